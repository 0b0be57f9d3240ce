"""From a msgspec decode failure to the :class:`wire.WireError` the pydantic codec gave.

Only the failure path runs this (a valid payload never reaches it), so it may re-read the
payload. The reasons follow :class:`wire.DropReason`:

* OUT_OF_RANGE: a number beyond its bound, a non-finite number (a ``NaN``/``Infinity`` token,
  which is not JSON, or a literal that overflows a double) where a float may stand, a tuple too
  long or short;
* UNKNOWN_VERSION: ``schema_version`` is an int other than :data:`wire.SCHEMA_VERSION`
  (whatever else is wrong, as before);
* MALFORMED: everything else (not JSON, truncated, wrong types, unknown or missing fields, a bad
  id or enum value, a string too long or short, inconsistent fields).

msgspec stops at the first failing field (in payload order) where pydantic collected them all:
for a payload with several faults the reason is that of the first (pydantic said OUT_OF_RANGE
only when every fault was a range).
"""

from __future__ import annotations

import json
import math
import re
from collections.abc import Callable
from typing import Any, Final

import msgspec

from agent.wire.errors import DropReason, WireError
from agent.wire.struct_codec import decoder
from agent.wire.struct_ids import id_fields
from agent.wire.struct_state import decode_mode
from agent.wire.struct_units import ID_PATTERN
from agent.wire.units import SCHEMA_VERSION, InvalidIdError, id_problem, validate_id

_AT: Final = re.compile(r"^(?P<msg>.*?) - at `\$(?P<path>[^`]*)`$", re.S)
_BOUND: Final = re.compile(r"^Expected `(?:float|int)` (?P<op>>=|<=|>|<) (?P<lim>\S+)$")
_LENGTH: Final = re.compile(
    r"^Expected `(?P<what>array|str|object)` of length (?P<op>>=|<=) (?P<lim>\d+)$"
)
_UNKNOWN: Final = re.compile(r"^Object contains unknown field `(?P<name>[^`]*)`$")
_MISSING: Final = re.compile(r"^Object missing required field `(?P<name>[^`]*)`$")
_OPS: Final = {
    ">=": "greater than or equal to",
    "<=": "less than or equal to",
    ">": "greater than",
    "<": "less than",
}
_MISSING_VALUE: Final = object()


def _short(value: Any, limit: int = 60) -> str:
    text = repr(value)
    return text if len(text) <= limit else text[: limit - 3] + "..."


def _path(text: str) -> list[str | int]:
    """``.plan_s_m[3]`` -> ``["plan_s_m", 3]``."""
    return [
        int(idx) if idx else name
        for name, idx in re.findall(r"\.([^.\[]+)|\[(\d+)\]", text)
    ]


def _lookup(root: Any, path: list[str | int], *, attrs: bool) -> Any:
    node = root
    for part in path:
        try:
            if attrs and isinstance(part, str) and not isinstance(node, dict):
                node = getattr(node, part)
            else:
                node = node[part]
        except (KeyError, IndexError, TypeError, AttributeError):
            return _MISSING_VALUE
    return node


def _loose(payload: bytes | None) -> Any:
    if payload is None:
        return _MISSING_VALUE
    try:
        return json.loads(payload)  # accepts NaN/Infinity tokens, unlike msgspec
    except (ValueError, RecursionError):
        return _MISSING_VALUE


def _non_finite(node: Any, loc: list[str | int]) -> list[str | int] | None:
    if isinstance(node, float) and not math.isfinite(node):
        return loc
    items = node.items() if isinstance(node, dict) else (
        enumerate(node) if isinstance(node, list) else ()
    )
    for key, child in items:
        found = _non_finite(child, [*loc, key])
        if found is not None:
            return found
    return None


def _version_error(name: str, doc: Any) -> WireError | None:
    if isinstance(doc, dict):
        version = doc.get("schema_version")
        if type(version) is int and version != SCHEMA_VERSION:
            return WireError(
                DropReason.UNKNOWN_VERSION,
                f"{name}: field schema_version={version!r}, supported {SCHEMA_VERSION}",
            )
    return None


def _dotted(path: list[str | int]) -> str:
    return ".".join(str(p) for p in path) or "<payload>"


def _replace_non_finite(node: Any) -> Any:
    if isinstance(node, float) and not math.isfinite(node):
        return _NON_FINITE_STAND_IN
    if isinstance(node, dict):
        return {k: _replace_non_finite(v) for k, v in node.items()}
    if isinstance(node, list):
        return [_replace_non_finite(v) for v in node]
    return node


_NON_FINITE_STAND_IN: Final = 1.0e308
"""A finite float beyond every bound of the wire, standing in for a NaN/Infinity token so that
the strict decoder says what pydantic said of it: out of range where a float may stand, the
wrong type elsewhere."""


def _non_finite_error(model: type, doc: Any, bad: list[str | int]) -> WireError:
    stand_in = msgspec.json.encode(_replace_non_finite(doc))
    try:
        with decode_mode():
            decoder(model).decode(stand_in)
    except (msgspec.ValidationError, msgspec.DecodeError) as exc:
        err = error_of(model, exc, stand_in)
        return WireError(
            err.reason, err.detail.replace(repr(_NON_FINITE_STAND_IN), "nan or inf")
        )
    return WireError(
        DropReason.OUT_OF_RANGE,
        f"{model.__name__}: field {_dotted(bad)}: Input should be a finite number",
    )


def _id_names(model: type) -> frozenset[str]:
    ids, id_tuples = id_fields(model) if hasattr(model, "__struct_fields__") else ((), ())
    return frozenset(ids) | frozenset(id_tuples)


def error_of(
    model: type,
    exc: msgspec.ValidationError | msgspec.DecodeError,
    payload: bytes | None,
    value_of: Callable[[str], Any] | None = None,
) -> WireError:
    """The :class:`WireError` for ``exc`` raised decoding ``payload`` as ``model``.

    ``value_of(field)`` gives a top-level value when checking a constructed message (then the
    values come from the object, not from re-reading ``payload``)."""
    name = model.__name__
    doc = _loose(payload) if value_of is None else _MISSING_VALUE
    version = _version_error(name, doc)
    if version is not None:
        return version
    text = str(exc)
    if not isinstance(exc, msgspec.ValidationError):  # not JSON (or NaN/Infinity tokens)
        bad = _non_finite(doc, []) if doc is not _MISSING_VALUE else None
        if bad is not None:
            return _non_finite_error(model, doc, bad)
        return WireError(DropReason.MALFORMED, f"{name}: payload: {text}")
    if value_of is None and doc is _MISSING_VALUE:  # msgspec checks as it parses: a field
        try:  # may fail before the end of a truncated payload; not JSON comes first
            msgspec.json.decode(payload or b"")
        except msgspec.DecodeError as not_json:
            return WireError(DropReason.MALFORMED, f"{name}: payload: {not_json}")
    if doc is not _MISSING_VALUE and (bad := _non_finite(doc, [])) is not None:
        return _non_finite_error(model, doc, bad)  # a literal beyond a double, e.g. 1e400
    match = _AT.match(text)
    msg, path = (match["msg"], _path(match["path"])) if match else (text, [])
    if value_of is not None and path:
        head = value_of(str(path[0]))
        value = _lookup(head, path[1:], attrs=True) if head is not None else None
    else:
        value = _lookup(doc, path, attrs=False) if path else _MISSING_VALUE
    field = _dotted(path)
    shown = "" if value is _MISSING_VALUE else f"={_short(value)}"

    def err(reason: DropReason, why: str) -> WireError:
        return WireError(reason, f"{name}: field {field}{shown}: {why}")

    if (bound := _BOUND.match(msg)) is not None:
        if isinstance(value, float) and (not math.isfinite(value) or value == _NON_FINITE_STAND_IN):
            return err(DropReason.OUT_OF_RANGE, "Input should be a finite number")
        return err(DropReason.OUT_OF_RANGE, f"Input should be {_OPS[bound['op']]} {bound['lim']}")
    if msg == "Number out of range":
        return err(DropReason.OUT_OF_RANGE, "Input should be a finite number")
    if (length := _LENGTH.match(msg)) is not None:
        most = "at most" if length["op"] == "<=" else "at least"
        if length["what"] == "str":  # pydantic's string_too_long/short were not ranges
            if isinstance(value, str) and path and path[0] in _id_names(model):
                return err(DropReason.MALFORMED, id_problem(value))
            return err(DropReason.MALFORMED, f"should have {most} {length['lim']} characters")
        return err(DropReason.OUT_OF_RANGE, f"should have {most} {length['lim']} items")
    if msg.startswith("Expected `str` matching regex"):
        if isinstance(value, str) and repr(ID_PATTERN)[1:-1] in msg:
            try:
                validate_id(value, "id")
            except InvalidIdError as bad_id:
                return err(DropReason.MALFORMED, str(bad_id))
        return err(DropReason.MALFORMED, msg)
    if msg.startswith("Expected `float`, got `null`") and isinstance(value, float):
        return err(DropReason.OUT_OF_RANGE, "Input should be a finite number")  # NaN built
    if (unknown := _UNKNOWN.match(msg)) is not None:
        return WireError(
            DropReason.MALFORMED,
            f"{name}: field {_dotted([*path, unknown['name']])}: Extra inputs are not permitted",
        )
    if (missing := _MISSING.match(msg)) is not None:
        return WireError(
            DropReason.MALFORMED,
            f"{name}: field {_dotted([*path, missing['name']])}: Field required",
        )
    if not path:
        return WireError(DropReason.MALFORMED, f"{name}: {msg}")
    return err(DropReason.MALFORMED, msg)
