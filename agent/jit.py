"""Optional numba for the compiled kernels, and the one rule that chooses a kernel by batch size.

A hot operation with a compiled kernel (:mod:`agent.tracker.plan_kernel`,
:mod:`agent.tracker.fallback_kernel`, :mod:`agent.tracker.qp_batch_kernel`,
:mod:`agent.safety.safe_following_kernel`) keeps its numpy form beside it for one reason: the
onboard agent steers one vehicle (a batch of one or two), and importing numba costs it ~0.3 s and
~60 MB of resident memory (llvmlite), more than the whole agent otherwise needs. So every such
operation asks :func:`compiled_for` with its batch size: a fleet (the simulator) runs the kernel,
one vehicle runs numpy and never imports numba. There is no configuration switch between them.

Kernels are compiled lazily and cached on disk (``cache=True``): next to the sources when that
directory is writable (an editable install), else numba's user-wide cache (``~/.cache/numba``,
:mod:`numba.core.caching` ``UserWideCacheLocator``), so an installed package caches too;
``NUMBA_CACHE_DIR`` overrides both. Importing this module does not import numba.

numba is imported by :func:`numba_module`, which first loads scipy's BLAS module for Cython
alone (:func:`_load_scipy_cython_blas`): numba's set-up checks for BLAS with ``import
scipy.linalg.cython_blas``, which would otherwise import the whole ``scipy.linalg`` package
first (~0.17 s of CPU: its array-API layer clones numpy, loading ``numpy.f2py``,
``numpy.testing`` and ``unittest``), none of which numba uses.
"""

from __future__ import annotations

import sys
from importlib.util import find_spec
from types import ModuleType
from typing import Any

#: Whether numba is installed (the compiled forms can be used); found without importing it.
AVAILABLE: bool = find_spec("numba") is not None

#: Largest batch run by the numpy forms: the onboard agent's own vehicle and one more (its
#: controller's batch), which must not import numba; a larger batch is a fleet.
ONBOARD_MAX_N = 2


def compiled_for(n_vehicles: int) -> bool:
    """Whether a batch of ``n_vehicles`` runs the compiled kernels: a fleet (more than
    :data:`ONBOARD_MAX_N`) where numba is installed; one vehicle runs numpy."""
    return AVAILABLE and n_vehicles > ONBOARD_MAX_N


#: scipy's BLAS for Cython: the module numba's set-up imports to check for BLAS (and, where a
#: kernel calls BLAS, takes the functions' addresses from).
SCIPY_CYTHON_BLAS = "scipy.linalg.cython_blas"


def _load_scipy_cython_blas() -> None:
    """Load :data:`SCIPY_CYTHON_BLAS` by itself, without its package ``scipy.linalg``, and
    register it under its name in ``sys.modules`` (where ``import scipy.linalg.cython_blas``
    finds it, as numba's ``numba.np.linalg.ensure_blas`` and Cython's imports of its functions
    do). The module is the same either way: a compiled extension that only exports BLAS's
    addresses (``__pyx_capi__``) and imports nothing from its package; a later ``import
    scipy.linalg`` imports the package as usual and uses this module (one difference: the
    package then lacks the attribute ``cython_blas``; ``import scipy.linalg.cython_blas`` and
    ``from scipy.linalg import cython_blas`` give the module, and nothing here reads the
    attribute). Nothing is done where
    ``scipy.linalg`` is loaded already or the module is not a compiled extension of scipy's
    layout (then numba's own import runs, as before)."""
    if SCIPY_CYTHON_BLAS in sys.modules or "scipy.linalg" in sys.modules:
        return
    from importlib.machinery import ExtensionFileLoader, PathFinder
    from importlib.util import module_from_spec
    from os.path import join

    scipy_spec = find_spec("scipy")
    if scipy_spec is None or not scipy_spec.submodule_search_locations:
        return
    where = [join(p, "linalg") for p in scipy_spec.submodule_search_locations]
    spec = PathFinder.find_spec(SCIPY_CYTHON_BLAS, where)
    if spec is None or not isinstance(spec.loader, ExtensionFileLoader):
        return
    module = module_from_spec(spec)
    sys.modules[SCIPY_CYTHON_BLAS] = module
    try:
        spec.loader.exec_module(module)
    except BaseException:
        del sys.modules[SCIPY_CYTHON_BLAS]
        raise


def numba_module() -> ModuleType:
    """numba, imported (the first time) after :func:`_load_scipy_cython_blas`."""
    if "numba" not in sys.modules:
        _load_scipy_cython_blas()
    import numba

    return numba


def jit(fn: Any) -> Any:
    """numba's ``njit`` (lazy: compiled, or loaded from the cache, on the first call); ``fn``
    itself where numba is absent. Imports numba: call it only from a kernel module, itself
    imported only on a compiled path."""
    if not AVAILABLE:  # pragma: no cover - exercised only where numba is absent
        return fn
    return numba_module().njit(cache=True, nogil=True)(fn)


def jit_inline(fn: Any) -> Any:
    """A part of a kernel: inlined into its caller in numba's IR (``inline="always"``), so the
    kernel is compiled as one function; splitting a kernel into separately compiled parts
    costs compile time (about 0.1-0.3 s of CPU a part). Only for a part called from one place:
    each call site is inlined and typed again, so a part called from three places compiles
    slower inlined (measured cold, the fallback roll-out with its law inlined at its 3 calls
    0.7 -> 2.3 s, the jerk filter with its margin inlined at 3 calls 0.4 -> 0.9 s; the QP
    set-up with its three one-call parts inlined 1.7 -> 1.4 s). Called from Python it compiles
    (and caches) a function of its own."""
    if not AVAILABLE:  # pragma: no cover - exercised only where numba is absent
        return fn
    return numba_module().njit(cache=True, nogil=True, inline="always")(fn)
