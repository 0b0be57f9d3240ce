"""The network design message: the scenario a run uses, with its content hash.

Key ``kv2x/<network>/design`` (:func:`wire.design_key`), served by the plant as a queryable
(slow-changing data for late joiners, not a stream): every other process of the run (agents,
SPaT broadcaster, aggregator) compares the hash with its own scenario's before its first step
and refuses to run on a mismatch (:mod:`agent.runtime.design_check`). Registered in the default
registry at import.
"""

from __future__ import annotations

from typing import Annotated, Final

import msgspec

from agent.wire.codec import REGISTRY
from agent.wire.header import MessageHeader
from agent.wire.keys import KeyKind

__all__ = ["MAX_DESIGN_BYTES", "DesignMsg"]

MAX_DESIGN_BYTES: Final = 65_536
"""Payload limit of a design message (it carries a whole scenario; decode with
``max_bytes=MAX_DESIGN_BYTES``)."""

Sha256Hex = Annotated[str, msgspec.Meta(pattern=r"^[0-9a-f]{64}\Z")]


class DesignMsg(MessageHeader, frozen=True, kw_only=True):
    """The plant's scenario (plant -> every process, on query)."""

    scenario_sha256: Sha256Hex
    """Hex sha256 of the scenario's canonical JSON (:func:`agent.scenario.model.scenario_sha256`),
    before the plant's vehicle cap and drain are applied."""
    scenario_name: Annotated[str, msgspec.Meta(min_length=1, max_length=100)]
    scenario_json: Annotated[str, msgspec.Meta(min_length=2, max_length=MAX_DESIGN_BYTES - 1024)]
    """The scenario's canonical JSON (:func:`agent.scenario.model.scenario_json`)."""
    vehicles: Annotated[int, msgspec.Meta(ge=1, le=1_000_000)]
    """The plant's vehicle cap (the first N arrivals of the scenario's demand)."""
    drain_s: Annotated[float, msgspec.Meta(ge=0.0, le=86_400.0)]
    """The plant's drain after the last arrival [s]."""


REGISTRY.register(KeyKind.DESIGN, DesignMsg)
