"""``kv2x sumo run --net`` under ``kuramoto`` with the fallback slots (issue 22: fallback
movements reserve too; simulator_bridge/sumo/net_fallback_slots.py): on the shipped two-way
grid with fallback traffic, vehicles at fallback stop lines are granted slots (some of them a
later one while standing) and cross in them, and the run stays free of collisions, conflicts
and headway violations, with every crossing at least the design gap apart less the one-step
slot tolerance.

Needs Eclipse SUMO; fails, not skips, without it.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from agent.scenario.model import load_scenario
from kv2x.cli_design_net import net_design
from simulator_bridge.sumo.example_nets import example_net
from simulator_bridge.sumo.net_run import run_net

pytestmark = pytest.mark.sumo

GRID = example_net("two-way-grid")


def test_fallback_vehicles_take_slots_and_the_run_stays_safe(tmp_path: Path) -> None:
    sc = load_scenario("paper-safe")
    sc = sc.model_copy(update={
        "demand": sc.demand.model_copy(update={"duration_s": 40.0, "seed": 5}),
        "sim": sc.sim.model_copy(update={"drain_s": 60.0}),
    })
    d = net_design(sc, str(GRID), "single")
    _, s = run_net(d, sc, GRID, controller="kuramoto", rate_veh_h=500.0, out_dir=tmp_path,
                  fallback_slots=True)
    assert (s["collisions"], s["monitor_collisions"], s["conflicts"],
            s["headway_violations"]) == (0, 0, 0, 0)
    slots = s["fallback_slots"]
    assert isinstance(slots, dict)
    assert slots["grants"] > 0 and slots["confirmed"] > 0, slots
    fb = s["fallback"]
    assert isinstance(fb, dict) and fb["fallback_released"] > 0, fb
    pet = s["pet_s_min"]
    assert pet is None or (isinstance(pet, float) and pet >= d.safety_gap_s - sc.sim.dt_s), pet
