"""The msgspec JSON encoder and the strict per-model decoders behind :func:`wire.encode` and
:func:`wire.decode`.

Encoding: compact JSON (UTF-8, no whitespace, fields in declaration order, header first),
byte-compatible in content with the pydantic codec it replaced, so a capture stays readable and
old and new processes understand each other. Measured against MessagePack with the same structs
by ``bench/bench_codec.py``; see the choice recorded there.

A field typed with a pydantic model (SPaT's :class:`agent.wire.spat_model.SpatMessage`, a
domain model of
``core``) is encoded with its ``model_dump_json()`` and validated on decode by pydantic in
strict JSON mode on the raw bytes of the value, as before (:class:`NestedDecoder`); the reason
of a failure there is kept by :func:`nested_reason`.
"""

from __future__ import annotations

import threading
import typing
from typing import Any, Final

import msgspec
import numpy as np
import pydantic

from agent.wire.errors import DropReason

_LOCAL = threading.local()
PYDANTIC_RANGE_ERRORS: Final = frozenset(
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
"""The pydantic error types that make a refusal OUT_OF_RANGE (any other one: MALFORMED)."""


def _enc_hook(obj: Any) -> Any:
    if isinstance(obj, pydantic.BaseModel):
        return msgspec.Raw(obj.model_dump_json().encode())
    if isinstance(obj, np.generic):
        return obj.item()
    raise NotImplementedError(f"cannot encode {type(obj).__name__} {obj!r}")


class NestedModelError(ValueError):
    """A pydantic-typed field failed; ``reason`` as the pydantic codec classified it."""

    def __init__(self, reason: DropReason, detail: str) -> None:
        super().__init__(detail)
        self.reason = reason


def _validate_nested(tp: type[pydantic.BaseModel], raw: bytes | msgspec.Raw) -> Any:
    try:
        return tp.model_validate_json(bytes(raw), strict=True)
    except pydantic.ValidationError as exc:
        errors = exc.errors(include_url=False)
        reason = (
            DropReason.OUT_OF_RANGE
            if all(e["type"] in PYDANTIC_RANGE_ERRORS for e in errors)
            else DropReason.MALFORMED
        )
        first = errors[0]
        loc = ".".join(str(p) for p in first["loc"]) or "<value>"
        _LOCAL.nested = reason
        raise NestedModelError(
            reason, f"{tp.__name__}.{loc}={first.get('input')!r}: {first['msg']}"
        ) from None


def nested_reason() -> DropReason | None:
    """The reason of the last pydantic-typed field failure on this thread (then cleared)."""
    reason: DropReason | None = getattr(_LOCAL, "nested", None)
    _LOCAL.nested = None
    return reason


class NestedDecoder:
    """Decoder of a model with pydantic-typed fields: the fields of the model are checked by a
    twin struct whose pydantic fields are :class:`msgspec.Raw` (the bytes of the value), each
    of which pydantic then validates (strict JSON) once, without a second parse."""

    def __init__(self, model: type, nested: dict[str, type[pydantic.BaseModel]]) -> None:
        hints = typing.get_type_hints(model, include_extras=True)
        fields = []
        for name in _fields(model):
            default = _default_of(model, name)
            tp = msgspec.Raw if name in nested else hints[name]
            fields.append((name, tp) if default is msgspec.NODEFAULT else (name, tp, default))
        self.model = model
        self.nested = nested
        self.twin = msgspec.defstruct(
            f"{model.__name__}Wire", fields, kw_only=True, forbid_unknown_fields=True
        )
        self._dec = msgspec.json.Decoder(self.twin)

    def decode(self, payload: bytes | bytearray | memoryview, reuse: Any = None) -> Any:
        """Decode and validate; with ``reuse`` (a message being constructed) its pydantic
        values, already validated models of the declared types, stand for themselves."""
        twin = self._dec.decode(payload)
        values = {name: getattr(twin, name) for name in _fields(self.model)}
        for name, tp in self.nested.items():
            mine = getattr(reuse, name, None) if reuse is not None else None
            if type(mine) is tp:
                values[name] = mine
            else:
                try:
                    values[name] = _validate_nested(tp, values[name])
                except NestedModelError as exc:
                    raise msgspec.ValidationError(f"{exc} - at `$.{name}`") from None
        try:
            return self.model(**values)
        except (ValueError, TypeError) as exc:
            raise msgspec.ValidationError(str(exc)) from None


def _fields(model: type) -> tuple[str, ...]:
    names: tuple[str, ...] = model.__struct_fields__  # type: ignore[attr-defined]
    return names


def _default_of(model: type, name: str) -> Any:
    info = {f.name: f for f in msgspec.structs.fields(model)}[name]
    if info.default is not msgspec.NODEFAULT:
        return info.default
    if info.default_factory is not msgspec.NODEFAULT:
        return msgspec.field(default_factory=info.default_factory)
    return msgspec.NODEFAULT


def _nested_fields(model: type) -> dict[str, type[pydantic.BaseModel]]:
    hints = typing.get_type_hints(model)
    return {
        name: tp
        for name, tp in hints.items()
        if name in _fields(model)
        and isinstance(tp, type)
        and issubclass(tp, pydantic.BaseModel)
    }


_ENCODER: Final = msgspec.json.Encoder(enc_hook=_enc_hook)
_DECODERS: dict[type, Any] = {}


def encoder() -> msgspec.json.Encoder:
    """The one JSON encoder of wire messages."""
    return _ENCODER


def decoder(model: type) -> Any:
    """The strict JSON decoder of ``model`` (built once per model): a
    :class:`msgspec.json.Decoder`, or a :class:`NestedDecoder` for a model with pydantic
    fields; both have ``decode(payload)``."""
    dec = _DECODERS.get(model)
    if dec is None:
        nested = _nested_fields(model)
        dec = _DECODERS[model] = (
            NestedDecoder(model, nested) if nested else msgspec.json.Decoder(model)
        )
    return dec
