"""The compiled all-to-all coordination step (agent.coordination.phase_kernel) against the numpy
forms."""

from __future__ import annotations

import math

import numpy as np
import pytest

from agent.coordination import communication as topo
from agent.coordination import phase as ph


@pytest.mark.parametrize("n", [1, 2, 7, 60, 1000])
def test_fused_step_equals_order_parameter_then_coordination_step(n: int) -> None:
    """Crowded segments (many resets), phases off their positions, a vehicle at +-pi from the
    beacon: the same (r, Psi), phases, projections, arrival times and reset set to rounding."""
    rng = np.random.default_rng(n)
    seg = rng.integers(0, 6, n)
    s = -rng.uniform(0.0, 150.0, n)
    off = np.where(seg >= 3, math.pi, 0.0)
    theta = ph.position_to_phase(s, off, 20.0) + rng.normal(0.0, 0.5, n)
    r_ref, psi_ref = topo.mean_field(theta, topo.ALL_TO_ALL)
    if n >= 7:
        theta[3] = ph.project_mean_phase(psi_ref, theta[3]) + math.pi  # the unstable point
        r_ref, psi_ref = topo.mean_field(theta, topo.ALL_TO_ALL)
    ref = ph.coordination_step(theta, r_ref, psi_ref, seg, s, off, math.pi, 1.0, 0.1)
    r, psi, got = ph.coordination_step_all_to_all(theta, seg, s, off, math.pi, 1.0, 0.1)
    assert abs(r - r_ref) < 1e-12 and abs(psi - psi_ref) < 1e-12
    np.testing.assert_array_equal(got.reset, ref.reset)
    np.testing.assert_allclose(got.theta_rad, ref.theta_rad, atol=1e-11)
    np.testing.assert_allclose(got.psi_i_rad, ref.psi_i_rad, atol=1e-11)
    np.testing.assert_allclose(got.time_to_go_s, ref.time_to_go_s, atol=1e-11)
    if n >= 60:
        assert 0 < ref.reset.sum() < n


def test_numpy_fallback_and_non_finite_positions() -> None:
    """compiled=False and a non-finite position take the numpy forms (the same results)."""
    rng = np.random.default_rng(5)
    n = 30
    seg, s = rng.integers(0, 3, n), -rng.uniform(0, 100, n)
    theta = ph.position_to_phase(s, 0.0, 20.0)
    a = ph.coordination_step_all_to_all(theta, seg, s, 0.0, math.pi, 1.0, 0.1)
    b = ph.coordination_step_all_to_all(theta, seg, s, 0.0, math.pi, 1.0, 0.1, compiled=False)
    np.testing.assert_allclose(a[2].theta_rad, b[2].theta_rad, atol=1e-11)
    s[4] = np.inf
    c = ph.coordination_step_all_to_all(theta, seg, s, 0.0, math.pi, 1.0, 0.1)
    assert c[2].theta_rad.shape == (n,)
    with pytest.raises(ValueError, match="dt_s"):
        ph.coordination_step_all_to_all(theta, seg, s, 0.0, math.pi, 1.0, -0.1)
