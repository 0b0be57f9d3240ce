"""What every msgspec wire message shares beyond its fields: checking on construction.

msgspec checks field types and :class:`msgspec.Meta` bounds when it *decodes*; a constructor
checks nothing. So that a sender cannot build (and publish) a message its receivers would drop,
:meth:`wire.MessageHeader.__post_init__` runs :func:`check_constructed` on construction: it
encodes the new message and decodes it with the same strict decoder a receiver uses (about a
microsecond), raising :class:`wire.InvalidMessageError` (a ``ValueError``) that names the field,
the value and the limit, and then adopts the decoded values (lists become tuples, strings enum
members, numpy scalars Python numbers), as the pydantic models did. While the codec decodes,
:func:`decoding` is true on that thread and the construction check is skipped (the decoder
has just checked the same things).
"""

from __future__ import annotations

import threading
from collections.abc import Iterator
from contextlib import contextmanager
from typing import TYPE_CHECKING, Any

import msgspec

from agent.wire.errors import DropReason, InvalidMessageError
from agent.wire.struct_codec import NestedDecoder, decoder, encoder
from agent.wire.struct_errors import error_of

if TYPE_CHECKING:
    from agent.wire.header import MessageHeader


class _State(threading.local):
    decoding = False
    """True while this thread decodes (construction checks off)."""


STATE = _State()
"""Per-thread codec state; the codec sets ``STATE.decoding`` around a decode."""


def decoding() -> bool:
    """True while this thread decodes."""
    return STATE.decoding


@contextmanager
def decode_mode() -> Iterator[None]:
    """Mark this thread as decoding (construction checks off) for the ``with`` body."""
    before = STATE.decoding
    STATE.decoding = True
    try:
        yield
    finally:
        STATE.decoding = before


def check_constructed(msg: MessageHeader) -> None:
    """Raise :class:`wire.InvalidMessageError` unless ``msg`` would pass a receiver's decode;
    else give its fields the decoded (canonical) values."""
    cls = type(msg)
    try:
        payload = encoder().encode(msg)
    except (TypeError, ValueError, OverflowError) as exc:
        raise InvalidMessageError(
            DropReason.MALFORMED, f"{cls.__name__}: cannot encode: {exc}"
        ) from None
    STATE.decoding = True
    try:
        dec = decoder(cls)
        copy = dec.decode(payload, msg) if isinstance(dec, NestedDecoder) else dec.decode(payload)
    except (msgspec.ValidationError, msgspec.DecodeError) as exc:
        err = error_of(cls, exc, payload, lambda name: getattr(msg, name, None))
        raise InvalidMessageError(err.reason, err.detail) from None
    finally:
        STATE.decoding = False
    for name in cls.__struct_fields__:
        mine: Any = getattr(msg, name)
        theirs: Any = getattr(copy, name)
        if mine.__class__ is not theirs.__class__:
            msgspec.structs.force_setattr(msg, name, theirs)
