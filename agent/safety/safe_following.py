"""The supervisor's limits and its car-following rule (pure numpy): the stopping distance of a
jerk-limited emergency stop and the jerk filter that keeps every vehicle's stopping invariant
``s + D(v, a) <= X`` towards the obstacle ahead (see :mod:`agent.safety.supervisor` for the
argument).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from agent.arrays import BoolArray, FloatArray, IntArray
from agent.jit import compiled_for
from agent.scenario.supervisor_limits import (
    COMFORT_DECEL_MPS2,
    COMFORT_JERK_MPS3,
    EMERGENCY_DECEL_MPS2,
    EMERGENCY_JERK_MPS3,
    HOLD_MARGIN_M,
)


@dataclass(frozen=True)
class SupervisorParams:
    """Limits of the supervisor (positive magnitudes; the defaults the scenario's
    :class:`agent.scenario.controllers.SupervisorSpec` shares are in
    :mod:`agent.scenario.supervisor_limits`)."""

    #: Emergency braking: deceleration [m/s^2] and the jerk that reaches it [m/s^3].
    emergency_decel_mps2: float = EMERGENCY_DECEL_MPS2
    emergency_jerk_mps3: float = EMERGENCY_JERK_MPS3
    #: Comfortable braking used to decide admission while a stop is still comfortable.
    comfort_decel_mps2: float = COMFORT_DECEL_MPS2
    comfort_jerk_mps3: float = COMFORT_JERK_MPS3
    #: Front-to-front distance kept to a stopped obstacle [m] (the safety distance S).
    headway_m: float = 6.0
    #: Design gap between occupancies of one conflict point [s].
    gap_s: float = 0.4
    #: Kept on top of the headway by the car-following rule (numerical margin) [m].
    headway_margin_m: float = 0.05
    #: Where a held vehicle's front stops: this far before the stop line [m].
    hold_margin_m: float = HOLD_MARGIN_M
    #: A leader past the stop line moving at least this fast is not a queue [m/s].
    room_speed_mps: float = 3.0
    #: Merging vehicles follow each other projected onto the exit lane from this far [m]
    #: (``merge_projection``; off by default: on the paper grids the extra braking disturbed the
    #: slots enough to cause crossing conflicts, 6 and 15 over 600 s).
    merge_projection: bool = False
    merge_window_m: float = 40.0
    #: Run box admission (False: the car-following rule only).
    admission: bool = True
    #: Ask for admission this many control steps before a comfortable stop becomes impossible.
    admission_lead_steps: int = 3

    def __post_init__(self) -> None:
        for name in (
            "emergency_decel_mps2", "emergency_jerk_mps3", "comfort_decel_mps2",
            "comfort_jerk_mps3", "headway_m",
        ):
            val = getattr(self, name)
            if not (math.isfinite(val) and val > 0):
                raise ValueError(f"SupervisorParams.{name} must be finite and > 0, got {val!r}")
        if not (math.isfinite(self.gap_s) and self.gap_s >= 0):
            raise ValueError(f"SupervisorParams.gap_s must be finite and >= 0, got {self.gap_s!r}")
        if self.comfort_decel_mps2 > self.emergency_decel_mps2:
            raise ValueError(
                f"SupervisorParams.comfort_decel_mps2 ({self.comfort_decel_mps2}) must not exceed "
                f"emergency_decel_mps2 ({self.emergency_decel_mps2})"
            )



# ---------------------------------------------------------------------------------------------
# Stopping distance and the car-following rule
# ---------------------------------------------------------------------------------------------


#: Bisection steps of the jerk filter (the jerk is found to ``range / 2**30``).
FILTER_ITERATIONS = 30


def stop_distance_m(v: FloatArray, a: FloatArray, decel: float, jerk: float) -> FloatArray:
    """Distance [m] of a jerk-limited stop from ``(v, a)``: jerk ``-jerk`` until the acceleration
    is ``-decel``, then ``-decel`` until ``v = 0`` (a stopped vehicle stays stopped).

    Closed form: phase 1 lasts ``t1 = (a + decel) / jerk`` (0 if ``a <= -decel``); if the speed
    reaches 0 within it, at ``t* = (a + sqrt(a^2 + 2 jerk v)) / jerk``, the distance is
    ``v t* + a t*^2 / 2 - jerk t*^3 / 6``; else it adds ``v1^2 / (2 decel)`` to phase 1's.
    A fleet (:func:`agent.jit.compiled_for`, one-dimensional ``v`` and ``a`` of one size) runs
    the compiled scalar form (:func:`agent.safety.safe_following_kernel.stop_distance_rows`,
    equal within rounding: numpy's ``t**3`` and ``math.pow`` may differ in the last bit), one
    vehicle numpy (no numba import).
    """
    v = np.asarray(v, dtype=np.float64)
    a = np.asarray(a, dtype=np.float64)
    if v.ndim == 1 and v.shape == a.shape and compiled_for(v.size):
        from agent.safety.safe_following_kernel import stop_distance_rows

        return stop_distance_rows(np.ascontiguousarray(v), np.ascontiguousarray(a), decel, jerk)
    return stop_distance_numpy(v, a, decel, jerk)


def stop_distance_numpy(v: FloatArray, a: FloatArray, decel: float, jerk: float) -> FloatArray:
    """:func:`stop_distance_m` as numpy array operations (one vehicle; any shapes that
    broadcast)."""
    v = np.maximum(np.asarray(v, dtype=np.float64), 0.0)
    a = np.asarray(a, dtype=np.float64)
    a0 = np.maximum(a, -decel)
    t1 = (a0 + decel) / jerk
    v1 = v + a0 * t1 - 0.5 * jerk * t1 * t1
    d1 = v * t1 + 0.5 * a0 * t1 * t1 - jerk * t1**3 / 6.0
    full = d1 + np.maximum(v1, 0.0) ** 2 / (2.0 * decel)
    ts = (a0 + np.sqrt(np.maximum(a0 * a0 + 2.0 * jerk * v, 0.0))) / jerk
    d_early = v * ts + 0.5 * a0 * ts * ts - jerk * ts**3 / 6.0
    return np.where(v1 > 0.0, full, np.maximum(d_early, 0.0))


def step_state(s: FloatArray, v: FloatArray, a: FloatArray, u: FloatArray, dt: float) -> tuple[
    FloatArray, FloatArray, FloatArray
]:
    return (
        s + v * dt + 0.5 * a * dt * dt + u * dt**3 / 6.0,
        np.maximum(v + a * dt + 0.5 * u * dt * dt, 0.0),
        a + u * dt,
    )


def filter_jerk(
    state: FloatArray,
    jerk_mps3: FloatArray,
    obstacle_m: FloatArray,
    dt_s: float,
    params: SupervisorParams,
    iterations: int = FILTER_ITERATIONS,
    position_limit_m: FloatArray | None = None,
) -> tuple[FloatArray, BoolArray]:
    """The largest jerk ``<= jerk_mps3`` keeping ``s' + D(v', a') <= obstacle_m`` (and
    ``s' <= position_limit_m`` if given) one step on.

    ``state`` (N, 3) ``(s, v, a)``; ``obstacle_m`` (N,) the stop point ahead in each vehicle's
    frame (``+inf``: none); ``position_limit_m`` the position its front must not pass during the
    step (the leader's least position after it, less the headway). The emergency jerk is the
    floor: a vehicle already past its invariant brakes as hard as it can. Returns the jerk and a
    mask of the vehicles whose jerk changed. A fleet (:func:`agent.jit.compiled_for`) runs the
    same operations as one numba loop (:func:`agent.safety.safe_following_kernel.
    filter_jerk_rows`, equal to the bit), one vehicle numpy (no numba import).
    """
    s, v, a = state[:, 0], state[:, 1], state[:, 2]
    u = np.asarray(jerk_mps3, dtype=np.float64).copy()
    x = np.asarray(obstacle_m, dtype=np.float64)
    dec, jk = params.emergency_decel_mps2, params.emergency_jerk_mps3

    lim = (
        np.full(u.size, math.inf) if position_limit_m is None
        else np.asarray(position_limit_m, dtype=np.float64)
    )
    if compiled_for(u.size):
        from agent.safety.safe_following_kernel import filter_jerk_rows

        return filter_jerk_rows(
            np.ascontiguousarray(state, dtype=np.float64), u, x, lim, dt_s, dt_s**3, dec, jk,
            iterations,
        )

    def margin(rows: IntArray, uu: FloatArray) -> FloatArray:
        s1, v1, a1 = step_state(s[rows], v[rows], a[rows], uu, dt_s)
        return np.minimum(x[rows] - (s1 + stop_distance_m(v1, a1, dec, jk)), lim[rows] - s1)

    cand = np.flatnonzero(np.isfinite(x) | np.isfinite(lim))
    changed = np.zeros(u.size, dtype=bool)
    if cand.size == 0:
        return u, changed
    bad = cand[margin(cand, u[cand]) < 0.0]
    if bad.size == 0:
        return u, changed
    # The emergency jerk, not driving the acceleration below -decel within the step.
    floor = np.maximum(-jk, np.minimum(0.0, (-dec - a[bad]) / dt_s))
    lo = floor.copy()
    hi = u[bad].copy()
    lo = np.minimum(lo, hi)
    ok_lo = margin(bad, lo) >= 0.0
    for _ in range(iterations):
        mid = 0.5 * (lo + hi)
        good = margin(bad, mid) >= 0.0
        lo = np.where(good, mid, lo)
        hi = np.where(good, hi, mid)
    u[bad] = np.where(ok_lo, lo, floor)
    changed[bad] = True
    return u, changed


__all__ = [
    "FILTER_ITERATIONS", "SupervisorParams", "filter_jerk", "step_state", "stop_distance_m",
]
