"""The header every wire message carries (:class:`MessageHeader`)."""

from __future__ import annotations

from typing import Literal

from pydantic import BaseModel, ConfigDict

from wire.units import SCHEMA_VERSION, Id, Seq, StampNs


class MessageHeader(BaseModel):
    """Common header of every message."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    schema_version: Literal[1] = SCHEMA_VERSION
    sender_id: Id
    """Id of the sending process (vehicle id for agents)."""
    seq: Seq
    """Per-stream sequence number, 0, 1, 2, ... (see module docstring)."""
    stamp_ns: StampNs
    """Sender's clock when the message was made [ns since the Unix epoch]."""


Message = MessageHeader
"""Base type of every wire message; models registered by other modules derive from it too."""
