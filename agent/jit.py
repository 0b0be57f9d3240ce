"""Optional numba for the compiled kernels (:mod:`agent.coordination.phase_kernel`,
:mod:`agent.tracker.fallback_kernel`).

Imported only by those kernels, themselves imported only when a compiled path is taken, so the
rest of ``core`` never imports numba.
"""

from __future__ import annotations

from typing import Any

try:  # numba is a declared dependency; without it the callers use their numpy forms
    import numba as _numba
except ImportError:  # pragma: no cover - exercised only where numba is absent
    _numba = None  # type: ignore[assignment]

#: Whether numba is installed (the compiled forms can be used).
AVAILABLE = _numba is not None


def jit(fn: Any) -> Any:
    """numba's ``njit`` (lazy: compiled, or loaded from the cache, on the first call); ``fn``
    itself where numba is absent."""
    return fn if _numba is None else _numba.njit(cache=True, nogil=True)(fn)
