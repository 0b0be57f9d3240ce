"""The header every wire message carries (:class:`MessageHeader`), a frozen msgspec Struct."""

from __future__ import annotations

import operator
import os
from collections.abc import Callable
from typing import Any, ClassVar, Literal

import msgspec

from agent.wire.struct_base import check_constructed
from agent.wire.struct_ids import id_fields
from agent.wire.struct_state import STATE
from agent.wire.struct_units import BAD_ID_CHAR, Epoch, Id, Seq, StampNs
from agent.wire.units import (
    MAX_ABS_PHASE_RAD,
    SCHEMA_VERSION,
    TWO_PI,
    InvalidIdError,
    id_problem,
    wrap_phase,
)


def new_epoch() -> int:
    """A fresh sender epoch: a random 62-bit session id, drawn once per process start (so a
    restarted sender opens new streams; see :class:`wire.ReceiveFilter`). From ``os.urandom``,
    as ``secrets.randbits`` draws it, without importing ``secrets`` (its ``hmac`` maps
    OpenSSL's libcrypto: about 4 MB resident in every agent process)."""
    return int.from_bytes(os.urandom(8), "big") >> 2


class MessageHeader(msgspec.Struct, frozen=True, forbid_unknown_fields=True, kw_only=True):
    """Common header of every message.

    Every message is a frozen, keyword-only msgspec Struct that refuses unknown fields; its
    field types carry the bounds (:mod:`agent.wire.struct_units`). Construction checks what a
    receiver's decode checks (:mod:`agent.wire.struct_base`; :class:`wire.InvalidMessageError`),
    wraps the fields named in ``PHASE_FIELDS`` to [0, 2pi) and runs :meth:`_consistent` (the checks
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
        """Check (on construction only), wrap phases, check consistency (always).

        On construction the finite ``float`` phases are wrapped before the check, so that the
        check's encoding is the message's: :func:`wire.encode` of this message then returns it
        (``STATE.encoded``) instead of encoding again, unless the check adopted a value or a
        phase was wrapped after it."""
        payload = None
        if not STATE.decoding:
            for name in self.PHASE_FIELDS:
                value = getattr(self, name)
                if (value.__class__ is float and not 0.0 < value < TWO_PI
                        and abs(value) <= MAX_ABS_PHASE_RAD):  # else refused by the check
                    msgspec.structs.force_setattr(self, name, wrap_phase(value))
            payload = check_constructed(self)
        for name in self.PHASE_FIELDS:
            value = getattr(self, name)
            if value is not None and not 0.0 < value < TWO_PI:  # (-0.0 folds to 0.0)
                msgspec.structs.force_setattr(self, name, wrap_phase(value))
                payload = None
        get_ids, id_tuples = _id_getter(type(self))
        text = "".join(filter(None, get_ids(self)))
        for name in id_tuples:
            text += "".join(getattr(self, name) or ())
        if BAD_ID_CHAR.search(text) is not None:
            _refuse_id(self, *id_fields(type(self)))
        self._consistent()
        if payload is not None:
            STATE.encoded = (self, payload)

    def _consistent(self) -> None:
        """Checks across fields; raise ValueError naming them (override in a message)."""


def _refuse_id(msg: MessageHeader, ids: tuple[str, ...], id_tuples: tuple[str, ...]) -> None:
    for name in ids:
        value = getattr(msg, name)
        if value is not None and BAD_ID_CHAR.search(value):
            raise InvalidIdError(f"field {name}={value!r}: {id_problem(value)}")
    for name in id_tuples:
        for i, value in enumerate(getattr(msg, name) or ()):
            if BAD_ID_CHAR.search(value):
                raise InvalidIdError(f"field {name}.{i}={value!r}: {id_problem(value)}")


_ID_GETTERS: dict[type, tuple[Callable[[Any], tuple[str | None, ...]], tuple[str, ...]]] = {}


def _id_getter(cls: type) -> tuple[Callable[[Any], tuple[str | None, ...]], tuple[str, ...]]:
    found = _ID_GETTERS.get(cls)
    if found is None:
        ids, id_tuples = id_fields(cls)
        get = operator.attrgetter(*ids, *ids[:1])  # one name more: always a tuple
        found = _ID_GETTERS[cls] = (get, id_tuples)
    return found


Message = MessageHeader
"""Base type of every wire message; models registered by other modules derive from it too."""
