"""Worst-case foe occupancy for the yield rule (infrastructure/roads/foe_exit.py) and the
rule's decisions on the hand-built right-angle box of :mod:`tests.hand_built` (issue 22: the
foe's latest exit held its current deceleration, and a foe that had just left was dropped)."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from agent.safety.box_gate import occupancy_interval
from agent.safety.safe_following import stop_distance_m
from infrastructure.roads.foe_exit import (
    brake_profile_m,
    brake_stop,
    latest_exit_s,
    left_at_least_s,
)
from infrastructure.roads.yield_rule import Approach, Candidate, FallbackYield, crossing_plan
from tests.hand_built import FOLLOW, crossing_box_graph
from tests.infrastructure.roads.test_road_yield import P

ATOL_S = 1e-6
DECEL, JERK = 6.0, 10.0  # the car-following rule's emergency limits


def test_latest_exit_is_the_jerk_limited_brake_by_hand() -> None:
    # from 10 m/s, a = 0: jerk -10 for t1 = 0.6 s (x1 = 6 - 10 * 0.6^3 / 6 = 5.64 m,
    # v1 = 10 - 5 * 0.36 = 8.2 m/s), then -6 m/s^2: 8.2 tau - 3 tau^2 = 9 - 5.64 gives
    # tau = (8.2 - sqrt(8.2^2 - 12 * 3.36)) / 6
    tau = (8.2 - math.sqrt(8.2**2 - 12.0 * 3.36)) / 6.0
    assert latest_exit_s(0.0, 10.0, 0.0, 9.0, DECEL, JERK) == pytest.approx(0.6 + tau,
                                                                            abs=ATOL_S)
    # the old bound (holding a = 0) said 0.9 s: earlier than the foe may leave
    assert 0.9 < 0.6 + tau
    # it stops within 5.64 + 8.2^2 / 12 = 11.24 m: a zone ending at 12 m may hold it forever
    assert brake_stop(10.0, 0.0, DECEL, JERK)[1] == pytest.approx(5.64 + 8.2**2 / 12.0)
    assert latest_exit_s(0.0, 10.0, 0.0, 12.0, DECEL, JERK) == math.inf
    # unbounded braking (SUMO's driver): it occupies the zone until it is past it
    assert latest_exit_s(0.0, 10.0, 0.0, 1.0, math.inf, math.inf) == math.inf
    assert latest_exit_s(9.5, 10.0, 0.0, 9.0, math.inf, math.inf) == 0.0


@pytest.mark.parametrize("v,a", [(10.0, 0.0), (10.0, 1.5), (4.0, -2.0), (12.0, -7.0),
                                 (0.5, 2.0)])
def test_brake_stop_agrees_with_the_supervisors_stop_distance(v: float, a: float) -> None:
    _, x = brake_stop(v, a, DECEL, JERK)
    want = float(stop_distance_m(np.array([v]), np.array([a]), DECEL, JERK)[0])
    assert x == pytest.approx(want, abs=1e-9)
    # and the profile is that brake integrated step by step (an acceleration below -decel
    # counts as -decel, as in stop_distance_m)
    dt, s, vv, aa = 1e-3, 0.0, v, max(a, -DECEL)
    for k in range(1, 4000):
        u = -JERK if aa > -DECEL else 0.0
        s += vv * dt + 0.5 * aa * dt * dt + u * dt**3 / 6.0
        vv += aa * dt + 0.5 * u * dt * dt
        aa = max(aa + u * dt, -DECEL)
        if vv <= 0.0:
            break
        assert brake_profile_m(k * dt, v, a, DECEL, JERK) == pytest.approx(s, abs=1e-3)


def test_left_at_least_is_the_distance_at_v_max() -> None:
    assert left_at_least_s(12.0, 11.3, 15.0) == pytest.approx(0.7 / 15.0)
    assert left_at_least_s(11.0, 11.3, 15.0) == -math.inf


def _gate() -> FallbackYield:
    return FallbackYield(crossing_box_graph(), {0}, P, follow=FOLLOW)


def test_a_foe_that_may_stop_in_the_zone_is_never_crossed_behind() -> None:
    """The foe in the zone at 6 m of box progress (zone 3.2-11.3 m) at 4 m/s, a = 0: holding
    its speed it leaves after 5.3 / 4 = 1.33 s, so a candidate standing at -0.5 m (entering
    the zone 2.3 s from now) kept 1.33 + 0.6 s; under its emergency brake it stops within
    2.44 m (< 5.3 m) and may stand in the zone: no release."""
    gate = _gate()
    z = gate.zones[0][0]
    plan = crossing_plan(-0.5, 0.0, 0.0, P, gate.clear_m(0))
    a0, _ = occupancy_interval(plan, -0.5, z.enter_m, z.leave_m, P.dt_s)
    assert a0 == pytest.approx(2.3)
    old_b1 = (z.foe_leave_m - 6.0) / 4.0
    assert old_b1 + P.gap_s + P.dt_s <= a0  # the old rule released it
    own = Candidate(7, 0, -0.5, 0.0, 0.0, math.inf, 0.0)
    foe = Approach(8, 1, 6.0, 4.0, 0.0, brake_mps2=DECEL, brake_jerk_mps3=JERK)
    assert gate.step(0.0, [own], [foe]) == set()
    # once it is committed (fast, near the far end) the bound is finite and it is released
    late = Approach(8, 1, 10.5, 8.0, 0.0, brake_mps2=DECEL, brake_jerk_mps3=JERK)
    b1 = latest_exit_s(10.5, 8.0, 0.0, z.foe_leave_m, DECEL, JERK)
    assert b1 + P.gap_s + P.dt_s <= a0
    assert _gate().step(0.0, [own], [late]) == {7}


def test_a_foe_just_out_of_the_zone_still_keeps_the_gap() -> None:
    """A foe 0.1 m past the zone's far end left it at most 0.1 / 15 s ago; a candidate 3 m
    before its stop line at 6 m/s enters the zone 1.0 s from now: with g = 1 s (margin
    1.1 s) it waits. The old rule dropped the foe and released it."""
    p = dataclasses.replace(P, gap_s=1.0)
    gate = FallbackYield(crossing_box_graph(), {0}, p, follow=FOLLOW)
    z = gate.zones[0][0]
    plan = crossing_plan(-3.0, 6.0, 0.0, p, gate.clear_m(0))
    a0, _ = occupancy_interval(plan, -3.0, z.enter_m, z.leave_m, p.dt_s)
    since = 0.1 / p.v_max_mps
    assert a0 + since < p.gap_s + p.dt_s
    own = Candidate(7, 0, -3.0, 6.0, 0.0, math.inf, 0.0)
    foe = Approach(8, 1, z.foe_leave_m + 0.1, 10.0, 0.0)
    assert gate.step(0.0, [own], [foe]) == set()
    # far enough past (it left at least 1.1 s ago): released
    gone = Approach(8, 1, z.foe_leave_m + p.v_max_mps * (p.gap_s + p.dt_s), 10.0, 0.0)
    assert gate.step(0.0, [own], [gone]) == {7}
