"""The yield rule of fallback movements (infrastructure/roads/yield_rule.py) on a hand-built box:
two
movements crossing at right angles, 5 m past each stop line."""

from __future__ import annotations

import math

import numpy as np

from agent.safety.box_gate import occupancy_interval
from infrastructure.roads.yield_rule import (
    Approach,
    Candidate,
    FallbackYield,
    crossing_jerk,
    crossing_plan,
    road_zones,
)
from tests.hand_built import FOLLOW, YIELD_PARAMS, crossing_box_graph

P = YIELD_PARAMS


def test_crossing_profile_levels_off_at_v_cross_within_the_limits() -> None:
    v, a = 0.0, 0.0
    for _ in range(400):
        j = float(crossing_jerk(np.array([v]), np.array([a]), P)[0])
        assert abs(j) <= P.jerk_mps3 + 1e-12
        v, a = v + a * P.dt_s + 0.5 * j * P.dt_s**2, a + j * P.dt_s
        assert a <= P.a_cross_mps2 + 1e-9 and v <= P.v_cross_mps + 0.05
    # it settles within the dead band of one step of jerk lag: (j dt)^2 / 2j = 15 mm/s
    assert abs(v - P.v_cross_mps) <= 0.5 * P.jerk_mps3 * P.dt_s**2 and abs(a) < 1e-2


def test_zones_are_the_conflict_point_plus_minus_w_over_l_plus_2w() -> None:
    z = road_zones(crossing_box_graph(), P)[0][0]
    assert (z.foe, z.enter_m, z.leave_m) == (1, 5.0 - 1.8, 5.0 + 1.8 + 4.5)


def _decide(foe_prog_m: float) -> tuple[bool, float, float]:
    gate = FallbackYield(crossing_box_graph(), {0}, P, follow=FOLLOW)
    own = Candidate(7, 0, -0.5, 0.0, 0.0, math.inf, 0.0)
    foe = Approach(8, 1, foe_prog_m, 10.0, 0.0)
    released = gate.step(0.0, [own], [foe])
    z = gate.zones[0][0]
    plan = crossing_plan(-0.5, 0.0, 0.0, P, gate.clear_m(0))
    _, a1 = occupancy_interval(plan, -0.5, z.enter_m, z.leave_m, P.dt_s)
    # the foe's earliest entry: a_max from 10 m/s up to v_max (2.5 s, 31.25 m), then v_max
    d = z.foe_enter_m - foe_prog_m
    b0 = (-10.0 + math.sqrt(100.0 + 4.0 * d)) / 2.0 if d <= 31.25 else 2.5 + (d - 31.25) / 15.0
    return 7 in released, a1, b0


def test_released_only_when_it_clears_before_the_earliest_foe_arrival() -> None:
    go, a1, b0 = _decide(-120.0)
    assert a1 + P.gap_s + P.dt_s <= b0 - P.dt_s and go
    stay, a1, b0 = _decide(-30.0)
    assert a1 + P.gap_s + P.dt_s > b0 + P.dt_s and not stay


def test_room_on_the_exit_and_a_released_vehicle_blocks_the_next() -> None:
    gate = FallbackYield(crossing_box_graph(), {0, 1}, P, follow=FOLLOW)
    near = Candidate(7, 0, -0.5, 0.0, 0.0, 15.0, 0.0)  # leader 15 m ahead: no room
    assert gate.step(0.0, [near], []) == set()
    a = Candidate(7, 0, -0.5, 0.0, 0.0, math.inf, 0.0)
    b = Candidate(9, 1, -0.5, 0.0, 0.0, math.inf, 0.0)
    # both wait at crossing movements: the one held longer goes, the other yields to it
    assert gate.step(1.0, [a, b], []) == {7}
    assert gate.report.as_dict({0, 1})["fallback_released"] == 1
    assert gate.report.wait_s[(7, 0)] == 1.0
