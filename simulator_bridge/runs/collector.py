"""The cyclic garbage collector paused while a run sets itself up.

Start-up creates long-lived objects by the hundred thousand and no garbage: the project's
modules, pydantic's and numpy's (~40k objects), then numba's first import and its target's set-up
when the first plant loads its kernels (~85k more). With the collector on, each 700 allocations
start a collection and every tenth of those a wider one, ~350 collections in all, two of them
full, about 0.1 s of CPU before the first step. :func:`collector_paused` holds them off and
moves what was made into the oldest generation; the collector resumes as it was found.

At the interpreter's exit the same objects would be traversed again by the shutdown's
collections (~0.1-0.15 s after a run): :func:`freeze_at_exit` moves them all into the
collector's permanent generation first.
"""

from __future__ import annotations

import atexit
import gc
from collections.abc import Iterator
from contextlib import contextmanager


@contextmanager
def collector_paused() -> Iterator[None]:
    """The cyclic garbage collector disabled inside, restored to its state on leaving (also on
    an exception); reference counting frees objects as always. On leaving, every object is put
    in the oldest generation (:func:`gc.freeze` then :func:`gc.unfreeze`, which returns the
    frozen objects to the oldest generation) unless some are frozen already (they stay so): the
    young collections that would carry the new objects there, traversing them all on the way,
    are skipped; a full collection still examines them."""
    was = gc.isenabled()
    gc.disable()
    try:
        yield
    finally:
        if gc.get_freeze_count() == 0:  # (not thawing someone else's frozen objects)
            gc.freeze()
            gc.unfreeze()
        if was:
            gc.enable()


def freeze_at_exit() -> None:
    """At the interpreter's exit, before it tears the modules down, :func:`gc.freeze` every
    object (a process's last step: reference counting still frees them, only cycles alive at
    exit stay, as the process ends). For a command's process; registered by every call (the
    freeze itself is cheap), the first registered running last."""
    atexit.register(gc.freeze)
