"""Compiled set-up and check of the batched condensed QPs (:mod:`agent.tracker.qp_batch`).

The same arithmetic as the numpy form of :meth:`agent.tracker.qp_batch.BatchDenseQp.solve`: bound
vectors, linear costs and terminal rows of every vehicle, the warm-start active sets from the
vehicles' last plans, and after the solves the clipped jerks, exact roll-outs, re-check against
the true bounds and terminal errors. One loop each, compiled by numba and cached on disk, in place
of some fifty numpy calls per batch (their fixed cost dominates at a handful of vehicles); tested
against the numpy form in ``tests/agent/tracker/test_tracker_qp_batch.py``.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from agent.arrays import FloatArray, IntArray
from agent.jit import AVAILABLE as AVAILABLE  # whether the compiled loops can be used
from agent.jit import jit as _jit
from agent.jit import jit_inline as _jit_inline

_INF = 1e30
_INEQ, _ACTIVE_UPPER, _ACTIVE_LOWER, _EQ = 0, 1, 3, 5


@_jit
def prepare(
    x0: FloatArray, t_go: FloatArray, v_d: float, lead: FloatArray, has_lead: bool,
    relaxed: NDArray[np.bool_], start: FloatArray, has_start: NDArray[np.bool_],
    tail_q: FloatArray, tail_xi: FloatArray, phi_rows_t: FloatArray, phi_k: FloatArray,
    gamma_k: FloatArray, a_base_t: FloatArray, relax_w: FloatArray, cst: FloatArray,
    check_after: bool, t_grid: FloatArray, dt: float,
    bu: FloatArray, bl: FloatArray, sense: NDArray[np.int32], warm: NDArray[np.int32],
    f: FloatArray, k_t: IntArray, target: FloatArray,
) -> None:
    """Fill ``bu, bl, sense, warm, f, k_t, target`` (m rows) for the vehicles ``x0``.
    ``cst``: jerk max, jerk min, headway + margin, v low, v high, a low, a high (tightened)."""
    m = x0.shape[0]
    h = t_grid.size
    free = np.empty(3 * h)
    dev = np.empty(3)
    for i in range(m):
        _box_rows(i, x0, t_go, lead, has_lead, phi_rows_t, cst, check_after, t_grid, free,
                  bu, bl)
        kk = _terminal_rows(i, x0, t_go, v_d, relaxed, tail_q, tail_xi, phi_k, gamma_k,
                            relax_w, dt, h, dev, bu, bl, sense, f, k_t, target)
        _warm_active_set(i, start, has_start, a_base_t, gamma_k, kk, h, bu, bl, sense, warm)


@_jit_inline
def _box_rows(
    i: int, x0: FloatArray, t_go: FloatArray, lead: FloatArray, has_lead: bool,
    phi_rows_t: FloatArray, cst: FloatArray, check_after: bool, t_grid: FloatArray,
    free: FloatArray, bu: FloatArray, bl: FloatArray,
) -> None:
    """Row ``i``'s box rows ``0..4H-1``: jerk, headway to the leader, speed and acceleration,
    the state bounds less the zero-jerk response (``free``, overwritten)."""
    h = t_grid.size
    for r in range(3 * h):
        free[r] = x0[i, 0] * phi_rows_t[0, r] + x0[i, 1] * phi_rows_t[1, r] + (
            x0[i, 2] * phi_rows_t[2, r]
        )
    for k in range(h):
        bu[i, k] = cst[0]
        bl[i, k] = cst[1]
        if has_lead:
            ub = lead[i, k] - cst[2]
            if math.isnan(ub) or (not check_after and t_grid[k] > t_go[i] + 1e-9):
                ub = _INF
            bu[i, h + k] = min(ub, _INF) - free[k]
        else:
            bu[i, h + k] = _INF
        bl[i, h + k] = -_INF
        bl[i, 2 * h + k] = cst[3] - free[h + k]
        bu[i, 2 * h + k] = cst[4] - free[h + k]
        bl[i, 3 * h + k] = cst[5] - free[2 * h + k]
        bu[i, 3 * h + k] = cst[6] - free[2 * h + k]


@_jit_inline
def _terminal_rows(
    i: int, x0: FloatArray, t_go: FloatArray, v_d: float, relaxed: NDArray[np.bool_],
    tail_q: FloatArray, tail_xi: FloatArray, phi_k: FloatArray, gamma_k: FloatArray,
    relax_w: FloatArray, dt: float, h: int, dev: FloatArray,
    bu: FloatArray, bl: FloatArray, sense: NDArray[np.int32], f: FloatArray, k_t: IntArray,
    target: FloatArray,
) -> int:
    """Row ``i``'s constraint types, terminal rows ``4H..4H+2`` and linear cost: the hard
    terminal condition (replacing the box at ``k_T``) or its relaxed penalty when arriving
    within the horizon, else the tail cost. The step whose terminal rows the warm start
    checks (``k_T``, or ``H``)."""
    nrow = 4 * h + 3
    for r in range(nrow):
        sense[i, r] = _INEQ
    for j in range(3):
        bu[i, 4 * h + j] = _INF
        bl[i, 4 * h + j] = -_INF
        target[i, j] = 0.0
    for c in range(h):
        f[i, c] = 0.0
    kk = h
    if t_go[i] <= h * dt + 1e-9:  # arrival step and target (arrival_target)
        kt = min(h, max(1, int(math.ceil(t_go[i] / dt - 1e-9))))
        k_t[i] = kt
        kk = kt
        target[i, 0] = v_d * (kt * dt - t_go[i])
        target[i, 1] = v_d
        for j in range(3):
            dev[j] = (
                phi_k[kt - 1, j, 0] * x0[i, 0] + phi_k[kt - 1, j, 1] * x0[i, 1]
                + phi_k[kt - 1, j, 2] * x0[i, 2]
            ) - target[i, j]
        if relaxed[i]:
            for c in range(h):
                acc = 0.0
                for j in range(3):
                    acc += gamma_k[kt - 1, j, c] * (relax_w[j] * dev[j])
                f[i, c] = acc
        else:  # the terminal condition replaces the box at k_T
            for j in range(3):
                bu[i, h + j * h + kt - 1] = _INF
                bl[i, h + j * h + kt - 1] = -_INF
                bu[i, 4 * h + j] = -dev[j]
                bl[i, 4 * h + j] = -dev[j]
                sense[i, 4 * h + j] = _EQ
    else:  # tail cost
        k_t[i] = -1
        for j in range(3):
            dev[j] = (
                phi_k[h - 1, j, 0] * x0[i, 0] + phi_k[h - 1, j, 1] * x0[i, 1]
                + phi_k[h - 1, j, 2] * x0[i, 2]
            ) - tail_xi[i, j]
        for c in range(h):
            acc = 0.0
            for j in range(3):
                qd = tail_q[i, j, 0] * dev[0] + tail_q[i, j, 1] * dev[1] + (
                    tail_q[i, j, 2] * dev[2]
                )
                acc += gamma_k[h - 1, j, c] * qd
            f[i, c] = acc
    return kk


@_jit_inline
def _warm_active_set(
    i: int, start: FloatArray, has_start: NDArray[np.bool_], a_base_t: FloatArray,
    gamma_k: FloatArray, kk: int, h: int, bu: FloatArray, bl: FloatArray,
    sense: NDArray[np.int32], warm: NDArray[np.int32],
) -> None:
    """Row ``i``'s warm-start constraint types: ``sense``, with the inequalities active at the
    last plan (``start``, if it has one) marked active at their bound."""
    nrow = 4 * h + 3
    for r in range(nrow):
        warm[i, r] = sense[i, r]
    if not has_start[i]:
        return
    for r in range(nrow):
        if sense[i, r] != _INEQ:
            continue
        if r < h:
            val = start[i, r]
        elif r < 4 * h:
            val = 0.0
            for c in range(h):
                val += a_base_t[c, r - h] * start[i, c]
        else:
            val = 0.0
            for c in range(h):
                val += gamma_k[kk - 1, r - 4 * h, c] * start[i, c]
        if val <= bl[i, r] + 1e-7:
            warm[i, r] = _ACTIVE_LOWER
        elif val >= bu[i, r] - 1e-7:
            warm[i, r] = _ACTIVE_UPPER


@_jit
def finish(
    x0: FloatArray, u: FloatArray, solved: NDArray[np.bool_], t_go: FloatArray, lead: FloatArray,
    has_lead: bool, k_t: IntArray, target: FloatArray, phi_stack: FloatArray,
    gamma_stack: FloatArray, cst: FloatArray, check_after: bool, t_grid: FloatArray,
    jerk: FloatArray, states: FloatArray, accepted: NDArray[np.bool_], term: FloatArray,
) -> None:
    """Clipped jerk, exact roll-out, re-check and terminal error of every solved row.
    ``cst``: jerk min, jerk max, v low, v high, a low, a high (true bounds with the tolerance),
    headway, tolerance."""
    m, h = u.shape
    for i in range(m):
        for j in range(3):
            term[i, j] = 0.0
        if not solved[i]:
            accepted[i] = False
            for k in range(h):
                jerk[i, k] = np.nan
                for j in range(3):
                    states[i, k, j] = np.nan
            if k_t[i] > 0:
                for j in range(3):
                    term[i, j] = np.nan
            continue
        for k in range(h):
            jerk[i, k] = min(max(u[i, k], cst[0]), cst[1])
        good = True
        for k in range(h):
            for j in range(3):
                r = 3 * k + j
                acc = phi_stack[r, 0] * x0[i, 0] + phi_stack[r, 1] * x0[i, 1] + (
                    phi_stack[r, 2] * x0[i, 2]
                )
                g = 0.0
                for c in range(k + 1):  # Gamma is lower block-triangular
                    g += gamma_stack[r, c] * jerk[i, c]
                states[i, k, j] = acc + g
            sk, vk, ak = states[i, k, 0], states[i, k, 1], states[i, k, 2]
            if not (math.isfinite(sk) and math.isfinite(vk) and math.isfinite(ak)):
                good = False
            if not (vk >= cst[2] and vk <= cst[3] and ak >= cst[4] and ak <= cst[5]):
                good = False
            if has_lead and (check_after or t_grid[k] <= t_go[i] + 1e-9):
                if lead[i, k] - sk - cst[6] < -cst[7]:
                    good = False
        accepted[i] = good
        if k_t[i] > 0:
            for j in range(3):
                term[i, j] = states[i, k_t[i] - 1, j] - target[i, j]
