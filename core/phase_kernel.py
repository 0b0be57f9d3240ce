"""Compiled segmented cumulative minimum of the spacing reset (eq. resetting), numba.

:func:`core.phase._apply_reset` sorts the vehicles front to back within each segment and needs,
for every vehicle, the smallest ``k_m + rank_m`` over the vehicles at or ahead of it in its
segment. With numpy that is a dozen array passes (ranks, group shifts, one cumulative minimum);
here it is one loop over the sorted order, compiled once and cached by numba (``cache=True``).
The result is the same integers (tested against the numpy form in ``tests/core/test_phase.py``).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from core.numba_jit import AVAILABLE as AVAILABLE  # whether the compiled loop can be used
from core.numba_jit import jit as _jit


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
