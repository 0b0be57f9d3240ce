"""The msgspec SPaT structs (agent/wire/spat_model.py) spell the fields of the pydantic models
they replaced (kept as the oracle in tests/agent/wire/pydantic_spat_oracle.py): the same names,
order, defaults and bounds (behaviour on malformed input: test_codec_oracle.py), and a valid
message round-trips through both."""

from __future__ import annotations

import typing
from typing import Any

import annotated_types as at
import msgspec
import pytest
from hypothesis import given, settings

from agent.wire import spat_model
from tests.agent.wire import pydantic_spat_oracle as old
from tests.agent.wire.message_strategies import spat_messages

_KEYS = {at.Ge: "ge", at.Gt: "gt", at.Le: "le", at.Lt: "lt", at.MinLen: "min_length",
         at.MaxLen: "max_length"}


def _bounds_of_struct(tp: Any) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for arg in (tp, *typing.get_args(tp)):
        if typing.get_origin(arg) is typing.Annotated:
            for meta in typing.get_args(arg)[1:]:
                if isinstance(meta, msgspec.Meta):
                    out.update({k: getattr(meta, k) for k in _KEYS.values()
                                if getattr(meta, k) is not None})
    return out


@pytest.mark.parametrize("name", sorted(old.MODELS))
def test_struct_has_the_old_models_fields_defaults_and_bounds(name: str) -> None:
    model, struct = old.MODELS[name], getattr(spat_model, name)
    assert struct.__struct_fields__ == tuple(model.model_fields), name
    hints = typing.get_type_hints(struct, include_extras=True)
    for f in msgspec.structs.fields(struct):
        info = model.model_fields[f.name]
        want = {_KEYS[type(m)]: getattr(m, _KEYS[type(m)]) for m in info.metadata}
        assert _bounds_of_struct(hints[f.name]) == want, (name, f.name)
        required = f.default is msgspec.NODEFAULT and f.default_factory is msgspec.NODEFAULT
        assert required == info.is_required(), (name, f.name)
        if not required:
            assert f.default == info.default, (name, f.name)


@settings(max_examples=30, deadline=None)
@given(case=spat_messages())
def test_a_message_reads_the_same_in_both(case: tuple[str, spat_model.SpatMessage]) -> None:
    _, msg = case
    text = spat_model.spat_json(msg)
    assert old.SpatMessage.model_validate_json(text, strict=True).model_dump_json().encode() == text
    assert spat_model.decode_spat_json(text) == msg == spat_model.validated(msg)
