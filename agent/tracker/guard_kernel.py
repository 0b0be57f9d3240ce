"""The tracker's jerk guard (:func:`agent.tracker.fallback.guard_jerk`) as one compiled loop
(numba through :mod:`agent.jit`): the same three saturations in the same order, NaN
propagating as in numpy, so the same jerk to the bit (tested); used with ``compiled_kernels``.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from agent.jit import AVAILABLE as AVAILABLE  # whether the compiled loop can be used
from agent.jit import jit

FloatArray = NDArray[np.float64]


@jit
def guard_jerk_rows(
    u: FloatArray, a: FloatArray, a_max: float, a_min: float, dt: float, j_min: float,
    j_max: float,
) -> FloatArray:
    """``clip(max(min(u, (a_max - a) / dt), (a_min - a) / dt), j_min, j_max)`` per row."""
    out = np.empty(u.size)
    for i in range(u.size):
        x = u[i]
        hi = (a_max - a[i]) / dt
        if not (x != x or x <= hi):  # np.minimum: NaN propagates from either side
            x = hi
        lo = (a_min - a[i]) / dt
        if not (x != x or x >= lo):  # np.maximum
            x = lo
        if x == x:  # np.clip
            if x < j_min:
                x = j_min
            if x > j_max:
                x = j_max
        out[i] = x
    return out


__all__ = ["AVAILABLE", "guard_jerk_rows"]
