"""The msgspec field types of the wire messages: the bounds of :mod:`agent.wire.units` as
:class:`msgspec.Meta` constraints, checked by the decoder in C (and on construction, see
:mod:`agent.wire.struct_base`).

The bounds are the constants of :mod:`agent.wire.units` (one source); only the spelling differs from
the pydantic types there, which configurations keep using. NaN and inf never pass a bound (a
comparison with NaN is false) and JSON has no token for them (see :mod:`agent.wire.struct_errors`).
"""

from __future__ import annotations

import re
from typing import Annotated, Final

import msgspec

from agent.wire.units import (
    MAX_ABS_ACCEL_MPS2,
    MAX_ABS_JERK_MPS3,
    MAX_ABS_OMEGA_RAD_S,
    MAX_ABS_PHASE_RAD,
    MAX_ABS_S_M,
    MAX_GAP_M,
    MAX_ID_LEN,
    MAX_INT64,
    MAX_SPEED_MPS,
    MAX_T_S,
)

ID_PATTERN: Final = rf"^[^/*$#?\s]{{1,{MAX_ID_LEN}}}\Z"
"""An id (:func:`wire.validate_id`): 1..64 characters, none of ``/ * $ # ?`` or whitespace
(``\\Z``, not ``$``: ``$`` would let a trailing newline through)."""
ID_RE: Final = re.compile(ID_PATTERN)

ID_MARK: Final = object()
"""Marks :data:`Id` fields: :class:`wire.MessageHeader` checks their characters (msgspec ignores
metadata other than :class:`msgspec.Meta`)."""
BAD_ID_CHAR: Final = re.compile(r"[/*$#?\s]")
"""A character no id may hold; one search over all ids of a message (a ``pattern`` per id, run
by Python's ``re`` for each field, cost about 0.26 us an id: most of a decode)."""

Id = Annotated[str, msgspec.Meta(min_length=1, max_length=MAX_ID_LEN), ID_MARK]
"""An id: the length checked by the decoder, the characters by the message (``ID_MARK``)."""
Int64 = Annotated[int, msgspec.Meta(ge=0, le=MAX_INT64)]
"""A non-negative int64 (seq, epoch, stamp_ns, step)."""
Seq = Int64
Epoch = Int64
StampNs = Int64
StepIndex = Int64
PhaseRad = Annotated[float, msgspec.Meta(ge=-MAX_ABS_PHASE_RAD, le=MAX_ABS_PHASE_RAD)]
"""A finite phase [rad]; the message wraps it to [0, 2pi) (``PHASE_FIELDS``)."""
UnwrappedRad = Annotated[float, msgspec.Meta(ge=-MAX_ABS_PHASE_RAD, le=MAX_ABS_PHASE_RAD)]
SpeedMps = Annotated[float, msgspec.Meta(ge=0.0, le=MAX_SPEED_MPS)]
PositionM = Annotated[float, msgspec.Meta(ge=-MAX_ABS_S_M, le=MAX_ABS_S_M)]
AccelMps2 = Annotated[float, msgspec.Meta(ge=-MAX_ABS_ACCEL_MPS2, le=MAX_ABS_ACCEL_MPS2)]
JerkMps3 = Annotated[float, msgspec.Meta(ge=-MAX_ABS_JERK_MPS3, le=MAX_ABS_JERK_MPS3)]
OmegaRadS = Annotated[float, msgspec.Meta(ge=-MAX_ABS_OMEGA_RAD_S, le=MAX_ABS_OMEGA_RAD_S)]
GapM = Annotated[float, msgspec.Meta(ge=0.0, le=MAX_GAP_M)]
TimeS = Annotated[float, msgspec.Meta(ge=0.0, le=MAX_T_S)]
"""Simulation time [s]."""
Unit = Annotated[float, msgspec.Meta(ge=0.0, le=1.0)]
"""A coherence r in [0, 1]."""
Count = Annotated[int, msgspec.Meta(ge=0, le=1_000_000)]
"""A number of vehicles or phases."""
UnitSum = Annotated[float, msgspec.Meta(ge=-1_000_000, le=1_000_000)]
"""A sum of unit-vector components (|.| <= the number of terms)."""
