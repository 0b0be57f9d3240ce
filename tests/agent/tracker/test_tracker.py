"""Tests of the minimum-jerk arrival tracker (agent.tracker.batch, agent.tracker.osqp_qp)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, Phase, given, settings
from hypothesis import strategies as st
from pydantic import ValidationError

from agent.tracker.batch import (
    BatchTracker,
    TrackerParams,
    TrackerPath,
    TrackerStatus,
    validate_inputs,
)
from agent.tracker.dynamics import triple_integrator_step
from agent.tracker.osqp_qp import VehicleQP
from agent.tracker.plan import (
    MinJerkPlan,
    plan_basis,
    predict_leader_constant_accel,
    sample_plan,
    shift_plan,
    solve_min_jerk,
    time_grid,
)
from agent.tracker.qp_problem import QpStructure, inverse_gramian
from tests.agent.tracker.closed_loop import drive_to_line

# Named tolerances.
BC_ATOL = 1e-9  # boundary conditions of the analytic solution
QUINTIC_ATOL = 1e-9  # rest-to-rest closed form
QP_VS_ANALYTIC_S_ATOL = 0.05  # [m] ZOH-discretised QP vs continuous optimum, states
QP_VS_ANALYTIC_V_ATOL = 0.02  # [m/s]
QP_VS_ANALYTIC_U_ATOL = 0.15  # [m/s^3] ZOH jerk vs continuous jerk at step start
BOUND_TOL = 1e-9  # applied trajectories vs the true bounds
ARRIVAL_TIME_TOL_S = 0.05  # closed-loop crossing time vs the slot
ARRIVAL_SPEED_TOL_MPS = 0.1  # closed-loop crossing speed vs v_d

P = TrackerParams()
V_D = 10.0


def _gramian(t: float) -> np.ndarray:
    return np.array(
        [[t**5 / 20, t**4 / 8, t**3 / 6], [t**4 / 8, t**3 / 3, t**2 / 2], [t**3 / 6, t**2 / 2, t]]
    )


def _analytic_cost(x0: np.ndarray, t_go: float, v_d: float) -> float:
    """Exact int_0^T u^2 dt of the analytic plan (Gauss-Legendre, exact for the quartic u^2)."""
    plan = solve_min_jerk(x0[None, :], np.array([t_go]), v_d)
    nodes, weights = np.polynomial.legendre.leggauss(8)
    t = 0.5 * t_go * (nodes + 1.0)
    u = plan.jerk(t, cruise_after_arrival=False)[0]
    return float(0.5 * t_go * np.sum(weights * u**2))


# ------------------------------------------------------------------------------------------
# Parameters
# ------------------------------------------------------------------------------------------


def test_params_defaults_and_frozen() -> None:
    p = TrackerParams()
    assert (p.v_max_mps, p.a_min_mps2, p.a_max_mps2, p.headway_m) == (15.0, -3.0, 2.0, 6.0)
    assert (p.jerk_min_mps3, p.jerk_max_mps3, p.horizon_steps) == (-3.0, 3.0, 50)
    with pytest.raises(ValidationError):
        p.v_max_mps = 3.0  # type: ignore[misc]


@pytest.mark.parametrize(
    ("kwargs", "needle"),
    [
        ({"v_min_mps": 16.0}, "v_min_mps=16.0 must be < v_max_mps=15.0"),
        ({"jerk_min_mps3": -1.0, "jerk_max_mps3": 0.5, "a_max_mps2": 1.0}, None),
        ({"horizon_s": 5.05}, "integer multiple of dt_s"),
        ({"horizon_s": 0.05}, "horizon_s=0.05 must be >= dt_s=0.1"),
        ({"dt_s": 0.0}, "dt_s"),
        ({"headway_mm": 6.0}, "headway_mm"),
    ],
)
def test_params_validation(kwargs: dict[str, float], needle: str | None) -> None:
    if needle is None:
        TrackerParams(**kwargs)  # valid
        return
    with pytest.raises(ValidationError, match=needle):
        TrackerParams(**kwargs)


# ------------------------------------------------------------------------------------------
# Analytic solution
# ------------------------------------------------------------------------------------------


def _random_plans(
    seed: int, n: int, s_m: tuple[float, float], v_mps: tuple[float, float],
    a_mps2: tuple[float, float], t_go_s: tuple[float, float],
) -> tuple[np.ndarray, np.ndarray, MinJerkPlan]:
    """``n`` uniform random states (s, v, a) and times to go, and their analytic plans."""
    rng = np.random.default_rng(seed)
    x0 = np.stack([rng.uniform(*s_m, n), rng.uniform(*v_mps, n), rng.uniform(*a_mps2, n)], 1)
    t_go = rng.uniform(*t_go_s, n)
    return x0, t_go, solve_min_jerk(x0, t_go, V_D)


def test_analytic_meets_boundary_conditions() -> None:
    n = 200
    x0, t_go, plan = _random_plans(1, n, (-200, -1), (0, 15), (-3, 2), (0.5, 20.0))
    at0 = plan.states(np.zeros((n, 1)), cruise_after_arrival=False)[:, 0]
    at_t = plan.states(t_go[:, None], cruise_after_arrival=False)[:, 0]
    np.testing.assert_allclose(at0, x0, atol=BC_ATOL, rtol=0)
    np.testing.assert_allclose(at_t[:, 0], 0.0, atol=BC_ATOL * 100)  # s scale ~ 200 m
    np.testing.assert_allclose(at_t[:, 1], V_D, atol=BC_ATOL * 10)
    np.testing.assert_allclose(at_t[:, 2], 0.0, atol=BC_ATOL * 10)
    # c6, c5, c4 are the initial state and u(0) = -c3.
    np.testing.assert_array_equal(plan.coeffs[:, 5:2:-1], x0)
    np.testing.assert_array_equal(plan.jerk_now_mps3, -plan.coeffs[:, 2])


def test_analytic_costate_structure() -> None:
    """Pontryagin: the optimal jerk is a quadratic in t (eq. unconstrainedSol), and it is optimal:
    its cost equals the Gramian minimum-energy value d' G^-1 d."""
    x0 = np.array([-70.0, 12.0, 0.4])
    t_go = 6.0
    free = np.array([[1, t_go, t_go**2 / 2], [0, 1, t_go], [0, 0, 1]]) @ x0
    d = np.array([0.0, V_D, 0.0]) - free
    expected = float(d @ np.linalg.solve(_gramian(t_go), d))
    assert _analytic_cost(x0, t_go, V_D) == pytest.approx(expected, rel=1e-9)


@pytest.mark.parametrize("distance_m", [10.0, 55.0, 140.0])
@pytest.mark.parametrize("t_go", [2.0, 7.5])
def test_rest_to_rest_quintic(distance_m: float, t_go: float) -> None:
    x0 = np.array([[-distance_m, 0.0, 0.0]])
    plan = solve_min_jerk(x0, np.array([t_go]), 0.0)
    t = np.linspace(0.0, t_go, 41)
    tau = t / t_go
    expected = -distance_m + distance_m * (10 * tau**3 - 15 * tau**4 + 6 * tau**5)
    got = plan.states(t, cruise_after_arrival=False)[0, :, 0]
    np.testing.assert_allclose(got, expected, atol=QUINTIC_ATOL * distance_m)


def test_basis_sampling_matches_polynomial_and_cruises_after_arrival() -> None:
    _, t_go, plan = _random_plans(2, 50, (-80, -1), (2, 14), (-1, 1), (0.5, 9.0))
    ts, tj = time_grid(P)
    states, jerk = sample_plan(plan, plan_basis(ts, tj), ts, tj)
    np.testing.assert_allclose(states, plan.states(ts), atol=1e-10)
    np.testing.assert_allclose(jerk, plan.jerk(tj), atol=1e-10)
    after = ts[None, :] > t_go[:, None]
    np.testing.assert_allclose(states[..., 1][after], V_D)
    np.testing.assert_allclose(states[..., 0][after], (V_D * (ts[None, :] - t_go[:, None]))[after])


def test_inverse_gramian_closed_form() -> None:
    for t in (0.3, 1.0, 4.0):
        np.testing.assert_allclose(inverse_gramian(t), np.linalg.inv(_gramian(t)), rtol=1e-8)


# ------------------------------------------------------------------------------------------
# QP
# ------------------------------------------------------------------------------------------


def _qp_solve(
    p: TrackerParams, x0: np.ndarray, t_go: float, lead: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray, bool, int]:
    qp = VehicleQP(QpStructure.build(p.horizon_steps, p.dt_s), p)
    sol = qp.solve(x0, t_go, V_D, lead, None, relaxed=False, tick=1)
    return sol.jerk_mps3, sol.states, sol.accepted, sol.status


@pytest.mark.parametrize(
    ("x0", "t_go", "params"),
    [
        (np.array([-38.0, 9.0, 0.3]), 4.0, P),
        (np.array([-95.0, 10.5, 0.0]), 9.0, TrackerParams(tail_curvature_step=0.0)),
    ],
    ids=["T<=horizon", "T>horizon"],
)
def test_qp_without_active_constraints_agrees_with_analytic(
    x0: np.ndarray, t_go: float, params: TrackerParams
) -> None:
    ts, tj = time_grid(params)
    plan = solve_min_jerk(x0[None, :], np.array([t_go]), V_D)
    an_states, an_jerk = plan.states(ts)[0], plan.jerk(tj)[0]
    assert TrackerPath.ANALYTIC == BatchTracker(params).step([0], x0[None], [t_go], V_D).path[0]
    jerk, states, accepted, _ = _qp_solve(params, x0, t_go)
    assert accepted
    np.testing.assert_allclose(states[:, 0], an_states[:, 0], atol=QP_VS_ANALYTIC_S_ATOL)
    np.testing.assert_allclose(states[:, 1], an_states[:, 1], atol=QP_VS_ANALYTIC_V_ATOL)
    # ZOH jerk on [k dt, (k+1) dt] ~ continuous jerk at the mid-point.
    mid = solve_min_jerk(x0[None, :], np.array([t_go]), V_D).jerk(tj + params.dt_s / 2)[0]
    np.testing.assert_allclose(jerk, mid, atol=QP_VS_ANALYTIC_U_ATOL)
    assert not np.allclose(jerk, 0.0) and np.abs(jerk - an_jerk).max() < 1.0


#: Wide acceleration/jerk bounds so that only the speed cap binds.
P_WIDE = TrackerParams(a_min_mps2=-6.0, a_max_mps2=6.0, jerk_min_mps3=-20.0, jerk_max_mps3=20.0)


def test_speed_cap_binds_qp_respects_it_and_costs_more_jerk() -> None:
    p = P_WIDE
    x0 = np.array([-68.0, 14.5, 0.0])
    t_go = 5.0  # a multiple of dt: the discrete terminal condition is the continuous one
    ts, tj = time_grid(p)
    plan = solve_min_jerk(x0[None, :], np.array([t_go]), V_D)
    an = plan.states(ts)[0]
    assert an[:, 1].max() > p.v_max_mps  # the analytic plan breaks the cap, nothing else
    assert an[:, 2].min() > p.a_min_mps2 and np.abs(plan.jerk(tj)).max() < p.jerk_max_mps3
    res = BatchTracker(p).step([3], x0[None], [t_go], V_D)
    assert res.path[0] == TrackerPath.QP
    assert res.solver_status[0] in (1, 2)  # OSQP_SOLVED, or SOLVED_INACCURATE at the hard cap
    traj = res.trajectory[0]
    assert traj[:, 1].max() <= p.v_max_mps + BOUND_TOL
    np.testing.assert_allclose(traj[49], [0.0, V_D, 0.0], atol=2e-3)  # arrival step k = 50
    jerk, _, _, _ = _qp_solve(p, x0, t_go)
    qp_cost = float(np.sum(p.dt_s * jerk**2))
    assert qp_cost > _analytic_cost(x0, t_go, V_D) * 1.01


def test_headway_binds_qp_respects_it_and_costs_more_jerk() -> None:
    x0 = np.array([-45.0, 10.0, 0.0])
    t_go = 4.5
    ts, tj = time_grid(P)
    # Slow leader ahead; it crosses the stop line, so the follower can make its slot only late.
    lead = predict_leader_constant_accel(np.array([[-33.0, 6.5, 0.0]]), P)
    plan = solve_min_jerk(x0[None, :], np.array([t_go]), V_D)
    gap_an = lead[0] - plan.states(ts)[0, :, 0]
    assert gap_an[ts <= t_go].min() < P.headway_m  # the analytic plan tailgates
    res = BatchTracker(P).step([3], x0[None], [t_go], V_D, lead)
    assert res.path[0] in (TrackerPath.QP, TrackerPath.RELAXED)
    gap = lead[0] - res.trajectory[0, :, 0]
    assert gap[ts <= t_go + 1e-9].min() >= P.headway_m - BOUND_TOL
    qp_cost = float(np.sum(P.dt_s * np.diff(res.trajectory[0, :, 2], prepend=x0[2])[:45] ** 2)
                    / P.dt_s**2)
    assert qp_cost > _analytic_cost(x0, t_go, V_D)


def test_unreachable_slot_is_relaxed_and_bounds_hold() -> None:
    x0 = np.array([[-60.0, 14.5, 0.5]])  # 60 m in 3 s needs 20 m/s on average
    bt = BatchTracker(P)
    res = bt.step([9], x0, [3.0], V_D)
    assert res.path[0] == TrackerPath.RELAXED
    traj = res.trajectory[0]
    assert traj[:, 1].max() <= P.v_max_mps + BOUND_TOL
    assert traj[:, 2].min() >= P.a_min_mps2 - BOUND_TOL
    assert traj[:, 2].max() <= P.a_max_mps2 + BOUND_TOL
    assert res.terminal_error[0, 0] < -10.0  # reported: misses the slot by > 10 m


def test_qp_failure_falls_back_with_status() -> None:
    p = TrackerParams(qp_max_iter=1, qp_max_iter_cold=1, qp_check_termination=1)
    x0 = np.array([[-55.0, 12.0, 0.0]])
    res = BatchTracker(p).step([1], x0, [4.0], V_D)
    assert res.path[0] == TrackerPath.FALLBACK
    assert res.solver_status[0] == 7  # OSQP_MAX_ITER_REACHED
    assert p.jerk_min_mps3 <= res.jerk_mps3[0] <= p.jerk_max_mps3
    assert np.all(np.isfinite(res.trajectory[0]))


def test_solver_is_created_lazily_reused_and_forgotten() -> None:
    bt = BatchTracker(P)
    x = np.array([[-100.0, 10.0, 0.0], [-68.0, 14.5, 0.0]])
    bt = BatchTracker(P_WIDE)
    bt.step([1, 2], x, [10.0, 5.0], V_D)
    assert bt.n_solvers == 1  # only vehicle 2 needed the QP
    qp = bt._qp[2]
    res = bt.step([1, 2], x, [10.0, 5.0], V_D)
    assert res.path[1] == TrackerPath.QP and bt._qp[2] is qp and qp.n_solves >= 2
    bt.forget(2)
    bt.forget(12345)  # unknown id: no error
    assert bt.n_solvers == 0


# ------------------------------------------------------------------------------------------
# Closed loop
# ------------------------------------------------------------------------------------------


def _closed_loop(
    bt: BatchTracker,
    x0: np.ndarray,
    t_go0: float,
    lead_state0: np.ndarray | None = None,
    extra_s: float = 5.0,
) -> tuple[float, float, np.ndarray, np.ndarray, list[int], np.ndarray]:
    """Run one vehicle until it crosses s = 0 (or ``T + extra_s``; the controller's loop,
    :func:`tests.agent.tracker.closed_loop.drive_to_line`); return crossing time and speed
    (NaN if it did not cross), state log, jerk log, paths and the realised gap log."""
    run = drive_to_line(bt, x0, t_go0, V_D, lead_state0, extra_s)
    return run.t_cross_s, run.v_cross_mps, run.states, run.jerk, run.paths, run.gaps_m


def _assert_bounds(p: TrackerParams, xs: np.ndarray, us: np.ndarray) -> None:
    assert us.min() >= p.jerk_min_mps3 - BOUND_TOL and us.max() <= p.jerk_max_mps3 + BOUND_TOL
    assert xs[:, 2].min() >= p.a_min_mps2 - BOUND_TOL
    assert xs[:, 2].max() <= p.a_max_mps2 + BOUND_TOL
    assert xs[:, 1].min() >= p.v_min_mps - BOUND_TOL
    assert xs[:, 1].max() <= p.v_max_mps + BOUND_TOL


@pytest.mark.parametrize(
    ("x0", "t_go0"),
    [
        (np.array([-80.0, 12.0, 0.0]), 9.0),  # early: must slow down
        (np.array([-110.0, 10.0, 0.0]), 8.5),  # late: speeds up against the cap (QP)
    ],
    ids=["slow-down", "speed-cap"],
)
def test_receding_horizon_arrives_on_time(x0: np.ndarray, t_go0: float) -> None:
    bt = BatchTracker(P)
    t_cross, v_cross, xs, us, paths, _ = _closed_loop(bt, x0, t_go0)
    assert np.isfinite(t_cross), "vehicle never crossed the stop line"
    assert abs(t_cross - t_go0) < ARRIVAL_TIME_TOL_S
    assert abs(v_cross - V_D) < ARRIVAL_SPEED_TOL_MPS
    _assert_bounds(P, xs, us)
    if x0[0] == -110.0:
        assert paths.count(TrackerPath.QP) > 40


#: A wait's arrival: within this of its slot [s] and of v_d [m/s] (the half-wave clock of
#: paper-safe at a 0.005 speed margin leaves 2.5 ms per vehicle; 0.01 m/s short costs 0.53 ms
#: of zone crossing, S = 6 m at 10.6 m/s).
WAIT_ARRIVAL_TOL_S = 5e-4
WAIT_SPEED_TOL_MPS = 0.01


@pytest.mark.parametrize(
    ("wait_m", "v_least", "a_peak"), [(16.0, 8.5, 0.2309), (32.0, 7.0, 0.4619)]
)
def test_wait_from_cruise_is_the_closed_form_quintic(
    wait_m: float, v_least: float, a_peak: float
) -> None:
    """A vehicle cruising at v_d = 10 m/s told to reach its line ``d`` metres later than
    cruise would (s0 = -(v_d T - d), T = 20 s): the minimum-jerk plan is
    ``s = s0 + v_d t - d (10 tau^3 - 15 tau^4 + 6 tau^5)``, ``tau = t/T``, so its least speed
    is ``v_d - 1.875 d/T`` at ``T/2`` (8.5 / 7.0 m/s), its acceleration peaks at
    ``+-(sqrt(3)/18) 60 d/T^2`` (0.231 / 0.462 m/s^2) and its first jerk is ``-60 d/T^3``
    (-0.12 / -0.24 m/s^3). Replanned every 0.1 s with the true time to go (the fallback law
    under ``min_time_to_go_s``), the closed loop follows it and reaches its line at its time
    and at v_d (a loop that held T at ``min_time_to_go_s`` crossed at 9.94 m/s for d = 16 m)."""
    t_go0 = 20.0
    bt = BatchTracker(P)
    run = drive_to_line(bt, np.array([-(V_D * t_go0 - wait_m), V_D, 0.0]), t_go0, V_D)
    assert abs(run.t_cross_s - t_go0) <= WAIT_ARRIVAL_TOL_S
    assert abs(run.v_cross_mps - V_D) <= WAIT_SPEED_TOL_MPS
    v, a = run.states[:, 1], run.states[:, 2]
    assert v.min() == pytest.approx(v_least, abs=1e-3)
    assert int(np.argmin(v)) * P.dt_s == pytest.approx(t_go0 / 2)
    assert max(a.max(), -a.min()) == pytest.approx(a_peak, abs=5e-3)
    assert run.jerk[0] == pytest.approx(-60.0 * wait_m / t_go0**3, abs=1e-9)
    # the quintic every tick, then the fallback law on the last ticks (T < 0.3 s: 2 or 3)
    n_fb = run.paths.count(int(TrackerPath.FALLBACK))
    assert n_fb in (2, 3)
    assert run.paths == [int(TrackerPath.ANALYTIC)] * (len(run.paths) - n_fb) + [
        int(TrackerPath.FALLBACK)] * n_fb


@settings(
    max_examples=15,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow],
    derandomize=True,
    phases=[Phase.explicit, Phase.reuse, Phase.generate],  # no shrinking: examples are slow
)
@given(
    s0=st.floats(-150.0, -30.0),
    v0=st.floats(2.0, 14.0),
    a0=st.floats(-1.0, 1.0),
    slack=st.floats(0.85, 1.4),
)
def test_property_closed_loop_bounds_hold(s0: float, v0: float, a0: float, slack: float) -> None:
    t_go0 = slack * (-s0) / V_D
    bt = BatchTracker(P)
    _, _, xs, us, _, _ = _closed_loop(bt, np.array([s0, v0, a0]), t_go0)
    _assert_bounds(P, xs, us)


@settings(
    max_examples=10,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow],
    derandomize=True,
    phases=[Phase.explicit, Phase.reuse, Phase.generate],
)
@given(
    s0=st.floats(-120.0, -40.0),
    extra_gap=st.floats(0.0, 25.0),
    v_lead=st.floats(5.0, 12.0),
    slack=st.floats(0.9, 1.3),
)
def test_property_closed_loop_headway_holds(
    s0: float, extra_gap: float, v_lead: float, slack: float
) -> None:
    t_go0 = slack * (-s0) / V_D
    bt = BatchTracker(P)
    # Feasible start: room to shed the closing speed with the jerk-limited braking
    # (about 1 s of jerk ramp, then 2 m/s^2 average), plus 2 m.
    closing = max(V_D - v_lead, 0.0)
    gap0 = P.headway_m + 2.0 + closing * 1.0 + closing**2 / 4.0 + extra_gap
    x0 = np.array([s0, V_D, 0.0])
    lead0 = np.array([s0 + gap0, v_lead, 0.0])
    _, _, xs, us, _, gaps = _closed_loop(bt, x0, t_go0, lead0, extra_s=0.0)
    _assert_bounds(P, xs, us)
    # Headway is enforced up to arrival (the check window is min(T, horizon)).
    n_before = max(1, int(np.floor(t_go0 / P.dt_s)) - 1)
    assert gaps[:n_before].min() >= P.headway_m - 1e-6


# ------------------------------------------------------------------------------------------
# Degenerate inputs
# ------------------------------------------------------------------------------------------

DEGENERATE = [
    (np.array([-0.1, 10.0, 0.0]), 0.0, TrackerStatus.TIME_TO_GO_TOO_SHORT, "time_to_go_s=0.0"),
    (np.array([-0.01, 10.0, 0.0]), 1e-3, TrackerStatus.TIME_TO_GO_TOO_SHORT, "time_to_go_s=0.001"),
    (np.array([-5.0, 10.0, 0.0]), -1.0, TrackerStatus.TIME_TO_GO_TOO_SHORT, "time_to_go_s=-1.0"),
    (np.array([2.0, 10.0, 0.0]), 3.0, TrackerStatus.PAST_STOP_LINE, "s_m=2.0 > 0"),
    (np.array([np.nan, 10.0, 0.0]), 3.0, TrackerStatus.NONFINITE_STATE, "nan"),
    (np.array([-20.0, np.inf, 0.0]), 3.0, TrackerStatus.NONFINITE_STATE, "inf"),
    (np.array([-20.0, 10.0, 0.0]), np.nan, TrackerStatus.NONFINITE_TIME_TO_GO, "time_to_go_s=nan"),
]


@pytest.mark.parametrize(("bad_state", "bad_t", "code", "needle"), DEGENERATE)
def test_degenerate_inputs(
    bad_state: np.ndarray, bad_t: float, code: TrackerStatus, needle: str
) -> None:
    good = np.array([[-40.0, 10.0, 0.0], [-60.0, 10.0, 0.0]])
    state = np.vstack([good[0], good[1], bad_state])
    t_go = np.array([4.0, 6.0, bad_t])
    with pytest.raises(ValueError, match=r"vehicle 2: .*" + needle):
        validate_inputs(state, t_go, P)
    validate_inputs(good, t_go[:2], P)  # valid rows pass
    res = BatchTracker(P).step([10, 11, 12], state, t_go, V_D)  # must not raise
    assert list(res.path) == [TrackerPath.ANALYTIC, TrackerPath.ANALYTIC, TrackerPath.FALLBACK]
    assert res.solver_status[2] == code
    assert np.all(np.isfinite(res.jerk_mps3))
    assert P.jerk_min_mps3 <= res.jerk_mps3[2] <= P.jerk_max_mps3
    # The good vehicles get exactly what they would get alone.
    alone = BatchTracker(P).step([10, 11], good, t_go[:2], V_D)
    np.testing.assert_allclose(res.jerk_mps3[:2], alone.jerk_mps3, rtol=1e-12, atol=1e-12)


def test_malformed_calls_raise() -> None:
    bt = BatchTracker(P)
    x = np.array([[-40.0, 10.0, 0.0]])
    with pytest.raises(ValueError, match="v_d_mps=20.0"):
        bt.step([0], x, [4.0], 20.0)
    with pytest.raises(ValueError, match="state must have shape"):
        bt.step([0], x[0], [4.0], V_D)
    with pytest.raises(ValueError, match="unique"):
        bt.step([0, 0], np.vstack([x, x]), [4.0, 4.0], V_D)
    with pytest.raises(ValueError, match="leader_s_m must have shape"):
        bt.step([0], x, [4.0], V_D, np.zeros((1, 3)))


# ------------------------------------------------------------------------------------------
# Leader prediction
# ------------------------------------------------------------------------------------------


def test_leader_prediction_constant_accel_clipped() -> None:
    ts, _ = time_grid(P)
    leaders = np.array(
        [[-10.0, 4.0, -2.0], [-10.0, 14.0, 1.0], [-10.0, 8.0, 0.0], [np.nan, 0.0, 0.0]]
    )
    pred = predict_leader_constant_accel(leaders, P)
    # Braking: stops after 2 s, 4 m further, and stays.
    np.testing.assert_allclose(pred[0, ts >= 2.0], -6.0)
    np.testing.assert_allclose(pred[0, ts <= 2.0], -10 + 4 * ts[ts <= 2] - ts[ts <= 2] ** 2)
    # Accelerating: capped at v_max after 1 s.
    np.testing.assert_allclose(pred[1, ts >= 1.0], -10 + 14.5 + 15.0 * (ts[ts >= 1.0] - 1.0))
    np.testing.assert_allclose(pred[2], -10 + 8 * ts)
    assert np.all(np.isnan(pred[3]))
    np.testing.assert_allclose(shift_plan(pred[2:3])[0], -10 + 8 * (ts + P.dt_s))


def test_leader_nan_row_means_no_leader() -> None:
    x = np.array([[-55.0, 12.0, 0.0], [-55.0, 12.0, 0.0]])
    lead = np.full((2, P.horizon_steps), np.nan)
    lead[1] = predict_leader_constant_accel(np.array([[-30.0, 12.0, 0.0]]), P)[0]
    res = BatchTracker(P).step([0, 1], x, [8.0, 8.0], V_D, lead)
    no_lead = BatchTracker(P).step([0], x[:1], [8.0], V_D)
    np.testing.assert_allclose(res.jerk_mps3[0], no_lead.jerk_mps3[0], rtol=1e-12)


def test_fallback_rollout_is_fallback_jerk_applied_step_by_step() -> None:
    """The sliced roll-out equals the definition: fallback_jerk on each rolled state."""
    from agent.tracker.fallback import fallback_jerk, fallback_rollout

    rng = np.random.default_rng(7)
    n, p = 40, P
    h = p.horizon_steps
    state = np.stack([rng.uniform(-30, 2, n), rng.uniform(0, 14, n), rng.uniform(-2, 1.5, n)], 1)
    state[3] = np.nan  # a non-finite row: zero jerk, NaN prediction
    lead0 = np.stack([state[:, 0] + rng.uniform(4, 30, n), rng.uniform(0, 12, n),
                      np.zeros(n)], 1)
    leader = predict_leader_constant_accel(lead0, p)
    leader[5] = np.nan  # a leader without a prediction
    for lead in (leader, None):
        u0, traj = fallback_rollout(state, V_D, lead, p)
        x = state.copy()
        u = fallback_jerk(x, V_D, lead, p)
        np.testing.assert_array_equal(u0, u)
        for k in range(h):
            x = triple_integrator_step(x, u, p.dt_s)
            np.testing.assert_allclose(traj[:, k], np.where(np.isfinite(state[:, :1]), x, np.nan),
                                       rtol=1e-12, atol=1e-12)
            if k + 1 < h:
                u = fallback_jerk(x, V_D, None if lead is None else lead[:, k + 1:], p)
        assert np.all(np.isnan(traj[3])) and u0[3] == 0.0
