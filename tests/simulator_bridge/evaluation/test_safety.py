"""The safety monitor on hand-made observations: a collision, a headway violation and a box
conflict are each flagged once; a clean step flags nothing."""

from __future__ import annotations

import numpy as np

from agent.design.network import MovementKind
from agent.design.network_design import design
from agent.scenario.model import PAPER
from simulator_bridge.evaluation.safety import SafetyMonitor
from simulator_bridge.plant.grid import Observation

NET = design(PAPER).network
LENGTH_M, WIDTH_M, HEADWAY_M = PAPER.vehicle.length_m, PAPER.vehicle.width_m, 6.0


def monitor() -> SafetyMonitor:
    return SafetyMonitor(NET, LENGTH_M, WIDTH_M, HEADWAY_M)


def obs(
    t_s: float, ids: list[int], seg: list[int], move: list[int], s_m: list[float],
    leader: list[int],
) -> Observation:
    """An observation of vehicles at rest-free cruise (10 m/s) with the given leaders."""
    n = len(ids)
    lead = np.asarray(leader, dtype=np.int64)
    s = np.asarray(s_m, dtype=np.float64)
    lead_s = np.where(lead >= 0, s[np.maximum(lead, 0)], np.inf)
    return Observation(
        t_s=t_s,
        ids=np.asarray(ids, dtype=np.int64),
        seg=np.asarray(seg, dtype=np.int64),
        move=np.asarray(move, dtype=np.int64),
        s_m=s,
        v_mps=np.full(n, 10.0),
        a_mps2=np.zeros(n),
        entered=np.zeros(n, dtype=bool),
        leader=lead,
        leader_s_m=lead_s,
        leader_same_segment=lead >= 0,
        next_seg=np.full(n, -1, dtype=np.int64),
    )


def follower_pair(gap_m: float, t_s: float = 0.0) -> Observation:
    """Vehicle 1 follows vehicle 0 on the first entry segment, ``gap_m`` front to front."""
    seg = NET.entries[0]
    return obs(t_s, [0, 1], [seg, seg], [-1, -1], [-50.0, -50.0 - gap_m], [-1, 0])


def test_clean_step_flags_nothing() -> None:
    m = monitor()
    m.check(follower_pair(LENGTH_M + HEADWAY_M + 1.0))
    rep = m.finish(0.1)
    assert (rep.collisions, rep.headway_violations, rep.conflicts) == (0, 0, 0)
    assert rep.min_front_gap_m == LENGTH_M + HEADWAY_M + 1.0


def test_headway_violation_flagged_once() -> None:
    m = monitor()
    gap = LENGTH_M + 1.0  # bodies apart, closer than the safety distance
    assert LENGTH_M <= gap < HEADWAY_M
    m.check(follower_pair(gap))
    m.check(follower_pair(gap, t_s=0.1))  # the same pair again: not counted twice
    rep = m.finish(0.2)
    assert (rep.collisions, rep.headway_violations, rep.conflicts) == (0, 1, 0)
    assert rep.events[0]["kind"] == "headway" and rep.events[0]["vehicles"] == [1, 0]


def test_collision_flagged() -> None:
    m = monitor()
    m.check(follower_pair(LENGTH_M - 0.5))  # bodies overlap by 0.5 m
    rep = m.finish(0.1)
    assert rep.collisions == 1
    assert rep.headway_violations == 1  # an overlap is also closer than the headway
    assert any(e["kind"] == "collision" for e in rep.events)


def _straight_into(inter: int, axis: int) -> int:
    for mv in NET.movements:
        if (
            mv.intersection == inter
            and mv.kind == MovementKind.STRAIGHT
            and int(NET.segments[mv.from_segment].axis) == axis
        ):
            return mv.index
    raise AssertionError(f"no straight movement on axis {axis} at intersection {inter}")


def _at_conflict_point(mv: int) -> tuple[int, float]:
    """(segment, s) of a vehicle whose front is at movement ``mv``'s collision point."""
    m = NET.movements[mv]
    seg = m.to_segment
    return seg, -(float(NET.length_m[seg]) + m.length_m) + m.to_conflict_m


def test_box_conflict_flagged_and_separated_crossings_not() -> None:
    mh, mv = _straight_into(0, 0), _straight_into(0, 1)
    (sh, xh), (sv, xv) = _at_conflict_point(mh), _at_conflict_point(mv)
    m = monitor()
    m.check(obs(0.0, [0, 1], [sh, sv], [mh, mv], [xh, xv], [-1, -1]))
    rep = m.finish(0.1)
    assert rep.conflicts == 1
    assert rep.events[0]["kind"] == "conflict" and rep.events[0]["vehicles"] == [0, 1]
    # one after the other through the same point: vehicle 0 is seen there at 0 s and gone at
    # 0.5 s, vehicle 1 is there at 1.5 s: no conflict, a gap of 1 s between the occupancies
    m = monitor()
    m.check(obs(0.0, [0], [sh], [mh], [xh], [-1]))
    m.check(obs(0.5, [], [], [], [], []))
    m.check(obs(1.5, [1], [sv], [mv], [xv], [-1]))
    rep = m.finish(2.0)
    assert rep.conflicts == 0
    assert rep.min_conflict_gap_s == 1.0
