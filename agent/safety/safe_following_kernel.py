"""The supervisor's car-following rule as compiled loops (numba through :mod:`agent.jit`):
the leaders' stop points and least next positions, and the jerk filter's bisection, one row at a
time. The same operations in the same order as the numpy forms of :mod:`agent.safety.safe_following`
and :meth:`agent.safety.supervisor.Supervisor._leader_bounds` (tested equal), so the
supervised jerk is the same to the bit; used for a fleet (:func:`agent.jit.compiled_for`),
one vehicle runs numpy.
"""

from __future__ import annotations

import math

import numpy as np

from agent.arrays import BoolArray, FloatArray, IntArray
from agent.jit import jit
from agent.safety.stop_distance import stop_distance_one_m


@jit
def _max(x: float, y: float) -> float:
    """``np.maximum`` of two floats (NaN propagates; a tie gives ``x``)."""
    if x != x:
        return x
    if y != y:
        return y
    return x if x >= y else y


@jit
def _min(x: float, y: float) -> float:
    """``np.minimum`` of two floats: ``-max(-x, -y)``, with :func:`_max`'s NaN and tie rules
    (negation is exact, so the result is ``x`` or ``y`` to the bit)."""
    return -_max(-x, -y)


stop_distance_kernel = jit(stop_distance_one_m)
"""The compiled :func:`agent.safety.stop_distance.stop_distance_one_m`."""


@jit
def stop_distance_rows(v: FloatArray, a: FloatArray, decel: float, jerk: float) -> FloatArray:
    """:func:`stop_distance_kernel` of every row (one-dimensional ``v`` and ``a`` of one size):
    the compiled form of :func:`agent.safety.safe_following.stop_distance_m` for a fleet."""
    out = np.empty(v.size)
    for i in range(v.size):
        out[i] = stop_distance_kernel(v[i], a[i], decel, jerk)
    return out


@jit
def leader_bounds(
    state: FloatArray, leader: IntArray, leader_s_m: FloatArray, decel: float, jerk: float,
    s_hw: float, dt: float, dt3: float,
) -> tuple[FloatArray, FloatArray]:
    """Per row the obstacle ``s_l + D(v_l, a_l) - s_hw`` and the position limit (the leader's
    least position after one step, less ``s_hw``); ``+inf`` for rows without a leader.
    ``dt3`` is ``dt**3`` (computed by the caller as the numpy form does)."""
    n = leader.size
    obstacle = np.full(n, np.inf)
    limit = np.full(n, np.inf)
    for i in range(n):
        lr = leader[i]
        if lr < 0:
            continue
        vl, al, sl = state[lr, 1], state[lr, 2], leader_s_m[i]
        obstacle[i] = sl + stop_distance_kernel(vl, al, decel, jerk) - s_hw
        s1 = sl + vl * dt + 0.5 * al * dt * dt + (-jerk) * dt3 / 6.0
        limit[i] = _max(s1, sl) - s_hw
    return obstacle, limit


@jit
def _margin(
    s: float, v: float, a: float, u: float, x: float, lim: float, dt: float, dt3: float,
    decel: float, jerk: float,
) -> float:
    s1 = s + v * dt + 0.5 * a * dt * dt + u * dt3 / 6.0
    v1 = _max(v + a * dt + 0.5 * u * dt * dt, 0.0)
    a1 = a + u * dt
    return _min(x - (s1 + stop_distance_kernel(v1, a1, decel, jerk)), lim - s1)


@jit
def filter_jerk_rows(
    state: FloatArray, jerk_mps3: FloatArray, obstacle_m: FloatArray, limit_m: FloatArray,
    dt: float, dt3: float, decel: float, jerk: float, iterations: int,
) -> tuple[FloatArray, BoolArray]:
    """:func:`agent.safety.safe_following.filter_jerk` with the position limit given (``+inf``:
    none)."""
    n = jerk_mps3.size
    u = jerk_mps3.copy()
    changed = np.zeros(n, dtype=np.bool_)
    for i in range(n):
        x, lim = obstacle_m[i], limit_m[i]
        if not (math.isfinite(x) or math.isfinite(lim)):
            continue
        s, v, a = state[i, 0], state[i, 1], state[i, 2]
        if not (_margin(s, v, a, u[i], x, lim, dt, dt3, decel, jerk) < 0.0):
            continue
        floor = _max(-jerk, _min(0.0, (-decel - a) / dt))
        hi = u[i]
        lo = _min(floor, hi)
        ok_lo = _margin(s, v, a, lo, x, lim, dt, dt3, decel, jerk) >= 0.0
        for _ in range(iterations):
            mid = 0.5 * (lo + hi)
            if _margin(s, v, a, mid, x, lim, dt, dt3, decel, jerk) >= 0.0:
                lo = mid
            else:
                hi = mid
        u[i] = lo if ok_lo else floor
        changed[i] = True
    return u, changed


__all__ = ["filter_jerk_rows", "leader_bounds", "stop_distance_kernel", "stop_distance_rows"]
