"""Compiled roll-out of the tracker's explicit fallback law over the horizon (all vehicles at once).

The fallback law (:func:`agent.tracker.fallback.fallback_jerk`) is a state feedback, so its
roll-out over the ``H`` steps of the horizon is sequential in time: written with numpy it costs
``H`` times a few dozen array calls per control tick, whatever the number of fallback vehicles (a
handful in practice), i.e. milliseconds of per-call overhead for microseconds of arithmetic. This
module runs the same arithmetic as one loop over vehicles and steps, compiled with numba
(``cache=True``: compiled once per machine and loaded from the cache afterwards).

The loop reproduces numpy's semantics line by line (``np.minimum``/``np.maximum`` propagate NaN, a
comparison with NaN is false), so its output equals
:func:`agent.tracker.fallback.fallback_rollout_numpy` to rounding (tested). When numba is not
installed, :data:`AVAILABLE` is false and the tracker uses the numpy version.
"""

from __future__ import annotations

import math

import numpy as np

from agent.arrays import FloatArray
from agent.jit import AVAILABLE as AVAILABLE  # whether the compiled roll-out can be used
from agent.jit import jit as _jit


@_jit
def _nmin(x: float, y: float) -> float:
    """``np.minimum`` of two floats (NaN if either is NaN)."""
    if x != x or y != y:
        return math.nan
    return x if x < y else y


@_jit
def _nmax(x: float, y: float) -> float:
    """``np.maximum`` of two floats (NaN if either is NaN)."""
    if x != x or y != y:
        return math.nan
    return x if x > y else y


@_jit
def _law(
    s: float,
    v: float,
    a: float,
    s_l1: float,
    v_l: float,
    has_leader: bool,
    prm: FloatArray,
) -> float:
    """:func:`agent.tracker.fallback._fallback_law` for one vehicle (scalars)."""
    v_d, dt, headway, gap_t, g_v, g_a = prm[0], prm[1], prm[2], prm[3], prm[4], prm[5]
    a_min, a_max, j_min, j_max, v_min = prm[6], prm[7], prm[8], prm[9], prm[10]
    a_des = g_v * (v_d - v)
    if has_leader:
        gap = s_l1 - (s + v * dt) - headway
        a_gap = 0.5 * (gap - v * gap_t) + (v_l - v)
        # _safe_accel: the Gipps-style safe-speed bound
        b = -a_min
        tau = dt + (_nmax(a, 0.0) - a_min) / -j_min + 0.5 / g_a
        bt = b * tau
        v_safe = math.sqrt(_nmax(bt * bt + v_l * v_l + 2.0 * b * (s_l1 - s - headway), 0.0)) - bt
        a_gap = _nmin(a_gap, (v_safe - v) / tau)
        if gap <= 0.0:
            a_gap = a_min
        if math.isfinite(a_gap):
            a_des = _nmin(a_des, a_gap)
    # np.clip(a_des, a_min, a_max) then the no-reversing floor
    a_des = _nmin(_nmax(a_des, a_min), a_max)
    a_des = _nmax(a_des, -g_v * 4.0 * (v - v_min))
    u = g_a * (a_des - a)
    # _guard_jerk
    u = _nmin(u, (a_max - a) / dt)
    u = _nmax(u, (a_min - a) / dt)
    return _nmin(_nmax(u, j_min), j_max)


@_jit
def _rollout(
    state: FloatArray, lead: FloatArray, has_lead: bool, prm: FloatArray, traj: FloatArray
) -> FloatArray:
    """Jerk now (N,) of the fallback law; fills ``traj`` (N, H, 3) with its roll-out."""
    n = state.shape[0]
    h = traj.shape[1]
    dt = prm[1]
    dt2 = dt * dt / 2.0
    dt3 = dt * dt * dt / 6.0
    u0 = np.zeros(n)
    for i in range(n):
        s, v, a = state[i, 0], state[i, 1], state[i, 2]
        finite = math.isfinite(s) and math.isfinite(v) and math.isfinite(a)
        # jerk now: the leader's next position and its speed over the first step
        if has_lead:
            s_l1 = lead[i, 0]
            v_l = (lead[i, 1] - lead[i, 0]) / dt if h > 1 else v
        else:
            s_l1 = math.nan
            v_l = math.nan
        u = _law(s, v, a, s_l1, v_l, has_lead, prm) if finite else 0.0
        u0[i] = u
        for k in range(h):
            s_n = s + v * dt + a * dt2 + u * dt3
            v_n = v + a * dt + u * dt2
            a_n = a + u * dt
            s, v, a = s_n, v_n, a_n
            traj[i, k, 0] = s
            traj[i, k, 1] = v
            traj[i, k, 2] = a
            if k + 1 < h:
                if not finite:
                    u = 0.0
                elif has_lead:
                    v_l = (lead[i, k + 2] - lead[i, k + 1]) / dt if k + 2 < h else v
                    u = _law(s, v, a, lead[i, k + 1], v_l, has_lead, prm)
                else:  # has_lead, not a literal: one specialisation of _law, not three
                    u = _law(s, v, a, math.nan, math.nan, has_lead, prm)
        if not finite:
            for k in range(h):
                traj[i, k, 0] = math.nan
                traj[i, k, 1] = math.nan
                traj[i, k, 2] = math.nan
    return u0


def fallback_rollout_compiled(
    state: FloatArray, lead: FloatArray | None, params: FloatArray, horizon_steps: int
) -> tuple[FloatArray, FloatArray]:
    """Jerk now (N,) and roll-out (N, H, 3) of the fallback law (compiled loop).

    ``params`` is the vector of :func:`law_params`; ``lead`` (N, H) the leader positions in each
    follower's frame (NaN = none) or None for no leaders at all.
    """
    n = state.shape[0]
    traj = np.empty((n, horizon_steps, 3))
    x = np.ascontiguousarray(state, dtype=np.float64)
    if lead is None:
        u0 = _rollout(x, np.empty((n, horizon_steps)), False, params, traj)
    else:
        u0 = _rollout(x, np.ascontiguousarray(lead, dtype=np.float64), True, params, traj)
    return u0, traj


def law_params(
    v_d_mps: float,
    dt_s: float,
    headway_m: float,
    time_gap_s: float,
    gain_v_per_s: float,
    gain_a_per_s: float,
    a_min_mps2: float,
    a_max_mps2: float,
    jerk_min_mps3: float,
    jerk_max_mps3: float,
    v_min_mps: float,
) -> FloatArray:
    """The fallback law's constants packed in the order the compiled loop reads them."""
    return np.array(
        [
            v_d_mps,
            dt_s,
            headway_m,
            time_gap_s,
            gain_v_per_s,
            gain_a_per_s,
            a_min_mps2,
            a_max_mps2,
            jerk_min_mps3,
            jerk_max_mps3,
            v_min_mps,
        ],
        dtype=np.float64,
    )
