"""The yield rule's view of the others (simulator_bridge/sumo/net_passages.Passages) on SUMO
(the T junction of test_sumo_lanes): restricted to some movements it is the full view filtered
to them, in the same order (the control builds only the foes of its candidates' movements,
the only ones the yield rule reads); each passage's box progress follows the route (issue 23:
the run's wall time)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest


@pytest.mark.sumo
def test_passages_restricted_to_movements_are_the_full_view_filtered(tmp_path: Path) -> None:
    from agent.scenario.model import load_scenario
    from simulator_bridge.runs.simulate import SlotTally
    from simulator_bridge.sumo.net_kuramoto import NetKuramotoControl
    from tests.simulator_bridge.sumo.t_junction import t_junction_plant, t_net

    scenario = load_scenario("paper")
    routes = {"ours": ("SC", "CN"), "theirs": ("WC", "CE"), "third": ("EC", "CW")}
    with t_junction_plant(t_net(tmp_path), scenario, routes) as (_mod, d, plant):
        plant.controlled = np.array([True, False, True])
        ctl = NetKuramotoControl(d, scenario, plant, SlotTally())
        for _ in range(30):
            obs = plant.observe()
            plant.apply(jerk_mps3=np.zeros(obs.ids.size))
        obs = plant.observe()
        assert sorted(obs.ids.tolist()) == [0, 1, 2]
        hold = np.full(obs.ids.size, math.inf)
        hold[obs.ids.tolist().index(0)] = -1.0  # ours held at its stop line
        full = ctl._others(obs, hold)
        seen = sorted({o.move for o in full})
        assert len(seen) >= 3
        for moves in ({seen[0]}, set(seen[1:]), set(), set(seen)):
            got = ctl._others(obs, hold, moves)
            assert got == [o for o in full if o.move in moves]
    # the held vehicle is held at its next box only; every passage of ours at its box
    # progress: less than the length to its stop line ahead (negative), along its route
    row = obs.ids.tolist().index(0)
    mine = [o for o in full if o.vehicle_id == 0]
    assert mine and mine[0].held and all(not o.held for o in mine[1:])
    assert mine[0].prog_m == pytest.approx(float(obs.s_m[row]))
    g = d.graph
    assert all(o.move in {m.index for m in g.movements} for o in full)
