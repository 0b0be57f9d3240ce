"""Roadside-aggregation maths: per-group phase sums and the mean field formed from them."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from agent.coordination.communication import (
    ALL_TO_ALL,
    local_order_parameter,
    mean_field_from_sums,
    phase_sums,
)

SUM_ATOL = 1e-12
"""Summation order differs (per group, then over groups): rounding at ~1e-16 per term."""


@given(
    st.lists(
        st.tuples(st.floats(-20.0, 20.0), st.integers(0, 9)), min_size=1, max_size=60
    )
)
def test_aggregate_of_groups_equals_all_to_all(items: list[tuple[float, int]]) -> None:
    theta = np.asarray([t for t, _ in items])
    group = np.asarray([g for _, g in items])
    c, s, n = phase_sums(theta, group, 10)
    assert n.sum() == theta.size
    assert np.all(np.hypot(c, s) <= n + 1e-12)
    r, psi = mean_field_from_sums(c, s, n)
    r_ref, psi_ref = local_order_parameter(theta, ALL_TO_ALL)
    assert 0.0 <= r <= 1.0
    assert r == pytest.approx(float(r_ref[0]), abs=SUM_ATOL)
    if r_ref[0] > 1e-6:  # the mean phase of a vanishing mean field is undefined
        d = np.angle(np.exp(1j * (psi - psi_ref[0])))
        assert abs(d) < 1e-9


def test_identical_phases_give_full_coherence_and_their_phase() -> None:
    c, s, n = phase_sums(np.full(5, 1.25), np.array([0, 0, 1, 2, 2]), 3)
    np.testing.assert_array_equal(n, [2, 1, 2])
    r, psi = mean_field_from_sums(c, s, n)
    assert r == pytest.approx(1.0, abs=1e-15) and psi == pytest.approx(1.25, abs=1e-15)


def test_opposite_phases_cancel_and_empty_is_zero() -> None:
    c, s, n = phase_sums(np.array([0.0, np.pi]), np.array([0, 1]), 2)
    r, _ = mean_field_from_sums(c, s, n)
    assert r == pytest.approx(0.0, abs=1e-15)
    assert mean_field_from_sums(np.zeros(3), np.zeros(3), np.zeros(3, dtype=np.int64)) == (0.0, 0.0)


def test_bad_groups_are_rejected() -> None:
    with pytest.raises(ValueError, match="out of range"):
        phase_sums(np.zeros(2), np.array([0, 3]), 3)
    with pytest.raises(ValueError, match="shape"):
        phase_sums(np.zeros(2), np.array([0]), 3)
