"""The AIM driver's scalar laws and roll-outs as compiled loops (numba through :mod:`agent.jit`;
plain Python where numba is absent): the bounded jerk, the speed law, the roll-out of a
vehicle without a plan and the roll-outs of a request (the speed law or the minimum-jerk
arrival on the plant's step, the speed law on SUMO's Euler step). One implementation:
:mod:`simulator_bridge.competitors.aim_plans` unpacks the driver's settings and calls these.
The operations are Python's, in Python's order (``min``/``max`` of two floats as the builtins
choose, ``dt**3 / 6`` computed by the caller, a square as a product), so the compiled and
the plain forms give the same bits (tested). The AIM competitor runs in the simulator
only (never onboard), so this module is on a compiled path wherever numba is.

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


@jit
def min_jerk_u0_k(row0: tuple[float, float, float], s: float, v: float, a: float, t_go: float,
                  v_f: float, a_f: float) -> float:
    """Initial jerk of the minimum-jerk plan from ``(s, v, a)`` to ``(0, v_f, a_f)`` in ``t_go``
    [s]; ``row0`` is the first row of the plan's inverse moment matrix
    (:data:`simulator_bridge.competitors.aim_plans.MIN_JERK_ROW0`)."""
    d_a = a_f - a
    d_v = v_f - v - a * t_go
    d_s = -s - v * t_go - 0.5 * a * t_go * t_go
    return (row0[0] * d_a + row0[1] * d_v / t_go + row0[2] * d_s / (t_go * t_go)) / t_go


@jit
def _record(out: FloatArray, k: int, u: float, s: float, v: float, a: float) -> None:
    """Step ``k`` of a roll-out into ``out`` (4, n + 1): its jerk ``u`` and the state
    ``(s, v, a)`` it leads to."""
    out[0, k] = u
    out[1, k + 1] = s
    out[2, k + 1] = v
    out[3, k + 1] = a


@jit
def plan_rollout_k(  # noqa: PLR0913
    lim: tuple[float, float, float, float, float, float], law: tuple[float, float, float],
    roll: tuple[float, float, float, float, float, float], s: float, v: float, a: float,
    clear_m: float, target: tuple[float, float, float], has_target: bool, out: FloatArray,
) -> int:
    """A request's roll-out on the plant's step into ``out`` (4, n + 1), rows jerk, s, v, a
    (:meth:`simulator_bridge.competitors.aim_control.AimController.rollout`): the minimum-jerk
    arrival to ``target = (t_go, v_f, a_f)`` before the stop line (``has_target``), else the
    speed law to cruise speed, until the front reaches ``clear_m``. Returns the number of steps
    K (jerk in ``out[0, :K]``, states in ``out[1:, :K + 1]``), or -1 where the vehicle would
    roll back, crawl in the box, or not clear within ``n`` steps. ``roll`` is ``cruise_speed_mps,
    box_min_speed_mps, dt**3 / 6`` and the three numbers of ``min_jerk_u0_k``'s ``row0``."""
    dt = lim[0]
    cruise, box_min, dt3_6 = roll[0], roll[1], roll[2]
    row0 = (roll[3], roll[4], roll[5])
    t_go, v_f, a_f = target
    out[1, 0] = s
    out[2, 0] = v
    out[3, 0] = a
    for k in range(out.shape[1] - 1):
        if has_target and s < 0.0:
            t_left = t_go - k * dt
            if t_left > 1.5 * dt:
                u0 = min_jerk_u0_k(row0, s, v, a, t_left, v_f, a_f)
            else:
                u0 = law[1] * (a_f - a)
            u = bounded_k(lim, v, a, u0)
        else:
            u = speed_law_k(lim, law, v, a, cruise)
        s_n = s + v * dt + a * (dt * dt / 2.0) + u * dt3_6
        v_n = v + a * dt + u * (dt * dt / 2.0)
        a_n = a + u * dt
        if v_n < -1e-9 or (s_n >= 0.0 and v_n < box_min and a_n < 0.0):
            return -1  # no rolling back, no slowing to a crawl in the box
        if v_n < 0.0:  # the plant's stop clamp (GridPlant.apply): speed 0, accel >= 0
            v_n, a_n = 0.0, py_max(a_n, 0.0)
        s, v, a = s_n, v_n, a_n
        _record(out, k, u, s, v, a)
        if s >= clear_m:
            return k + 1
    return -1


@jit
def euler_rollout_k(
    lim: tuple[float, float, float, float, float, float], law: tuple[float, float, float],
    cruise: float, s: float, v: float, a: float, clear_m: float, out: FloatArray,
) -> int:
    """The earliest passage on SUMO's update into ``out`` (4, n + 1) as :func:`plan_rollout_k`
    (:func:`simulator_bridge.sumo.net_aim.euler_rollout`): the speed law to ``cruise``, ``v' =
    v + a dt + u dt^2 / 2``, ``a' = a + u dt``, the stop clamp, then ``s' = s + v' dt``; K or
    -1 where ``n`` steps do not clear ``clear_m``."""
    dt = lim[0]
    out[1, 0] = s
    out[2, 0] = v
    out[3, 0] = a
    for k in range(out.shape[1] - 1):
        u = speed_law_k(lim, law, v, a, cruise)
        v_n = v + a * dt + 0.5 * u * dt * dt
        a_n = a + u * dt
        if v_n < 0.0:
            v_n, a_n = 0.0, py_max(a_n, 0.0)
        s, v, a = s + v_n * dt, v_n, a_n
        _record(out, k, u, s, v, a)
        if s >= clear_m:
            return k + 1
    return -1


__all__ = ["bounded_k", "euler_rollout_k", "free_rollout_k", "min_jerk_u0_k", "plan_rollout_k",
           "py_max", "py_min", "speed_law_k"]
