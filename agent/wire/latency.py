"""Latency compensation: a received phase extrapolated to the receiver's clock."""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from agent.wire.units import TWO_PI, wrap_phase


def advance_phase(
    phase_rad: float,
    stamp_ns: int,
    now_ns: int,
    omega_rad_s: float,
    max_age_ns: int,
    *,
    max_skew_ns: int | None = None,
) -> float | None:
    """Extrapolate a received phase to ``now_ns``: ``wrap(phase + omega * (now - stamp))``.

    Returns None if the phase is stale (older than ``max_age_ns``) or stamped more than
    ``max_skew_ns`` (default ``max_age_ns``) in the future. A future stamp within the skew bound
    is clock skew, not latency: the phase is returned wrapped but not moved backwards.
    """
    skew = max_age_ns if max_skew_ns is None else max_skew_ns
    age_ns = now_ns - stamp_ns
    if age_ns > max_age_ns or -age_ns > skew:
        return None
    if not (math.isfinite(phase_rad) and math.isfinite(omega_rad_s)):
        return None
    return wrap_phase(phase_rad + omega_rad_s * (max(age_ns, 0) * 1e-9))


def advance_phases(
    phases_rad: NDArray[np.float64],
    stamps_ns: NDArray[np.int64],
    now_ns: int,
    omegas_rad_s: NDArray[np.float64] | float,
    max_age_ns: int,
    *,
    max_skew_ns: int | None = None,
) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
    """Array form of :func:`advance_phase`: ``(advanced phases in [0, 2pi), valid mask)``.

    Invalid (stale, too far ahead or non-finite) entries are NaN in the first array.
    """
    skew = max_age_ns if max_skew_ns is None else max_skew_ns
    phases = np.asarray(phases_rad, dtype=np.float64)
    age_ns = now_ns - np.asarray(stamps_ns, dtype=np.int64)
    omegas = np.broadcast_to(np.asarray(omegas_rad_s, dtype=np.float64), phases.shape)
    valid = (age_ns <= max_age_ns) & (-age_ns <= skew) & np.isfinite(phases) & np.isfinite(omegas)
    advanced = phases + omegas * (np.maximum(age_ns, 0) * 1e-9)
    out = np.mod(advanced, TWO_PI)
    out = np.where(out >= TWO_PI, 0.0, out)
    out = np.where(valid, out, np.nan)
    return out, valid
