"""The slot family of the wire (agent/wire/slot_msgs.py): round trips on their keys over the
whole ranges (hypothesis), the key layout and bindings, and refusals that name the field, the
value and the limit, on construction and on decode alike."""

from __future__ import annotations

import json
from typing import Any

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from agent import wire
from agent.wire.slot_msgs import (
    MAX_ABS_SLOT,
    MAX_CLOCK_S,
    MAX_INDEX,
    MAX_SLOT_HOPS,
    MAX_SLOT_STEP,
    MAX_SLOT_WINDOW,
)
from tests.agent.wire.message_strategies import bounded, header, i64, ids

NET = "net"
slots = st.integers(-MAX_ABS_SLOT, MAX_ABS_SLOT)
clock = bounded(MAX_CLOCK_S, 0.0)


@st.composite
def hop_lists(draw: st.DrawFn) -> tuple[wire.SlotHopWire, ...]:
    n = draw(st.integers(1, MAX_SLOT_HOPS))
    nodes = draw(st.lists(st.integers(0, MAX_INDEX), min_size=n, max_size=n, unique=True))
    hops = []
    for i, node in enumerate(nodes):
        lo = draw(st.integers(1 if i else 0, MAX_SLOT_STEP))
        hi = draw(st.integers(lo, MAX_SLOT_STEP))
        hops.append(wire.SlotHopWire(node=node, movement=draw(st.integers(-1, MAX_INDEX)),
                                     lane=draw(st.integers(0, MAX_INDEX)),
                                     min_step_slots=lo, max_step_slots=hi))
    return tuple(hops)


def _ids(draw: st.DrawFn, manager_sends: bool) -> dict[str, Any]:
    vid, mid = draw(ids), draw(ids)
    return dict(header(draw, mid if manager_sends else vid), vehicle_id=vid, manager_id=mid)


@st.composite
def requests(draw: st.DrawFn) -> wire.SlotRequestMsg:
    first = draw(st.integers(-MAX_ABS_SLOT, MAX_ABS_SLOT - MAX_SLOT_WINDOW))
    return wire.SlotRequestMsg(
        **_ids(draw, False), request_id=draw(i64), hops=draw(hop_lists()), earliest_slot=first,
        latest_slot=first + draw(st.integers(0, MAX_SLOT_WINDOW)), t_s=draw(clock),
        lane_key=draw(bounded(1e12)), lane_key_is_slot=draw(st.booleans()),
        first_conflict_sep_slots=draw(st.one_of(st.none(), st.integers(1, 1000))))


@st.composite
def grants(draw: st.DrawFn) -> wire.SlotGrantMsg:
    hops = draw(hop_lists())
    out = [draw(st.integers(-MAX_ABS_SLOT, 0))]
    for hop in hops[1:]:
        out.append(out[-1] + draw(st.integers(hop.min_step_slots, hop.max_step_slots)))
    # (the last slot stays below 32 * MAX_SLOT_STEP, far inside the range)
    issued = draw(clock)
    return wire.SlotGrantMsg(
        **_ids(draw, True), request_id=draw(i64), grant_id=draw(st.integers(1, 2**63 - 1)),
        hops=hops, slots=tuple(out), issued_s=issued,
        expires_s=draw(bounded(MAX_CLOCK_S, issued)), confirmed=draw(st.booleans()))


@st.composite
def others(draw: st.DrawFn) -> wire.Message:
    which = draw(st.sampled_from(["deny", "confirm", "release", "revoke"]))
    gid = draw(st.integers(1, 2**63 - 1))
    if which == "deny":
        return wire.SlotDenyMsg(**_ids(draw, True), request_id=draw(i64),
                                reason=draw(st.sampled_from(list(wire.SlotDenyReason))),
                                detail=draw(st.text(max_size=240)), t_s=draw(clock))
    if which == "revoke":
        return wire.SlotRevokeMsg(**_ids(draw, True), grant_id=gid,
                                  reason=draw(st.sampled_from(list(wire.SlotRevokeReason))),
                                  t_s=draw(clock))
    model = wire.SlotConfirmMsg if which == "confirm" else wire.SlotReleaseMsg
    return model(**_ids(draw, False), grant_id=gid, t_s=draw(clock))


@settings(max_examples=150, deadline=None)
@given(st.one_of(requests(), grants(), others()))
def test_roundtrip_on_its_key(msg: wire.Message) -> None:
    key = wire.key_for(NET, msg)
    parsed = wire.parse_key(key)
    assert parsed.kind in wire.SLOT_KINDS
    assert parsed.ids == {"manager": msg.manager_id,  # type: ignore[attr-defined]
                          "vehicle": msg.vehicle_id}  # type: ignore[attr-defined]
    payload = wire.encode(msg)
    # every valid message fits the default payload limit (32 hops of 7-digit indices too)
    assert len(payload) <= wire.MAX_PAYLOAD_BYTES
    assert wire.decode(key, payload) == msg


def test_the_largest_request_and_grant_fit_the_payload_limit() -> None:
    hops = tuple(wire.SlotHopWire(node=MAX_INDEX - i, movement=MAX_INDEX, lane=MAX_INDEX,
                                  min_step_slots=MAX_SLOT_STEP, max_step_slots=MAX_SLOT_STEP)
                 for i in range(MAX_SLOT_HOPS))
    big, top = "x" * wire.MAX_ID_LEN, 2**63 - 1
    head: dict[str, Any] = dict(sender_id=big, epoch=top, seq=top, stamp_ns=top, vehicle_id=big,
                manager_id=big, request_id=top, hops=hops)
    req = wire.SlotRequestMsg(
        **head, earliest_slot=-MAX_ABS_SLOT, latest_slot=-MAX_ABS_SLOT + MAX_SLOT_WINDOW,
        t_s=MAX_CLOCK_S / 3, lane_key=-1.0e12 / 3, lane_key_is_slot=True,
        first_conflict_sep_slots=1000)
    grant = wire.SlotGrantMsg(
        **head, grant_id=top, slots=tuple(-MAX_ABS_SLOT + i * MAX_SLOT_STEP
                                          for i in range(MAX_SLOT_HOPS)),
        issued_s=MAX_CLOCK_S / 3, expires_s=MAX_CLOCK_S / 3, confirmed=True)
    for msg in (req, grant):
        assert len(wire.encode(msg)) <= wire.MAX_PAYLOAD_BYTES, type(msg).__name__


def test_key_layout_and_subscriptions() -> None:
    assert wire.slot_key(NET, "slot_grant", "m1", "v7") == "kv2x/net/slot_grant/m1/v7"
    assert (wire.slot_manager_subscription(NET, wire.KeyKind.SLOT_REQUEST, "m1")
            == "kv2x/net/slot_request/m1/*")
    assert (wire.slot_vehicle_subscription(NET, wire.KeyKind.SLOT_REVOKE, "v7")
            == "kv2x/net/slot_revoke/*/v7")
    with pytest.raises(ValueError, match="not a slot kind"):
        wire.slot_key(NET, "phase", "m1", "v7")
    with pytest.raises(wire.InvalidIdError, match="manager id"):
        wire.slot_key(NET, "slot_grant", "m/1", "v7")
    assert set(wire.SLOT_TO_MANAGER) | set(wire.SLOT_TO_AGENT) == wire.SLOT_KINDS


HOP0 = wire.SlotHopWire(node=0, movement=0, lane=0)
HOP1 = wire.SlotHopWire(node=1, movement=1, lane=1, min_step_slots=10, max_step_slots=20)
GRANT: dict[str, Any] = dict(
    sender_id="m1", epoch=1, seq=0, stamp_ns=0, vehicle_id="v", manager_id="m1", request_id=1,
    grant_id=3, hops=(HOP0, HOP1), slots=(4, 14), issued_s=0.0, expires_s=1.0)


@pytest.mark.parametrize(("change", "text"), [
    ({"slots": (4, 40)}, "slots[1] - slots[0]=36: must be in [10, 20]"),
    ({"slots": (4,)}, "slots has 1 items, hops 2"),
    ({"expires_s": -1.0}, "expires_s=-1.0: Input should be greater than or equal to 0"),
    ({"issued_s": 5.0}, "expires_s=1.0: must be >= issued_s=5.0"),
    ({"grant_id": 0}, "grant_id=0: Input should be greater than or equal to 1"),
    ({"slots": (4, 2 * MAX_ABS_SLOT)}, "less than or equal to 1000000000"),
    ({"issued_s": float("inf")}, "issued_s"),
])
def test_bad_grant_is_refused_on_construction_and_on_decode(change: dict[str, Any],
                                                            text: str) -> None:
    with pytest.raises(wire.InvalidMessageError) as built:
        wire.SlotGrantMsg(**{**GRANT, **change})
    assert text in str(built.value)
    good = wire.SlotGrantMsg(**GRANT)
    doc = json.loads(wire.encode(good))
    doc.update({k: list(v) if isinstance(v, tuple) else v for k, v in change.items()})
    with pytest.raises(wire.WireError) as decoded:
        wire.decode(wire.key_for(NET, good), json.dumps(doc).encode())
    assert decoded.value.reason is built.value.reason
    assert text.split(":")[0].split("=")[0] in decoded.value.detail


def test_grant_from_another_sender_than_the_manager_is_spoofed() -> None:
    good = wire.SlotGrantMsg(**GRANT)
    doc = json.loads(wire.encode(good))
    doc["sender_id"] = "v"  # the vehicle forging its own grant
    with pytest.raises(wire.WireError, match="spoofed: field sender_id='v' differs from manager"):
        wire.decode(wire.key_for(NET, good), json.dumps(doc).encode())


def test_a_grant_may_pass_a_node_twice_but_not_twice_running() -> None:
    """A route of four right turns round a block passes its first segment again (the plant's
    wave-slot grants name segments): the grant is valid and round-trips; a hop on the node of
    the hop before it is refused, by name, on construction and on decode."""
    hop2 = wire.SlotHopWire(node=0, movement=2, lane=0, min_step_slots=10, max_step_slots=20)
    loop = wire.SlotGrantMsg(**{**GRANT, "hops": (HOP0, HOP1, hop2), "slots": (4, 14, 24)})
    assert wire.decode(wire.key_for(NET, loop), wire.encode(loop)) == loop
    again = wire.SlotHopWire(node=1, movement=2, lane=1, min_step_slots=10, max_step_slots=20)
    with pytest.raises(wire.InvalidMessageError, match=r"hops\[2\] repeats the node of hops\[1\]"):
        wire.SlotGrantMsg(**{**GRANT, "hops": (HOP0, HOP1, again), "slots": (4, 14, 24)})
