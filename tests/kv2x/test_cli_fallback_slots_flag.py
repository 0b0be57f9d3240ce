"""`kv2x sumo run --fallback-slots / --no-fallback-slots` (issue 22, the fallback slots of
`--net`): parsed with its default unset (the run's own default,
simulator_bridge/sumo/net_run.py FALLBACK_SLOTS_DEFAULT), applied with --net and --sumocfg,
an error naming it on the scenario's grid."""

from __future__ import annotations

import argparse
from pathlib import Path

import pytest

from kv2x.cli import build_parser, main
from kv2x.cli_sumo_flags import unapplied_flags
from kv2x.cli_sumocfg import sumocfg_flag_problem

RAND = Path(__file__).resolve().parents[2] / "simulator_bridge" / "nets" / "rand-seed11.net.xml"


def _args(argv: list[str]) -> argparse.Namespace:
    return build_parser().parse_args(["sumo", "run", *argv])


def test_the_flag_parses_both_ways_and_defaults_to_the_runs_default() -> None:
    assert _args([]).fallback_slots is None
    assert _args(["--fallback-slots"]).fallback_slots is True
    assert _args(["--no-fallback-slots"]).fallback_slots is False


@pytest.mark.parametrize("flag", ["--fallback-slots", "--no-fallback-slots"])
def test_it_is_applied_with_net_and_sumocfg(flag: str) -> None:
    a = _args(["--net", str(RAND), flag])
    assert unapplied_flags(a, a.run_flag_defaults) is None
    b = _args(["--sumocfg", "x.sumocfg", flag])
    assert sumocfg_flag_problem(b, b.run_flag_defaults) is None


def test_on_the_grid_it_is_an_error_naming_it(tmp_path: Path,
                                              capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "o"
    assert main(["sumo", "run", "--no-fallback-slots", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "--no-fallback-slots" in err and "not applied on the scenario's grid" in err
    assert not out.exists()
