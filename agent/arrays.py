"""The numpy array aliases every package uses in its signatures (declared once, here).

Beside :mod:`agent.jit` below every agent subpackage; imports numpy only.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]
"""An array of float64 (the unit is in the name that holds it)."""
IntArray = NDArray[np.int64]
"""An array of int64 (ids, indices, counts)."""
BoolArray = NDArray[np.bool_]
"""An array of booleans (masks)."""
