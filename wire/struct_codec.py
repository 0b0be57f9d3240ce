"""The msgspec JSON encoder and the strict per-model decoders behind :func:`wire.encode` and
:func:`wire.decode`.

Encoding: compact JSON (UTF-8, no whitespace, fields in declaration order, header first),
byte-compatible in content with the pydantic codec it replaced, so a capture stays readable and
old and new processes understand each other. Measured against MessagePack with the same structs
by ``bench/bench_codec.py``; see the choice recorded there.

A field typed with a pydantic model (SPaT's :class:`core.spat.SpatMessage`, a domain model of
``core``) is encoded with its ``model_dump(mode="json")`` and validated on decode by pydantic
in strict JSON mode, as before; the reason of a failure there is kept by
:func:`nested_reason`.
"""

from __future__ import annotations

import threading
from typing import Any, Final

import msgspec
import numpy as np
import pydantic

from wire.errors import DropReason

_LOCAL = threading.local()
_RANGE_TYPES: Final = frozenset(
    {
        "finite_number",
        "greater_than",
        "greater_than_equal",
        "less_than",
        "less_than_equal",
        "too_long",
        "too_short",
    }
)


def _enc_hook(obj: Any) -> Any:
    if isinstance(obj, pydantic.BaseModel):
        return obj.model_dump(mode="json")
    if isinstance(obj, np.generic):
        return obj.item()
    raise NotImplementedError(f"cannot encode {type(obj).__name__} {obj!r}")


class NestedModelError(ValueError):
    """A pydantic-typed field failed; ``reason`` as the pydantic codec classified it."""

    def __init__(self, reason: DropReason, detail: str) -> None:
        super().__init__(detail)
        self.reason = reason


def _dec_hook(tp: Any, obj: Any) -> Any:
    if isinstance(tp, type) and issubclass(tp, pydantic.BaseModel):
        try:
            return tp.model_validate_json(msgspec.json.encode(obj), strict=True)
        except pydantic.ValidationError as exc:
            errors = exc.errors(include_url=False)
            reason = (
                DropReason.OUT_OF_RANGE
                if all(e["type"] in _RANGE_TYPES for e in errors)
                else DropReason.MALFORMED
            )
            first = errors[0]
            loc = ".".join(str(p) for p in first["loc"]) or "<value>"
            _LOCAL.nested = reason
            raise NestedModelError(
                reason, f"{tp.__name__}.{loc}={first.get('input')!r}: {first['msg']}"
            ) from None
    raise NotImplementedError(f"cannot decode {tp!r}")


def nested_reason() -> DropReason | None:
    """The reason of the last pydantic-typed field failure on this thread (then cleared)."""
    reason: DropReason | None = getattr(_LOCAL, "nested", None)
    _LOCAL.nested = None
    return reason


_ENCODER: Final = msgspec.json.Encoder(enc_hook=_enc_hook)
_DECODERS: dict[type, msgspec.json.Decoder[Any]] = {}


def encoder() -> msgspec.json.Encoder:
    """The one JSON encoder of wire messages."""
    return _ENCODER


def decoder(model: type) -> msgspec.json.Decoder[Any]:
    """The strict JSON decoder of ``model`` (built once per model)."""
    dec = _DECODERS.get(model)
    if dec is None:
        dec = _DECODERS[model] = msgspec.json.Decoder(model, dec_hook=_dec_hook)
    return dec
