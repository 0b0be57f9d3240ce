"""The AIM driver's scalar laws and roll-outs as compiled loops (numba through :mod:`agent.jit`;
plain Python where numba is absent): the bounded jerk, the speed law and the roll-out of a
vehicle without a plan. One implementation: :mod:`simulator_bridge.competitors.aim_plans`
unpacks the driver's settings and calls these. The operations are Python's, in Python's order
(``min``/``max`` of two floats as the builtins choose, ``dt**3 / 6`` computed by the caller),
so the compiled and the plain forms give the same bits (tested). The AIM competitor runs in
the simulator only (never onboard), so this module is on a compiled path wherever numba is.

The settings ``lim`` of the bounded jerk are, in order: ``dt_s, a_min_mps2, a_max_mps2,
v_max_mps, jerk_min_mps3, jerk_max_mps3``; the speed law's ``law`` adds
``speed_gain_per_s, accel_gain_per_s, comfort_decel_mps2``.
"""

from __future__ import annotations

import math

from agent.arrays import FloatArray
from agent.jit import jit
from agent.safety.safe_following_kernel import stop_distance_kernel


@jit
def py_max(x: float, y: float) -> float:
    """Python's ``max(x, y)`` of two floats: ``y`` only where ``y > x``."""
    return y if y > x else x


@jit
def py_min(x: float, y: float) -> float:
    """Python's ``min(x, y)`` of two floats: ``y`` only where ``y < x``."""
    return y if y < x else x


@jit
def bounded_k(lim: tuple[float, float, float, float, float, float], v: float, a: float,
              u: float) -> float:
    """Jerk ``u`` clipped so that the next acceleration and speed stay inside the bounds."""
    dt, a_min, a_max, v_max, j_min, j_max = lim
    u = py_min(py_max(u, (a_min - a) / dt), (a_max - a) / dt)
    if v + a * dt + 0.5 * u * dt * dt > v_max:
        u = 2.0 * (v_max - v - a * dt) / (dt * dt)
    u = py_max(u, -2.0 * (v + a * dt) / (dt * dt))
    return py_min(py_max(u, j_min), j_max)


@jit
def speed_law_k(lim: tuple[float, float, float, float, float, float],
                law: tuple[float, float, float], v: float, a: float, v_ref: float) -> float:
    """The jerk-limited speed law towards ``v_ref``."""
    k_v, k_a, comfort = law
    a_ref = py_min(py_max(k_v * (v_ref - v), -comfort), lim[2])
    u = py_min(py_max(k_a * (a_ref - a), lim[4]), lim[5])
    return bounded_k(lim, v, a, u)


@jit
def free_rollout_k(
    lim: tuple[float, float, float, float, float, float], law: tuple[float, float, float],
    brake: tuple[float, float, float, float, float], s: float, v: float, a: float,
    x_stop: float, x_hard: FloatArray, has_hard: bool, out: FloatArray,
) -> None:
    """``n`` states of the law of a vehicle without a plan into ``out`` (3, n)
    (:func:`simulator_bridge.competitors.aim_plans.free_rollout`; the caller allocates: an
    array made inside a kernel costs compile time); ``brake`` is ``lag_s,
    emergency_decel_mps2, emergency_jerk_mps3, cruise_speed_mps, dt**3 / 6``; ``x_hard`` is
    read only where ``has_hard``."""
    dt = lim[0]
    lag_s, e_dec, e_jk, cruise, dt3_6 = brake
    comfort = law[2]
    n = out.shape[1]
    for k in range(n):
        out[0, k] = s
        out[1, k] = v
        out[2, k] = a
        hard = x_hard[min(k + 1, n - 1)] if has_hard else math.inf
        x_law = py_min(x_stop, x_hard[k] if has_hard else math.inf)
        room = py_max(x_law - s - v * lag_s, 0.0) if math.isfinite(x_law) else 1e9
        v_ref = py_min(cruise, math.sqrt(2.0 * comfort * room))
        s_n, v_n, a_n = s, v, a
        for emergency in (False, True):
            u = speed_law_k(lim, law, v, a, v_ref)
            if emergency:
                u = py_max(-e_jk, py_min((-e_dec - a) / dt, u))
                u = py_max(u, -2.0 * (v + a * dt) / (dt * dt))
            s_n = s + v * dt + a * (dt * dt / 2.0) + u * dt3_6
            v_n = v + a * dt + u * (dt * dt / 2.0)
            a_n = a + u * dt
            if v_n < 0.0:  # the plant's stop clamp
                v_n, a_n = 0.0, py_max(a_n, 0.0)
            if not math.isfinite(hard) or s_n + stop_distance_kernel(
                v_n, a_n, e_dec, e_jk
            ) <= hard + 1e-9:
                break
        s, v, a = s_n, v_n, a_n


__all__ = ["bounded_k", "free_rollout_k", "py_max", "py_min", "speed_law_k"]
