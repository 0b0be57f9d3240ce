"""The wire format of kuramoto-v2x: key expressions, message models, encode/decode, receive
filter and latency compensation (pydantic and the standard library only; no zenoh import)."""

from wire.design import MAX_DESIGN_BYTES, DesignMsg  # noqa: E402  (registers the design key)
from wire.protocol import *  # noqa: F403
from wire.protocol import (  # noqa: F401  (names used as ``wire.X`` outside ``__all__``)
    MAX_ABS_ACCEL_MPS2,
    MAX_ABS_JERK_MPS3,
    MAX_ABS_OMEGA_RAD_S,
    MAX_ABS_S_M,
    MAX_GAP_M,
    MAX_INT64,
    MAX_SPEED_MPS,
    PREFIX,
    REGISTRY,
    Id,
    PhaseRad,
)
from wire.protocol import __all__ as _protocol_all

__all__ = [
    *_protocol_all,
    "MAX_DESIGN_BYTES",
    "DesignMsg",
    "MAX_ABS_ACCEL_MPS2",
    "MAX_ABS_JERK_MPS3",
    "MAX_ABS_OMEGA_RAD_S",
    "MAX_ABS_S_M",
    "MAX_GAP_M",
    "MAX_INT64",
    "MAX_SPEED_MPS",
    "PREFIX",
    "REGISTRY",
    "Id",
    "PhaseRad",
]
