"""Coordination core: mapping, order parameter, projection, Kuramoto step, reset, arrival."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.integrate import solve_ivp

from agent.coordination import communication as topo
from agent.coordination import phase as ph

ATOL = 1e-9
finite = st.floats(-1e4, 1e4, allow_nan=False, allow_infinity=False)


@given(finite)
def test_wrap_ranges(x: float) -> None:
    w2 = float(ph.wrap_2pi(x))
    wp = float(ph.wrap_pi(x))
    assert ph._wrap_pi_scalar(x) == wp  # the scalar fast path is the same formula
    assert 0.0 <= w2 < ph.TWO_PI
    assert -math.pi < wp <= math.pi
    assert math.isclose(math.cos(w2), math.cos(x), abs_tol=1e-7)
    assert math.isclose(math.sin(wp), math.sin(x), abs_tol=1e-7)


@given(
    s=st.floats(-5000, 100, allow_nan=False),
    off=st.floats(-10, 10, allow_nan=False),
    lam=st.floats(1.0, 500.0, allow_nan=False),
)
def test_mapping_round_trip(s: float, off: float, lam: float) -> None:
    theta = ph.position_to_phase(s, off, lam)
    assert math.isclose(float(ph.phase_to_position(theta, off, lam)), s, abs_tol=1e-7)


def test_mapping_zero_and_wavelength() -> None:
    # eq. gr0: theta = phi_p at s = 0; eq. grLambda: k wavelengths <-> 2 pi k.
    off, lam = 0.7, 20.0
    assert float(ph.position_to_phase(0.0, off, lam)) == pytest.approx(off, abs=ATOL)
    assert float(ph.phase_to_position(off, off, lam)) == pytest.approx(0.0, abs=ATOL)
    for k in (-3, -1, 1, 4):
        d = ph.phase_to_position(1.3 + ph.TWO_PI * k, off, lam) - ph.phase_to_position(
            1.3, off, lam
        )
        assert float(d) == pytest.approx(k * lam, abs=1e-9)
    assert float(ph.speed_from_frequency(math.pi, lam)) == pytest.approx(10.0)
    assert float(ph.natural_frequency(10.0, lam)) == pytest.approx(math.pi)
    res = ph.omega_constraint_residual(math.pi, [10.0, 12.0], [20.0, 20.0])
    assert res[0] == pytest.approx(0.0) and res[1] == pytest.approx(2 * math.pi * 2 / 20)


@settings(max_examples=200)
@given(st.lists(st.floats(-100, 100, allow_nan=False), min_size=1, max_size=50))
def test_order_parameter_in_unit_interval(thetas: list[float]) -> None:
    r, psi = ph.order_parameter(np.array(thetas))
    assert 0.0 <= r <= 1.0
    assert -math.pi <= psi <= math.pi


def test_order_parameter_closed_forms() -> None:
    assert ph.order_parameter(np.array([0.3, 0.3 + ph.TWO_PI]))[0] == pytest.approx(1.0)
    r, _ = ph.order_parameter(np.array([0.0, math.pi]))
    assert r == pytest.approx(0.0, abs=1e-12)
    r, psi = ph.order_parameter(np.array([0.0, math.pi / 2]))
    assert r == pytest.approx(math.sqrt(2) / 2) and psi == pytest.approx(math.pi / 4)
    assert ph.order_parameter(
        np.array([1.0, 2.0, 9.0]), mask=[True, False, False]
    ) == pytest.approx((1.0, 1.0))
    assert ph.order_parameter(np.array([])) == (0.0, 0.0)


@given(psi=st.floats(-50, 50, allow_nan=False), theta=st.floats(-500, 500, allow_nan=False))
def test_projection_is_nearest_beacon(psi: float, theta: float) -> None:
    pi_i = float(ph.project_mean_phase(psi, theta))
    assert abs(pi_i - theta) <= math.pi + 1e-9
    k = (pi_i - psi) / ph.TWO_PI
    assert abs(k - round(k)) < 1e-6


def test_random_population_locks() -> None:
    """Identical natural frequencies, K > 0: r -> 1 and each phase converges to its projection."""
    rng = np.random.default_rng(3)
    theta = rng.uniform(-math.pi, math.pi, 200)
    omega, k_c, dt = math.pi, 2.0, 0.05
    rs = []
    for _ in range(int(20.0 / dt)):  # 20 s
        r, psi = ph.order_parameter(theta)
        rs.append(r)
        theta = ph.kuramoto_step(theta, r, psi, omega, k_c, dt)
    r, psi = ph.order_parameter(theta)
    assert r > 1.0 - 1e-6, f"r={r} after 20 s"
    assert np.max(np.abs(theta - ph.project_mean_phase(psi, theta))) < 1e-3
    assert all(0.0 <= x <= 1.0 for x in rs)


def test_step_matches_pairwise_ode() -> None:
    """The frozen-mean-field step converges to the full pairwise Kuramoto ODE (eq. KuramotoFull)."""
    rng = np.random.default_rng(7)
    theta0 = rng.uniform(-1.0, 1.0, 12)
    omega, k_c, t_end = 1.3, 1.5, 3.0

    def rhs(_t: float, th: np.ndarray) -> np.ndarray:
        return omega + k_c * np.mean(np.sin(th[None, :] - th[:, None]), axis=1)

    ref = solve_ivp(rhs, (0, t_end), theta0, rtol=1e-11, atol=1e-11).y[:, -1]
    errs = []
    for dt in (0.01, 0.005):
        th = theta0.copy()
        for _ in range(int(round(t_end / dt))):
            r, psi = ph.order_parameter(th)
            th = ph.kuramoto_step(th, r, psi, omega, k_c, dt)
        errs.append(np.max(np.abs(th - ref)))
    assert errs[0] < 5e-3
    assert errs[1] < errs[0] * 0.7  # converges as dt shrinks


def test_step_exact_single_oscillator() -> None:
    # delta' = -rK sin(delta) has tan(delta/2) = tan(delta0/2) exp(-rKt).
    d0, r, k_c, t = 2.0, 0.8, 1.7, 0.9
    th = ph.kuramoto_step(np.array([d0]), r, 0.0, 0.0, k_c, t)
    expect = 2 * math.atan(math.tan(d0 / 2) * math.exp(-r * k_c * t))
    assert float(th[0]) == pytest.approx(expect, abs=1e-12)
    with pytest.raises(ValueError, match="dt_s"):
        ph.kuramoto_step(np.array([0.0]), 1.0, 0.0, 1.0, 1.0, -0.1)


def _reset_cases(max_n: int, max_groups: int):  # type: ignore[no-untyped-def]
    """Hypothesis cases of the spacing reset: ``n`` vehicles in ``groups`` segments, a seed for
    their positions and phases, and the mean phase ``psi``."""
    return given(
        n=st.integers(2, max_n),
        seed=st.integers(0, 10_000),
        psi=st.floats(-math.pi, math.pi, allow_nan=False),
        groups=st.integers(1, max_groups),
    )


@settings(max_examples=200)
@_reset_cases(max_n=30, max_groups=4)
def test_spacing_reset_no_shared_beacon(n: int, seed: int, psi: float, groups: int) -> None:
    rng = np.random.default_rng(seed)
    s = -rng.uniform(0, 200, n)
    grp = rng.integers(0, groups, n)
    theta = ph.position_to_phase(s, 0.0, 20.0) + rng.normal(0, 0.5, n)
    new, reset = ph.spacing_reset(theta, psi, grp, s)
    assert np.all(new <= theta + 1e-12)  # only pushes back
    assert np.all(new[~reset] == theta[~reset])
    k = ph.beacon_index(psi, new)
    for g in range(groups):
        idx = np.flatnonzero(grp == g)
        order = idx[np.argsort(-s[idx])]
        # Followers track strictly lower beacons than their leaders: no beacon is shared.
        assert np.all(np.diff(k[order]) <= -1)


def _reset_by_loop(theta, psi, grp, s, eps=ph.RESET_EPSILON_RAD):  # type: ignore[no-untyped-def]
    """Eq. resetting one vehicle at a time, front to back (the definition, O(N^2) free)."""
    out = np.array(theta, dtype=float)
    for g in np.unique(grp):
        idx = np.flatnonzero(grp == g)
        idx = idx[np.argsort(-s[idx], kind="stable")]
        for lead, fol in zip(idx[:-1], idx[1:], strict=True):
            psi_lead = ph.project_mean_phase(psi, out[lead])
            if ph.project_mean_phase(psi, out[fol]) >= psi_lead - 1e-9:
                out[fol] = min(out[fol], psi_lead - math.pi - eps)
    return out


@settings(max_examples=200)
@_reset_cases(max_n=40, max_groups=5)
def test_spacing_reset_equals_front_to_back_loop(
    n: int, seed: int, psi: float, groups: int
) -> None:
    rng = np.random.default_rng(seed)
    s = -rng.uniform(0, 200, n)
    grp = rng.integers(0, groups, n)
    theta = ph.position_to_phase(s, 0.0, 20.0) + rng.normal(0, 2.0, n)
    new, reset = ph.spacing_reset(theta, psi, grp, s)
    np.testing.assert_allclose(new, _reset_by_loop(theta, psi, grp, s), atol=1e-9)
    assert np.array_equal(reset, new != theta)


def test_kuramoto_step_with_projected_mean_phase_is_the_same_step() -> None:
    rng = np.random.default_rng(3)
    theta = rng.uniform(-60.0, 5.0, 200)
    r, psi = rng.uniform(0.1, 1.0, 200), rng.uniform(-math.pi, math.pi, 200)
    psi_i = ph.project_mean_phase(psi, theta)
    a = ph.kuramoto_step(theta, r, psi, math.pi, 1.3, 0.1)
    b = ph.kuramoto_step(theta, r, psi_i, math.pi, 1.3, 0.1, psi_projected=True)
    np.testing.assert_array_equal(a, b)


def test_spacing_reset_cascade_closed_form() -> None:
    theta = np.array([0.0, -0.2, -ph.TWO_PI + 0.1])
    new, reset = ph.spacing_reset(theta, 0.0, np.zeros(3, int), np.array([-1.0, -2.0, -22.0]))
    eps = ph.RESET_EPSILON_RAD
    assert list(reset) == [False, True, True]
    assert new[1] == pytest.approx(-math.pi - eps)
    assert new[2] == pytest.approx(-3 * math.pi - eps)


def test_arrival_time_and_terminal() -> None:
    # phi_p = 0, vehicle 30 m before the stop line on its beacon, omega = pi (v_d = 10, lambda = 20)
    theta = ph.position_to_phase(-30.0, 0.0, 20.0)
    t = ph.arrival_time(0.0, ph.project_mean_phase(float(ph.wrap_pi(theta)), theta), math.pi)
    assert float(t) == pytest.approx(3.0)
    term = ph.terminal_conditions(2, 10.0)
    assert term.tolist() == [[0.0, 10.0, 0.0], [0.0, 10.0, 0.0]]


def test_select_phase_on_entry() -> None:
    th = ph.select_phase_on_entry(
        np.array([5.0, 6.0]), [True, False], np.array([-20.0, -1.0]), math.pi, 20.0
    )
    assert th[0] == pytest.approx(math.pi - 2 * math.pi) and th[1] == 6.0


def test_sparse_topology_matches_all_to_all_when_complete() -> None:
    rng = np.random.default_rng(1)
    theta = rng.uniform(-3, 3, 40)
    xy = rng.uniform(0, 100, (40, 2))
    r_a, p_a = topo.local_order_parameter(theta, topo.ALL_TO_ALL)
    r_s, p_s = topo.local_order_parameter(theta, topo.radius(xy, 1e6))
    np.testing.assert_allclose(r_a, r_s, atol=1e-12)
    np.testing.assert_allclose(np.cos(p_a - p_s), 1.0, atol=1e-12)


def test_sparse_topologies_and_locking() -> None:
    rng = np.random.default_rng(2)
    n = 20
    xy = np.c_[np.arange(n) * 10.0, np.zeros(n)]  # a line: radius 15 m links neighbours only
    t_r = topo.radius(xy, 15.0)
    assert t_r.n_edges == n + 2 * (n - 1)
    t_k = topo.k_nearest(xy, 2)
    assert t_k.n_edges <= n * 3
    t_g = topo.from_groups([[i // 10] for i in range(n)], n)
    assert t_g.n_edges == 2 * 100
    theta = rng.uniform(-0.5, 0.5, n)
    r0 = ph.order_parameter(theta)[0]
    for _ in range(2000):  # 100 s: diffusion along a chain is slow (time ~ n^2 / K)
        r, psi = topo.local_order_parameter(theta, t_r)
        theta = ph.kuramoto_step(theta, r, psi, 1.0, 2.0, 0.05)
    r1 = ph.order_parameter(theta)[0]
    assert r1 > 0.9999 and r1 > r0, (r0, r1)
    with pytest.raises(ValueError, match="topology has"):
        topo.local_order_parameter(theta[:5], t_r)
    with pytest.raises(ValueError, match="radius_m"):
        topo.radius(xy, 0.0)


@pytest.mark.parametrize("sparse", [False, True])
def test_coordination_step_equals_reset_project_arrival_kuramoto(sparse: bool) -> None:
    rng = np.random.default_rng(4)
    n = 300
    seg = rng.integers(0, 6, n)
    s = -rng.uniform(0, 200, n)
    off = np.where(seg >= 3, math.pi, 0.0)
    theta = ph.position_to_phase(s, off, 20.0) + rng.normal(0, 1.0, n)
    tp = topo.k_nearest(rng.uniform(0, 300, (n, 2)), 5) if sparse else topo.ALL_TO_ALL
    r, psi = topo.mean_field(theta, tp)
    r_l, psi_l = topo.local_order_parameter(theta, tp)
    np.testing.assert_allclose(np.broadcast_to(r, (n,)), r_l, atol=1e-12)
    np.testing.assert_allclose(np.cos(np.broadcast_to(psi, (n,)) - psi_l), 1.0, atol=1e-12)
    omega, k_c, dt, eps = math.pi, 1.1, 0.1, math.pi / 8
    co = ph.coordination_step(theta, r, psi, seg, s, off, omega, k_c, dt, eps)
    th_r, reset = ph.spacing_reset(theta, psi, seg, s, eps)
    psi_i = ph.project_mean_phase(psi, th_r)
    assert reset.any() and np.array_equal(co.reset, reset)
    np.testing.assert_allclose(co.psi_i_rad, psi_i, atol=1e-12)
    np.testing.assert_allclose(co.time_to_go_s, ph.arrival_time(off, psi_i, omega), atol=1e-12)
    np.testing.assert_allclose(
        co.theta_rad, ph.kuramoto_step(th_r, r, psi, omega, k_c, dt), atol=1e-12
    )


def test_continuity_and_servicing_separations_closed_form() -> None:
    from agent.coordination.phase import continuity_separation_rad, servicing_separation_rad

    # whole waves between two stop lines: a multiple of 2 pi, batched over segments
    lam = np.array([20.0, 25.0, 33.0])
    np.testing.assert_allclose(
        continuity_separation_rad(np.array([100.0, 100.0, 99.0]), lam),
        2 * np.pi * np.array([5.0, 4.0, 3.0]),
    )
    # a symmetric box: crossing flows half a wave apart; a half-wave asymmetry cancels it
    assert servicing_separation_rad(5.0, 5.0, 20.0) == pytest.approx(-np.pi)
    assert servicing_separation_rad(15.0, 5.0, 20.0) == pytest.approx(0.0, abs=1e-12)
