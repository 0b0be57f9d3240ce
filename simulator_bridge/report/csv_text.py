"""Fixed-point CSV text of a float array as array operations: the bytes of ``"%.<d>f"`` / ``"%d"``.

Python's ``%`` formats about ten million numbers a second, so the 3.6 million numbers of one
run's trajectories took a third of a second. :func:`fixed_csv_bytes` writes the same bytes from
numpy arrays: each number becomes an integer count of its last digit (``rint(x * 10**d)``), the
digits of every field land in one byte matrix, the characters a field does not have (no sign,
leading zeros) are NULs, and the matrix's bytes in row order less its NULs are the text.

Exactly the text of ``%``, by construction: for ``|x * 10**d| < 2**31`` the product's rounding
error is below ``2**-22`` of a last digit, so ``rint`` of it is the correctly rounded value unless
the exact product lies within ``TIE_MARGIN`` of a half (a possible tie): the rows with such a
value, a non-finite or a larger one are formatted by ``%`` itself and spliced in. The sign is
that of ``x`` (``"%.3f" % -0.0001 == "-0.000"``); ``"%d"`` truncates towards zero as ``int()``
does.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from agent.arrays import FloatArray, IntArray

#: Largest magnitude of ``x * 10**d`` formatted here (above it ``%`` formats the row).
LIMIT = float(2**31)
#: A product this near a half of the last digit might be a rounding tie: ``%`` formats it.
TIE_MARGIN = 1e-6
_POW10 = 10 ** np.arange(10, dtype=np.int64)  # 2**31 has 10 digits


def _digits(
    x: FloatArray, decimals: int
) -> tuple[NDArray[np.bool_], NDArray[np.bool_], NDArray[np.uint32], NDArray[np.uint32], int]:
    """One column as the values formatted here (the others are set to 0), their signs, integer
    parts, decimals (an integer of ``decimals`` digits) and the integer digits of the widest."""
    with np.errstate(invalid="ignore", over="ignore"):
        y = x * float(10**decimals) if decimals else np.trunc(x)
        ok = np.abs(y) < LIMIT  # also false for NaN
        if decimals:
            ok &= np.abs(np.abs(y - np.floor(y)) - 0.5) >= TIE_MARGIN
        if not ok.all():
            y = np.where(ok, y, 0.0)
        n = np.rint(y)
    mag = np.abs(n).astype(np.uint32)
    neg = (np.signbit(x) & ok) if decimals else n < 0
    whole = mag // np.uint32(10**decimals)  # (``//`` by a scalar is SIMD; divmod is not)
    frac = mag - whole * np.uint32(10**decimals)
    wide = len(str(int(whole.max()))) if x.size else 1
    return ok, neg, whole, frac, wide


def _digit(n: NDArray[np.uint32], out: NDArray[np.uint8]) -> NDArray[np.uint32]:
    """The last decimal digit of each ``n`` written to ``out`` as its ASCII character; ``n``
    without it (``n // 10``) returned."""
    rest = n // np.uint32(10)
    digit = n - rest * np.uint32(10)
    np.add(digit, ord("0"), out=out, casting="unsafe")
    return rest


def _percent(row: Sequence[float], decimals: Sequence[int]) -> bytes:
    fmt = ",".join(f"%.{d}f" if d else "%d" for d in decimals) + "\n"
    return (fmt % tuple(float(v) for v in row)).encode("ascii")


def fixed_csv_bytes(data: FloatArray | Sequence[FloatArray], decimals: Sequence[int]) -> bytes:
    """The rows of ``data`` (an (m, k) array, or its ``k`` columns of ``m`` values each) as
    ASCII CSV lines, column ``j`` formatted as ``"%.<decimals[j]>f"`` (``"%d"`` where
    ``decimals[j]`` is 0): the bytes of ``(row * m) % tuple(data.ravel())``, a row with a value
    not formatted here by ``%`` itself (module docstring)."""
    columns = list(data.T) if isinstance(data, np.ndarray) and data.ndim == 2 else list(data)
    if len(columns) != len(decimals):
        raise ValueError(f"data has {len(columns)} columns, decimals {len(decimals)}")
    if not columns:
        return b""
    m = np.shape(columns[0])[0]
    cols = [
        _digits(np.ascontiguousarray(c, dtype=np.float64), d)
        for c, d in zip(columns, decimals, strict=True)
    ]
    # a field: sign, integer digits (right-aligned), point and decimals, then "," or a newline;
    # the matrix holds a character position per row (contiguous writes); a character a field
    # does not have (no sign, a leading zero) is a NUL, deleted from the text in row order
    widths = [1 + c[4] + (1 + d if d else 0) + 1 for c, d in zip(cols, decimals, strict=True)]
    chars = np.empty((sum(widths), m), dtype=np.uint8)
    at = 0
    for (_, neg, whole, frac, wide), d, w in zip(cols, decimals, widths, strict=True):
        np.multiply(neg, ord("-"), out=chars[at], casting="unsafe")  # "-" or NUL
        rest = whole
        for p in range(wide):  # integer digit p (0: units)
            rest = _digit(rest, chars[at + wide - p])
            if p:  # no leading zeros
                np.multiply(chars[at + wide - p], whole >= _POW10[p], out=chars[at + wide - p])
        if d:
            chars[at + wide + 1] = ord(".")
            for q in range(d):  # the last decimal first
                frac = _digit(frac, chars[at + w - 2 - q])
        at += w
        chars[at - 1] = ord(",") if at < chars.shape[0] else ord("\n")
    ok = np.logical_and.reduce([c[0] for c in cols])
    bad: IntArray = np.flatnonzero(~ok)
    if not bad.size:
        return chars.T.tobytes().translate(None, b"\0")
    # rows with a value formatted by ``%``: left out of the matrix, spliced in at their place
    chars[:, bad] = 0
    text = chars.T.tobytes().translate(None, b"\0")
    start = np.concatenate([[0], np.cumsum(np.count_nonzero(chars, axis=0))])
    pieces: list[bytes] = []
    prev = 0
    for r in bad.tolist():
        pos = int(start[r])
        pieces += [text[prev:pos], _percent([c[r] for c in columns], decimals)]
        prev = pos
    pieces.append(text[prev:])
    return b"".join(pieces)
