"""The header every wire message carries (:class:`MessageHeader`), a frozen msgspec Struct."""

from __future__ import annotations

import secrets
from typing import ClassVar, Literal

import msgspec

from wire.struct_base import STATE, check_constructed
from wire.struct_units import Epoch, Id, Seq, StampNs
from wire.units import SCHEMA_VERSION, TWO_PI, wrap_phase


def new_epoch() -> int:
    """A fresh sender epoch: a random 62-bit session id, drawn once per process start (so a
    restarted sender opens new streams; see :class:`wire.ReceiveFilter`)."""
    return secrets.randbits(62)


class MessageHeader(msgspec.Struct, frozen=True, forbid_unknown_fields=True, kw_only=True):
    """Common header of every message.

    Every message is a frozen, keyword-only msgspec Struct that refuses unknown fields; its
    field types carry the bounds (:mod:`wire.struct_units`). Construction checks what a
    receiver's decode checks (:mod:`wire.struct_base`; :class:`wire.InvalidMessageError`), wraps
    the fields named in ``PHASE_FIELDS`` to [0, 2pi) and runs :meth:`_consistent` (the checks
    across fields), which decode runs too.
    """

    PHASE_FIELDS: ClassVar[tuple[str, ...]] = ()
    """Fields wrapped to [0, 2pi) [rad] on construction and decode."""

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

    def __post_init__(self) -> None:
        """Check (on construction only), wrap phases, check consistency (always)."""
        if not STATE.decoding:
            check_constructed(self)
        for name in self.PHASE_FIELDS:
            value = getattr(self, name)
            if value is not None and not 0.0 < value < TWO_PI:  # (-0.0 folds to 0.0)
                msgspec.structs.force_setattr(self, name, wrap_phase(value))
        self._consistent()

    def _consistent(self) -> None:
        """Checks across fields; raise ValueError naming them (override in a message)."""


Message = MessageHeader
"""Base type of every wire message; models registered by other modules derive from it too."""
