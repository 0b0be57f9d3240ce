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

from agent.scenario.model import Scenario, load_scenario
from kv2x.cli import main
from kv2x.cli_design_net import net_design
from simulator_bridge.runs.simulate import run, summarize
from simulator_bridge.sumo.example_nets import example_net
from simulator_bridge.sumo.net_plant import net_demand, served_movements
from simulator_bridge.sumo.net_run import run_net

pytestmark = pytest.mark.sumo

GRID = example_net("two-way-grid")


def _short(duration_s: float = 40.0, seed: int = 11) -> Scenario:
    sc = load_scenario("paper")
    return sc.model_copy(update={
        "demand": sc.demand.model_copy(update={"duration_s": duration_s, "seed": seed}),
        "sim": sc.sim.model_copy(update={"drain_s": 60.0}),
    })


def test_demand_routes_fallback_movements_too() -> None:
    d = net_design(load_scenario("paper"), str(GRID), "single")
    served = served_movements(d)
    fallback = {m.index for m in d.graph.movements} - served
    # the movement that yields in each violated slot pair is not served
    for r in d.rows:
        if not r.held:
            assert r.row.conflict is not None and r.row.conflict.yielder not in served
    dem = net_demand(d, 600.0, 120.0, 0.3, 11)
    moves = dem.route_moves[dem.route_moves >= 0]
    assert np.isin(moves, list(fallback)).any() and np.isin(moves, list(served)).any()
    # every route is connected by its movements
    g = d.graph
    for v in range(dem.n):
        segs = dem.routes[v][dem.routes[v] >= 0]
        for h in range(1, segs.size):
            m = g.movements[int(dem.route_moves[v, h])]
            assert (m.from_segment, m.to_segment) == (segs[h - 1], segs[h])


def test_kuramoto_with_fallback_traffic_is_safe_and_wrong_offsets_are_not(
    tmp_path: Path,
) -> None:
    sc = _short()
    d = net_design(sc, str(GRID), "single")
    _, s = run_net(d, sc, GRID, controller="kuramoto", rate_veh_h=600.0, out_dir=tmp_path)
    assert s["vehicles_finished"] > 20
    assert (s["collisions"], s["monitor_collisions"], s["conflicts"],
            s["headway_violations"]) == (0, 0, 0, 0)
    fb = s["fallback"]
    assert isinstance(fb, dict)
    assert fb["vehicles_routed"] > 0 and fb["fallback_released"] > 0
    assert fb["fallback_wait_s_mean"] is not None and fb["fallback_wait_s_mean"] >= 0.0
    assert isinstance(s["teleports"], int)
    # the monitors can fail: the same run with every offset 0 has crossing flows in phase
    bad = dataclasses.replace(d, offsets_rad=np.zeros_like(d.offsets_rad))
    _, s_bad = run_net(bad, sc, GRID, controller="kuramoto", rate_veh_h=600.0, out_dir=tmp_path)
    assert s_bad["conflicts"] > 0


def test_cli_sumo_run_net_writes_what_simulate_writes(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "o"
    assert main(["sumo", "run", "--net", str(GRID), "--rate-veh-h", "300", "--seed", "12",
                 "--duration", "30", "--controller", "both", "--out", str(out)]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert (out / "report.md").is_file() and (out / "fuel_vs_delay.png").is_file()
    assert summary["plant"] == "sumo" and "plant: sumo" in (out / "report.md").read_text()
    assert set(summary["runs"]) == {"baseline", "kuramoto"}
    # the keys of kv2x simulate's runs (delay_by needs the grid's approaches; the box
    # supervisor and the slot reservation are the grid's gates, not run on a road network; SUMO
    # inserts vehicles through its own insertion queue: the bundled plant's entry link is not in it)
    bundled = summarize(run(_short(30.0), "kuramoto", record=False))
    entry_link = {"entry_delay_s_mean", "entry_queue_max_veh", "entry_link", "entry_fuel_g_mean"}
    want = set(bundled) - {"delay_by", "supervisor", "slot_reservation"} - entry_link
    for c, r in summary["runs"].items():
        only_kuramoto = {"slot_misses", "slot_miss_vehicles"} if c == "baseline" else set()
        assert want - only_kuramoto - set(r) == set()
        assert r["stops_mean"] is not None
        assert {"teleports", "sumo_fuel_g_mean", "monitor_collisions", "fallback"} <= set(r)
        assert r["fuel_g_mean"] > 0 and r["sumo_fuel_g_mean"] > 0
    assert summary["design"]["violated_constraints"] == 4
    capsys.readouterr()
    assert main(["sumo", "run", "--net", str(GRID), "--controller", "actuated",
                 "--out", str(out)]) == 2
    assert "--controller actuated with --net" in capsys.readouterr().err
    assert main(["sumo", "run", "--net", str(GRID), "--rate-veh-h", "0", "--out", str(out)]) == 2
    assert "--rate-veh-h must be in (0, 3600]" in capsys.readouterr().err


def test_sumo_fuel_covers_the_insertion_wait_as_our_model_does(tmp_path: Path) -> None:
    """SUMO's emissions device starts at the insertion; our model adds idle fuel from the
    demand's arrival. At 1800 veh/h per entry SUMO delays insertions, and SUMO's fuel must get
    that wait at HBEFA's idle rate (it did not: the two numbers covered different spans)."""
    import xml.etree.ElementTree as ET

    from simulator_bridge.sumo.hbefa import hbefa_idle_gps

    sc = _short(20.0, seed=12)
    d = net_design(sc, str(GRID), "single")
    res, s = run_net(d, sc, GRID, controller="baseline", rate_veh_h=1800.0, out_dir=tmp_path)
    fuel, delay = [], []
    for el in ET.parse(tmp_path / "tripinfo_net_baseline.xml").getroot().iter("tripinfo"):
        em = el.find("emissions")
        assert em is not None
        fuel.append(float(em.get("fuel_abs", "nan")) / 1000.0)  # mg -> g
        delay.append(float(el.get("departDelay", "nan")))
    waits = np.array(delay)
    assert s["vehicles_finished"] == len(fuel) > 0
    idle = hbefa_idle_gps("HBEFA4/PC_petrol_Euro-4")
    assert 0.3 < idle < 0.7  # HBEFA4's idling petrol car [g/s]
    assert idle * waits.mean() > 0.1  # the insertions were delayed: > 100x the tolerance
    want = float(np.mean(np.array(fuel) + idle * waits))
    assert s["sumo_fuel_g_mean"] == pytest.approx(want, abs=1e-3)
    assert s["sumo_fuel_idle_gps"] == idle
    # against our raw fuel of the same (counted, finished) vehicles, not the neutral mean over
    # every counted vehicle (unfinished ones completed at free speed)
    done = res.counted & res.finished
    ours = float(res.fuel_g[done].mean())
    assert s["sumo_fuel_ratio_to_model"] == pytest.approx(want / ours, rel=1e-3)
