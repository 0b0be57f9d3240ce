"""The header every wire message carries (:class:`MessageHeader`)."""

from __future__ import annotations

import secrets
from typing import Literal

from pydantic import BaseModel, ConfigDict

from agent.wire.units import SCHEMA_VERSION, Epoch, Id, Seq, StampNs


def new_epoch() -> int:
    """A fresh sender epoch: a random 62-bit session id, drawn once per process start (so a
    restarted sender opens new streams; see :class:`wire.ReceiveFilter`)."""
    return secrets.randbits(62)


class MessageHeader(BaseModel):
    """Common header of every message."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    schema_version: Literal[2] = SCHEMA_VERSION
    sender_id: Id
    """Id of the sending process (vehicle id for agents)."""
    epoch: Epoch
    """Sender's session id (:func:`new_epoch`, new on every process start); a stream is
    ``(kind, sender_id, subject, epoch)``."""
    seq: Seq
    """Per-stream sequence number, 0, 1, 2, ... (see module docstring)."""
    stamp_ns: StampNs
    """Sender's clock when the message was made [ns since the Unix epoch]."""


Message = MessageHeader
"""Base type of every wire message; models registered by other modules derive from it too."""
