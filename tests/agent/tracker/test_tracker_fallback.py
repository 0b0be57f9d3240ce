"""The compiled fallback roll-out (agent.tracker.fallback_kernel, a fleet's) against the numpy form
(one vehicle's, agent.jit.compiled_for)."""

from __future__ import annotations

import numpy as np
import pytest

from agent.tracker.batch import TrackerParams
from agent.tracker.fallback import fallback_rollout, fallback_rollout_numpy

V_D = 10.0



def _cases(rng: np.random.Generator, n: int, h: int) -> tuple[np.ndarray, np.ndarray]:
    x = np.column_stack([-rng.uniform(0, 80, n), rng.uniform(0, 15, n), rng.uniform(-3, 2, n)])
    lead = x[:, :1] + rng.uniform(-3, 30, (n, 1)) + np.cumsum(rng.uniform(0, 1.5, (n, h)), axis=1)
    return x, lead


@pytest.mark.parametrize("horizon_s", [0.1, 0.2, 5.0])
def test_compiled_rollout_equals_numpy(horizon_s: float) -> None:
    """Same jerk and trajectory as the numpy loop, NaN pattern included, for leaders that are
    absent (None), missing per row or per entry, closer than the headway, and bad states."""
    p = TrackerParams(horizon_s=horizon_s)
    h = p.horizon_steps
    rng = np.random.default_rng(3)
    for n in (1, 7, 40):
        x, lead = _cases(rng, n, h)
        lead[0, h // 2 :] = np.nan
        if n > 3:
            lead[1] = np.nan
            x[2, 1] = np.nan
            x[3, 0] = np.inf
            lead[4] = x[4, 0] + 1.0  # inside the headway: brake at a_min
        for ld in (lead, None):
            ref_u, ref_traj = fallback_rollout_numpy(x, V_D, ld, p)
            u, traj = fallback_rollout(x, V_D, ld, p, batch_n=100)  # a fleet: compiled
            np.testing.assert_array_equal(np.isnan(traj), np.isnan(ref_traj))
            np.testing.assert_allclose(u, ref_u, rtol=0, atol=1e-12)
            np.testing.assert_allclose(traj, ref_traj, rtol=1e-12, atol=1e-9, equal_nan=True)


def test_compiled_rollout_respects_bounds() -> None:
    """Every rolled-out acceleration stays within the bounds and every jerk within its bounds."""
    p = TrackerParams()
    rng = np.random.default_rng(5)
    x, lead = _cases(rng, 200, p.horizon_steps)
    u0, traj = fallback_rollout(x, V_D, lead, p)  # 200 vehicles: compiled
    a = traj[:, :, 2]
    assert np.all(a >= p.a_min_mps2 - 1e-12) and np.all(a <= p.a_max_mps2 + 1e-12)
    jerk = np.diff(np.concatenate([x[:, None, 2], a], axis=1), axis=1) / p.dt_s
    assert np.all(jerk >= p.jerk_min_mps3 - 1e-9) and np.all(jerk <= p.jerk_max_mps3 + 1e-9)
    assert np.all(np.abs(u0 - jerk[:, 0]) < 1e-9)


def test_context_rows_are_not_rolled_out_and_leave_the_others_alone() -> None:
    """``BatchTracker.step(context=...)``: a context row that falls back (past its stop line)
    gets NaN jerk and trajectory and path FALLBACK; a context row that plans keeps its plan; the
    other rows' outputs are those of the same batch without ``context``, to the bit (own-row
    fallback included)."""
    from agent.tracker.batch import BatchTracker, TrackerPath

    p = TrackerParams()
    x = np.array([[-60.0, 9.0, 0.0], [4.0, 8.0, 0.0], [-2.0, 10.0, 1.0], [-90.0, 10.0, 0.0]])
    t_go = np.array([6.0, 5.0, 0.05, 9.0])  # rows 1 (past the line) and 2 (too late) fall back
    ids = np.arange(4)
    ref = BatchTracker(p).step(ids, x, t_go, V_D)
    assert ref.path.tolist()[1:3] == [TrackerPath.FALLBACK] * 2
    context = np.array([False, True, False, True])
    got = BatchTracker(p).step(ids, x, t_go, V_D, context=context)
    own = ~context
    np.testing.assert_array_equal(got.jerk_mps3[own], ref.jerk_mps3[own])
    np.testing.assert_array_equal(got.trajectory[own], ref.trajectory[own])
    np.testing.assert_array_equal(got.path, ref.path)
    assert np.isnan(got.jerk_mps3[1]) and np.isnan(got.trajectory[1]).all()
    assert np.isnan(got.terminal_error[1]).all()
    np.testing.assert_array_equal(got.jerk_mps3[3], ref.jerk_mps3[3])  # planned: kept
    np.testing.assert_array_equal(got.trajectory[3], ref.trajectory[3])
