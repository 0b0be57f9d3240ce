"""Compiled per-step scan of :class:`simulator_bridge.evaluation.zone_crossings.ZoneCrossings`
(numba,
cached): which observed vehicles entered, left or are first seen inside a conflict zone since the
previous sample, with the interpolated crossing times.

:func:`zone_scan` repeats the floating-point operations of the numpy reference
(:meth:`~simulator_bridge.evaluation.zone_crossings.ZoneCrossings.add_reference` and
:func:`~simulator_bridge.evaluation.zone_crossings.hermite_crossing_time`) in the same order;
tests/simulator_bridge/test_pet_interpolated.py checks the two give the same intervals.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from agent.arrays import FloatArray, IntArray
from agent.jit import AVAILABLE as AVAILABLE
from agent.jit import jit as _jit
from agent.jit import jit_inline as _jit_inline

#: Event flags of :func:`zone_scan`.
ENTER, LEAVE, BRACKETED = 1, 2, 4


@_jit_inline
def _hermite(s: float, p0: float, v0h: float, p1: float, v1h: float) -> float:
    s2 = s * s
    s3 = s2 * s
    return ((2 * s3 - 3 * s2 + 1) * p0 + (s3 - 2 * s2 + s) * v0h
            + (-2 * s3 + 3 * s2) * p1 + (s3 - s2) * v1h)


@_jit_inline
def hermite_cross(t0: float, p0: float, v0: float, t1: float, p1: float, v1: float,
                  thr: float, steps: int) -> float:
    """Scalar :func:`simulator_bridge.evaluation.zone_crossings.hermite_crossing_time`."""
    h = t1 - t0
    v0h = v0 * h
    v1h = v1 * h
    lo = 0.0
    hi = 1.0
    for _ in range(steps):
        mid = 0.5 * (lo + hi)
        if _hermite(mid, p0, v0h, p1, v1h) < thr:
            lo = mid
        else:
            hi = mid
    return t0 + hi * h if h > 0 else t1


@_jit
def zone_scan(  # noqa: PLR0913
    ids: IntArray,
    seg: IntArray,
    move: IntArray,
    s_m: FloatArray,
    v_mps: FloatArray,
    t_s: float,
    straight: NDArray[np.bool_],
    from_seg: IntArray,
    zone_lo: FloatArray,
    zone_hi: FloatArray,
    length_m: FloatArray,
    move_length_m: FloatArray,
    prev_t: FloatArray,
    prev_seg: IntArray,
    prev_move: IntArray,
    prev_s: FloatArray,
    prev_v: FloatArray,
    steps: int,
    near: IntArray,
    ev_row: IntArray,
    ev_flag: NDArray[np.int8],
    ev_in: FloatArray,
    ev_out: FloatArray,
) -> tuple[int, int]:
    """One sample: how many vehicles are in or crossing a zone (``n_near``; their ids written
    into ``near``) and how many events there are (``n_ev``; written into ``ev_row``, ``ev_flag``
    (:data:`ENTER`, :data:`LEAVE`, :data:`BRACKETED`), ``ev_in`` and ``ev_out``: the entry and
    exit times, interpolated where bracketed); the output arrays have at least the rows' size
    (arrays made and returned here cost compile time). The previous-sample arrays (indexed by
    vehicle id) are updated in place."""
    n = ids.size
    n_near = 0
    n_ev = 0
    for r in range(n):
        i = ids[r]
        m = move[r]
        if m >= 0 and straight[m]:
            base = length_m[seg[r]] + move_length_m[m]
            p1 = s_m[r] + base
            lo = zone_lo[m]
            hi = zone_hi[m]
            if p1 >= lo:
                seen = not math.isnan(prev_t[i])
                same = seen and prev_move[i] == m and prev_seg[i] == seg[r]
                came = seen and not same and prev_seg[i] == from_seg[m]
                bracket = same or came
                p0 = prev_s[i] + base if same else (prev_s[i] if came else lo - 1.0)
                if not (bracket and p0 >= hi):
                    near[n_near] = i
                    n_near += 1
                    enter = bracket and p0 < lo
                    leave = p1 >= hi
                    if enter or leave or not bracket:
                        t0 = prev_t[i] if bracket else t_s
                        ev_row[n_ev] = r
                        ev_flag[n_ev] = ((ENTER if enter else 0) | (LEAVE if leave else 0)
                                         | (BRACKETED if bracket else 0))
                        ev_in[n_ev] = hermite_cross(t0, p0, prev_v[i], t_s, p1, v_mps[r], lo,
                                                    steps)
                        ev_out[n_ev] = hermite_cross(t0, p0, prev_v[i], t_s, p1, v_mps[r], hi,
                                                     steps)
                        n_ev += 1
        prev_t[i] = t_s
        prev_seg[i] = seg[r]
        prev_move[i] = m
        prev_s[i] = s_m[r]
        prev_v[i] = v_mps[r]
    return n_near, n_ev
