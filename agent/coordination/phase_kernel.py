"""Compiled segmented cumulative minimum of the spacing reset (eq. resetting), numba.

:func:`agent.coordination.phase._apply_reset` sorts the vehicles front to back within each segment
and needs,
for every vehicle, the smallest ``k_m + rank_m`` over the vehicles at or ahead of it in its
segment. With numpy that is a dozen array passes (ranks, group shifts, one cumulative minimum);
here it is one loop over the sorted order, compiled once and cached by numba (``cache=True``).
The result is the same integers (tested against the numpy form in
``tests/agent/coordination/test_phase.py``).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from agent.jit import AVAILABLE as AVAILABLE  # whether the compiled loop can be used
from agent.jit import jit as _jit


@_jit
def _allowed(
    order: NDArray[np.int64], grp: NDArray[np.int64], k: NDArray[np.int64]
) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
    n = order.size
    idx = np.empty(n, dtype=np.int64)
    val = np.empty(n, dtype=np.int64)
    m = 0
    rank = 0
    run = 0
    for j in range(n):
        i = order[j]
        if j == 0 or grp[i] != grp[order[j - 1]]:
            rank = 0
            run = k[i]
        else:
            rank += 1
            c = k[i] + rank
            if c < run:
                run = c
        allowed = run - rank
        if allowed < k[i]:
            idx[m] = i
            val[m] = allowed
            m += 1
    return idx[:m], val[:m]


def reset_targets(
    order: NDArray[np.int64], grp: NDArray[np.int64], k: NDArray[np.int64]
) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
    """Vehicles to reset (indices into ``grp``/``k``, in sorted order) and their allowed beacon
    index, given ``order`` (front to back within each group), the groups and beacon indices."""
    return _allowed(
        np.ascontiguousarray(order, dtype=np.int64),
        np.ascontiguousarray(grp, dtype=np.int64),
        np.ascontiguousarray(k, dtype=np.int64),
    )


_TWO_PI = 2.0 * np.pi
_PI = np.pi


@_jit
def _wrap_pi(x: float) -> float:
    out = x - _TWO_PI * np.ceil((x - _PI) / _TWO_PI)
    if out > _PI:
        out -= _TWO_PI
    if out <= -_PI:
        out += _TWO_PI
    return out


@_jit
def _coordination_all_to_all(
    theta_in: NDArray[np.float64], grp: NDArray[np.int64], s: NDArray[np.float64],
    off: NDArray[np.float64], omega: float, coupling: float, dt: float, eps: float,
    theta_out: NDArray[np.float64], psi_i: NDArray[np.float64], t_go: NDArray[np.float64],
    reset: NDArray[np.bool_],
) -> tuple[float, float]:
    n = theta_in.size
    c = 0.0
    sn = 0.0
    for i in range(n):
        c += np.cos(theta_in[i])
        sn += np.sin(theta_in[i])
    c /= n
    sn /= n
    r = min(1.0, np.hypot(c, sn))
    psi = np.arctan2(sn, c)
    theta = theta_in.copy()
    for i in range(n):
        psi_i[i] = theta[i] + _wrap_pi(psi - theta[i])
        reset[i] = False
    if n >= 2:
        ref = _wrap_pi(psi)
        k = np.empty(n, dtype=np.int64)
        for i in range(n):
            k[i] = np.int64(np.rint((psi_i[i] - ref) / _TWO_PI))
        # front to back within each group: the key of agent.coordination.phase._apply_reset
        s_max = s.max()
        w = 2.0 * (s_max - s.min()) + 1.0
        order = np.argsort(grp * w + (s_max - s))
        idx, allowed = _allowed(order, grp, k)
        for j in range(idx.size):
            i = idx[j]
            theta[i] = ref + _TWO_PI * (allowed[j] + 1) - _PI - eps
            psi_i[i] = theta[i] + _wrap_pi(psi - theta[i])
            reset[i] = True
    decay = np.exp(-r * coupling * dt)
    for i in range(n):
        d0 = theta[i] - psi_i[i]
        if abs(d0) >= _PI:
            d1 = d0
        else:
            d1 = 2.0 * np.arctan(np.tan(0.5 * d0) * decay)
        theta_out[i] = psi_i[i] + omega * dt + d1
        t_go[i] = (off[i] - psi_i[i]) / omega
    return r, psi


def coordination_all_to_all(
    theta: NDArray[np.float64], grp: NDArray[np.int64], s: NDArray[np.float64],
    off: NDArray[np.float64], omega: float, coupling: float, dt: float, eps: float,
) -> tuple[float, float, NDArray[np.float64], NDArray[np.float64], NDArray[np.float64],
           NDArray[np.bool_]]:
    """The all-to-all order parameter and :func:`agent.coordination.phase.coordination_step` in one
    compiled
    pass: ``(r, Psi, theta_next, Psi_i, T, reset)`` for finite positions ``s`` (n >= 1)."""
    n = theta.size
    theta_out = np.empty(n)
    psi_i = np.empty(n)
    t_go = np.empty(n)
    reset = np.empty(n, dtype=np.bool_)
    r, psi = _coordination_all_to_all(
        np.ascontiguousarray(theta, dtype=np.float64), np.ascontiguousarray(grp, dtype=np.int64),
        np.ascontiguousarray(s, dtype=np.float64), np.ascontiguousarray(off, dtype=np.float64),
        float(omega), float(coupling), float(dt), float(eps), theta_out, psi_i, t_go, reset,
    )
    return float(r), float(psi), theta_out, psi_i, t_go, reset
