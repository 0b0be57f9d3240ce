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


def test_key_for_remembers_keys_and_still_refuses_bad_ids() -> None:
    """``key_for`` gives the key helper's key, the same one again from its memory, per
    network and ids; a bad network id is refused (named) before and after a good one."""
    def phase(vid: str) -> wire.PhaseMsg:
        return wire.PhaseMsg(sender_id=vid, epoch=1, seq=0, stamp_ns=0, vehicle_id=vid,
                             intersection_id="I1", segment_id="S1", phase_rad=1.0,
                             omega_rad_s=0.5, speed_mps=10.0, s_m=-50.0)

    first = wire.key_for("net", phase("7"))
    assert first == wire.phase_key("net", "I1", "7")
    assert wire.key_for("net", phase("7")) is first  # remembered
    assert wire.key_for("other", phase("7")) == wire.phase_key("other", "I1", "7")
    assert wire.key_for("net", phase("8")) == wire.phase_key("net", "I1", "8")
    for bad in ("ne/t", "", 5):
        with pytest.raises(wire.InvalidIdError, match="network id"):
            wire.key_for(bad, phase("7"))  # type: ignore[arg-type]
