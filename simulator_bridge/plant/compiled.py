"""Whether the bridge's compiled kernels are used, and their lazy import.

The kernel modules (:mod:`simulator_bridge.plant.kernels`, :mod:`simulator_bridge.
baseline_kernels`, :mod:`simulator_bridge.evaluation.kernels`) import numba through
:mod:`agent.jit`; they are imported when an object that steps with them is built (a
plant, a controller, a monitor), never at import time, so importing the bridge does not import
numba. Each such object has a ``compiled`` flag (default :data:`AVAILABLE`); False selects its
numpy reference, which gives the same results bit for bit.
"""

from __future__ import annotations

from importlib import import_module
from importlib.util import find_spec
from typing import Any

#: Whether numba is installed (a declared dependency): the kernels are used by default.
AVAILABLE: bool = find_spec("numba") is not None


def kernels(name: str) -> Any:
    """The kernel module ``simulator_bridge.<name>`` (imported, with numba, on first use);
    ``name`` is dotted below the bridge, e.g. ``plant.kernels``."""
    return import_module(f"simulator_bridge.{name}")
