"""The scalar stop distance (agent/safety/stop_distance.py) against the closed form, against the
numpy form :func:`agent.safety.safe_following.stop_distance_numpy` it stands for, and, to the bit,
against its compiled form in the car-following kernel (the AIM competitor calls the scalar one);
:func:`agent.safety.safe_following.stop_distance_m` runs the compiled rows for a fleet, numpy for
one vehicle."""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
import pytest

from agent.safety.safe_following import stop_distance_m, stop_distance_numpy
from agent.safety.safe_following_kernel import stop_distance_kernel, stop_distance_rows
from agent.safety.stop_distance import stop_distance_one_m

RNG = np.random.default_rng(7)
V = np.concatenate([RNG.uniform(-2.0, 30.0, 400), [0.0, -0.0, 1e-300, math.nan, math.inf]])
A = np.concatenate([RNG.uniform(-9.0, 4.0, 400), [0.0, -0.0, -6.0, math.nan, 2.0]])
LIMITS = ((6.0, 10.0), (3.0, 3.0), (4.5, 7.0))
"""(decel [m/s^2], jerk [m/s^3]) pairs: emergency, comfort, one between."""


def test_closed_form_of_a_stop_from_cruise() -> None:
    # v = 10 m/s, a = 0, decel 6 m/s^2 reached at jerk 10 m/s^3: t1 = 0.6 s, v1 = 8.2 m/s,
    # phase 1 covers 6 - 10 * 0.6^3 / 6 = 5.64 m, then 8.2^2 / 12 m at -6 m/s^2.
    assert stop_distance_one_m(10.0, 0.0, 6.0, 10.0) == pytest.approx(
        5.64 + 8.2**2 / 12.0, rel=1e-12
    )
    # already braking harder than decel: the constant-deceleration distance v^2 / (2 decel)
    assert stop_distance_one_m(10.0, -8.0, 6.0, 10.0) == pytest.approx(100.0 / 12.0, rel=1e-12)
    assert stop_distance_one_m(0.0, 0.0, 6.0, 10.0) == 0.0
    assert stop_distance_one_m(-1.0, -2.0, 6.0, 10.0) == 0.0  # a stopped vehicle stays stopped


StopDistance = Callable[[float, float, float, float], float]


def _scalar(fn: StopDistance, decel: float, jerk: float) -> np.ndarray:
    with np.errstate(invalid="ignore"):
        return np.array([fn(float(x), float(y), decel, jerk) for x, y in zip(V, A, strict=True)])


def test_equals_the_numpy_form_within_rounding() -> None:
    for decel, jerk in LIMITS:
        with np.errstate(invalid="ignore"):
            want = stop_distance_numpy(V, A, decel, jerk)
        np.testing.assert_allclose(_scalar(stop_distance_one_m, decel, jerk), want, rtol=1e-12,
                                   atol=0.0, equal_nan=True)


def test_the_kernel_compiles_it_to_the_same_bits() -> None:
    for decel, jerk in LIMITS:
        got = _scalar(stop_distance_kernel, decel, jerk)
        want = _scalar(stop_distance_one_m, decel, jerk)
        assert got.tobytes() == want.tobytes()


def test_a_fleet_runs_the_compiled_rows_and_one_vehicle_numpy() -> None:
    for decel, jerk in LIMITS:
        want = _scalar(stop_distance_one_m, decel, jerk)
        assert stop_distance_rows(V, A, decel, jerk).tobytes() == want.tobytes()
        assert stop_distance_m(V, A, decel, jerk).tobytes() == want.tobytes()  # 405 rows
        with np.errstate(invalid="ignore"):
            for i in (0, 7, 400, 403):  # one vehicle (and two): numpy, to the bit
                for rows in (slice(i, i + 1), slice(i, i + 2)):
                    assert (stop_distance_m(V[rows], A[rows], decel, jerk).tobytes()
                            == stop_distance_numpy(V[rows], A[rows], decel, jerk).tobytes())
    # shapes the rows do not take (a scalar, a 2-d batch) stay on numpy, broadcasting
    assert float(stop_distance_m(np.float64(10.0), np.float64(0.0), 6.0, 10.0)) == pytest.approx(
        5.64 + 8.2**2 / 12.0, rel=1e-12)
    grid = stop_distance_m(np.full((2, 3), 10.0), np.zeros((2, 3)), 6.0, 10.0)
    assert grid.shape == (2, 3)
