"""A queue of yielding vehicles whose wave has passed closes up on the ``--net`` path (issue
22, session 12: on ``rand-seed11`` at 300 veh/h vehicles off their slot stood 40-70 m before
junction 6 for 250 s, their leader 30-80 m ahead, until SUMO teleported them: their time to
go had gone negative while they stood, the tracker fell back to its explicit law, and that law
never accelerates from a standstill behind a leader, standing or not).

On the T junction of :mod:`t_junction`, a and b both take SC -> CN (served by phase). The
test stands a about 35 m before its stop line, then b about 30 m behind a, puts b off its
slot once its time to go is negative (its phase runs on while it stands, as in a queue) and
keeps a standing: within 20 s b must close up 10 m on a, a headway behind it at least,
where before the fix it stood where it was. (The test ends there: SUMO's default vehicle
type, 5 m long with a 2.5 m minGap, would count the method's 6 m front-to-front standstill
spacing as a collision.)

Needs Eclipse SUMO; fails, not skips, without it.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest

from agent.controller.kuramoto import ControlOutput
from agent.scenario.model import load_scenario
from simulator_bridge.runs.simulate import SlotTally
from simulator_bridge.sumo.net_kuramoto import NetKuramotoControl
from tests.simulator_bridge.sumo.t_junction import t_junction_plant, t_net

pytestmark = pytest.mark.sumo

ROUTES = {"a": ("SC", "CN"), "b": ("SC", "CN")}  # plant ids 0 and 1
A, B = 0, 1
DT = 0.1


def _stand_jerk(v: float, a: float) -> float:
    """Brake at about 2 m/s^2 to a stand, then hold it (jerk-limited to 3 m/s^3)."""
    target = -2.0 if v > 0.3 else -v / 0.5
    return float(np.clip((target - a) / DT, -3.0, 3.0))


def test_a_yielding_vehicle_whose_wave_has_passed_closes_up_behind_its_leader(
        tmp_path: Path) -> None:
    scenario = load_scenario("paper")
    with t_junction_plant(t_net(tmp_path), scenario, ROUTES) as (_mod, d, plant):
        ctl = NetKuramotoControl(d, scenario, plant, SlotTally())
        kur_step = ctl.kur.step
        t_go: list[float] = []  # b's time to go from the controller

        def step(*args: Any, **kw: Any) -> ControlOutput:
            out = kur_step(*args, **kw)
            rows = np.flatnonzero(args[0] == B)
            if rows.size:
                t_go.append(float(out.time_to_go_s[rows[0]]))
            return out

        ctl.kur.step = step  # type: ignore[method-assign]
        sc = next(s.index for s in d.graph.segments if s.lane_id.startswith("SC_"))
        t0 = s0 = None
        s_b: list[tuple[float, float, float]] = []  # (t, b's s, a's s) after t0
        for k in range(900):
            obs = plant.observe()
            cmd = ctl(obs, k)
            jerk = np.asarray(cmd.jerk_mps3, dtype=np.float64).copy()
            row = {int(v): r for r, v in enumerate(obs.ids.tolist())}
            ra, rb = row.get(A), row.get(B)
            t = obs.t_s
            hold_a = t0 is None or t < t0 + 20.0
            if ra is not None and hold_a and int(obs.seg[ra]) == sc and obs.s_m[ra] >= -60.0:
                jerk[ra] = _stand_jerk(float(obs.v_mps[ra]), float(obs.a_mps2[ra]))
            if rb is not None and t0 is None and int(obs.seg[rb]) == sc and obs.s_m[rb] >= -85.0:
                vb, ab = float(obs.v_mps[rb]), float(obs.a_mps2[rb])
                if (ra is not None and vb < 0.05 and abs(ab) < 0.05 and obs.v_mps[ra] < 0.05
                        and t_go and t_go[-1] < 0.0):
                    # both stand, b's wave has passed: b off its slot, left to the control
                    t0, s0 = t, float(obs.s_m[rb])
                    ctl.off_slot[B] = ctl._next_move(obs, rb)
                else:
                    jerk[rb] = _stand_jerk(vb, ab)
            if t0 is not None and rb is not None and ra is not None and t <= t0 + 20.0:
                s_b.append((t, float(obs.s_m[rb]), float(obs.s_m[ra])))
            plant.apply(jerk_mps3=jerk)
            if t0 is not None and (t > t0 + 20.0 or (s_b and s_b[-1][1] - s0 >= 10.0)):
                break
        collisions = len(plant.collision_pairs)
    assert t0 is not None and s0 is not None, "a and b were never both standing on SC"
    t_end, s_end, a_end = s_b[-1]
    assert a_end - s0 >= 25.0, (s0, a_end)  # b stood well behind a
    # b closed up: 10 m nearer within 20 s, and it stays a headway behind a
    assert s_end - s0 >= 10.0, (s0, s_end, a_end)
    assert t_end - t0 <= 20.0 + 1e-9
    assert max(t_go[-len(s_b):]) < 0.0  # its wave had passed all along
    assert all(sa - sb >= d.params.safety_distance_m for _, sb, sa in s_b), s_b[-3:]
    assert collisions == 0
