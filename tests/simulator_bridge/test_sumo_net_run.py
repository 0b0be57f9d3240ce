"""``kv2x sumo run --net``: SUMO as the plant on an imported network (issue 14).

These tests need Eclipse SUMO (``eclipse-sumo``, ``libsumo``, ``sumolib``); they fail, not
skip, without them.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest

from core.scenario import load_scenario
from kv2x.cli import main
from kv2x.cli_design_net import net_design
from simulator_bridge.sumo_example_nets import example_net
from simulator_bridge.sumo_net_run import NetSumoRun, net_routes, served_movements

pytestmark = pytest.mark.sumo

GRID = example_net("two-way-grid")


def _run(d, tmp: Path, controller: str, rate: float = 600.0):  # type: ignore[no-untyped-def]
    sc = load_scenario("paper")
    run = NetSumoRun(d, sc, GRID, controller=controller, rate_veh_h=rate, seed=11,
                     duration_s=90.0, drain_s=90.0, out_dir=tmp)
    return run.run()


def test_routes_use_only_movements_served_by_phase() -> None:
    d = net_design(load_scenario("paper"), str(GRID), "single")
    served = served_movements(d)
    routes = net_routes(d)
    assert routes and all(set(r.movements) <= served for r in routes)
    # the movement that yields in each violated slot pair is not served
    for r in d.rows:
        if not r.held:
            assert r.row.conflict is not None and r.row.conflict.yielder not in served


def test_kuramoto_on_the_two_way_grid_is_safe_and_wrong_offsets_are_not(tmp_path: Path) -> None:
    d = net_design(load_scenario("paper"), str(GRID), "single")
    s = _run(d, tmp_path, "kuramoto")
    assert s["vehicles_counted"] == s["vehicles"] > 50
    assert (s["collisions"], s["conflicts"], s["headway_violations"], s["teleports"]) == (0,) * 4
    # the monitors can fail: the same run with every offset 0 has crossing flows in phase
    bad = dataclasses.replace(d, offsets_rad=np.zeros_like(d.offsets_rad))
    s_bad = _run(bad, tmp_path, "kuramoto")
    assert s_bad["conflicts"] > 0


def test_cli_sumo_run_net(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "o"
    assert main(["sumo", "run", "--net", str(GRID), "--rate-veh-h", "300", "--seed", "12",
                 "--duration", "60", "--controller", "both", "--out", str(out)]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert set(summary["runs"]) == {"baseline", "kuramoto"}
    for r in summary["runs"].values():
        assert {"collisions", "conflicts", "headway_violations", "teleports",
                "delay_s_per_km_mean", "vehicles_counted"} <= set(r)
    assert summary["design"]["violated_constraints"] == 4
    capsys.readouterr()
    assert main(["sumo", "run", "--net", str(GRID), "--controller", "actuated",
                 "--out", str(out)]) == 2
    assert "--controller actuated with --net" in capsys.readouterr().err
    assert main(["sumo", "run", "--net", str(GRID), "--rate-veh-h", "0", "--out", str(out)]) == 2
    assert "--rate-veh-h must be in (0, 3600]" in capsys.readouterr().err
