"""The condensed DAQP backend (agent.tracker.dense_qp) against the OSQP reference
(agent.tracker.osqp_qp)."""

from __future__ import annotations

import numpy as np

from agent.tracker import dense_qp as td
from agent.tracker.batch import BatchTracker, TrackerParams, TrackerPath
from agent.tracker.dense_qp import DenseVehicleQP
from agent.tracker.dynamics import triple_integrator_step
from agent.tracker.osqp_qp import VehicleQP
from agent.tracker.plan import plan_basis, sample_plan, solve_min_jerk, time_grid
from agent.tracker.qp_problem import QpStructure
from tests.agent.tracker.qp_problems import V_D, qp_problems

#: DAQP returns the exact optimum, OSQP one to eps_abs = eps_rel = 1e-4: their first jerks agree
#: to 2e-2 m/s^3 and their costs to 0.5 % (largest seen: 8e-3 m/s^3 and 0.25 %). Planned positions
#: agree to 5 cm, except on the cruise after a relaxed arrival where the cost is nearly flat
#: (largest seen: 0.73 m); those are compared through the cost.
JERK_ATOL = 2e-2
COST_RTOL = 5e-3
S_ATOL = 5e-2


def _cost(sol: object, relaxed: bool, p: TrackerParams) -> float:
    u = sol.jerk_mps3  # type: ignore[attr-defined]
    j = 0.5 * p.dt_s * float(np.sum(u**2))
    if relaxed:
        w = np.array([p.relaxed_weight_s, p.relaxed_weight_v, p.relaxed_weight_a])
        j += 0.5 * float(np.sum(w * sol.terminal_error**2))  # type: ignore[attr-defined]
    return j


def test_dense_solutions_match_osqp_on_recorded_problems() -> None:
    """Hard, relaxed and tail problems: same acceptance, first jerk and cost as OSQP."""
    p = TrackerParams()
    st = QpStructure.build(p.horizon_steps, p.dt_s)
    ts, tj = time_grid(p)
    basis = plan_basis(ts, tj)
    cache = td.DenseQpCache(st, p)
    n_cmp = 0
    for x0, t_go, lead, relaxed in qp_problems(p, 45):
        plan = solve_min_jerk(x0[None], np.array([t_go]), V_D)
        s_, u_ = sample_plan(plan, basis, ts, tj)
        warm = np.concatenate([s_[0].ravel(), u_[0]])
        ref = VehicleQP(st, p).solve(x0, t_go, V_D, lead, warm, relaxed, 1)
        got = DenseVehicleQP(st, p, cache=cache).solve(x0, t_go, V_D, lead, warm, relaxed, 1)
        assert got.accepted == ref.accepted
        if not ref.accepted:
            continue
        n_cmp += 1
        assert abs(got.jerk_mps3[0] - ref.jerk_mps3[0]) < JERK_ATOL
        c_ref, c_got = _cost(ref, relaxed, p), _cost(got, relaxed, p)
        assert abs(c_got - c_ref) <= COST_RTOL * c_ref + 1e-6
        if not relaxed:
            assert np.max(np.abs(got.states[:, 0] - ref.states[:, 0])) < S_ATOL
    assert n_cmp >= 25


def test_hard_terminal_is_met_exactly() -> None:
    """A feasible hard terminal condition holds at the arrival step to solver precision."""
    p = TrackerParams()
    st = QpStructure.build(p.horizon_steps, p.dt_s)
    x0 = np.array([-42.0, 10.0, 0.0])
    lead = x0[0] + 7.5 + 11.0 * p.dt_s * np.arange(1, p.horizon_steps + 1)
    sol = DenseVehicleQP(st, p).solve(x0, 4.0, V_D, lead, None, relaxed=False, tick=1)
    assert sol.accepted
    np.testing.assert_allclose(sol.terminal_error, 0.0, atol=1e-8)
    assert np.all(lead - sol.states[:, 0] >= p.headway_m - 1e-7)


def test_closed_loop_same_paths_and_states_as_osqp() -> None:
    """A batch of vehicles that all need the relaxed QP, 20 ticks in closed loop: the same path
    for every vehicle and tick and final states within 1 cm and 1 cm/s of OSQP's."""
    rng = np.random.default_rng(3)
    n = 12
    t0 = rng.uniform(2.0, 4.5, n)
    x_init = np.column_stack([-V_D * t0 - rng.uniform(8, 15, n), np.full(n, V_D), np.zeros(n)])
    finals = {}
    for solver in ("osqp", "daqp"):
        p = TrackerParams(qp_solver=solver)
        bt = BatchTracker(p)
        x = x_init.copy()
        paths = []
        for k in range(20):
            res = bt.step(np.arange(n), x, np.maximum(t0 - k * p.dt_s, 0.05), V_D)
            paths.append(res.path.copy())
            x = triple_integrator_step(x, res.jerk_mps3, p.dt_s)
        finals[solver] = (x, np.array(paths))
    np.testing.assert_array_equal(finals["osqp"][1], finals["daqp"][1])
    assert np.any(finals["daqp"][1] == TrackerPath.RELAXED)
    np.testing.assert_allclose(finals["daqp"][0][:, :2], finals["osqp"][0][:, :2], atol=1e-2)
