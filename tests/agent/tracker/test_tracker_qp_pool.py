"""Pooled OSQP solvers (vectors-only updates) against one fresh OSQP object per problem."""

from __future__ import annotations

import numpy as np

from agent.tracker.batch import TrackerParams
from agent.tracker.osqp_qp import QpSolverPool, VehicleQP
from agent.tracker.plan import plan_basis, sample_plan, solve_min_jerk, time_grid
from agent.tracker.qp_problem import QpStructure
from tests.agent.tracker.qp_problems import V_D, qp_problems

#: Agreement of two OSQP runs at eps_abs = eps_rel = 1e-4 that differ only in the rho the solver
#: adapted on earlier problems: first jerk [m/s^3] and planned positions over the horizon [m]
#: (largest seen: 0.011 m/s^3 and 0.075 m, the latter on the cruise after a relaxed arrival).
JERK_ATOL = 2e-2
S_ATOL = 0.15


def test_pooled_solvers_match_fresh_osqp_objects() -> None:
    """Vehicles sharing a pool (interleaved, each with its own warm start) get the solutions of
    vehicles with private OSQP objects, to the stated tolerance; the pool holds one solver per
    cost matrix, not one per vehicle."""
    p = TrackerParams()
    st = QpStructure.build(p.horizon_steps, p.dt_s)
    ts, tj = time_grid(p)
    basis = plan_basis(ts, tj)
    pool = QpSolverPool(st, p)
    probs = qp_problems(p, 30)
    shared = [VehicleQP(st, p, pool) for _ in probs]
    private = [VehicleQP(st, p) for _ in probs]  # one OSQP object per vehicle and P, as before
    n_ok = 0
    for tick in (1, 2):  # the second pass warm-starts from each vehicle's own first solution
        for k, (x0, t_go, lead, relaxed) in enumerate(probs):
            plan = solve_min_jerk(x0[None], np.array([t_go]), V_D)
            s_, u_ = sample_plan(plan, basis, ts, tj)
            warm = np.concatenate([s_[0].ravel(), u_[0]])
            got = shared[k].solve(x0, t_go, V_D, lead, warm, relaxed, tick)
            ref = private[k].solve(x0, t_go, V_D, lead, warm, relaxed, tick)
            assert got.accepted == ref.accepted, k
            if ref.accepted:
                n_ok += 1
                assert abs(got.jerk_mps3[0] - ref.jerk_mps3[0]) < JERK_ATOL, k
                assert np.max(np.abs(got.states[:, 0] - ref.states[:, 0])) < S_ATOL, k
    assert n_ok >= 30
    assert len(pool) < len(probs)


def test_osqp_statuses_and_lazy_import() -> None:
    """The solved statuses the pool accepts are osqp's own, and the DAQP tracker (the default)
    steps a batch without importing osqp (it is imported when an OSQP solver is set up)."""
    import osqp

    from agent.tracker import osqp_qp

    assert osqp_qp._SOLVED == int(osqp.SolverStatus.OSQP_SOLVED)
    assert osqp_qp._SOLVED_INACCURATE == int(osqp.SolverStatus.OSQP_SOLVED_INACCURATE)
    from tests.helpers import assert_python_ok

    assert_python_ok(
        "import sys\n"
        "import numpy as np\n"
        "from agent.tracker.batch import BatchTracker, TrackerParams, TrackerPath\n"
        "from tests.agent.tracker.qp_problems import V_D, qp_problems\n"
        "p = TrackerParams()\n"
        "assert p.qp_solver == 'daqp'\n"
        "probs = qp_problems(p, 6)\n"
        "h = p.horizon_steps\n"
        "x0 = np.array([pr[0] for pr in probs])\n"
        "t = np.array([pr[1] for pr in probs])\n"
        "lead = np.array([np.full(h, np.nan) if pr[2] is None else pr[2] for pr in probs])\n"
        "out = BatchTracker(p).step(np.arange(len(probs)), x0, t, V_D, lead)\n"
        "assert (out.path == int(TrackerPath.QP)).any(), out.path\n"
        "assert 'osqp' not in sys.modules, 'osqp imported'\n"
    )
