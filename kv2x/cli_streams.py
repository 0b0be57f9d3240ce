"""Standard streams of the ``kv2x`` commands: machine-readable output stays alone on stdout."""

from __future__ import annotations

import os
import sys
from collections.abc import Iterator
from contextlib import contextmanager


@contextmanager
def stdout_to_stderr() -> Iterator[None]:
    """Send everything written to standard output while the block runs to standard error,
    at the file-descriptor level (fd 1 onto fd 2), so that also a C library's log (HiGHS's MIP
    log from :func:`scipy.optimize.milp`) cannot get in front of a ``--json`` document.

    Python's ``sys.stdout`` is flushed before and after; fd 1 is restored when the block ends.
    Where stdout has no file descriptor (an embedding that replaced it), only ``sys.stdout``
    is redirected."""
    sys.stdout.flush()
    try:
        saved = os.dup(1)
    except OSError:
        saved = -1
    real_stdout = sys.stdout
    sys.stdout = sys.stderr
    try:
        if saved >= 0:
            sys.stderr.flush()
            os.dup2(2, 1)
        yield
    finally:
        sys.stdout = real_stdout
        if saved >= 0:
            sys.stderr.flush()
            os.dup2(saved, 1)
            os.close(saved)
