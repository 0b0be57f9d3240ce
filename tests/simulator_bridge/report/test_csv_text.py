"""``fixed_csv_bytes`` writes the bytes of Python's ``%`` formatting (``"%.<d>f"``, ``"%d"``) or
declines: on random rows, on signs and zeros, at the limits, and for any finite input."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from simulator_bridge.report.csv_text import LIMIT, fixed_csv_bytes

DECIMALS = (1, 0, 0, 3, 3, 3, 4, 4)  # the trajectory file's columns


def percent(data: np.ndarray, decimals: tuple[int, ...]) -> bytes:
    row = ",".join(f"%.{d}f" if d else "%d" for d in decimals) + "\n"
    return ((row * data.shape[0]) % tuple(data.ravel().tolist())).encode("ascii")


def test_random_rows_are_the_bytes_of_percent() -> None:
    rng = np.random.default_rng(5)
    n = 5000
    data = np.column_stack([
        np.round(rng.random(n) * 900.0, 1), rng.integers(0, 1200, n), rng.integers(0, 60, n),
        rng.normal(0.0, 500.0, n), rng.normal(0.0, 500.0, n), -rng.random(n) * 1200.0,
        rng.random(n) * 15.0, rng.normal(0.0, 1.5, n),
    ]).astype(np.float64)
    got = fixed_csv_bytes(data, DECIMALS)
    assert got is not None  # ordinary values: no tie within 1e-6 of a last digit
    assert got == percent(data, DECIMALS)


@pytest.mark.parametrize(("x", "d", "text"), [
    (0.0, 3, "0.000"), (-0.0, 3, "-0.000"), (-0.0004, 3, "-0.000"), (0.0004, 3, "0.000"),
    (-0.0006, 3, "-0.001"), (9.9996, 3, "10.000"), (-225.049, 3, "-225.049"),
    (-0.7, 0, "0"), (-3.9, 0, "-3"), (2.5, 0, "2"), (7.0, 0, "7"), (1e9, 0, "1000000000"),
    (2147483.6469, 3, "2147483.647"), (13.89, 4, "13.8900"), (98.3, 1, "98.3"),
])
def test_one_value(x: float, d: int, text: str) -> None:
    data = np.array([[x]])
    assert percent(data, (d,)) == (text + "\n").encode()
    assert fixed_csv_bytes(data, (d,)) == (text + "\n").encode()


@pytest.mark.parametrize(("x", "d"), [
    (float("nan"), 3), (float("inf"), 1), (-float("inf"), 0), (float("nan"), 0),
    (LIMIT / 1000.0, 3), (LIMIT, 0), (0.0005, 3), (0.25, 1), (-0.0025, 3),
])
def test_declines_what_it_cannot_match(x: float, d: int) -> None:
    """Non-finite values, magnitudes from LIMIT up and products within the tie margin of a
    half go to ``%``."""
    assert fixed_csv_bytes(np.array([[x, 1.0]]), (d, 2)) is None


def test_rejects_a_column_count_other_than_the_formats() -> None:
    with pytest.raises(ValueError, match="3 columns, decimals 2"):
        fixed_csv_bytes(np.zeros((4, 3)), (1, 2))


@settings(max_examples=300, deadline=None)
@given(
    hnp.arrays(np.float64, st.tuples(st.integers(1, 30), st.just(3)),
               elements=st.floats(-3e6, 3e6, allow_nan=False)),
    st.tuples(st.integers(0, 4), st.integers(0, 4), st.integers(0, 4)),
)
def test_any_finite_rows_are_percent_or_declined(data: np.ndarray, decimals: tuple[int, ...],
                                                 ) -> None:
    got = fixed_csv_bytes(data, decimals)
    if got is not None:
        assert got == percent(data, decimals)


def test_no_rows_no_bytes() -> None:
    assert fixed_csv_bytes(np.zeros((0, 2)), (1, 0)) == b""
