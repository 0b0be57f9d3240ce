"""The entry admission on the ``--net`` path (issue 22: above what the boxes serve, the
network gridlocked instead of holding vehicles at their entries; then vehicles held at their
first stop line stood there until SUMO teleported them). On the T junction of
:mod:`t_junction` two vehicles both bound for CE: a from S (a right turn), b from W (the
straight), both arriving at 0 s. With room for one vehicle per segment, b waits in the point
queue outside the network (SUMO is not told of it) while a is on its route, and is added to
SUMO only once a has left.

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


def test_a_vehicle_waits_outside_the_network_while_its_route_is_full(tmp_path: Path) -> None:
    scenario = load_scenario("paper")
    with t_junction_plant(t_net(tmp_path), scenario, ROUTES, gated=True) as (_mod, d, plant):
        ce = [s.index for s in d.graph.segments if s.lane_id.startswith("CE_")]
        ctl = NetKuramotoControl(d, scenario, plant, SlotTally(),
                                 admission=AdmissionParams(fill_share=1e-3))
        assert ctl.admission.room[ce].tolist() == [1.0] * len(ce)
        a_left = None
        b_queued_steps = 0
        for step in range(900):
            obs = plant.observe()
            if not obs.ids.size and step > 0 and not ctl.queue:
                break
            cmd = ctl(obs, step)
            ids = obs.ids.tolist()
            if A not in ids and a_left is None and step > 0:
                a_left = obs.t_s
            if B in ctl.queue:
                b_queued_steps += 1
                # held outside: not in SUMO, not observed, not admitted
                assert B not in ids and not plant.added[B] and B not in ctl.admission.admitted
            plant.apply(jerk_mps3=np.asarray(cmd.jerk_mps3))
        rep = ctl.admission.report.as_dict()
        b_in = float(plant.depart_s[B])
        collisions = len(plant.collision_pairs)
    assert a_left is not None and np.isfinite(b_in), (a_left, b_in)
    assert b_queued_steps > 50, b_queued_steps
    assert b_in >= a_left  # SUMO inserted it only after a had left its route
    assert rep["vehicles_held"] == 1 and rep["vehicles_admitted"] == 2, rep
    assert rep["still_held"] == 0 and rep["queue_max_veh"] == 1, rep
    assert ctl.admission.report.wait_s[A] == 0.0 and ctl.admission.report.wait_s[B] > 5.0
    assert collisions == 0
