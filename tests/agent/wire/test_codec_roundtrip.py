"""Round trips of every wire message through the msgspec codec (hypothesis, whole ranges)."""

from __future__ import annotations

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from agent import wire
from agent.wire.codec import decode_as
from tests.agent.wire.message_strategies import HOT_PATH, KWARGS, messages

LIMIT = wire.MAX_DESIGN_BYTES
"""Byte limit for these tests: a full 200-position plan or a scenario exceeds the default."""


@pytest.mark.parametrize("name", sorted(KWARGS))
@settings(max_examples=150, deadline=None)
@given(data=st.data())
def test_roundtrip_on_its_key(name: str, data: st.DataObject) -> None:
    msg = data.draw(messages(name))
    payload = wire.encode(msg)
    key = wire.key_for("net", msg) if type(msg) is not wire.DesignMsg else wire.design_key("net")
    back = wire.decode(key, payload, max_bytes=LIMIT)
    assert type(back) is type(msg)
    assert back == msg
    assert wire.encode(back) == payload  # one encoding per message
    for field in msg.PHASE_FIELDS:
        value = getattr(back, field)
        assert value is None or 0.0 <= value < 2 * math.pi


@pytest.mark.parametrize("name", HOT_PATH)
@settings(max_examples=100, deadline=None)
@given(data=st.data())
def test_construction_keeps_values_exactly(name: str, data: st.DataObject) -> None:
    """Every field reads back what was given (phases wrapped), bit for bit after decode."""
    kwargs = data.draw(KWARGS[name])
    msg = getattr(wire, name)(**kwargs)
    back = decode_as(type(msg), wire.encode(msg), max_bytes=LIMIT)
    for field, given_value in kwargs.items():
        got = getattr(back, field)
        if field in msg.PHASE_FIELDS and given_value is not None:
            assert got == wire.wrap_phase(given_value)
        else:
            assert got == given_value, field
