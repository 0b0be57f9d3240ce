"""Round trips of every wire message through the msgspec codec (hypothesis, whole ranges)."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from agent import wire
from agent.wire.codec import decode_as
from agent.wire.struct_codec import encoder
from agent.wire.struct_state import STATE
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


@pytest.mark.parametrize("name", sorted(KWARGS))
@settings(max_examples=100, deadline=None)
@given(data=st.data())
def test_encode_gives_the_encoders_bytes_of_the_finished_message(name: str,
                                                                 data: st.DataObject) -> None:
    """``wire.encode`` returns the construction check's bytes for the message constructed
    last (``STATE.encoded``): they are the encoder's bytes of the finished message (phases
    wrapped, values adopted), as are those of any other message."""
    msg = data.draw(messages(name))
    fresh = encoder().encode(msg)
    kept = STATE.encoded
    if kept is not None and kept[0] is msg:
        assert kept[1] == fresh
    assert wire.encode(msg) == fresh


def _phase(vid: str, phase_rad: Any, plan: tuple[float, ...] | None = None) -> wire.PhaseMsg:
    return wire.PhaseMsg(sender_id=vid, epoch=1, seq=0, stamp_ns=0, vehicle_id=vid,
                         intersection_id="I1", segment_id="S1", phase_rad=phase_rad,
                         phase_unwrapped_rad=float(phase_rad), omega_rad_s=0.5,
                         speed_mps=10.0, s_m=-50.0, plan_s_m=plan)


def test_a_hot_path_message_encodes_once() -> None:
    """An agent's phase (unwrapped phase, a plan) and command keep their check's bytes; a
    message whose check adopted a value (a numpy float) is encoded afresh, and so is an earlier
    message once another was constructed; the bytes are the same either way."""
    first = _phase("7", 40.25, (1.0, 2.5, 4.0))
    assert first.phase_rad == wire.wrap_phase(40.25)
    assert STATE.encoded is not None and STATE.encoded[0] is first
    assert wire.encode(first) is STATE.encoded[1]
    assert wire.encode(first) == encoder().encode(first)
    cmd = wire.CmdMsg(sender_id="7", epoch=1, seq=0, stamp_ns=0, vehicle_id="7", step=3,
                      jerk_mps3=0.5, tracker=wire.TrackerPath.QP, phase_next_rad=-1.5)
    assert STATE.encoded is not None and STATE.encoded[0] is cmd
    assert wire.encode(cmd) == encoder().encode(cmd)
    assert wire.encode(first) == encoder().encode(first)  # no longer the one kept
    adopted = _phase("8", np.float64(1.5))
    assert STATE.encoded is None or STATE.encoded[0] is not adopted
    assert type(adopted.phase_rad) is float
    assert wire.encode(adopted) == encoder().encode(adopted)
    with pytest.raises(wire.InvalidMessageError, match="phase_rad"):
        _phase("9", 2.0e6)  # beyond the bound: refused, not wrapped into range
