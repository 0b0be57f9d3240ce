"""TEST ORACLE: the pydantic wire models and JSON codec that ``wire`` used before msgspec.

The decode path of ``agent/wire/codec.py`` as it was (as of main 01ffcb3, pydantic in strict
JSON mode and its error classification) and pydantic twins of the ``wire`` messages, kept only
so that tests can check that the msgspec codec refuses and accepts exactly what this one did
(``tests/agent/wire/test_codec_oracle.py``) and ``bench/bench_codec.py`` can time both. Not
imported by any production module. ``decode`` here takes the model instead of a key (the key
checks are shared code in :mod:`agent.wire.codec` and are not what this oracle is for).

A twin's fields (names, order, defaults, bounds) are read from its ``wire`` struct and spelled
as the old models spelled them (:func:`_old_type`), and its checks across fields are the
struct's own ``_consistent`` (run as a pydantic ``model_validator``, as the old models ran the
same rules): a field and a rule are written once, on the wire model. What this oracle checks is
the codec: strict parsing, bounds, error classification, truncation and size (the rules across
fields are tested by example in ``tests/agent/wire/test_consistency_rules.py``). Which pydantic
error types count as range errors is :data:`PYDANTIC_RANGE_ERRORS`; the nested SPaT is the old
pydantic model of :mod:`tests.agent.wire.pydantic_spat_oracle`.
"""

# ruff: noqa: D101, D102, D105, D107, E501
from __future__ import annotations

import functools
import operator
import types
import typing
from typing import Annotated, Any, Final

import msgspec
import pydantic
from pydantic import (
    AfterValidator,
    BaseModel,
    ConfigDict,
    Field,
    StringConstraints,
    model_validator,
)

from agent import wire
from agent.wire.errors import DropReason, WireError
from agent.wire.spat_model import SpatMessage as SpatStruct
from agent.wire.struct_units import ID_MARK
from agent.wire.units import MAX_PAYLOAD_BYTES, SCHEMA_VERSION, validate_id, wrap_phase
from tests.agent.wire.pydantic_spat_oracle import SpatMessage as OldSpatMessage

PYDANTIC_RANGE_ERRORS: Final = frozenset({
    "finite_number", "greater_than", "greater_than_equal", "less_than", "less_than_equal",
    "too_long", "too_short",
})
"""The pydantic error types that made a refusal OUT_OF_RANGE (any other one: MALFORMED)."""


def _id_field(value: str) -> str:
    return validate_id(value, "id")


Id = Annotated[str, AfterValidator(_id_field)]
"""The old pydantic id type (``agent.wire.units.Id`` before msgspec)."""


# --- the twins: fields and checks across fields from the wire structs, pydantic spelling
def _old_type(tp: Any, phase: bool = False) -> Any:
    """The pydantic spelling of a wire field type, as the old models wrote it: an id is
    :data:`agent.wire.units.Id` (its characters and length checked by one validator), a float
    bound is finite, a phase is wrapped to [0, 2pi) on validation, a pattern's ``\\Z`` is
    pydantic's (rust-regex) ``$``."""
    origin, args = typing.get_origin(tp), typing.get_args(tp)
    if origin is Annotated:
        base, *extras = args
        if ID_MARK in extras:
            return Id
        metas: list[Any] = []
        for meta in extras:
            if isinstance(meta, msgspec.Meta):
                bounds = {k: getattr(meta, k) for k in _META_BOUNDS if getattr(meta, k) is not None}
                if "pattern" in bounds:
                    metas.append(StringConstraints(pattern=bounds.pop("pattern").replace("\\Z", "$")))
                if base is float:
                    bounds["allow_inf_nan"] = False
                metas.append(Field(**bounds))
        if phase:
            metas.append(AfterValidator(wrap_phase))
        return Annotated[(_old_type(base), *metas)] if metas else _old_type(base)
    if origin in (types.UnionType, typing.Union):
        return functools.reduce(operator.or_, (_old_type(a, phase) for a in args))
    if origin is tuple:
        return tuple[_old_type(args[0]), ...]  # type: ignore[misc]
    if tp is SpatStruct:  # the nested SPaT: the old pydantic model
        return OldSpatMessage
    return tp


_META_BOUNDS: Final = ("ge", "le", "gt", "lt", "min_length", "max_length", "pattern")


def _fields_of(struct: Any, base: type[BaseModel] | None) -> dict[str, Any]:
    """``create_model`` fields of ``struct`` beyond those of ``base``, in declaration order."""
    hints = typing.get_type_hints(struct, include_extras=True)
    phase = set(struct.PHASE_FIELDS)
    out: dict[str, Any] = {}
    for f in msgspec.structs.fields(struct):
        if base is not None and f.name in base.model_fields:
            continue
        default = ... if f.default is msgspec.NODEFAULT else f.default
        out[f.name] = (_old_type(hints[f.name], f.name in phase), default)
    return out


def _model(struct: Any, base: type[BaseModel] | None = None) -> Any:
    """The pydantic twin of the wire struct ``struct``: its fields, frozen, unknown fields
    refused, on ``base``; after validation it runs the struct's own checks across fields
    (``_consistent``, a ``ValueError`` there is pydantic's ``value_error``: MALFORMED)."""

    def consistent(self: Any) -> Any:
        struct._consistent(self)
        return self

    make: Any = pydantic.create_model  # (its overloads do not take a computed base)
    return make(
        struct.__name__,
        __config__=None if base else ConfigDict(frozen=True, extra="forbid"),
        __base__=base,
        __validators__={"_consistent": model_validator(mode="after")(consistent)},
        **_fields_of(struct, base),
    )


MessageHeader: Final = _model(wire.MessageHeader)
"""Base of every twin (the header fields)."""


def old_kwargs(kwargs: dict[str, Any]) -> dict[str, Any]:
    """``kwargs`` of a wire message with each msgspec struct value (the nested SPaT) as the old
    pydantic model."""
    return {k: OldSpatMessage.model_validate(msgspec.to_builtins(v))
            if isinstance(v, msgspec.Struct) else v for k, v in kwargs.items()}


def encode(msg: BaseModel) -> bytes:
    """Compact JSON bytes of ``msg`` (UTF-8, no whitespace)."""
    return msg.model_dump_json().encode("utf-8")


def _short(value: Any, limit: int = 60) -> str:
    text = repr(value)
    return text if len(text) <= limit else text[: limit - 3] + "..."


def _classify(model: type[BaseModel], exc: pydantic.ValidationError) -> WireError:
    errors = exc.errors(include_url=False)
    parts = []
    for err in errors[:3]:
        loc = ".".join(str(p) for p in err["loc"]) or "<payload>"
        if err["type"] == "json_invalid":
            parts.append(f"payload: {err['msg']}")
        else:
            parts.append(f"field {loc}={_short(err.get('input'))}: {err['msg']}")
    more = f" (+{len(errors) - 3} more)" if len(errors) > 3 else ""
    detail = f"{model.__name__}: " + "; ".join(parts) + more
    for err in errors:
        if err["loc"] == ("schema_version",) and type(err.get("input")) is int:
            return WireError(
                DropReason.UNKNOWN_VERSION,
                f"{model.__name__}: field schema_version={err.get('input')!r}, "
                f"supported {SCHEMA_VERSION}",
            )
    if all(err["type"] in PYDANTIC_RANGE_ERRORS for err in errors):
        return WireError(DropReason.OUT_OF_RANGE, detail)
    return WireError(DropReason.MALFORMED, detail)


def decode(model: Any, payload: bytes, max_bytes: int = MAX_PAYLOAD_BYTES) -> Any:
    """Validate ``payload`` as ``model`` exactly as ``wire.decode`` did before msgspec (size
    checked first; no key checks); raises :class:`WireError` with ``errors``, the number of
    faults pydantic found (0: oversized)."""
    size = len(payload)
    if size > max_bytes:
        err = WireError(DropReason.OVERSIZED, f"payload is {size} bytes, limit {max_bytes}")
        err.errors = 0  # type: ignore[attr-defined]
        raise err
    try:
        return model.model_validate_json(bytes(payload), strict=True)
    except pydantic.ValidationError as exc:
        err = _classify(model, exc)
        err.errors = exc.error_count()  # type: ignore[attr-defined]
        raise err from None


MODELS: Final[dict[str, Any]] = {
    name: _model(getattr(wire, name), MessageHeader)
    for name in ("PhaseMsg", "StateMsg", "CmdMsg", "AggregateMsg", "SpatWireMsg", "ProxyMsg",
                 "MisbehaviourReport", "DesignMsg")
}
"""Oracle model by the name of its ``wire`` counterpart."""
