"""``fixed_csv_bytes`` writes the bytes of Python's ``%`` formatting (``"%.<d>f"``, ``"%d"``): on
random rows, on signs and zeros, at the limits, where ``%`` itself formats a row (non-finite
values, large ones, near ties) and for any finite input."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from simulator_bridge.report import csv_text
from simulator_bridge.report.csv_text import LIMIT, fixed_csv_bytes

DECIMALS = (1, 0, 0, 3, 3, 3, 4, 4)  # the trajectory file's columns


def percent(data: np.ndarray, decimals: tuple[int, ...]) -> bytes:
    row = ",".join(f"%.{d}f" if d else "%d" for d in decimals) + "\n"
    return ((row * data.shape[0]) % tuple(data.ravel().tolist())).encode("ascii")


def random_rows(n: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return np.column_stack([
        np.round(rng.random(n) * 900.0, 1), rng.integers(0, 1200, n), rng.integers(0, 60, n),
        rng.normal(0.0, 500.0, n), rng.normal(0.0, 500.0, n), -rng.random(n) * 1200.0,
        rng.random(n) * 15.0, rng.normal(0.0, 1.5, n),
    ]).astype(np.float64)


def test_random_rows_are_the_bytes_of_percent(monkeypatch: pytest.MonkeyPatch) -> None:
    data = random_rows(5000, 5)
    calls: list[int] = []
    real = csv_text._percent

    def counted(row: list[float], dec: tuple[int, ...]) -> bytes:
        calls.append(1)  # one row
        return real(row, dec)

    monkeypatch.setattr(csv_text, "_percent", counted)
    assert fixed_csv_bytes(data, DECIMALS) == percent(data, DECIMALS)
    assert sum(calls) <= 2  # ordinary rows: formatted as arrays (a near tie is one in 1e5)


def test_columns_are_the_rows_of_their_array() -> None:
    data = random_rows(2000, 9)
    data[[3, 1999], [4, 6]] = [np.nan, 0.00005]  # two rows formatted by ``%``
    columns = [data[:, j].copy() for j in range(data.shape[1])]
    columns[1] = columns[1].astype(np.int64)  # an integer column as it is recorded
    assert fixed_csv_bytes(columns, DECIMALS) == percent(data, DECIMALS)


@pytest.mark.parametrize(("x", "d", "text"), [
    (0.0, 3, "0.000"), (-0.0, 3, "-0.000"), (-0.0004, 3, "-0.000"), (0.0004, 3, "0.000"),
    (-0.0006, 3, "-0.001"), (9.9996, 3, "10.000"), (-225.049, 3, "-225.049"),
    (-0.7, 0, "0"), (-3.9, 0, "-3"), (2.5, 0, "2"), (7.0, 0, "7"), (1e9, 0, "1000000000"),
    (2147483.6469, 3, "2147483.647"), (13.89, 4, "13.8900"), (98.3, 1, "98.3"),
    # formatted by % (non-finite, from LIMIT up, within the tie margin of a half)
    (float("nan"), 3, "nan"), (float("inf"), 1, "inf"), (-float("inf"), 4, "-inf"),
    (LIMIT / 1000.0, 3, "2147483.648"), (3e12, 0, "3000000000000"), (0.0005, 3, "0.001"),
    (0.25, 1, "0.2"), (-0.0025, 3, "-0.003"), (1.0000005, 6, "1.000001"),
])
def test_one_value(x: float, d: int, text: str) -> None:
    data = np.array([[x, -1.25]])
    want = f"{text},-1.25\n".encode()
    assert percent(data, (d, 2)) == want
    assert fixed_csv_bytes(data, (d, 2)) == want


def test_rows_formatted_by_percent_keep_their_place() -> None:
    data = random_rows(3000, 7)
    data[[0, 1, 1500, 2999], [3, 5, 7, 4]] = [np.nan, 0.0125, np.inf, 1e12]
    assert fixed_csv_bytes(data, DECIMALS) == percent(data, DECIMALS)


def test_nan_in_an_integer_column_fails_as_percent_does() -> None:
    with pytest.raises(ValueError, match="NaN"):
        fixed_csv_bytes(np.array([[1.0, np.nan]]), (1, 0))


def test_rejects_a_column_count_other_than_the_formats() -> None:
    with pytest.raises(ValueError, match="3 columns, decimals 2"):
        fixed_csv_bytes(np.zeros((4, 3)), (1, 2))


@settings(max_examples=300, deadline=None)
@given(
    hnp.arrays(np.float64, st.tuples(st.integers(1, 30), st.just(3)),
               elements=st.floats(allow_nan=True, allow_infinity=True)),
    st.tuples(st.integers(1, 5), st.integers(1, 5), st.integers(1, 5)),
)
def test_any_rows_are_percent(data: np.ndarray, decimals: tuple[int, ...]) -> None:
    assert fixed_csv_bytes(data, decimals) == percent(data, decimals)


@settings(max_examples=200, deadline=None)
@given(
    hnp.arrays(np.float64, st.tuples(st.integers(1, 30), st.just(2)),
               elements=st.floats(-3e6, 3e6, allow_nan=False)),
    st.integers(0, 4),
)
def test_finite_rows_with_an_integer_column_are_percent(data: np.ndarray, d: int) -> None:
    assert fixed_csv_bytes(data, (0, d)) == percent(data, (0, d))


def test_no_rows_no_bytes() -> None:
    assert fixed_csv_bytes(np.zeros((0, 2)), (1, 0)) == b""
