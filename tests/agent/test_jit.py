"""numba's set-up through :mod:`agent.jit`: scipy's BLAS module for Cython loaded alone, the
``scipy.linalg`` package not imported, and BLAS still working in a kernel and in scipy."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

KERNEL_MODULE = textwrap.dedent(
    """
    import numpy as np

    from agent.jit import jit


    @jit
    def gram(a):
        return np.dot(a, a.T)  # BLAS (dgemm) through numba
    """
)

PROBE = textwrap.dedent(
    """
    import sys

    import numpy as np

    import probe_kernel

    a = np.arange(12.0).reshape(3, 4) / 7.0
    got = probe_kernel.gram(a)
    blas = sys.modules["scipy.linalg.cython_blas"]
    print("package_loaded", "scipy.linalg" in sys.modules)
    print("f2py_loaded", "numpy.f2py" in sys.modules)
    print("kernel_equal", bool(np.array_equal(got, a @ a.T)))
    import scipy.linalg
    from scipy.linalg import cython_blas

    print("same_module", cython_blas is blas)
    print("scipy_blas_equal",
          bool(np.array_equal(scipy.linalg.blas.dgemm(1.0, a, a.T), a @ a.T)))
    """
)


def _run_in(tmp_path: Path, code: str) -> str:
    """The stdout of ``python -c code`` in ``tmp_path`` (its modules importable, numba's cache
    there too, so runs of one test share it and tests do not), which must exit 0."""
    env = dict(os.environ)
    env["NUMBA_CACHE_DIR"] = str(tmp_path / "numba-cache")
    env["PYTHONPATH"] = os.pathsep.join(
        [str(tmp_path), str(Path(__file__).resolve().parents[2]),
         *filter(None, [env.get("PYTHONPATH")])]
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         env=env, cwd=tmp_path, timeout=600)
    assert out.returncode == 0, out.stderr
    return out.stdout


def test_numba_set_up_skips_the_scipy_linalg_package_and_blas_still_works(
    tmp_path: Path,
) -> None:
    (tmp_path / "probe_kernel.py").write_text(KERNEL_MODULE)
    seen = dict(line.split(" ", 1) for line in _run_in(tmp_path, PROBE).splitlines())
    assert seen == {
        "package_loaded": "False",  # numba's BLAS check did not import the package
        "f2py_loaded": "False",  # (what the package's array-API layer loads)
        "kernel_equal": "True",  # the kernel's np.dot ran scipy's BLAS
        "same_module": "True",  # the package, imported later, uses the module loaded
        "scipy_blas_equal": "True",
    }


def test_numba_module_leaves_a_loaded_scipy_linalg_alone() -> None:
    code = textwrap.dedent(
        """
        import sys
        import scipy.linalg
        before = sys.modules.get("scipy.linalg.cython_blas")
        import agent.jit
        agent.jit.numba_module()
        import scipy.linalg.cython_blas as blas
        print(before is None or blas is before, "numba" in sys.modules)
        """
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=600)
    assert out.returncode == 0, out.stderr
    assert out.stdout.split() == ["True", "True"]


CALLEE_V1 = textwrap.dedent(
    """
    from agent.jit import jit


    @jit
    def bump(x):
        return x + 1.0
    """
)
CALLEE_V2 = CALLEE_V1.replace("x + 1.0", "x + 100.0")
CALLER = textwrap.dedent(
    """
    import dep_callee
    from dep_callee import bump

    from agent.jit import jit, jit_inline


    @jit
    def via_name(x):
        return 2.0 * bump(x)


    @jit
    def via_module(x):
        return 3.0 * dep_callee.bump(x)


    @jit_inline
    def _part(x):
        return bump(x)


    @jit
    def via_inlined_part(x):
        return 4.0 * _part(x)
    """
)
DEP_PROBE = textwrap.dedent(
    """
    import dep_caller
    for f in (dep_caller.via_name, dep_caller.via_module, dep_caller.via_inlined_part):
        print(f.py_func.__name__, f(1.0), len(f.stats.cache_hits))
    """
)


def _run_dep_probe(tmp_path: Path) -> dict[str, tuple[float, int]]:
    rows = (line.split() for line in _run_in(tmp_path, DEP_PROBE).splitlines())
    return {name: (float(val), int(hits)) for name, val, hits in rows}


def test_cached_kernel_is_recompiled_when_only_a_callee_file_changes(tmp_path: Path) -> None:
    """numba stamps a cache entry with its own file only; agent.jit adds the callees' files, so
    a kernel calling a kernel of another module (by name, as a module attribute, or through an
    inlined part) runs the new callee after only the callee's file changed, and a second run
    with nothing changed loads every kernel from the cache."""
    callee = tmp_path / "dep_callee.py"
    callee.write_text(CALLEE_V1)
    (tmp_path / "dep_caller.py").write_text(CALLER)
    first = _run_dep_probe(tmp_path)
    assert first == {"via_name": (4.0, 0), "via_module": (6.0, 0), "via_inlined_part": (8.0, 0)}
    again = _run_dep_probe(tmp_path)  # nothing changed: every kernel from the cache
    assert again == {"via_name": (4.0, 1), "via_module": (6.0, 1), "via_inlined_part": (8.0, 1)}
    callee.write_text(CALLEE_V2)
    st = callee.stat()
    os.utime(callee, ns=(st.st_atime_ns, st.st_mtime_ns + 2_000_000_000))  # a later stamp
    changed = _run_dep_probe(tmp_path)
    assert changed == {
        "via_name": (202.0, 0), "via_module": (303.0, 0), "via_inlined_part": (404.0, 0)
    }


def test_callee_files_follows_callees_across_files_transitively(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A kernel's dependency files: those of the kernels it calls and, through them, theirs
    (not its own file, not numpy's or math's)."""
    from agent import jit as agent_jit

    (tmp_path / "chain_c.py").write_text(
        "import math\nfrom agent.jit import jit\n\n@jit\ndef base(x):\n    return math.sqrt(x)\n"
    )
    (tmp_path / "chain_b.py").write_text(
        "from chain_c import base\nfrom agent.jit import jit\n\n"
        "@jit\ndef helper(x):\n    return x\n\n"
        "@jit\ndef mid(x):\n    return base(x) + helper(x)\n"
    )
    (tmp_path / "chain_a.py").write_text(
        "import numpy as np\nimport chain_b\nfrom agent.jit import jit\n\n"
        "@jit\ndef top(x):\n    return np.abs(chain_b.mid(x))\n"
    )
    monkeypatch.syspath_prepend(str(tmp_path))
    import chain_a
    import chain_b
    import chain_c

    b, c = str(tmp_path / "chain_b.py"), str(tmp_path / "chain_c.py")
    assert agent_jit.callee_files(chain_a.top.py_func) == sorted([b, c])
    assert agent_jit.callee_files(chain_b.mid.py_func) == [c]  # helper: its own file
    assert agent_jit.callee_files(chain_c.base.py_func) == []
