"""Room on the exit for a crossing of the yield rule (infrastructure/roads/exit_room.py) and the
yield rule's holds (issue 22), on the hand-built box of tests/hand_built.py: movement 0 crosses
movement 1 5 m past its stop line; its last zone is left at 5 + 1.8 + 4.5 = 11.3 m."""

from __future__ import annotations

import math

import numpy as np
import pytest

from agent.safety.safe_following import filter_jerk, step_state, stop_distance_m
from infrastructure.roads.exit_room import ROOM_MARGIN_M, exit_room
from infrastructure.roads.graph import RoadConflict, RoadGraph, RoadMovement, RoadSegment
from infrastructure.roads.yield_rule import (
    Approach,
    Candidate,
    FallbackYield,
    crossing_jerk_1,
    crossing_step,
)
from tests.hand_built import FOLLOW, YIELD_PARAMS, crossing_box_graph

P = YIELD_PARAMS
CLEAR_M = 11.3


def _gate() -> FallbackYield:
    gate = FallbackYield(crossing_box_graph(), {0, 1}, P, follow=FOLLOW)
    assert gate.clear_m(0) == pytest.approx(CLEAR_M)
    return gate


def _room(lead_m: float, lead_v: float, lead_a: float = 0.0, bounded: bool = True,
          state: tuple[float, float, float] = (-0.5, 0.0, 0.0)) -> bool:
    return exit_room(state, lambda s, v, a: crossing_step(s, v, a, P), CLEAR_M,
                     (lead_m, lead_v, lead_a), bounded, FOLLOW, P.dt_s)


def test_a_standing_yielder_goes_behind_a_leader_driving_off_the_exit() -> None:
    # the leader (one of ours) 25 m past the stop line at 10 m/s: it stops no nearer than
    # 25 + 11.24 m, the crossing from a stand has left its zone long before it could close up.
    # The old rule asked for the leader's position at 11.3 + 10 + 6 + 4.5 = 31.8 m and held it.
    gate = _gate()
    c = Candidate(7, 0, -0.5, 0.0, 0.0, 25.0, 10.0, 0.0, True)
    assert gate.room(c)
    assert gate.step(0.0, [c], []) == {7}


def test_a_leader_whose_braking_is_not_bounded_counts_as_standing() -> None:
    # SUMO's driver at 20 m and 10 m/s may stop where it is: 20 - 7.55 m is not room enough
    # to stop behind it once past 11.3 m; one of ours in the same state leaves room
    assert not _room(20.0, 10.0, bounded=False)
    assert _room(20.0, 10.0, bounded=True)
    assert _room(math.inf, 0.0, bounded=False)


def test_no_room_behind_a_leader_standing_in_or_just_past_the_box() -> None:
    for lead in (5.0, 11.3, 15.0, CLEAR_M + FOLLOW.headway_m + ROOM_MARGIN_M):
        assert not _room(lead, 0.0)
        assert not _room(lead, 0.0, bounded=False)
    # a leader braking hard 14 m out at 4 m/s stops at 14 + 1.4 m: no room either
    assert not _room(14.0, 4.0, -6.0)


def test_room_is_monotone_in_the_leaders_distance() -> None:
    got = [_room(x, 5.0) for x in np.arange(0.0, 60.0, 0.25)]
    first = got.index(True)
    assert not any(got[:first]) and all(got[first:])


@pytest.mark.parametrize("lead_v", [0.0, 3.0, 6.0, 10.0, 13.0])
@pytest.mark.parametrize("own", [(-0.5, 0.0, 0.0), (-6.0, 4.0, 1.0), (-20.0, 9.0, 0.0)])
def test_given_room_the_car_following_rule_never_brakes_the_crossing(
        lead_v: float, own: tuple[float, float, float]) -> None:
    """Closed loop against the car-following rule itself (stop point and position limit of
    the leader, as ``net_kuramoto.car_following`` builds them): wherever the room test passes
    for a leader, the rule never changes the crossing's jerk before its front is past its
    last zone, while the leader brakes at the emergency limits from now, after 1 s, or
    accelerates and then brakes (bounded leaders); and the first distance with room is no
    more than 1 m short of where the rule would brake it against the leader's worst case."""
    dt, hw = P.dt_s, FOLLOW.headway_m + FOLLOW.headway_margin_m
    dec, jk = FOLLOW.emergency_decel_mps2, FOLLOW.emergency_jerk_mps3

    def braked(lead_m: float, brake_at_s: float, lead_a: float) -> bool:
        s, v, a = own
        ls, lv, la = lead_m, lead_v, 0.0
        for k in range(600):
            if s > CLEAR_M:
                return False
            j = crossing_jerk_1(v, a, P)
            d_l = float(stop_distance_m(np.array([lv]), np.array([la]), dec, jk)[0])
            s1, _, _ = step_state(np.array([ls]), np.array([lv]), np.array([la]),
                                  np.array([-jk]), dt)
            _, changed = filter_jerk(np.array([[s, v, a]]), np.array([j]),
                                     np.array([ls + d_l - hw]), dt, FOLLOW,
                                     position_limit_m=np.array([max(float(s1[0]), ls) - hw]))
            if changed[0]:
                return True
            s, v, a = crossing_step(s, v, a, P)
            # the leader: its acceleration until brake_at_s, then the emergency brake
            u = (lead_a - la) / dt if k * dt < brake_at_s else max(-jk, min(0.0, (-dec - la) / dt))
            u = max(-jk, min(jk, u))
            ls, lv, la = (ls + lv * dt + 0.5 * la * dt * dt + u * dt**3 / 6.0,
                          lv + la * dt + 0.5 * u * dt * dt, la + u * dt)
            if lv <= 0.0:
                lv, la = 0.0, max(la, 0.0)
        return False

    first = next(float(x) for x in np.arange(own[0] + hw, 80.0, 0.25)
                 if _room(float(x), lead_v, state=own))
    for lead_m in np.arange(first, first + 12.0, 1.5):
        assert _room(float(lead_m), lead_v, state=own)
        for brake_at, lead_a in ((0.0, 0.0), (1.0, 0.0), (2.0, 1.5), (0.5, -2.0)):
            assert not braked(float(lead_m), brake_at, lead_a), (lead_m, brake_at, lead_a)
    # not much stricter than needed: 1 m nearer the rule brakes it against the worst case
    assert braked(float(first) - ROOM_MARGIN_M - 1.0, 0.0, 0.0)


def test_a_hold_counts_from_its_own_stop_line_not_from_the_first() -> None:
    """A vehicle held 1 s at one box and, 50 s later, 1 s at the next waited 1 s twice (the
    old report had 51 s: from its first hold to its last release)."""
    gate = _gate()
    foe = Approach(8, 1, -30.0, 10.0, 0.0)  # arrives in ~2.5 s: no gap now
    at0 = Candidate(7, 0, -0.5, 0.0, 0.0, math.inf, 0.0)
    assert gate.step(0.0, [at0], [foe]) == set()
    assert gate.step(1.0, [at0], []) == {7}
    at1 = Candidate(7, 1, -0.5, 0.0, 0.0, math.inf, 0.0)
    assert gate.step(50.0, [at1], [Approach(9, 0, -30.0, 10.0, 0.0)]) == set()
    assert gate.step(51.0, [at1], []) == {7}
    assert gate.report.wait_s == {(7, 0): 1.0, (7, 1): 1.0}
    rep = gate.report.as_dict({0, 1})
    assert (rep["fallback_vehicles"], rep["fallback_holds"], rep["fallback_wait_s_max"]) == (
        1, 2, 1.0)


def _merge_graph() -> RoadGraph:
    """Entries e0, e1 into one box, both onto exit e2, merging 8 m past their stop lines."""
    segs = tuple(RoadSegment(i, f"e{i}", f"e{i}_0", 100.0, 13.89,
                             "entry" if i < 2 else "exit", "a", "b") for i in range(3))
    moves = (RoadMovement(0, "J", 0, 0, 2, "s", 0.0, 10.0, True),
             RoadMovement(1, "J", 1, 1, 2, "r", -90.0, 10.0, False))
    return RoadGraph("hand", "single", segs, moves,
                     (RoadConflict("J", 0, 1, 8.0, 8.0, "merging", 1),), ("J",))


def test_room_behind_a_merge_counts_to_the_merge_zone_not_its_run_out() -> None:
    """The merge zone of the yield rule runs out S + v_cross^2 / 2 a_cross past the zone
    (8 + 1.8 + 4.5 + 6 + 25 = 45.3 m: a foe merging in behind need not brake for the crossing
    still accelerating); the monitor's zone and the design's gap end at 8 + 1.8 + 4.5 =
    14.3 m, and past the merge point the car-following rule keeps both apart. The room is
    counted to 14.3 m: a leader 40 m out at 10 m/s leaves room (the old rule wanted it
    45.3 + 10 + 6 + 4.5 = 65.8 m out, whatever its speed)."""
    gate = FallbackYield(_merge_graph(), {0, 1}, P, follow=FOLLOW)
    assert gate.clear_m(0) == pytest.approx(45.3)
    assert gate.room_clear_m(0) == pytest.approx(14.3)
    assert gate.room(Candidate(7, 0, -0.5, 0.0, 0.0, 40.0, 10.0, 0.0, True))
    assert not gate.room(Candidate(7, 0, -0.5, 0.0, 0.0, 20.0, 0.0, 0.0, True))
    # a crossing zone ends where the monitor's does: the room counts to the same point
    cross = _gate()
    assert cross.room_clear_m(0) == pytest.approx(cross.clear_m(0))
