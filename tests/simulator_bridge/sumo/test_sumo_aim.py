"""``kv2x sumo run --controller aim``: the AIM reservation competitor on SUMO, on the shipped
random network (``--net``) and on the scenario's grid. Short libsumo runs with every safety
check of the other controllers: SUMO's collisions (junctions checked), our monitors
(collisions, headway violations, conflicts of foe movements, PET) and teleports.

These tests need Eclipse SUMO (``eclipse-sumo``, ``libsumo``, ``sumolib``); they fail, not
skip, without them.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from agent.scenario.model import Scenario, load_scenario
from kv2x.cli_design_net import net_design
from simulator_bridge.sumo.example_nets import example_net
from simulator_bridge.sumo.net_run import run_net
from simulator_bridge.sumo.run import run_sumo, summarize_sumo

pytestmark = pytest.mark.sumo


def _short(name: str, duration_s: float, seed: int, rate_veh_h: float,
           drain_s: float = 60.0) -> Scenario:
    sc = load_scenario(name)
    return sc.model_copy(update={
        "demand": sc.demand.model_copy(update={"duration_s": duration_s, "seed": seed,
                                               "rate_veh_h": rate_veh_h}),
        "sim": sc.sim.model_copy(update={"drain_s": drain_s}),
    })


def test_aim_on_the_random_network_is_collision_free_and_keeps_g(tmp_path: Path) -> None:
    sc = _short("paper", 90.0, 5, 600.0, drain_s=240.0)  # long routes: 230 s for the last
    net = example_net("rand-seed11")
    d = net_design(sc, str(net), "single")
    _res, out = run_net(d, sc, net, controller="aim", rate_veh_h=600.0, out_dir=tmp_path)
    total = out["vehicles_total"]
    assert isinstance(total, int) and total > 50
    assert out["collisions"] == 0 and out["monitor_collisions"] == 0
    assert out["conflicts"] == 0 and out["headway_violations"] == 0
    assert out["teleports"] == 0
    assert out["vehicles_finished"] == out["vehicles_total"]
    pet = out["pet_s_min"]
    assert pet is None or (isinstance(pet, float) and pet >= d.safety_gap_s)
    aim = out["aim"]
    assert isinstance(aim, dict) and aim["granted"] > 0 and aim["revoke_failed"] == 0


def test_aim_on_the_sumo_grid_is_collision_free(tmp_path: Path) -> None:
    sc = _short("paper-safe", 60.0, 5, 600.0)
    run = run_sumo(sc, "aim", tmp_path)
    out = summarize_sumo(run)
    total = out["vehicles_total"]
    assert isinstance(total, int) and total > 30
    assert out["collisions"] == 0 and out["monitor_collisions"] == 0
    assert out["conflicts"] == 0 and out["headway_violations"] == 0
    assert out["teleports"] == 0
    aim = out["aim"]
    assert isinstance(aim, dict) and aim["granted"] > 0
