"""What every msgspec wire message shares beyond its fields: checking on construction.

msgspec checks field types and :class:`msgspec.Meta` bounds when it *decodes*; a constructor
checks nothing. So that a sender cannot build (and publish) a message its receivers would drop,
:meth:`wire.MessageHeader.__post_init__` runs :func:`check_constructed` on construction: it
encodes the new message and decodes it with the same strict decoder a receiver uses (about a
microsecond), raising :class:`wire.InvalidMessageError` (a ``ValueError``) that names the field,
the value and the limit, and then adopts the decoded values (lists become tuples, strings enum
members, numpy scalars Python numbers), as the pydantic models did. While the codec decodes,
:func:`decoding` is true on that thread and the construction check is skipped (the decoder
has just checked the same things). The encoding checked is kept for :func:`wire.encode` of the
same message (``STATE.encoded``: the message encodes once).
"""

from __future__ import annotations

from typing import Any

import msgspec

from agent.wire.errors import DropReason, InvalidMessageError
from agent.wire.struct_codec import decoder, encoder
from agent.wire.struct_errors import error_of
from agent.wire.struct_state import STATE


def check_constructed(msg: Any) -> bytes | None:
    # ``msg``: a :class:`agent.wire.header.MessageHeader` (not imported: it imports this module)
    """Raise :class:`wire.InvalidMessageError` unless ``msg`` would pass a receiver's decode;
    else give its fields the decoded (canonical) values. Returns the encoding checked if it is
    the message's (no value adopted), else None."""
    cls = type(msg)
    try:
        payload = encoder().encode(msg)
    except (TypeError, ValueError, OverflowError) as exc:
        raise InvalidMessageError(
            DropReason.MALFORMED, f"{cls.__name__}: cannot encode: {exc}"
        ) from None
    STATE.decoding = True
    try:
        copy = decoder(cls).decode(payload)
    except (msgspec.ValidationError, msgspec.DecodeError) as exc:
        err = error_of(cls, exc, payload, lambda name: getattr(msg, name, None))
        raise InvalidMessageError(err.reason, err.detail) from None
    finally:
        STATE.decoding = False
    exact = True
    for name in cls.__struct_fields__:
        mine: Any = getattr(msg, name)
        theirs: Any = getattr(copy, name)
        if mine.__class__ is not theirs.__class__:
            msgspec.structs.force_setattr(msg, name, theirs)
            exact = False
    return payload if exact else None
