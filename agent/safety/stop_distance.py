"""The jerk-limited stop distance of one vehicle in float arithmetic: the scalar form of
:func:`agent.safety.safe_following.stop_distance_m`, the same operations in the same order
(equal to it within rounding: numpy's ``x**3`` and ``math.pow`` may differ in the last bit).
Plain Python, so the AIM competitor calls it as it is and the compiled car-following rule
(:mod:`agent.safety.safe_following_kernel`) compiles it, to the same bits."""

from __future__ import annotations

import math


def stop_distance_one_m(v: float, a: float, decel: float, jerk: float) -> float:
    """Distance [m] of a jerk-limited stop from speed ``v`` [m/s] and acceleration ``a``
    [m/s^2]: jerk ``-jerk`` [m/s^3] until the acceleration is ``-decel`` [m/s^2], then
    ``-decel`` until ``v = 0`` (see :func:`agent.safety.safe_following.stop_distance_m`).
    ``max`` keeps its first argument where that is NaN, as ``np.maximum`` does."""
    v = max(v, 0.0)
    a0 = max(a, -decel)
    t1 = (a0 + decel) / jerk
    v1 = v + a0 * t1 - 0.5 * jerk * t1 * t1
    if v1 > 0.0:
        d1 = v * t1 + 0.5 * a0 * t1 * t1 - jerk * math.pow(t1, 3.0) / 6.0
        return d1 + v1 * v1 / (2.0 * decel)
    ts = (a0 + math.sqrt(max(a0 * a0 + 2.0 * jerk * v, 0.0))) / jerk
    return max(v * ts + 0.5 * a0 * ts * ts - jerk * math.pow(ts, 3.0) / 6.0, 0.0)
