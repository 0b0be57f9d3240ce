"""The tracker's analytic path as one compiled loop: plan, grid samples and constraint check.

:class:`agent.tracker.batch.BatchTracker` runs, every tick and for every vehicle, the closed-form
plan
(:func:`agent.tracker.plan.solve_min_jerk`), its samples on the prediction grid with cruise after
arrival (:func:`agent.tracker.plan.sample_plan`) and the check of those samples against the
tightened bounds and the headway (:func:`agent.tracker.plan.check_plan_constraints`). In numpy that
is some forty array calls per tick whose fixed cost dominates at tens of vehicles; here it is one
loop over vehicles and grid points, compiled once by numba and cached on disk (``cache=True``).
Same formulas and the same basis products (to rounding; tested against the numpy form in
``tests/agent/tracker/test_tracker_plan_kernel.py``).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from agent.arrays import FloatArray
from agent.jit import AVAILABLE as AVAILABLE  # whether the compiled loop can be used
from agent.jit import jit as _jit

if TYPE_CHECKING:
    from agent.tracker.params import TrackerParams

from agent.tracker.plan import _MIN_JERK_INV


@_jit
def _analytic(
    x: FloatArray,
    t_go: FloatArray,
    v_d: float,
    lead: FloatArray,
    has_lead: bool,
    basis: FloatArray,
    t_state: FloatArray,
    t_jerk: FloatArray,
    inv: FloatArray,
    bounds: FloatArray,
    head_after: bool,
    states: FloatArray,
    jerk: FloatArray,
    ok: NDArray[np.bool_],
) -> None:
    n = x.shape[0]
    h = t_state.size
    v_lo, v_hi, a_lo, a_hi, j_lo, j_hi, head = (
        bounds[0], bounds[1], bounds[2], bounds[3], bounds[4], bounds[5], bounds[6]
    )
    c = np.empty(6)
    for i in range(n):
        s0, v0, a0 = x[i, 0], x[i, 1], x[i, 2]
        t = t_go[i]
        r0 = -a0 / t
        r1 = (v_d - (v0 + a0 * t)) / (t * t)
        r2 = -(s0 + v0 * t + 0.5 * a0 * t * t) / (t * t * t)
        al = r0 * inv[0, 0] + r1 * inv[0, 1] + r2 * inv[0, 2]
        be = r0 * inv[1, 0] + r1 * inv[1, 1] + r2 * inv[1, 2]
        ga = r0 * inv[2, 0] + r1 * inv[2, 1] + r2 * inv[2, 2]
        c[0] = -2.0 * ga / (t * t)
        c[1] = be / t
        c[2] = -al
        c[3] = a0
        c[4] = v0
        c[5] = s0
        good = True
        for k in range(h):
            col = 3 * k
            if t_state[k] > t:  # cruise after arrival
                sk = v_d * (t_state[k] - t)
                vk = v_d
                ak = 0.0
            else:
                sk = 0.0
                vk = 0.0
                ak = 0.0
                for j in range(6):
                    sk += c[j] * basis[j, col]
                    vk += c[j] * basis[j, col + 1]
                    ak += c[j] * basis[j, col + 2]
            states[i, k, 0] = sk
            states[i, k, 1] = vk
            states[i, k, 2] = ak
            if t_jerk[k] >= t:
                uk = 0.0
            else:
                uk = 0.0
                for j in range(6):
                    uk += c[j] * basis[j, 3 * h + k]
            jerk[i, k] = uk
            if not (vk >= v_lo and vk <= v_hi and ak >= a_lo and ak <= a_hi):
                good = False
            if not (uk >= j_lo and uk <= j_hi):
                good = False
            if has_lead and (head_after or t_state[k] <= t + 1e-9):
                gap = lead[i, k] - sk
                if gap < head:  # NaN (no leader) compares false
                    good = False
        ok[i] = good


def analytic_path(
    x: FloatArray,
    t_go: FloatArray,
    v_d_mps: float,
    lead: FloatArray | None,
    basis: FloatArray,
    t_state: FloatArray,
    t_jerk: FloatArray,
    params: TrackerParams,
) -> tuple[FloatArray, FloatArray, NDArray[np.bool_]]:
    """States (N, H, 3), jerk (N, H) and admissibility (N,) of the analytic plans: what
    :func:`agent.tracker.plan.sample_plan` and :func:`agent.tracker.plan.check_plan_constraints`
    return for :func:`agent.tracker.plan.solve_min_jerk` (``T > 0`` for every row)."""
    p = params
    n, h = x.shape[0], t_state.size
    bounds = np.array([
        min(p.v_min_mps + p.margin_v_mps, v_d_mps),
        max(p.v_max_mps - p.margin_v_mps, v_d_mps),
        p.a_min_mps2 + p.margin_a_mps2,
        p.a_max_mps2 - p.margin_a_mps2,
        p.jerk_min_mps3,
        p.jerk_max_mps3,
        p.headway_m + p.margin_headway_m,
    ])
    states = np.empty((n, h, 3))
    jerk = np.empty((n, h))
    ok = np.empty(n, dtype=np.bool_)
    lead_a = np.empty((0, h)) if lead is None else np.ascontiguousarray(lead, dtype=np.float64)
    _analytic(
        np.ascontiguousarray(x, dtype=np.float64), np.ascontiguousarray(t_go, dtype=np.float64),
        float(v_d_mps), lead_a, lead is not None, basis, t_state, t_jerk, _MIN_JERK_INV, bounds,
        bool(p.check_headway_after_arrival), states, jerk, ok,
    )
    return states, jerk, ok


__all__ = ["AVAILABLE", "analytic_path"]
