"""The SPaT family: the signal phase and timing of one intersection (:class:`SpatWireMsg`).

Registered in :data:`wire.REGISTRY` at import (:mod:`agent.wire.codec`), so any decoder reads SPaT
without importing the broadcaster (:mod:`infrastructure.spat.node`)."""

from __future__ import annotations

from pydantic import Field

from agent.wire.header import MessageHeader
from agent.wire.spat_model import SpatMessage
from agent.wire.units import Id, PhaseRad


class SpatWireMsg(MessageHeader):
    """SPaT of one intersection on ``kv2x/<net>/spat/<intersection>``.

    ``spat`` holds exactly that intersection (J2735-style
    :class:`~infrastructure.spat.signals.SpatMessage`); the
    other fields are diagnostics of the mean field it was derived from."""

    intersection_id: Id
    failsafe: bool
    """True when ``spat`` is the flashing-red failsafe."""
    coherence_r: float = Field(allow_inf_nan=False, ge=0.0, le=1.0)
    """Network coherence r used (0 when no phase is valid)."""
    mean_phase_rad: PhaseRad
    """Network mean phase Psi at ``stamp_ns``, wrapped to [0, 2pi) [rad]."""
    n_phases: int = Field(ge=0, le=1_000_000)
    """Vehicles whose phases formed the mean field."""
    spat: SpatMessage
