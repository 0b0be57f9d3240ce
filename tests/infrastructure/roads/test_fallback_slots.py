"""The fallback slots' grant (infrastructure/roads/fallback_slots.py) against a hand-computed
schedule: two conflicting fallback movements A and B and a phased foe P of A, at one junction.

Numbers: dt = 0.1 s, g = 1.0 s (margin g + dt = 1.1 s), W = 2 m (zone +- 2 m), L = 4 m
(a crossing zone is [d - 2, d + 2 + 4]). Conflicts: A-B at 10 m on both (zones [8, 16]); A-P at
20 m on A ([18, 26]) and 10 m on P ([8, 16]). A and B cross from the stop line at 10 m/s (the
crossing speed: the profile keeps it, 1 m per step), so a crossing launched at t0 occupies
[8, 16] from t0 + 0.8 to t0 + 1.6 s and [18, 26] from t0 + 1.8 to t0 + 2.6 s. P crosses its stop
line at its crest t_c = 2.0 s at 10 m/s, tolerance 0.3 s: it holds A-P from 2.0 + 0.8 - 0.3 =
2.5 s to 2.0 + 1.6 + 0.3 = 3.9 s. Slots every 1.5 s.

* A at t = 0: launch 0 gives [1.8, 2.6] on A-P, within 1.1 s of [2.5, 3.9]; 1.5 gives
  [3.3, 4.1], 3.0 gives [4.8, 5.6] (3.9 + 1.1 = 5.0 > 4.8); 4.5 gives [6.3, 7.1]: granted
  4.5 (A-B then held [5.3, 6.1]).
* B asks at t = 3.0 (launches 3.0, 4.5, ...): 3.0 gives [3.8, 4.6] (4.6 + 1.1 > 5.3), 4.5
  [5.3, 6.1], 6.0 [6.8, 7.6] (6.1 + 1.1 = 7.2 > 6.8); 7.5 gives [8.3, 9.1]: granted 7.5.
"""

from __future__ import annotations

import math

import pytest

from agent.safety.box_gate import occupancy_interval
from infrastructure.roads.fallback_slots import (
    FallbackSlots,
    crest_windows,
    plant_plans,
    slot_launches,
)
from infrastructure.roads.graph import RoadConflict, RoadGraph, RoadMovement
from infrastructure.roads.yield_rule import Approach, YieldParams

A, B, P = 0, 1, 2


def _book() -> FallbackSlots:
    moves = tuple(RoadMovement(i, "J", i, i, 3 + i, "s", 0.0, 30.0, i == P) for i in range(3))
    conflicts = (RoadConflict("J", A, B, 10.0, 10.0, "crossing", -1),
                 RoadConflict("J", A, P, 20.0, 10.0, "crossing", -1))
    g = RoadGraph("test", "single", (), moves, conflicts, ("J",))
    p = YieldParams(dt_s=0.1, gap_s=1.0, v_max_mps=14.0, a_max_mps2=2.0, v_cross_mps=10.0,
                    a_cross_mps2=1.5, jerk_mps3=3.0, length_m=4.0, width_m=2.0, headway_m=8.0)
    return FallbackSlots(g, p)


LAUNCHES = [0.0, 1.5, 3.0, 4.5, 6.0, 7.5, 9.0]


def _p_crest(book: FallbackSlots) -> list[tuple[int, tuple[int, float, float]]]:
    return [(P, w) for w in crest_windows(book.zones_of(P), 2.0, 10.0, 10.0, 0.3)]


def test_the_grants_follow_the_hand_computed_schedule() -> None:
    book = _book()
    foes = _p_crest(book)
    assert foes == [(P, (1, pytest.approx(2.5), pytest.approx(3.9)))]
    a = book.request(1, A, (0.0, 10.0, 0.0), LAUNCHES, foes)
    assert a is not None and a.start_s == 4.5
    win = {ci: (t0, t1) for ci, t0, t1 in a.windows}
    assert win[0] == (pytest.approx(5.3), pytest.approx(6.1))
    assert win[1] == (pytest.approx(6.3), pytest.approx(7.1))
    b = book.request(2, B, (0.0, 10.0, 0.0), LAUNCHES[2:], foes)
    assert b is not None and b.start_s == 7.5
    assert b.windows[0][1:] == (pytest.approx(8.3), pytest.approx(9.1))
    # PET of the A-B pair: A leaves at 6.1, B enters at 8.3
    assert b.windows[0][1] - win[0][1] >= 1.0
    rep = book.report.as_dict()
    assert rep["grants"] == 2 and rep["granted_ahead"] == 2


def test_without_the_phased_foe_a_takes_the_first_slot_and_b_the_next_free() -> None:
    book = _book()
    a = book.request(1, A, (0.0, 10.0, 0.0), LAUNCHES, [])
    assert a is not None and a.start_s == 0.0  # A-B [0.8, 1.6]
    b = book.request(2, B, (0.0, 10.0, 0.0), LAUNCHES, [])
    # 0: same window; 1.5: [2.3, 3.1] (1.6 + 1.1 = 2.7 > 2.3); 3.0: [3.8, 4.6]
    assert b is not None and b.start_s == 3.0


def test_a_grant_is_revoked_when_a_new_foe_takes_its_zone_and_expires_after_use() -> None:
    book = _book()
    book.request(1, A, (0.0, 10.0, 0.0), LAUNCHES[3:], [])
    assert book.book[1].start_s == 4.5
    # a vehicle of P appears 10 m before its stop line at 10 m/s (a bound: it may reach the
    # A-P zone at 8 m from about 1.3 s on and, able to stop, never leave it for sure)
    from infrastructure.roads.fallback_slots import bound_windows

    other = Approach(9, P, -10.0, 10.0, 0.0, brake_mps2=6.0, brake_jerk_mps3=10.0)
    foes = [(P, w) for w in bound_windows(book.zones_of(P), other, book.p, 4.5)]
    assert foes[0][1][2] == math.inf
    assert not book.confirm(1, (0.0, 10.0, 0.0), 4.5, foes)
    assert 1 not in book.book and book.report.revoked == 1
    assert book.request(1, A, (0.0, 10.0, 0.0), [4.5], []) is not None
    assert book.confirm(1, (0.0, 10.0, 0.0), 4.5, [])
    book.expire(4.5 + 2.6 + 1.0)  # A-P left at 7.1, kept until 7.1 + 1.1
    assert 1 in book.book
    book.expire(8.3)
    assert 1 not in book.book


def test_slot_launches_are_the_half_wave_instants_rounded_to_steps() -> None:
    omega = 2.0 * math.pi / 3.0  # half wave 1.5 s
    # Psi = pi at (pi - 0.3) / omega = 1.357 s, then every 1.5 s; steps of 0.1 s
    assert slot_launches(0.0, 0.3, omega, 0.1, 3) == pytest.approx([1.4, 2.9, 4.4])
    assert slot_launches(10.0, 2.0 * math.pi, omega, 0.1, 2) == pytest.approx([10.0, 11.5])
    with pytest.raises(ValueError, match="omega_rad_s"):
        slot_launches(0.0, 0.0, 0.0, 0.1, 1)


def test_a_crossing_held_up_in_its_zone_stays_booked_until_it_leaves() -> None:
    # A starts at 0 from its stop line at 10 m/s: A-B booked [0.8, 1.6]. At 1.0 s it stands at
    # 8 m (held up: the zone [8, 16] entered, not left): from a standstill it needs at least
    # sqrt(2 * 8 / 1.5) = 3.27 s (a_cross = 1.5 m/s^2) to leave it, so its booking now ends
    # no earlier than 4.27 s, and B (the old end allowed its launch at 3.0: [3.8, 4.6]) gets
    # only a launch whose entry is 1.1 s after that end.
    book = _book()
    a = book.request(1, A, (0.0, 10.0, 0.0), [0.0], [])
    assert a is not None and a.windows[0][1:] == (pytest.approx(0.8), pytest.approx(1.6))
    book.track(1, (8.0, 0.0, 0.0), 1.0)
    t0, t1 = book.book[1].windows[0][1:]
    assert t0 == pytest.approx(0.8) and t1 >= 1.0 + math.sqrt(2 * 8 / 1.5)
    b = book.request(2, B, (0.0, 10.0, 0.0), LAUNCHES[2:], [])
    assert b is not None and b.start_s > 3.0 and b.windows[0][1] >= t1 + 1.1
    # A observed past the zone at 5.0 s: its booking of A-B ends then, not at the plan's end
    book.track(1, (17.0, 5.0, 0.0), 5.0)
    assert book.book[1].windows[0][1:] == (pytest.approx(0.8), pytest.approx(min(t1, 5.0)))


def test_tracking_a_grant_not_yet_started_changes_nothing() -> None:
    book = _book()
    a = book.request(1, A, (0.0, 0.0, 0.0), [4.5], [])
    assert a is not None
    book.track(1, (0.0, 0.0, 0.0), 1.0)
    assert book.book[1] == a


def test_the_euler_plant_runs_ahead_of_the_plan_by_half_the_speed_gained() -> None:
    # from a standstill to v_cross = 10 m/s's profile (a_cross 1.5, jerk 3): an Euler plant
    # (SUMO's default: x += v_new dt) leads the exact plan by sum(dv dt / 2 + j dt^3 / 12) =
    # v dt / 2 plus at most (2 a / j) / dt = 10 jerk steps of 3 * 0.001 / 12 m; the
    # ballistic plant only by the jerk terms
    book = _book()
    exact, ballistic, euler = plant_plans(0.0, 0.0, 0.0, book.p, 26.0)
    n = min(exact.size, euler.size)
    v = (exact[n - 1] - exact[n - 2]) / 0.1
    assert v * 0.05 <= euler[n - 1] - exact[n - 1] <= v * 0.05 + 0.01
    assert 0.0 <= ballistic[n - 1] - exact[n - 1] <= 0.01


def test_a_standing_start_is_granted_by_its_earliest_entry_of_any_plant() -> None:
    # The failing pair of rand-seed11 at 300 veh/h (helper u4: PET 1.0 s against a margin of
    # 1.1 s; at 500 veh/h 0.9 s): a vehicle standing at its stop line was granted by the exact
    # plan; SUMO integrates by Euler and it entered a step earlier. Here A crosses at 10 m/s
    # from 0.9 s: A-B [1.7, 2.5]. B from a standstill at 0 m enters [8, 16] at 3.6 s on the
    # exact plan (2.5 + 1.1 = 3.6: the old rule granted launch 0) but at 3.5 s by Euler (1.0 s
    # after A: PET = g, not g + dt); it is granted launch 0.1 s, entering at 3.6 s by Euler.
    book = _book()
    a = book.request(1, A, (0.0, 10.0, 0.0), [0.9], [])
    assert a is not None and a.windows[0][1:] == (pytest.approx(1.7), pytest.approx(2.5))
    exact, _, euler = plant_plans(0.0, 0.0, 0.0, book.p, 16.0)
    assert occupancy_interval(exact, 0.0, 8.0, 16.0, 0.1)[0] == pytest.approx(3.6)
    assert occupancy_interval(euler, 0.0, 8.0, 16.0, 0.1)[0] == pytest.approx(3.5)
    b = book.request(2, B, (0.0, 0.0, 0.0), [round(0.1 * k, 1) for k in range(10)], [])
    assert b is not None and b.start_s == pytest.approx(0.1)
    assert b.windows[0][1] == pytest.approx(3.6) and b.windows[0][1] - 2.5 >= 1.1 - 1e-9
