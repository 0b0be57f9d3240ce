"""Yielding to a non-cooperating vehicle (agent.safety.noncooperative): the kinematic bounds against
closed forms, and the hold / latch / release / too-late rules on the paper grid's first box."""

from __future__ import annotations

import math

import numpy as np
import pytest

from agent.design.network import MovementKind
from agent.design.network_design import design
from agent.safety.noncooperative import (
    NonCooperating,
    YieldGate,
    box_progress,
    occupancy_bounds,
    predict_positions,
)
from agent.safety.safe_following import SupervisorParams
from agent.scenario.model import PAPER

DT = 0.1
ATOL_M = 1e-9


def test_predictions_are_constant_acceleration_clipped_to_the_speed_bounds() -> None:
    x = predict_positions(-20.0, 10.0, 1.0, DT, 20, 13.0)
    t = DT * np.arange(1, 21)
    np.testing.assert_allclose(x, -20.0 + 10.0 * t + 0.5 * t * t, atol=ATOL_M)
    stop = predict_positions(0.0, 2.0, -2.0, DT, 30, 13.0)  # stops after 1 s at 1 m
    assert stop[-1] == pytest.approx(1.0, abs=ATOL_M) and np.all(np.diff(stop) >= 0.0)
    capped = predict_positions(0.0, 12.0, 5.0, DT, 50, 13.0)
    assert capped[-1] - capped[-2] == pytest.approx(13.0 * DT, abs=ATOL_M)


def test_bounds_earliest_entry_without_braking_latest_exit_with_it() -> None:
    cruise = NonCooperating("x", 0, -20.0, 10.0, 0.0)
    assert occupancy_bounds(cruise, 5.0, 15.0, DT, 13.0) == pytest.approx((2.5, 3.5), abs=0.11)
    braking = NonCooperating("x", 0, -20.0, 10.0, -3.0)  # stops after 16.7 m: may still come
    t_in, t_out = occupancy_bounds(braking, 5.0, 15.0, DT, 13.0)
    assert t_in == pytest.approx(2.5, abs=0.11) and t_out == math.inf
    standing = NonCooperating("x", 0, -1.0, 0.0, 0.0)
    assert occupancy_bounds(standing, 5.0, 15.0, DT, 13.0) == (math.inf, math.inf)
    gone = NonCooperating("x", 0, 20.0, 10.0, 0.0)
    assert occupancy_bounds(gone, 5.0, 15.0, DT, 13.0) == (-math.inf, -math.inf)


def _crossing_pair() -> tuple[object, int, int]:
    net = design(PAPER).network
    inter = net.intersections[0]
    a, b = (m for m in inter.movements if net.movements[m].kind == MovementKind.STRAIGHT)
    return net, a, b


def _gate() -> tuple[YieldGate, object, int, int]:
    net, a, b = _crossing_pair()
    gate = YieldGate(net, SupervisorParams(gap_s=0.4), 4.5, 1.8, 13.89)
    return gate, net, a, b


def _at_conflict(net: object, move: int, s_m: float, v: float) -> float:
    """Time [s] to the collision point of ``move`` at constant speed from ``s_m``."""
    return (net.movements[move].to_conflict_m - s_m) / v  # type: ignore[attr-defined]


def test_holds_for_a_crossing_non_cooperating_vehicle_until_it_has_cleared() -> None:
    gate, net, a, b = _gate()
    own_plan = predict_positions(-40.0, 10.0, 0.0, DT, 60, 13.89)
    # the other reaches the collision point at the same time as the own plan
    t_own = _at_conflict(net, a, -40.0, 10.0)
    prog_b = net.movements[b].to_conflict_m - 10.0 * t_own
    other = NonCooperating("9", b, prog_b, 10.0, 0.0)
    assert gate.step(a, -40.0, 10.0, 0.0, own_plan, [other], DT) is True
    assert gate.report.yields == 1
    # held: the own vehicle stands at its line; the hold stays while the other comes through
    still = np.full(60, -0.5)
    mid = NonCooperating("9", b, net.movements[b].to_conflict_m, 10.0, 0.0)
    assert gate.step(a, -0.5, 0.0, 0.0, still, [mid], DT) is True
    assert gate.report.yields == 1  # the same yield, latched
    past = NonCooperating("9", b, net.movements[b].to_conflict_m + 20.0, 10.0, 0.0)
    assert gate.step(a, -0.5, 0.0, 0.0, still, [past], DT) is False
    assert gate.report.holds == 2


def test_no_hold_without_a_shared_point_or_with_the_gap_kept_or_when_it_is_too_late() -> None:
    gate, net, a, b = _gate()
    own_plan = predict_positions(-40.0, 10.0, 0.0, DT, 60, 13.89)
    assert gate.step(a, -40.0, 10.0, 0.0, own_plan, [], DT) is False
    # the same movement (a vehicle ahead in the lane): the car-following rule's case
    ahead = NonCooperating("9", a, -20.0, 10.0, 0.0)
    assert gate.step(a, -40.0, 10.0, 0.0, own_plan, [ahead], DT) is False
    # the other crosses 3 s later: the gap is kept
    t_own = _at_conflict(net, a, -40.0, 10.0)
    late = NonCooperating("9", b, net.movements[b].to_conflict_m - 10.0 * (t_own + 3.0),
                          10.0, 0.0)
    assert gate.step(a, -40.0, 10.0, 0.0, own_plan, [late], DT) is False
    # standing before its line: it cannot come
    standing = NonCooperating("9", b, -0.5, 0.0, 0.0)
    assert gate.step(a, -40.0, 10.0, 0.0, own_plan, [standing], DT) is False
    # 3 m before the line at 10 m/s the own vehicle cannot stop any more: counted, not held
    near = predict_positions(-3.0, 10.0, 0.0, DT, 60, 13.89)
    t_near = _at_conflict(net, a, -3.0, 10.0)
    same = NonCooperating("9", b, net.movements[b].to_conflict_m - 10.0 * t_near, 10.0, 0.0)
    assert gate.step(a, -3.0, 10.0, 0.0, near, [same], DT) is False
    assert gate.report.too_late == 1 and gate.report.holds == 0


def test_box_progress_in_the_box_and_on_the_approach() -> None:
    net, a, _b = _crossing_pair()
    mv = net.movements[a]
    length = float(net.length_m[mv.to_segment])
    assert box_progress(net, mv.from_segment, -10.0, -1, mv.to_segment) == (a, -10.0)
    inside_s = -(length + mv.length_m) + 3.0  # 3 m past the stop line
    m, prog = box_progress(net, mv.to_segment, inside_s, mv.from_segment, -1)
    assert m == a and prog == pytest.approx(3.0, abs=ATOL_M)
    assert box_progress(net, mv.to_segment, -5.0, mv.from_segment, -1)[0] == -1
