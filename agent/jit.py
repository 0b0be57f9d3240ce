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

numba checks a cached kernel against its own source file only (its modification time and size),
so a kernel that calls a kernel of another module (``baseline_accel`` calling
``plant.kernels.gipps_speed_1``) would load its stale machine code, the old callee inlined, after
only the callee's file changed. The kernels compiled here are therefore cached with a source stamp
that also covers the files of every kernel they call, directly or through others
(:func:`_install_dependency_stamps`, :func:`callee_files`).

numba is imported by :func:`numba_module`, which first loads scipy's BLAS module for Cython
alone (:func:`_load_scipy_cython_blas`): numba's set-up checks for BLAS with ``import
scipy.linalg.cython_blas``, which would otherwise import the whole ``scipy.linalg`` package
first (~0.17 s of CPU: its array-API layer clones numpy, loading ``numpy.f2py``,
``numpy.testing`` and ``unittest``), none of which numba uses.
"""

from __future__ import annotations

import inspect
import os
import sys
import weakref
from importlib.util import find_spec
from types import CodeType, ModuleType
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
    """numba, imported (the first time) after :func:`_load_scipy_cython_blas`, with the
    dependency stamps of :func:`_install_dependency_stamps`."""
    if "numba" not in sys.modules:
        _load_scipy_cython_blas()
    import numba

    _install_dependency_stamps(numba)
    return numba


#: The Python functions compiled by :func:`jit` and :func:`jit_inline` (whose on-disk cache
#: entries carry the dependency stamps).
_OURS: weakref.WeakSet[Any] = weakref.WeakSet()


#: Modules a kernel names that hold no kernels of ours (not searched for callees).
_NO_KERNELS = frozenset({"math", "cmath", "numpy", "numba", "scipy"})


def _code_names(code: CodeType) -> set[str]:
    """The global names a function's code (and the code nested in it) refers to."""
    names = set(code.co_names)
    for const in code.co_consts:
        if isinstance(const, CodeType):
            names |= _code_names(const)
    return names


def callee_files(py_func: Any) -> list[str]:
    """The source files of the compiled functions (numba dispatchers) that ``py_func`` calls,
    directly or through other compiled functions, as a global name or an attribute of a module
    it names (``kernels.gipps_speed_1``), other than ``py_func``'s own file; sorted."""
    own = os.path.abspath(inspect.getfile(py_func))
    files: set[str] = set()
    seen: set[int] = set()
    stack = [py_func]
    while stack:
        fn = stack.pop()
        if id(fn) in seen:
            continue
        seen.add(id(fn))
        names = _code_names(fn.__code__)
        glb = getattr(fn, "__globals__", {})
        for name in names:
            value = glb.get(name)
            cands = [value]
            if isinstance(value, ModuleType):
                if value.__name__.partition(".")[0] in _NO_KERNELS:
                    continue
                cands = [getattr(value, n, None) for n in names]
            for cand in cands:
                callee = getattr(cand, "py_func", None)  # a numba dispatcher's Python function
                if callee is None or not callable(callee):
                    continue
                try:
                    files.add(os.path.abspath(inspect.getfile(callee)))
                except TypeError:  # pragma: no cover - a builtin: no file
                    continue
                stack.append(callee)
    files.discard(own)
    return sorted(files)


def _file_stamp(path: str) -> tuple[str, float, int]:
    """A file's name, modification time and size (numba's own stamp, plus the name); a file
    that is gone stamps as ``(path, -1, -1)``."""
    try:
        st = os.stat(path)
    except OSError:
        return path, -1.0, -1
    return path, st.st_mtime, st.st_size


def _install_dependency_stamps(numba: ModuleType) -> None:
    """Put a cache locator in front of numba's (once per process) that, for the functions of
    :data:`_OURS` which call compiled functions of other files, wraps the locator numba would
    pick and extends its source stamp with the stamps of those files (:func:`callee_files`).
    A change of a callee's file then changes the stamp, numba finds its index stale and
    compiles again. Functions without such callees keep numba's own stamp (their cache stays
    valid), and every other function numba caches is left to numba's locators."""
    caching = numba.core.caching
    impl = getattr(caching, "CacheImpl", None) or caching._CacheImpl  # _CacheImpl in older numba
    if any(getattr(c, "_kv2x_dependency_stamps", False) for c in impl._locator_classes):
        return
    base = caching._CacheLocator

    class DependencyStampedLocator(base):  # type: ignore[misc, valid-type]
        """numba's locator for the function, its source stamp extended by its callees'."""

        _kv2x_dependency_stamps = True

        def __init__(self, inner: Any, deps: list[str]) -> None:
            self._inner = inner
            self._deps = deps

        def ensure_cache_path(self) -> None:
            self._inner.ensure_cache_path()

        def get_cache_path(self) -> str:
            return str(self._inner.get_cache_path())

        def get_source_stamp(self) -> Any:
            return (self._inner.get_source_stamp(), tuple(_file_stamp(f) for f in self._deps))

        def get_disambiguator(self) -> str:
            return str(self._inner.get_disambiguator())

        @classmethod
        def from_function(cls, py_func: Any, py_file: str) -> Any:
            if py_func not in _OURS:
                return None
            deps = callee_files(py_func)
            if not deps:
                return None  # numba's own locator and stamp
            for other in impl._locator_classes:
                if other is cls:
                    continue
                inner = other.from_function(py_func, py_file)
                if inner is not None:
                    return cls(inner, deps)
            return None

    impl._locator_classes.insert(0, DependencyStampedLocator)


def jit(fn: Any) -> Any:
    """numba's ``njit`` (lazy: compiled, or loaded from the cache, on the first call); ``fn``
    itself where numba is absent. Imports numba: call it only from a kernel module, itself
    imported only on a compiled path."""
    if not AVAILABLE:  # pragma: no cover - exercised only where numba is absent
        return fn
    numba = numba_module()
    _OURS.add(fn)
    return numba.njit(cache=True, nogil=True)(fn)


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
    numba = numba_module()
    _OURS.add(fn)
    return numba.njit(cache=True, nogil=True, inline="always")(fn)
