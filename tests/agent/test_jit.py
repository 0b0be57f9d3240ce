"""numba's set-up through :mod:`agent.jit`: scipy's BLAS module for Cython loaded alone, the
``scipy.linalg`` package not imported, and BLAS still working in a kernel and in scipy."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
from pathlib import Path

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


def test_numba_set_up_skips_the_scipy_linalg_package_and_blas_still_works(
    tmp_path: Path,
) -> None:
    (tmp_path / "probe_kernel.py").write_text(KERNEL_MODULE)
    env = dict(os.environ)
    env["NUMBA_CACHE_DIR"] = str(tmp_path / "numba-cache")
    env["PYTHONPATH"] = os.pathsep.join(
        [str(tmp_path), str(Path(__file__).resolve().parents[2]),
         *filter(None, [env.get("PYTHONPATH")])]
    )
    out = subprocess.run([sys.executable, "-c", PROBE], capture_output=True, text=True,
                         env=env, cwd=tmp_path, timeout=600)
    assert out.returncode == 0, out.stderr
    seen = dict(line.split(" ", 1) for line in out.stdout.splitlines())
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
