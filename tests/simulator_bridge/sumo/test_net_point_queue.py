"""``kv2x sumo run --net --controller kuramoto`` holds vehicles in a point queue before SUMO
inserts them (issue 22): above what the boxes serve they wait outside the network, counted,
instead of standing at their first stop line until SUMO teleports them; their wait counts from
their arrival, at the boundary SUMO's departDelay gives the baseline (its vehicles are added at
their arrival, and SUMO counts from then to the start of the step that inserts them).

Needs Eclipse SUMO; fails, not skips, without it.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest

from agent.scenario.model import Scenario, load_scenario
from kv2x.cli_design_net import net_design
from simulator_bridge.sumo.example_nets import example_net
from simulator_bridge.sumo.net_run import run_net

pytestmark = pytest.mark.sumo

GRID = example_net("two-way-grid")


def _scenario(duration_s: float, drain_s: float) -> Scenario:
    sc = load_scenario("paper-safe")
    return sc.model_copy(update={
        "demand": sc.demand.model_copy(update={"duration_s": duration_s, "seed": 3}),
        "sim": sc.sim.model_copy(update={"drain_s": drain_s}),
    })


def _depart_delay(tripinfo: Path, n: int) -> np.ndarray:
    out = np.full(n, np.nan)
    for el in ET.parse(tripinfo).getroot().iter("tripinfo"):
        out[int(el.get("id", "-1"))] = float(el.get("departDelay", "nan"))
    return out


def test_above_capacity_vehicles_wait_outside_counted_from_their_arrival(tmp_path: Path) -> None:
    # 1,200 veh/h per entry on the grid: above what its boxes serve
    sc = _scenario(30.0, 90.0)
    d = net_design(sc, str(GRID), "single")
    res, s = run_net(d, sc, GRID, controller="kuramoto", rate_veh_h=1200.0, out_dir=tmp_path)
    adm = s["admission"]
    assert isinstance(adm, dict)
    assert adm["vehicles_held"] > 10 and adm["queue_max_veh"] > 5, adm
    assert (s["collisions"], s["conflicts"], s["headway_violations"], s["teleports"]) == (
        0, 0, 0, 0)
    assert int(str(s["vehicles_finished"])) > 30
    # the boundary: SUMO's departDelay counts from the add, the wait from the arrival: for
    # every finished vehicle wait - departDelay is its time in the point queue
    hold = res.extra["admission_hold_s"]
    assert isinstance(hold, np.ndarray)
    wait = res.admit_s - res.arrival_s
    dd = _depart_delay(tmp_path / "tripinfo_net_kuramoto.xml", res.demand.n)
    fin = np.isfinite(dd)
    assert fin.sum() == s["vehicles_finished"]
    np.testing.assert_allclose(wait[fin] - dd[fin], hold[fin], atol=1e-6)
    assert (hold[fin] > 1.0).sum() > 5
    # the ones still outside at the end count their wait up to the end, in the entry wait
    out = ~np.isfinite(hold)
    assert out.sum() == adm["still_held"]
    assert (wait[out] >= res.t_end_s - res.arrival_s[out] - 0.2).all()


def test_a_vehicle_admitted_at_its_arrival_waits_as_a_baseline_vehicle(tmp_path: Path) -> None:
    # light demand: the kuramoto vehicles are added at their arrival, as the baseline's; the
    # wait of both is SUMO's departDelay
    sc = _scenario(40.0, 60.0)
    d = net_design(sc, str(GRID), "single")
    for ctl in ("baseline", "kuramoto"):
        res, s = run_net(d, sc, GRID, controller=ctl, rate_veh_h=200.0, out_dir=tmp_path)
        dd = _depart_delay(tmp_path / f"tripinfo_net_{ctl}.xml", res.demand.n)
        wait = res.admit_s - res.arrival_s
        fin = np.isfinite(dd)
        assert fin.sum() == res.demand.n > 5
        if ctl == "kuramoto":
            adm = s["admission"]
            assert isinstance(adm, dict) and adm["vehicles_admitted"] == res.demand.n
            fin &= wait - dd > -1.0  # (every vehicle; a held one's wait exceeds departDelay)
            held = np.isclose(wait, dd, atol=1e-6)
            assert held.sum() >= res.demand.n - int(adm["vehicles_held"])
        else:
            np.testing.assert_allclose(wait[fin], dd[fin], atol=1e-6)
