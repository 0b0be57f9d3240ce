"""`kv2x sumo run`: a run that cannot run says why, and the report names what ran (issue 23)."""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path

import pytest

from kv2x.cli import build_parser, main
from kv2x.cli_sumo_flags import RUN_FLAG_MODES, unapplied_flags

NETS = Path(__file__).resolve().parents[2] / "simulator_bridge" / "nets"
RAND = NETS / "rand-seed11.net.xml"


def _args(argv: list[str]) -> argparse.Namespace:
    return build_parser().parse_args(["sumo", "run", *argv])


# (argv, flag named in the error, words naming the mode)
UNAPPLIED = [
    (["--rate-veh-h", "300"], "--rate-veh-h", "on the scenario's grid"),
    (["--lanes", "rightmost"], "--lanes", "on the scenario's grid"),
    (["--penetration", "0.5"], "--penetration", "on the scenario's grid"),
    (["--amber", "3"], "--amber", "on the scenario's grid"),
    (["--agent-seed", "4"], "--agent-seed", "on the scenario's grid"),
    (["--pacemaker-weight", "0"], "--pacemaker-weight", "on the scenario's grid"),
    (["--net", str(RAND), "--sigma", "0.2"], "--sigma", "with --net"),
    (["--net", str(RAND), "--tau", "1"], "--tau", "with --net"),
    (["--net", str(RAND), "--sumo-seed", "3"], "--sumo-seed", "with --net"),
    (["--net", str(RAND), "--backend", "traci"], "--backend", "with --net"),
    (["--net", str(RAND), "--compare"], "--compare", "with --net"),
    (["--controller", "mixed", "--no-plots"], "--no-plots", "with --controller mixed"),
    (["--controller", "mixed", "--compare"], "--compare", "with --controller mixed"),
]


@pytest.mark.parametrize(("argv", "flag", "mode"), UNAPPLIED, ids=[u[1] for u in UNAPPLIED])
def test_a_flag_its_mode_does_not_apply_is_an_error_naming_it(
    argv: list[str], flag: str, mode: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "o"
    assert main(["sumo", "run", *argv, "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("kv2x sumo run: ") and err.count("\n") == 1
    assert flag in err and f"not applied {mode}" in err
    assert not out.exists()  # refused before any work


def test_every_listed_flag_exists_and_applied_flags_pass() -> None:
    dests = set(vars(_args([])))
    assert set(RUN_FLAG_MODES) <= dests
    for argv in (["--net", str(RAND), "--rate-veh-h", "300", "--lanes", "rightmost",
                  "--no-plots"],
                 ["--controller", "mixed", "--penetration", "0.5", "--amber", "3",
                  "--sigma", "0.2", "--backend", "traci"],
                 ["--compare", "--no-plots", "--sigma", "0.2", "--sumo-seed", "2"],
                 ["--net", str(RAND), "--backend", "libsumo"]):  # the default, given: applied
        args = _args(argv)
        assert unapplied_flags(args, args.run_flag_defaults) is None, argv


def _square_net() -> Path:
    import sumo

    return Path(os.path.dirname(sumo.__file__)) / "tools" / "game" / "square" / "square.net.xml"


@pytest.mark.sumo
def test_a_network_without_entries_is_an_error_naming_it(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """The wheel's game/square (12 signals, every edge fed by a junction): no vehicle can
    enter, so the run is refused instead of reporting zeros."""
    net = _square_net()
    assert net.is_file()
    argv = ["sumo", "run", "--net", str(net), "--duration", "300", "--controller", "both",
            "--out", str(tmp_path / "o")]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert "square.net.xml" in err and "no entry edge" in err
    assert not (tmp_path / "o" / "summary.json").exists()


@pytest.mark.sumo
def test_a_demand_without_vehicles_is_an_error_naming_it(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    argv = ["sumo", "run", "--net", str(RAND), "--rate-veh-h", "1", "--duration", "2",
            "--out", str(tmp_path / "o")]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert "produces no vehicle" in err and "1 veh/h per entry edge on 7 entry edge" in err
    assert "2 s (seed 1)" in err


@pytest.mark.parametrize("controller", ["baseline", "mixed"])
def test_a_grid_demand_without_vehicles_is_an_error_naming_it(
    controller: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    argv = ["sumo", "run", "--duration", "0.5", "--controller", controller,
            "--out", str(tmp_path / "o")]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.startswith("kv2x sumo run: the demand produces no vehicle")
    assert "on 6 entries for 0.5 s (seed 1)" in err and "Traceback" not in err


@pytest.mark.sumo
def test_the_report_names_the_network_and_demand_run(tmp_path: Path) -> None:
    out = tmp_path / "o"
    assert main(["sumo", "run", "--net", str(RAND), "--rate-veh-h", "300", "--duration", "20",
                 "--seed", "3", "--controller", "baseline", "--no-plots",
                 "--out", str(out)]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["scenario"]["demand"]["rate_veh_h"] == 300.0  # not the preset's 750
    assert summary["rate_veh_h_per_entry"] == 300.0 and len(summary["entry_edges"]) == 7
    md = (out / "report.md").read_text()
    assert f"- network: `{RAND}`" in md
    assert "- demand: 300 veh/h per entry on 7 entry edges for 20 s, seed 3" in md


def test_a_grid_run_that_would_count_no_vehicle_is_an_error_naming_the_window(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """The paper scenario counts vehicles 100 to 1,600: 60 s of its demand draws fewer, so the
    run would report nothing (it exited 0 with ``vehicles_counted 0``); it says why instead."""
    argv = ["sumo", "run", "--duration", "60", "--controller", "kuramoto",
            "--out", str(tmp_path / "o")]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.startswith("kv2x sumo run: no vehicle would be counted")
    assert "metrics.first_vehicle = 100" in err and "Traceback" not in err
    assert not (tmp_path / "o").exists()
