"""The SPaT family: the signal phase and timing of one intersection (:class:`SpatWireMsg`).

Registered in :data:`wire.REGISTRY` at import (:mod:`agent.wire.codec`), so any decoder reads SPaT
without importing the broadcaster (:mod:`infrastructure.spat.node`)."""

from __future__ import annotations

from typing import ClassVar

from agent.wire.header import MessageHeader
from agent.wire.spat_model import SpatMessage
from agent.wire.struct_units import Count, Id, PhaseRad, Unit


class SpatWireMsg(MessageHeader, frozen=True, kw_only=True):
    """SPaT of one intersection on ``kv2x/<net>/spat/<intersection>``.

    ``spat`` holds exactly that intersection (J2735-style
    :class:`~agent.wire.spat_model.SpatMessage`); the
    other fields are diagnostics of the mean field it was derived from. ``spat`` is a pydantic
    model of ``core``: encoded from its JSON dump, validated by pydantic (strict) on decode."""

    PHASE_FIELDS: ClassVar[tuple[str, ...]] = ("mean_phase_rad",)

    intersection_id: Id
    failsafe: bool
    """True when ``spat`` is the flashing-red failsafe."""
    coherence_r: Unit
    """Network coherence r used (0 when no phase is valid)."""
    mean_phase_rad: PhaseRad
    """Network mean phase Psi at ``stamp_ns``, wrapped to [0, 2pi) [rad]."""
    n_phases: Count
    """Vehicles whose phases formed the mean field."""
    spat: SpatMessage
