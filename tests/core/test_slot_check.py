"""Slot check before the stop line: who is held for the next wave."""

from __future__ import annotations

import numpy as np

from core.controller import slot_miss_mask
from core.tracker import TrackerPath

KW = {
    "speed_mps": 10.0,
    "horizon_s": 5.0,
    "tolerance_s": 0.1,
    "tolerance_mps": 0.5,
    "brake_mps2": 3.0,
}


def test_slot_miss_cases() -> None:
    r, q = int(TrackerPath.RELAXED), int(TrackerPath.QP)
    state = np.array(
        [
            [-40.0, 10.0, 0.0],  # relaxed, 2 m short: held (braking distance 16.7 m < 40 m)
            [-40.0, 10.0, 0.0],  # relaxed, 0.5 m off: within v_d * 0.1 s = 1 m
            [-10.0, 10.0, 0.0],  # relaxed, 2 m off, cannot stop before the line: committed
            [-40.0, 10.0, 0.0],  # QP (hard terminal met): never held
            [-40.0, 10.0, 0.0],  # relaxed, speed 1 m/s off: held
            [-40.0, 10.0, 0.0],  # relaxed but T beyond the horizon
        ]
    )
    t_go = np.array([4.0, 4.0, 1.0, 4.0, 4.0, 6.0])
    path = np.array([r, r, r, q, r, r])
    err = np.array(
        [[-2.0, 0, 0], [0.5, 0, 0], [-2.0, 0, 0], [0, 0, 0], [0.0, -1.0, 0], [-2.0, 0, 0]]
    )
    got = slot_miss_mask(state, t_go, path, err, **KW)
    assert got.tolist() == [True, False, False, False, True, False]
