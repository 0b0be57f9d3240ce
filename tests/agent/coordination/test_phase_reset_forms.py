"""The two forms of the spacing reset's cascade (:func:`agent.coordination.phase._reset_python`
for a few rows, :func:`agent.coordination.phase._reset_numpy` for a fleet) give the same phases
and the same vehicles, and :func:`agent.coordination.phase.spacing_reset` picks them by size."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from agent.coordination import phase as ph

_phases = st.floats(-40.0, 40.0, allow_nan=False)


def _inputs(data: st.DataObject, n: int, per_vehicle_psi: bool):
    theta = np.array(data.draw(st.lists(_phases, min_size=n, max_size=n)))
    grp = np.array(data.draw(st.lists(st.integers(0, 2), min_size=n, max_size=n)), np.int64)
    # positions on a coarse grid, so that ties (equal positions) occur too
    s = np.array(data.draw(st.lists(st.integers(-40, 0), min_size=n, max_size=n)), float) * 5.0
    if per_vehicle_psi:
        psi = np.array(data.draw(st.lists(_phases, min_size=n, max_size=n)))
    else:
        psi = np.asarray(data.draw(_phases))
    return theta, psi, grp, s


def _both(theta, psi, grp, s, eps=1e-6):
    """The cascade of :func:`ph._apply_reset` run by each form on the same sorted inputs."""
    psi_i = ph.project_mean_phase(psi, theta)
    ref = np.asarray(ph._wrap_pi_scalar(float(psi))) if psi.ndim == 0 else ph.wrap_pi(psi)
    k = np.rint((psi_i - ref) / ph.TWO_PI).astype(np.int64)
    order = np.lexsort((-s, grp))
    out = []
    for form in (ph._reset_python, ph._reset_numpy):
        th = theta.copy()
        idx = form(th, ref, grp, k, order, eps)
        out.append((th, idx))
    return out


@settings(max_examples=300, deadline=None)
@given(data=st.data(), n=st.integers(1, 12), per_vehicle_psi=st.booleans())
def test_reset_forms_agree(data: st.DataObject, n: int, per_vehicle_psi: bool) -> None:
    theta, psi, grp, s = _inputs(data, n, per_vehicle_psi)
    (th_py, idx_py), (th_np, idx_np) = _both(theta, psi, grp, s)
    assert idx_py.dtype == np.int64
    np.testing.assert_array_equal(idx_py, idx_np)  # the same vehicles, in the same order
    np.testing.assert_array_equal(th_py, th_np)  # bit for bit


def test_reset_cascade_moves_followers_of_one_beacon() -> None:
    """Three vehicles on one segment, all on the mean phase's beacon: the front keeps it, the
    second is pushed one beacon back and the third two, in both forms (a closed-form case)."""
    theta = np.array([0.0, 0.0, 0.0])
    s = np.array([-10.0, -20.0, -30.0])
    grp = np.zeros(3, np.int64)
    for (th, idx) in _both(theta, np.asarray(0.0), grp, s, eps=1e-6):
        assert sorted(idx.tolist()) == [1, 2]
        np.testing.assert_allclose(th, [0.0, -np.pi - 1e-6, -3 * np.pi - 1e-6], rtol=0, atol=1e-12)


def test_spacing_reset_same_on_either_side_of_the_size_limit() -> None:
    """A batch one row over :data:`ph.RESET_PYTHON_MAX_N` (numpy form) resets its first rows as
    that batch without its last row (Python form) when the last row is the rearmost."""
    n = ph.RESET_PYTHON_MAX_N + 1
    rng = np.random.default_rng(3)
    theta = rng.uniform(-3.0, 3.0, n)
    s = -np.arange(n, dtype=float) * 7.0  # row order is front to back
    grp = np.zeros(n, np.int64)
    big, _ = ph.spacing_reset(theta, 0.4, grp, s)
    small, _ = ph.spacing_reset(theta[:-1], 0.4, grp[:-1], s[:-1])
    np.testing.assert_array_equal(big[:-1], small)
