"""Tests of simulator_bridge.plant.gipps: closed forms and collision-free simulations."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st
from pydantic import ValidationError

from simulator_bridge.plant.gipps import (
    GIPPS_1981,
    GippsParams,
    advance_position_m,
    free_flow_speed_mps,
    gipps_speed,
    must_stop_for_amber,
    safe_speed_mps,
    stop_line_speed,
)

RTOL = 1e-12
ATOL_POSITION_M = 1e-9  # rounding tolerance for "never passes the line"

# Round numbers for hand calculations.
HAND = GippsParams(
    max_accel_mps2=2.0,
    max_braking_mps2=-4.0,
    leader_braking_estimate_mps2=-4.0,
    desired_speed_mps=20.0,
    reaction_time_s=1.0,
    vehicle_length_m=4.0,
    min_gap_m=2.0,
    amber_braking_mps2=-3.0,
)
URBAN = GIPPS_1981.with_desired_speed(13.9)


def test_preset_values() -> None:
    assert GIPPS_1981.max_braking_mps2 == -2.0 * GIPPS_1981.max_accel_mps2
    assert GIPPS_1981.leader_braking_estimate_mps2 == min(
        -3.0, (GIPPS_1981.max_braking_mps2 - 3.0) / 2.0
    )
    assert GIPPS_1981.effective_size_m == pytest.approx(6.5)
    assert URBAN.desired_speed_mps == 13.9
    with pytest.raises(ValidationError):
        GIPPS_1981.with_desired_speed(-1.0)
    with pytest.raises(ValidationError):
        GippsParams(**{**GIPPS_1981.model_dump(), "max_braking_mps2": 3.4})
    with pytest.raises(ValidationError):
        setattr(GIPPS_1981, "reaction_time_s", 1.0)  # noqa: B010


def test_safe_speed_closed_form() -> None:
    # spacing x_{n-1} - s - x_n = gap - min_gap = 10 m, v = 8, v_leader = 6, b = b_hat = -4,
    # tau = 1: radicand = 16 + 4 (2*10 - 8 + 36/4) = 100, so v_safe = -4 + 10 = 6 m/s.
    assert float(safe_speed_mps(8.0, 12.0, 6.0, HAND)) == pytest.approx(6.0, rel=RTOL)
    # Free flow at 8 m/s: 8 + 2.5*2*1*(1 - 0.4)*sqrt(0.425).
    free = 8.0 + 5.0 * 0.6 * math.sqrt(0.425)
    assert float(free_flow_speed_mps(8.0, HAND)) == pytest.approx(free, rel=RTOL)
    assert float(gipps_speed(8.0, 12.0, 6.0, HAND)) == pytest.approx(6.0, rel=RTOL)
    # Far leader: free flow wins.
    assert float(gipps_speed(8.0, 200.0, 6.0, HAND)) == pytest.approx(free, rel=RTOL)


def test_vectorised_no_leader_and_nan_safety() -> None:
    v = np.array([0.0, 8.0, 20.0, 10.0, 5.0])
    gap = np.array([np.inf, 12.0, 0.0, np.nan, np.inf])
    v_lead = np.array([np.nan, 6.0, 0.0, 10.0, 7.0])
    out = gipps_speed(v, gap, v_lead, HAND)
    assert out.shape == (5,)
    # No leader: free flow, even with a NaN leader speed.
    assert out[0] == pytest.approx(2.5 * 2.0 * math.sqrt(0.025), rel=RTOL)
    assert out[4] == pytest.approx(float(free_flow_speed_mps(5.0, HAND)), rel=RTOL)
    assert out[1] == pytest.approx(6.0, rel=RTOL)
    # Radicand 16 + 4 (2 (0 - 2) - 20) < 0: no safe speed, stop. NaN gap: stop.
    assert out[2] == 0.0
    assert out[3] == 0.0
    assert np.all(np.isfinite(out))


def test_free_flow_from_rest_reaches_desired_speed() -> None:
    v = np.zeros(3)
    history = []
    for _ in range(300):  # 200 s at tau = 2/3 s
        v = gipps_speed(v, np.full(3, np.inf), np.zeros(3), URBAN)
        history.append(v[0])
    h = np.array(history)
    assert np.all(np.diff(h) >= 0.0)
    assert np.all(h <= URBAN.desired_speed_mps)
    assert h[-1] == pytest.approx(URBAN.desired_speed_mps, rel=1e-3)


def _simulate_stopping_leader(
    params: GippsParams, v0: float, gap0: float, leader_decel: float, steps: int
) -> np.ndarray:
    """Leader cruises then brakes at ``leader_decel`` to a stop; returns follower gaps."""
    tau = params.reaction_time_s
    length = params.vehicle_length_m
    x_lead, v_lead = gap0 + length, v0
    x, v = np.array([0.0]), np.array([v0])
    gaps = []
    for k in range(steps):
        gap = x_lead - length - x
        gaps.append(float(gap[0]))
        v_next = gipps_speed(v, gap, np.array([v_lead]), params)
        v_lead_next = v_lead if k < 5 else max(v_lead + leader_decel * tau, 0.0)
        x = advance_position_m(x, v, v_next, tau)
        x_lead = float(advance_position_m(x_lead, v_lead, v_lead_next, tau))
        v, v_lead = v_next, v_lead_next
    return np.array(gaps)


@pytest.mark.parametrize("leader_decel", [-1.0, -3.0, GIPPS_1981.leader_braking_estimate_mps2])
def test_follower_behind_stopping_leader_never_collides(leader_decel: float) -> None:
    gaps = _simulate_stopping_leader(URBAN, 13.9, 15.0, leader_decel, 400)
    assert np.all(gaps > 0.0)
    # Settles close to the jam margin behind the stopped leader.
    assert gaps[-1] == pytest.approx(URBAN.min_gap_m, abs=0.05)


@settings(max_examples=60, deadline=None)
@given(
    v0=st.floats(0.0, 20.0),
    gap0=st.floats(3.0, 80.0),
    leader_decel=st.floats(-3.2, -0.5),
)
def test_never_collides_property(v0: float, gap0: float, leader_decel: float) -> None:
    # Initial states that Gipps' follower considers safe (v0 not above its safe speed).
    assume(v0 <= float(safe_speed_mps(v0, gap0, v0, GIPPS_1981)))
    gaps = _simulate_stopping_leader(GIPPS_1981, v0, gap0, leader_decel, 300)
    assert np.all(gaps > 0.0)


def test_platoon_stops_at_red_line_without_passing_it() -> None:
    params = URBAN
    tau = params.reaction_time_s
    n = 6
    # Vehicles at 13.9 m/s, 25 m apart (front to front), the first 120 m before the line.
    x = -120.0 - 25.0 * np.arange(n)  # front positions, stop line at 0
    v = np.full(n, 13.9)
    min_gaps = []
    for _ in range(400):
        gap = np.empty(n)
        gap[0] = np.inf
        gap[1:] = x[:-1] - params.vehicle_length_m - x[1:]
        v_lead = np.concatenate(([np.nan], v[:-1]))
        v_next = np.minimum(gipps_speed(v, gap, v_lead, params), stop_line_speed(v, -x, params))
        x = advance_position_m(x, v, v_next, tau)
        v = v_next
        assert np.all(x <= ATOL_POSITION_M)
        min_gaps.append(np.min(x[:-1] - params.vehicle_length_m - x[1:]))
    assert min(min_gaps) > 0.0
    assert x[0] == pytest.approx(0.0, abs=0.1)  # the first stops at the line
    assert np.all(v < 0.05)


def test_stop_line_is_a_stationary_leader_without_margin() -> None:
    v = np.array([10.0, 0.0])
    d = np.array([30.0, 0.0])
    np.testing.assert_allclose(
        stop_line_speed(v, d, HAND), gipps_speed(v, d + HAND.min_gap_m, 0.0, HAND), rtol=RTOL
    )
    assert stop_line_speed(0.0, 0.0, HAND) == 0.0
    # Infinite distance: the light does not constrain.
    assert float(stop_line_speed(5.0, np.inf, HAND)) == pytest.approx(
        float(free_flow_speed_mps(5.0, HAND))
    )


@pytest.mark.parametrize(
    ("distance_m", "speed_mps", "time_left_s", "stop"),
    [
        (100.0, 14.0, 3.0, True),  # needs 0.98 m/s^2 and cannot clear: stop
        (50.0, 14.0, 3.0, True),  # needs 1.96 m/s^2, reaches the line at 3.6 s: stop
        (40.0, 14.0, 3.0, False),  # could stop (2.45 m/s^2) but clears in 2.9 s: go
        (30.0, 14.0, 3.0, False),  # needs 3.27 > 3.0 m/s^2: go
        (20.0, 14.0, 0.5, False),  # needs 4.9 m/s^2: go even though it will not clear
        (5.0, 0.0, 3.0, True),  # standing before the line: stays
        (0.0, 10.0, 3.0, False),  # at the line: already entering
        (-2.0, 10.0, 3.0, False),  # past the line
    ],
)
def test_must_stop_for_amber_cases(
    distance_m: float, speed_mps: float, time_left_s: float, stop: bool
) -> None:
    assert bool(must_stop_for_amber(distance_m, speed_mps, time_left_s, GIPPS_1981)) is stop


def test_must_stop_for_amber_vectorised() -> None:
    d = np.array([100.0, 40.0, 30.0])
    out = must_stop_for_amber(d, np.full(3, 14.0), 3.0, GIPPS_1981)
    assert out.dtype == np.bool_
    np.testing.assert_array_equal(out, [True, False, False])
