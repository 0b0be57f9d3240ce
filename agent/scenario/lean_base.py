"""The base of the msgspec twins of the scenario models (:mod:`agent.scenario.lean`, generated)
and their strict decoding, without pydantic.

An onboard agent process receives its scenario resolved (validated by the pydantic models of
:mod:`agent.scenario.model` in the launcher) as canonical JSON and decodes it with
:func:`decode_lean`: unknown fields are refused, every field's type and bounds are checked by
msgspec (``strict``: no string or boolean for a number), every float must be finite, and each
part's rule across fields is the same function its pydantic model runs
(:data:`agent.scenario.rules.RULES`). A refusal is a :class:`LeanScenarioError` naming the
field (dotted path), the value and the limit.
"""

from __future__ import annotations

import math
import re
from typing import Any, TypeVar

import msgspec

from agent.scenario.json_object import decode_json_object
from agent.scenario.rules import check_rule

__all__ = ["LeanScenarioError", "LeanSpec", "decode_lean"]


class LeanScenarioError(ValueError):
    """A resolved scenario payload is refused; ``field`` names the dotted path (``""``: the
    document)."""

    def __init__(self, field: str, message: str) -> None:
        self.field = field
        super().__init__(f"invalid scenario payload: {field}: {message}" if field
                         else f"invalid scenario payload: {message}")


class LeanSpec(msgspec.Struct, frozen=True, forbid_unknown_fields=True, kw_only=True):
    """Base of every twin: frozen, unknown fields refused; on decode, floats finite and the
    part's rule across fields (:data:`agent.scenario.rules.RULES`) checked."""

    def __post_init__(self) -> None:
        """Finite floats (in dict values too), then the rule across fields."""
        for name in self.__struct_fields__:
            value = getattr(self, name)
            values = value.values() if isinstance(value, dict) else (value,)
            for v in values:
                if isinstance(v, float) and not math.isfinite(v):
                    raise ValueError(f"{name} = {v!r}: not a finite number")
        check_rule(self)


S = TypeVar("S", bound=msgspec.Struct)
_PATH = re.compile(r" - at `\$\.?([^`]*)`$")
_UNKNOWN = re.compile(r"Object contains unknown field `([^`]+)`")


def _value_at(doc: Any, path: str) -> Any:
    """The value of ``doc`` at the dotted ``path`` (``...`` if there is none)."""
    for part in path.split(".") if path else ():
        if not isinstance(doc, dict) or part not in doc:
            return ...
        doc = doc[part]
    return doc


def decode_lean(data: bytes | str, tp: type[S]) -> S:
    """Decode JSON ``data`` as ``tp`` (strict); :class:`LeanScenarioError` naming the field, its
    value and the limit."""
    doc = decode_json_object(data, LeanScenarioError)
    try:
        return msgspec.convert(doc, tp, strict=True)
    except msgspec.ValidationError as exc:
        text = str(exc)
        m = _PATH.search(text)
        path = m.group(1) if m else ""
        detail = text[: m.start()] if m else text
        unknown = _UNKNOWN.search(detail)
        if unknown is not None:
            field = f"{path}.{unknown.group(1)}" if path else unknown.group(1)
            raise LeanScenarioError(field, f"unknown field (no field of {tp.__name__})") from None
        value = _value_at(doc, path)
        if value is ... or isinstance(value, dict):  # a rule across the fields of a part
            raise LeanScenarioError(path, detail) from None
        raise LeanScenarioError(path, f"{value!r} refused: {detail}") from None
