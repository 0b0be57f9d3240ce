"""The entry admission on the ``--net`` path (issue 22: above what the boxes serve, the
network gridlocked instead of holding vehicles at their entries). On the T junction of
:mod:`t_junction` two vehicles both bound for CE: a from S (a right turn), b from W (the
straight). With room for one vehicle per segment, b is held at its stop line while a is on
CE (or admitted towards it) and crosses only once a has left.

Needs Eclipse SUMO; fails, not skips, without it.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from agent.scenario.model import load_scenario
from infrastructure.roads.admission import AdmissionParams
from simulator_bridge.runs.simulate import SlotTally
from simulator_bridge.sumo.net_kuramoto import NetKuramotoControl
from tests.simulator_bridge.sumo.t_junction import t_junction_plant, t_net

pytestmark = pytest.mark.sumo

ROUTES = {"a": ("SC", "CE"), "b": ("WC", "CE")}  # plant ids 0 and 1
A, B = 0, 1


def test_a_vehicle_waits_at_its_entry_while_its_route_is_full(tmp_path: Path) -> None:
    scenario = load_scenario("paper")
    with t_junction_plant(t_net(tmp_path), scenario, ROUTES) as (_mod, d, plant):
        ce = [s.index for s in d.graph.segments if s.lane_id.startswith("CE_")]
        ctl = NetKuramotoControl(d, scenario, plant, SlotTally(),
                                 admission=AdmissionParams(fill_share=1e-3))
        assert ctl.admission.room[ce].tolist() == [1.0] * len(ce)
        a_left = b_in_box = None
        b_held_steps = 0
        for step in range(900):
            obs = plant.observe()
            if not obs.ids.size and step > 0:
                break
            cmd = ctl(obs, step)
            ids = obs.ids.tolist()
            if A not in ids and a_left is None and step > 0:
                a_left = obs.t_s
            if B in ids:
                k = ids.index(B)
                sg = int(obs.seg[k])
                if B not in ctl.admission.admitted:
                    b_held_steps += 1
                    assert obs.s_m[k] < 0.0  # before its stop line
                in_box = int(obs.move[k]) >= 0 and obs.s_m[k] < -plant.length_m[sg]
                if in_box and b_in_box is None:
                    b_in_box = obs.t_s
            plant.apply(jerk_mps3=np.asarray(cmd.jerk_mps3))
        rep = ctl.admission.report.as_dict()
    assert a_left is not None and b_in_box is not None, (a_left, b_in_box)
    assert b_held_steps > 50, b_held_steps
    assert b_in_box >= a_left  # it waited for a to leave its route
    assert rep["vehicles_held"] == 1 and rep["vehicles_admitted"] == 2, rep
    assert ctl.admission.report.wait_s[A] == 0.0 and ctl.admission.report.wait_s[B] > 5.0
