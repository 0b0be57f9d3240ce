"""Which fields of a message class are ids (:data:`~agent.wire.struct_units.Id`) or tuples of
ids, read from the type hints once per class."""

from __future__ import annotations

import types
import typing
from typing import Any

from agent.wire.struct_units import ID_MARK

_ID_FIELDS: dict[type, tuple[tuple[str, ...], tuple[str, ...]]] = {}


def id_fields(cls: type) -> tuple[tuple[str, ...], tuple[str, ...]]:
    """The :data:`~agent.wire.struct_units.Id` fields of a message class (ids or ``None``) and its
    tuple-of-ids fields, from the type hints (found once per class)."""
    found = _ID_FIELDS.get(cls)
    if found is None:
        hints = typing.get_type_hints(cls, include_extras=True)
        names: tuple[str, ...] = cls.__struct_fields__  # type: ignore[attr-defined]
        found = _ID_FIELDS[cls] = (
            tuple(n for n in names if _is_id(hints[n])),
            tuple(n for n in names if _is_id_tuple(hints[n])),
        )
    return found


def _is_id(hint: Any) -> bool:
    if typing.get_origin(hint) is typing.Annotated:
        return ID_MARK in hint.__metadata__
    if typing.get_origin(hint) in (typing.Union, types.UnionType):
        return any(_is_id(arg) for arg in typing.get_args(hint) if arg is not type(None))
    return False


def _is_id_tuple(hint: Any) -> bool:
    if typing.get_origin(hint) is typing.Annotated:
        return _is_id_tuple(typing.get_args(hint)[0])
    if typing.get_origin(hint) in (typing.Union, types.UnionType):
        return any(_is_id_tuple(arg) for arg in typing.get_args(hint))
    if typing.get_origin(hint) is tuple:
        args = typing.get_args(hint)
        return len(args) == 2 and args[1] is Ellipsis and _is_id(args[0])
    return False
