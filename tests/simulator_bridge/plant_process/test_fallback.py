"""The vehicles' fallback law (:mod:`simulator_bridge.plant_process.fallback`) against closed-form
kinematics: vehicles on the paper grid's first entry segment (``H0-0``, 200 m, its stop line at
``s = 0``), integrated with the plant's triple integrator, every command missing."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from agent.design.network_design import design
from agent.safety.safe_following import SupervisorParams, step_state, stop_distance_m
from agent.scenario.model import PAPER
from agent.tracker.dynamics import triple_integrator_step
from simulator_bridge.plant.grid import Observation
from simulator_bridge.plant_process.fallback import (
    CommandDropper,
    FallbackLaw,
    FallbackPolicy,
    VehicleFallback,
)

NET = design(PAPER).network
DT = 0.1
P = SupervisorParams(headway_m=6.0)
SEG = 0  # H0-0: entry segment into intersection 0, next segment 1
LEN = 4.5  # vehicle length [m]


def _obs(s: np.ndarray, v: np.ndarray, a: np.ndarray, t_s: float = 0.0) -> Observation:
    """Vehicles in one lane of segment SEG, row 0 ahead; each one's leader the row before."""
    n = s.size
    leader = np.arange(-1, n - 1, dtype=np.int64)
    lead_s = np.where(leader >= 0, s[np.maximum(leader, 0)], np.inf)
    return Observation(
        t_s=t_s, ids=np.arange(n, dtype=np.int64), seg=np.full(n, SEG, np.int64),
        move=np.full(n, -1, np.int64), s_m=s.astype(float), v_mps=v.astype(float),
        a_mps2=a.astype(float), entered=np.zeros(n, bool), leader=leader, leader_s_m=lead_s,
        leader_same_segment=leader >= 0, next_seg=np.full(n, 1, np.int64),
    )


def _advance(
    s: np.ndarray, v: np.ndarray, a: np.ndarray, u: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """One step of the grid plant (GridPlant.apply): exact under constant jerk, the speed
    saturating at 0 (brakes hold a stopped vehicle)."""
    x = triple_integrator_step(np.column_stack([s, v, a]), u, DT)
    neg = x[:, 1] < 0.0
    x[neg, 1] = 0.0
    x[neg, 2] = np.maximum(x[neg, 2], 0.0)
    return x[:, 0], x[:, 1], x[:, 2]


def _emergency(v: float, a: float) -> float:
    """The leader's jerk of an emergency stop (the profile the invariant assumes)."""
    if v <= 0.0:
        return max(-a, 0.0) / DT
    return max(-P.emergency_jerk_mps3, (-P.emergency_decel_mps2 - a) / DT)


def _run(
    s0: list[float], v0: list[float], a0: list[float], jerk0: list[float], steps: int,
    policy: FallbackPolicy, leader_brakes: bool = False,
) -> tuple[list[Observation], VehicleFallback]:
    """Every vehicle without a command for ``steps`` steps (``leader_brakes``: row 0 answers
    with an emergency stop instead); their last granted jerk ``jerk0``."""
    vids = [str(i) for i in range(len(s0))]
    fb = VehicleFallback(FallbackLaw(NET, P, DT, policy), vids, CommandDropper())
    s, v, a = (np.asarray(x, dtype=float) for x in (s0, v0, a0))
    jerk = np.asarray(jerk0, dtype=float)
    need = {vid: i for i, vid in enumerate(vids)}
    fb.drive(_obs(s, v, a), need, dict(need), {}, jerk, np.zeros(len(vids), np.int64))
    misses = np.zeros(len(vids), np.int64)
    seen = []
    for k in range(steps):
        obs = _obs(s, v, a, k * DT)
        seen.append(obs)
        got: dict[str, Any] = {}
        if leader_brakes:
            got["0"] = object()
            jerk[0] = _emergency(float(v[0]), float(a[0]))
        misses = np.where([vid in got for vid in vids], 0, misses + 1)
        fb.drive(obs, need, got, {}, jerk, misses)
        s, v, a = _advance(s, v, a, jerk)
    seen.append(_obs(s, v, a, steps * DT))
    return seen, fb


def test_follower_holding_a_throttle_stops_behind_a_braking_leader() -> None:
    """The follower's last command is full throttle (+3 m/s^3) and never comes again; its
    leader brakes at the emergency profile to a stop. Holding the jerk alone runs into it
    (checked below); the law keeps the front gap >= the headway, and the follower stops."""
    s0, v0, a0 = [-100.0 + 20.0, -100.0], [14.0, 14.0], [0.0, 0.0]
    seen, fb = _run(s0, v0, a0, [0.0, 3.0], 120, FallbackPolicy(plan_valid_steps=1000),
                    leader_brakes=True)
    gaps = [float(o.s_m[0] - o.s_m[1]) for o in seen]
    assert min(gaps) >= P.headway_m - 1e-6
    assert seen[-1].v_mps[1] == 0.0
    assert fb.counts["steps"] == 120 and fb.counts["held_plan_steps"] == 120
    assert fb.counts["bounded_steps"] > 0
    assert fb.report()["per_vehicle"] == {"1": 120}
    # the same run with the jerk merely held: the follower hits the leader
    s, v, a = (np.asarray(x) for x in (s0, v0, a0))
    worst = np.inf
    for _ in range(120):
        s, v, a = _advance(s, v, a, np.array([_emergency(float(v[0]), float(a[0])), 3.0]))
        worst = min(worst, float(s[0] - s[1]))
    assert worst < LEN


def test_lone_vehicle_stops_before_its_stop_line_after_the_plan_expires() -> None:
    """80 m before the line at 15 m/s, no command after its last (+1 m/s^3): it holds that for
    ``plan_valid_steps`` steps, then brakes at most comfortably and stops before the line,
    within the comfortable stopping distance of the point where its plan expired."""
    seen, fb = _run([-80.0], [15.0], [0.0], [1.0], 300, FallbackPolicy(plan_valid_steps=3))
    s = np.array([float(o.s_m[0]) for o in seen])
    v = np.array([float(o.v_mps[0]) for o in seen])
    acc = np.array([float(o.a_mps2[0]) for o in seen])
    assert s.max() <= -P.hold_margin_m + 1e-6
    assert v[-1] == 0.0
    assert acc.min() >= -P.comfort_decel_mps2 - 1e-9  # no emergency braking was needed
    assert fb.counts["held_plan_steps"] == 3
    assert fb.counts["braking_steps"] == 297
    # after the held plan: 3 steps of +1 m/s^3 from (15, 0)
    s3, v3, a3 = step_state(np.array([-80.0]), np.array([15.0]), np.array([0.0]),
                            np.array([1.0]), 3 * DT)
    assert s3[0] + float(stop_distance_m(v3, a3, P.comfort_decel_mps2, P.comfort_jerk_mps3)[0]
                         ) < 0  # a comfortable stop was possible, so it was not committed


def test_committed_vehicle_holds_its_speed_through_the_box() -> None:
    """4 m before the line at 15 m/s it cannot stop comfortably any more: it is committed and
    keeps its speed (acceleration driven to 0 within the comfort jerk) over the line."""
    seen, fb = _run([-4.0], [15.0], [0.5], [0.0], 3, FallbackPolicy(plan_valid_steps=0))
    assert fb.counts["committed_steps"] == 3 and fb.counts["braking_steps"] == 0
    assert seen[-1].s_m[0] > 0.0  # over the stop line (into the box)
    # a = 0.5 - 0.3 * 0.1 per step, never below 0: speed only grows from 15
    assert all(float(o.v_mps[0]) >= 15.0 for o in seen)


def test_queue_of_five_without_commands_keeps_the_headway() -> None:
    """Five vehicles 12 m apart at 12 m/s, all accelerating (last jerk +2), no commands for
    20 s: every gap stays >= the headway, the first stops before the line, all stop."""
    s0 = [-60.0 - 12.0 * k for k in range(5)]
    seen, fb = _run(s0, [12.0] * 5, [0.5] * 5, [2.0] * 5, 200, FallbackPolicy())
    gaps = np.array([o.s_m[:-1] - o.s_m[1:] for o in seen])
    assert gaps.min() >= P.headway_m - 1e-6
    assert max(float(o.s_m[0]) for o in seen) <= -P.hold_margin_m + 1e-6
    assert np.all(seen[-1].v_mps == 0.0)
    assert fb.report()["vehicles"] == 5 and fb.counts["steps"] == 1000


def test_orphans_are_bounded_by_the_car_following_law() -> None:
    """An orphan's jerk (here a held +3) is lowered to keep the invariant behind a stopped
    leader 10 m ahead; a free orphan's is left alone."""
    law = FallbackLaw(NET, P, DT)
    fb = VehicleFallback(law, ["0", "1"], CommandDropper())
    obs = _obs(np.array([-20.0, -30.0]), np.array([0.0, 10.0]), np.array([0.0, 0.0]))
    jerk = np.array([3.0, 3.0])
    fb.drive(obs, {}, {}, {0: 0, 1: 0}, jerk, np.zeros(2, np.int64))
    assert jerk[0] == 3.0
    assert jerk[1] == -P.emergency_jerk_mps3
    assert fb.counts["orphan_bounded_steps"] == 1 and fb.counts["steps"] == 0


def test_dropper_drops_its_share_and_counts_a_drop_as_a_miss() -> None:
    got = {str(i): i for i in range(1000)}
    assert CommandDropper(0.0).drop(got) == got
    assert CommandDropper(1.0).drop(got) == {}
    d = CommandDropper(0.3, seed=7)
    kept = d.drop(got)
    assert 250 < 1000 - len(kept) < 350 and d.dropped == 1000 - len(kept)
    assert kept == CommandDropper(0.3, seed=7).drop(got)  # seeded
    fb = VehicleFallback(FallbackLaw(NET, P, DT), list(got), CommandDropper(1.0))
    counters = {"missed_deadlines": 2, "steps_with_miss": 0}
    need = {"a": 0, "b": 1}
    assert fb.drop({"a": 1, "b": 2}, need, counters) == {}
    assert counters == {"missed_deadlines": 4, "steps_with_miss": 1, "dropped_cmds": 2}


@pytest.mark.parametrize("share", [-0.1, 1.5, float("nan")])
def test_dropper_refuses_a_share_outside_zero_one(share: float) -> None:
    with pytest.raises(ValueError, match="drop_command_share"):
        CommandDropper(share)


def test_policy_refuses_negative_plan_steps() -> None:
    with pytest.raises(ValueError, match="plan_valid_steps=-1"):
        FallbackPolicy(plan_valid_steps=-1)
