"""The compiled analytic path (agent.tracker.plan_kernel) against its numpy form
(agent.tracker.plan).
"""

from __future__ import annotations

from unittest.mock import patch

import numpy as np
import pytest

from agent.tracker import plan as tp
from agent.tracker import plan_kernel as tk
from agent.tracker.batch import BatchTracker, TrackerParams


@pytest.mark.parametrize("after", [False, True])
@pytest.mark.parametrize("with_lead", [False, True])
def test_kernel_equals_numpy_plan_samples_and_check(after: bool, with_lead: bool) -> None:
    """Random batches with arrivals inside and beyond the horizon, leaders (some absent, some
    NaN entries) close enough for the headway to bind: the same samples to rounding and the same
    admissibility for every vehicle."""
    p = TrackerParams(check_headway_after_arrival=after)
    bt = BatchTracker(p)
    ts, tj, basis = bt._t_state, bt._t_jerk, bt._basis
    rng = np.random.default_rng(12)
    n = 400
    t = rng.uniform(0.3, 12.0, n)
    x = np.column_stack([
        -t * 10.0 + rng.uniform(-6, 6, n), 10.0 + rng.uniform(-4, 4, n), rng.uniform(-1.5, 1.5, n)
    ])
    lead = None
    if with_lead:
        lead = x[:, :1] + rng.uniform(5.0, 25.0, (n, 1)) + 9.0 * ts[None, :]
        lead[rng.random(n) < 0.3] = np.nan
        lead[rng.random((n, ts.size)) < 0.05] = np.nan
    plan = tp.solve_min_jerk(x, t, 10.0)
    s_ref, u_ref = tp.sample_plan(plan, basis, ts, tj)
    ok_ref = tp.check_plan_constraints(s_ref, u_ref, t, 10.0, lead, p)
    s, u, ok = tk.analytic_path(x, t, 10.0, lead, basis, ts, tj, p)
    np.testing.assert_allclose(s, s_ref, rtol=1e-12, atol=1e-9)
    np.testing.assert_allclose(u, u_ref, rtol=1e-12, atol=1e-9)
    np.testing.assert_array_equal(ok, ok_ref)
    assert 0.2 < ok.mean() < 0.9  # both outcomes are exercised


def test_tracker_compiled_and_numpy_analytic_paths_agree() -> None:
    """BatchTracker.step of a fleet with the compiled plan and with numpy's (the rule of
    agent.jit.compiled_for patched): the same paths and jerks."""
    rng = np.random.default_rng(13)
    n = 60
    t = rng.uniform(0.5, 10.0, n)
    x = np.column_stack([-t * 10.0 + rng.uniform(-4, 4, n), 10.0 + rng.uniform(-2, 2, n),
                         np.zeros(n)])
    out = []
    for c in (True, False):
        with patch("agent.tracker.batch.compiled_for", lambda _n, c=c: c):
            out.append(BatchTracker(TrackerParams()).step(np.arange(n), x, t, 10.0))
    np.testing.assert_array_equal(out[0].path, out[1].path)
    np.testing.assert_allclose(out[0].jerk_mps3, out[1].jerk_mps3, atol=1e-9)
