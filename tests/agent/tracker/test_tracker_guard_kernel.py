"""The compiled jerk guard (agent/tracker/guard_kernel.py) equals numpy's guard_jerk to the bit,
NaN and infinities included, and keeps a + u dt and u within their bounds."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from agent.tracker import guard_kernel as gk
from agent.tracker.fallback import guard_jerk
from agent.tracker.params import TrackerParams

P = TrackerParams()
values = st.one_of(
    st.floats(-50.0, 50.0, allow_nan=False),
    st.sampled_from([np.nan, np.inf, -np.inf, 0.0, -0.0]),
)


def _compiled(u: np.ndarray, a: np.ndarray) -> np.ndarray:
    return gk.guard_jerk_rows(
        u, a, P.a_max_mps2, P.a_min_mps2, P.dt_s, P.jerk_min_mps3, P.jerk_max_mps3
    )


@settings(max_examples=200, deadline=None)
@given(st.lists(st.tuples(values, values), min_size=1, max_size=30))
def test_guard_compiled_equals_numpy(rows: list[tuple[float, float]]) -> None:
    u = np.array([r[0] for r in rows])
    a = np.array([r[1] for r in rows])
    assert np.array_equal(guard_jerk(u, a, P), _compiled(u, a), equal_nan=True)


def test_guard_keeps_the_bounds() -> None:
    rng = np.random.default_rng(3)
    a = rng.uniform(P.a_min_mps2, P.a_max_mps2, 500)
    u = _compiled(rng.uniform(-100.0, 100.0, 500), a)
    assert (u >= P.jerk_min_mps3).all() and (u <= P.jerk_max_mps3).all()
    a1 = a + u * P.dt_s
    assert (a1 <= P.a_max_mps2 + 1e-12).all() and (a1 >= P.a_min_mps2 - 1e-12).all()
