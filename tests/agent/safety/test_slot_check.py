"""Slot check before the stop line: who is held for the next wave."""

from __future__ import annotations

import numpy as np
import pytest

from agent.controller.kuramoto import slot_miss_mask, slot_off_mask
from agent.tracker.batch import TrackerPath

OFF_KW = {"speed_mps": 10.0, "horizon_s": 5.0, "tolerance_s": 0.1, "tolerance_mps": 0.5}
STOP_KW = {"brake_mps2": 3.0, "jerk_mps3": 3.0}


def _miss(state: np.ndarray, t_go: np.ndarray, path: np.ndarray, err: np.ndarray) -> list[bool]:
    """Held for the next wave: off its slot (:func:`slot_off_mask`) and able to stop."""
    off = slot_off_mask(t_go, path, err, **OFF_KW)
    return slot_miss_mask(off, state, **STOP_KW).tolist()


def test_slot_miss_cases() -> None:
    r, q = int(TrackerPath.RELAXED), int(TrackerPath.QP)
    state = np.array(
        [
            [-40.0, 10.0, 0.0],  # relaxed, 2 m short: held (jerk-limited stop 21.5 m < 40 m)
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
    assert _miss(state, t_go, path, err) == [True, False, False, False, True, False]


def test_slot_miss_can_stop_counts_the_acceleration_and_the_jerk_limit() -> None:
    """25 m before the line at 10 m/s, still accelerating at +1.5 m/s^2: v^2 / 2b = 16.7 m
    said it could stop (the old test), but the jerk limit first needs t1 = (1.5 + 3) / 3 =
    1.5 s to reach -3 m/s^2, covering 15 + 1.5 * 2.25 / 2 - 3 * 3.375 / 6 = 15 m and leaving
    v1 = 10 + 2.25 - 3.375 = 8.875 m/s, then 8.875^2 / 6 = 13.1 m: 28.1 m > 25 m, committed."""
    r = int(TrackerPath.RELAXED)
    state = np.array([[-25.0, 10.0, 1.5], [-30.0, 10.0, 1.5], [-25.0, 10.0, 0.0]])
    err = np.array([[-2.0, 0, 0]] * 3)
    # 30 m: room for the 28.1 m stop; at a = 0 the stop is 21.5 m
    assert _miss(state, np.full(3, 3.0), np.full(3, r), err) == [False, True, True]


def _relaxed_result(n: int, h: int, miss_m: float):  # type: ignore[no-untyped-def]
    from agent.tracker.batch import TrackerBatchResult

    return TrackerBatchResult(
        vehicle_ids=np.arange(n),
        jerk_mps3=np.zeros(n),
        path=np.full(n, int(TrackerPath.RELAXED)),
        solver_status=np.ones(n, dtype=np.int64),
        solve_time_s=np.zeros(n),
        trajectory=np.zeros((n, h, 3)),
        terminal_error=np.tile([miss_m, 0.0, 0.0], (n, 1)),
    )


def test_controller_holds_a_missing_vehicle_for_the_next_wave() -> None:
    from dataclasses import replace

    from agent.controller.kuramoto import CoordinationParams, KuramotoController
    from agent.tracker.batch import TrackerParams

    tp = TrackerParams()
    base = CoordinationParams(20.0, 10.0, 2 * np.pi / 2.0, 0.1)
    args = (
        np.array([0]),
        np.array([0]),
        np.array([[-40.0, 10.0, 0.0]]),
        np.array([True]),
        np.array([-1]),
        np.array([np.inf]),
        np.array([False]),
    )
    thetas = {}
    for check in (False, True):
        ctl = KuramotoController(replace(base, slot_check=check), tp, np.zeros(1))
        ctl.tracker.step = lambda *a, **k: _relaxed_result(1, tp.horizon_steps, -3.0)  # type: ignore[method-assign]
        out = ctl.step(*args)
        thetas[check] = float(out.theta_rad[0])
        assert out.slot_miss is not None and bool(out.slot_miss[0]) is check
    # held: phase one whole cycle back, so T grows by 2 pi / omega_n = lambda / v_d = 2 s
    assert thetas[True] == pytest.approx(thetas[False] - 2 * np.pi)

