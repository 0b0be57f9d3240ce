"""Fixed-point CSV text of a float array as array operations: the bytes of ``"%.<d>f"`` / ``"%d"``.

Python's ``%`` formats about ten million numbers a second, so the 3.6 million numbers of one
run's trajectories took a third of a second. :func:`fixed_csv_bytes` writes the same bytes from
numpy arrays: each number becomes an integer count of its last digit (``rint(x * 10**d)``), the
digits of every field land in one byte matrix, and a mask of the characters each field really
has picks them out in row order (``matrix[mask]``).

Exactly the text of ``%``, by construction: for ``|x * 10**d| < 2**31`` the product's rounding
error is below ``2**-22`` of a last digit, so ``rint`` of it is the correctly rounded value unless
the exact product lies within ``TIE_MARGIN`` of a half (a possible tie): such values, non-finite
values and larger ones make :func:`fixed_csv_bytes` return None, and the caller formats those
rows with ``%``. The sign is that of ``x`` (``"%.3f" % -0.0001 == "-0.000"``); ``"%d"`` truncates
towards zero as ``int()`` does.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from agent.arrays import FloatArray

#: Largest magnitude of ``x * 10**d`` formatted here (above it ``%`` formats the row).
LIMIT = float(2**31)
#: A product this near a half of the last digit might be a rounding tie: ``%`` formats it.
TIE_MARGIN = 1e-6
_POW10 = 10 ** np.arange(10, dtype=np.int64)  # 2**31 has 10 digits


def _digits(
    x: FloatArray, decimals: int
) -> tuple[NDArray[np.bool_], NDArray[np.uint32], NDArray[np.uint32], int] | None:
    """One column as its signs, integer parts, decimals (an integer of ``decimals`` digits) and
    the integer digits of the widest; None if a value is not formatted here."""
    with np.errstate(invalid="ignore"):
        y = x * float(10**decimals) if decimals else np.trunc(x)
        if not np.all(np.abs(y) < LIMIT):  # also false for NaN
            return None
        n = np.rint(y)
        if decimals and np.any(np.abs(np.abs(y - np.floor(y)) - 0.5) < TIE_MARGIN):
            return None
    mag = np.abs(n).astype(np.uint32)
    neg = np.signbit(x) if decimals else n < 0
    whole, frac = np.divmod(mag, np.uint32(10**decimals))
    wide = len(str(int(whole.max()))) if x.size else 1
    return neg, whole, frac, wide


def fixed_csv_bytes(data: FloatArray, decimals: Sequence[int]) -> bytes | None:
    """The rows of ``data`` (m, k) as ASCII CSV lines, column ``j`` formatted as
    ``"%.<decimals[j]>f"`` (``"%d"`` where ``decimals[j]`` is 0): the bytes of
    ``(row * m) % tuple(data.ravel())``; None if a value needs ``%`` (module docstring)."""
    m, k = data.shape
    if k != len(decimals):
        raise ValueError(f"data has {k} columns, decimals {len(decimals)}")
    cols = []
    for j, d in enumerate(decimals):
        got = _digits(np.ascontiguousarray(data[:, j]), d)
        if got is None:
            return None
        cols.append(got)
    # a field: sign, integer digits (right-aligned), point and decimals, then "," or a newline
    widths = [1 + c[3] + (1 + d if d else 0) + 1 for c, d in zip(cols, decimals, strict=True)]
    chars = np.empty((m, sum(widths)), dtype=np.uint8)
    mask = np.ones((m, sum(widths)), dtype=np.bool_)
    at = 0
    for (neg, whole, frac, wide), d, w in zip(cols, decimals, widths, strict=True):
        chars[:, at] = ord("-")
        mask[:, at] = neg
        rest = whole
        for p in range(wide):  # integer digit p (0: units)
            rest, digit = np.divmod(rest, np.uint32(10))
            chars[:, at + wide - p] = digit + ord("0")
            if p:
                mask[:, at + wide - p] = whole >= _POW10[p]  # no leading zeros
        if d:
            chars[:, at + wide + 1] = ord(".")
            for q in range(d):  # the last decimal first
                frac, digit = np.divmod(frac, np.uint32(10))
                chars[:, at + w - 2 - q] = digit + ord("0")
        at += w
        chars[:, at - 1] = ord(",") if at < chars.shape[1] else ord("\n")
    return chars[mask].tobytes()
