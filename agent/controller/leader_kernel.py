"""The leaders' predicted positions from their own last plans as one compiled loop (numba through
:mod:`agent.jit`): the numpy form in :meth:`agent.controller.kuramoto.KuramotoController.
_predict_leaders` (shift by one tick, extend by the last step's speed, anchor at the leader's
current position) in the same operations and order, so the same values to the bit (tested).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from agent.jit import AVAILABLE as AVAILABLE  # whether the compiled loop can be used
from agent.jit import jit

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]


@jit
def shifted_plans(
    out: FloatArray, rows: IntArray, plans: FloatArray, leader_s_m: FloatArray, dt: float
) -> None:
    """``out[rows[j]] = leader_s_m[rows[j]] + (plans[j, 1:] - plans[j, 0])``, the last point
    extended by ``(plans[j, -1] - plans[j, -2]) / dt * dt``; ``plans`` (M, H), H >= 2."""
    h = plans.shape[1]
    for j in range(rows.size):
        r = rows[j]
        base = leader_s_m[r]
        p0 = plans[j, 0]
        for k in range(h - 1):
            out[r, k] = base + (plans[j, k + 1] - p0)
        v_last = (plans[j, h - 1] - plans[j, h - 2]) / dt
        out[r, h - 1] = base + ((plans[j, h - 1] - p0) + v_last * dt)


__all__ = ["AVAILABLE", "shifted_plans"]
