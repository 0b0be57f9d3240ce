"""Explicit safe law of the arrival tracker: the jerk of a vehicle the optimiser cannot serve
(path ``FALLBACK`` of :class:`agent.tracker.batch.BatchTracker`) and its roll-out over the horizon.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from agent.arrays import FloatArray
from agent.jit import compiled_for
from agent.tracker.dynamics import triple_integrator_step

if TYPE_CHECKING:
    from agent.tracker.params import TrackerParams


def fallback_jerk(
    state: FloatArray,
    v_d_mps: float,
    leader_s_m: FloatArray | None,
    params: TrackerParams,
) -> FloatArray:
    """Explicit, conservative jerk (N,) for vehicles the optimiser cannot serve.

    Desired acceleration: track ``v_d`` (gain ``fallback_gain_v_per_s``), but behind a leader
    at most the least of a constant-time-gap term (towards ``headway + v * time_gap``), the
    braking that stops within the gap while closing on the leader, and a Gipps-style safe-speed
    bound (:func:`_safe_accel`); ``a_min`` once the predicted gap is under the headway; never
    decelerate below ``v_min``. Behind a leader that the gap allows it accelerates (from a stand
    too). The jerk then tracks that acceleration (gain
    ``fallback_gain_a_per_s``), saturated so that the next acceleration stays in bounds and the
    jerk in its bounds. Non-finite states get zero jerk (hold the current acceleration). It does
    not plan, so it cannot guarantee the headway if the situation is already unrecoverable.
    """
    p = params
    s, v, a = state[:, 0], state[:, 1], state[:, 2]
    s_l1 = v_l = None
    if leader_s_m is not None:
        s_l1 = leader_s_m[:, 0]
        v_l = (leader_s_m[:, 1] - leader_s_m[:, 0]) / p.dt_s if leader_s_m.shape[1] > 1 else v
    with np.errstate(invalid="ignore"):
        u = _fallback_law(s, v, a, v_d_mps, s_l1, v_l, p)
    return np.where(np.all(np.isfinite(state), axis=1), u, 0.0)


def _fallback_law(
    s: FloatArray,
    v: FloatArray,
    a: FloatArray,
    v_d_mps: float,
    s_l1: FloatArray | None,
    v_l: FloatArray | None,
    p: TrackerParams,
) -> FloatArray:
    """The law of :func:`fallback_jerk` given the leader's next position and speed (call it
    under ``np.errstate(invalid="ignore")``: a leader without a prediction is NaN)."""
    a_des = p.fallback_gain_v_per_s * (v_d_mps - v)
    if s_l1 is not None and v_l is not None:
        gap = s_l1 - (s + v * p.dt_s) - p.headway_m
        a_gap = 0.5 * (gap - v * p.fallback_time_gap_s) + (v_l - v)
        a_gap = np.minimum(a_gap, _safe_accel(s_l1 - s - p.headway_m, v, a, v_l, p))
        a_gap = np.where(gap <= 0.0, p.a_min_mps2, a_gap)
        a_des = np.where(np.isfinite(a_gap), np.minimum(a_des, a_gap), a_des)
    a_des = np.minimum(np.maximum(a_des, p.a_min_mps2), p.a_max_mps2)  # np.clip, cheaper
    a_des = np.maximum(a_des, -p.fallback_gain_v_per_s * 4.0 * (v - p.v_min_mps))
    u = p.fallback_gain_a_per_s * (a_des - a)
    return guard_jerk(u, a, p)


def _safe_accel(
    room: FloatArray, v: FloatArray, a: FloatArray, v_l: FloatArray, p: TrackerParams
) -> FloatArray:
    """Gipps-style bound on the desired acceleration: towards the safe speed from which the
    vehicle, braking at ``a_min`` after a reaction time, stops at least a headway behind the
    point where its leader stops braking at ``a_min`` from its next position.

    ``room``: the leader's next position less the vehicle's position and the headway [m]. The
    reaction time ``tau = dt + (max(a, 0) - a_min) / |jerk_min| + 1 / (2 k_a)`` is one step, the
    time the jerk bound takes to bring the acceleration to ``a_min`` and the lag of the
    acceleration tracking (gain ``k_a = fallback_gain_a_per_s``) on the way in. Safe speed
    ``v_safe = -b tau + sqrt((b tau)^2 + v_l^2 + 2 b room)`` (``b = -a_min``; no real root:
    ``-b tau``, i.e. brake), the solution of ``v tau + v^2 / (2 b) = room + v_l^2 / (2 b)``;
    bound ``(v_safe - v) / tau``. In steady following (``a = 0``, ``v = v_l``) it asks for
    ``room >= v tau``, 1.35 s of headway with the defaults, a little more than the time-gap
    term's 1.1 s. It is no plan either: from a state it would not have let arise (at a few
    m/s^2 half a metre behind a stopped leader; the no-reversing floor softens braking below
    1.5 m/s) it may still end inside the headway.
    """
    b = -p.a_min_mps2
    tau = p.dt_s + (np.maximum(a, 0.0) - p.a_min_mps2) / -p.jerk_min_mps3
    tau = tau + 0.5 / p.fallback_gain_a_per_s
    bt = b * tau
    v_safe = np.sqrt(np.maximum(bt * bt + v_l * v_l + 2.0 * b * room, 0.0)) - bt
    return (v_safe - v) / tau


def guard_jerk(u: FloatArray, a: FloatArray, p: TrackerParams) -> FloatArray:
    """Saturate jerk so that ``a + u dt`` stays in the acceleration bounds, then to jerk bounds
    (``np.clip``'s values, as two ufuncs: its Python wrapper costs more than the work for the
    onboard agent's one or two rows, every step)."""
    u = np.minimum(u, (p.a_max_mps2 - a) / p.dt_s)
    u = np.maximum(u, (p.a_min_mps2 - a) / p.dt_s)
    return np.minimum(np.maximum(u, p.jerk_min_mps3), p.jerk_max_mps3)


def fallback_rollout(
    state: FloatArray, v_d_mps: float, leader_s_m: FloatArray | None, params: TrackerParams,
    batch_n: int | None = None,
) -> tuple[FloatArray, FloatArray]:
    """Jerk now (N,) and predicted states (N, H, 3) of the fallback law rolled out over H.

    ``batch_n``: the size of the batch these vehicles were planned in (default N). A fleet
    (:func:`agent.jit.compiled_for`) runs one compiled loop over all fallback vehicles and steps
    (:mod:`agent.tracker.fallback_kernel`), one vehicle :func:`fallback_rollout_numpy` (no numba
    import); the two agree to rounding (tests/agent/tracker/test_tracker_fallback.py).
    """
    if not compiled_for(state.shape[0] if batch_n is None else batch_n):
        return fallback_rollout_numpy(state, v_d_mps, leader_s_m, params)
    from agent.tracker import fallback_kernel as tf  # numba is imported only here
    p = params
    prm = tf.law_params(
        v_d_mps,
        p.dt_s,
        p.headway_m,
        p.fallback_time_gap_s,
        p.fallback_gain_v_per_s,
        p.fallback_gain_a_per_s,
        p.a_min_mps2,
        p.a_max_mps2,
        p.jerk_min_mps3,
        p.jerk_max_mps3,
        p.v_min_mps,
    )
    return tf.fallback_rollout_compiled(state, leader_s_m, prm, p.horizon_steps)


def fallback_rollout_numpy(
    state: FloatArray, v_d_mps: float, leader_s_m: FloatArray | None, params: TrackerParams
) -> tuple[FloatArray, FloatArray]:
    """Reference roll-out of the fallback law with numpy (one batch of array calls per step).

    The same as calling :func:`fallback_jerk` at every step of the roll-out with the leader's
    remaining prediction, with the leader's positions and speeds sliced once for all steps.
    """
    p = params
    h = p.horizon_steps
    dt = p.dt_s
    traj = np.empty((state.shape[0], h, 3))
    finite = np.all(np.isfinite(state), axis=1)
    u0 = fallback_jerk(state, v_d_mps, leader_s_m, p)
    v_lead = None
    if leader_s_m is not None:
        v_lead = np.empty_like(leader_s_m)
        v_lead[:, :-1] = np.diff(leader_s_m, axis=1) / dt
    x, u = state, u0
    with np.errstate(invalid="ignore"):  # a leader without a prediction is NaN
        for k in range(h):
            x = triple_integrator_step(x, u, dt)
            traj[:, k] = x
            if k + 1 < h:
                s, v, a = x[:, 0], x[:, 1], x[:, 2]
                if leader_s_m is None or v_lead is None:
                    u = _fallback_law(s, v, a, v_d_mps, None, None, p)
                else:
                    # the leader window from step k + 1 (one column left: own speed as its speed)
                    v_l = v_lead[:, k + 1] if k + 2 < h else v
                    u = _fallback_law(s, v, a, v_d_mps, leader_s_m[:, k + 1], v_l, p)
                u = np.where(finite, u, 0.0)
    traj[~finite] = np.nan
    return u0, traj

