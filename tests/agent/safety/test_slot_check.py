"""Slot check before the stop line: who is held for the next wave."""

from __future__ import annotations

import numpy as np
import pytest

from agent.controller.kuramoto import slot_miss_mask
from agent.tracker.batch import TrackerPath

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


def test_a_launch_is_judged_on_time_not_on_speed() -> None:
    """A vehicle 5 m before the line at rest reaches sqrt(2 x 1 x 5) = 3.16 m/s there at
    1 m/s^2, short of v_d = 10 m/s: with ``launch_accel_mps2`` its speed error is no miss (it
    would be held for ever), its timing error still is; one 40 m back reaches 9.1 m/s < 9.5:
    also a launch; at 10 m/s 40 m back it reaches v_d, so the speed error counts."""
    r = int(TrackerPath.RELAXED)
    state = np.array([[-5.0, 0.0, 0.0], [-5.0, 0.0, 0.0], [-40.0, 3.0, 0.0],
                      [-40.0, 10.0, 0.0]])
    err = np.array([[0.0, -6.8, 0], [-2.0, -6.8, 0], [0.0, -1.0, 0], [0.0, -1.0, 0]])
    args = (np.full(4, 3.0), np.full(4, r), err)
    assert slot_miss_mask(state, *args, **KW).tolist() == [True, True, True, True]
    got = slot_miss_mask(state, *args, **KW, launch_accel_mps2=1.0)
    assert got.tolist() == [False, True, False, True]


def test_launch_speeds_closed_form() -> None:
    from agent.controller.kuramoto import LAUNCH_SPEED_STEP_MPS, launch_speeds

    # 5 m at rest, 1 m/s^2: 3.162 m/s -> 3.0 (0.25 steps); 1 cm: 0.14 -> one step 0.25;
    # 200 m back reaches v_d: v_d
    state = np.array([[-5.0, 0.0, 0.0], [-0.01, 0.0, 0.0], [-200.0, 8.0, 0.0]])
    got = launch_speeds(state, 11.0, 1.0)
    assert isinstance(got, np.ndarray)
    assert got.tolist() == [3.0, LAUNCH_SPEED_STEP_MPS, 11.0]
    assert launch_speeds(state[2:], 11.0, 1.0) == 11.0  # nobody launches: the scalar
