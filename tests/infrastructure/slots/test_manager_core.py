"""The slot manager's pure core (infrastructure/slots/manager_core.py) over encoded messages:
schedules computed by hand on the geometry of test_wave_slots.py (a slot is 1 s; 10 slots from
node 0 to node 1 at the design speed; movements 1 and 2 cross at node 1 and need one slot
between them), the grant lifecycle, idempotent repeats and refused hostile input."""

from __future__ import annotations

import json
import random

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from agent import wire
from tests.infrastructure.slots.slot_helpers import (
    ALL_NODES,
    H_ROUTE,
    MANAGER,
    NET,
    V_ROUTE,
    Agent,
    manager,
    only,
    send,
)


def test_grants_the_hand_computed_schedule_and_never_one_slot_twice() -> None:
    core = manager()
    a, b, c = Agent("a"), Agent("b"), Agent("c")
    ga = only(send(core, a.request(H_ROUTE, 4, 0.0)), wire.SlotGrantMsg)
    assert ga.slots == (4, 14, 20) and not ga.confirmed and ga.expires_s == 1.0
    # b crosses at node 1 and wants slot 14, held by the conflicting movement 1: 15.
    gb = only(send(core, b.request(V_ROUTE, 14, 0.1)), wire.SlotGrantMsg)
    assert gb.slots == (15, 21)
    # c follows a; it would reach node 1 at 15 (held by the crossing flow): it slows to 16.
    gc = only(send(core, c.request(H_ROUTE, 5, 0.2)), wire.SlotGrantMsg)
    assert gc.slots == (5, 16, 22)
    assert len({ga.grant_id, gb.grant_id, gc.grant_id}) == 3
    for g in (ga, gb, gc):
        assert g.sender_id == MANAGER and g.manager_id == MANAGER
    assert core.scheduler.holders(1, 14) == [(1, 1)]


def test_confirmed_grant_is_held_until_released_and_the_slot_is_given_again() -> None:
    core = manager(ttl_s=0.5)
    a, b = Agent("a"), Agent("b")
    ga = only(send(core, a.request(V_ROUTE, 14, 0.0)), wire.SlotGrantMsg)
    held = only(send(core, a.confirm(ga.grant_id, 0.1)), wire.SlotGrantMsg)
    assert held.confirmed and held.grant_id == ga.grant_id and held.slots == (14, 20)
    # long after the TTL: still held (confirmed), so b's follower request is pushed to 15
    gb = only(send(core, b.request(V_ROUTE, 14, 3.0, key=3.0)), wire.SlotGrantMsg)
    assert gb.slots == (15, 21)
    only(send(core, b.release(gb.grant_id, 3.1)), wire.SlotRevokeMsg)
    ack = only(send(core, a.release(ga.grant_id, 3.2)), wire.SlotRevokeMsg)
    assert ack.reason is wire.SlotRevokeReason.RELEASED and ack.grant_id == ga.grant_id
    assert core.grant_of("a") is None and core.scheduler.holders(1, 14) == []
    c = Agent("c")
    gc = only(send(core, c.request(V_ROUTE, 14, 3.3)), wire.SlotGrantMsg)
    assert gc.slots == (14, 20)  # a's freed slot


def test_tentative_grant_expires_and_frees_its_slots() -> None:
    core = manager(ttl_s=0.5)
    a, b = Agent("a"), Agent("b")
    ga = only(send(core, a.request(H_ROUTE, 4, 0.0)), wire.SlotGrantMsg)
    assert ga.expires_s == 0.5
    # b's request at t = 0.6 comes with the clock past a's expiry: a's grant ends first
    out = send(core, b.request(V_ROUTE, 14, 0.6))
    assert [type(m) for m in out] == [wire.SlotRevokeMsg, wire.SlotGrantMsg]
    rev, gb = out
    assert isinstance(rev, wire.SlotRevokeMsg) and isinstance(gb, wire.SlotGrantMsg)
    assert rev.vehicle_id == "a" and rev.reason is wire.SlotRevokeReason.EXPIRED
    assert gb.slots == (14, 20)  # node 1 slot 14 was a's
    # a confirming too late learns how its grant ended
    late = only(send(core, a.confirm(ga.grant_id, 0.7)), wire.SlotRevokeMsg)
    assert late.reason is wire.SlotRevokeReason.EXPIRED and late.grant_id == ga.grant_id


def test_wall_clock_tick_expires_and_hold_limit_revokes() -> None:
    core = manager(ttl_s=0.5, max_hold_s=10.0)
    a, b = Agent("a"), Agent("b")
    t0 = 1.8e9  # Unix time
    ga = only(send(core, a.request(H_ROUTE, 4, t0)), wire.SlotGrantMsg)
    gb = only(send(core, b.request(V_ROUTE, 14, t0)), wire.SlotGrantMsg)
    assert ga.issued_s == t0 and ga.expires_s == t0 + 0.5
    only(send(core, b.confirm(gb.grant_id, t0 + 0.1)), wire.SlotGrantMsg)
    assert core.tick(now_s=t0 + 0.4, stamp_ns=1) == []
    rev = only(core.tick(now_s=t0 + 0.5, stamp_ns=1), wire.SlotRevokeMsg)
    assert (rev.vehicle_id, rev.reason) == ("a", wire.SlotRevokeReason.EXPIRED)
    assert core.tick(now_s=t0 + 10.0, stamp_ns=1) == []
    rev = only(core.tick(now_s=t0 + 10.01, stamp_ns=1), wire.SlotRevokeMsg)
    assert (rev.vehicle_id, rev.reason) == ("b", wire.SlotRevokeReason.HELD_TOO_LONG)
    assert core.held() == {}


def test_repeated_request_confirm_and_release_are_idempotent() -> None:
    core = manager()
    a = Agent("a")
    req = a.request(H_ROUTE, 4, 0.0)
    g1 = only(send(core, req), wire.SlotGrantMsg)
    # the same request resent (new seq, same request id): the same grant, nothing new taken
    again = a.request(H_ROUTE, 4, 0.05, request_id=req.request_id)
    g2 = only(send(core, again), wire.SlotGrantMsg)
    assert (g2.grant_id, g2.slots) == (g1.grant_id, g1.slots) and g2.seq == g1.seq + 1
    assert core.scheduler.counters.granted == 1 and core.counts["duplicate_requests"] == 1
    # the very same bytes again: the receive filter drops the duplicate seq
    assert send(core, again) == []
    assert core.filter.counts["duplicate"] == 1
    c1 = only(send(core, a.confirm(g1.grant_id, 0.1)), wire.SlotGrantMsg)
    c2 = only(send(core, a.confirm(g1.grant_id, 0.1)), wire.SlotGrantMsg)
    assert c1.confirmed and c2.confirmed and core.counts["duplicate_confirms"] == 1
    # a newer request while holding: refused, the grant stays
    d = only(send(core, a.request(H_ROUTE, 8, 0.2)), wire.SlotDenyMsg)
    assert d.reason is wire.SlotDenyReason.ALREADY_HOLDS
    r1 = only(send(core, a.release(g1.grant_id, 0.3)), wire.SlotRevokeMsg)
    r2 = only(send(core, a.release(g1.grant_id, 0.3)), wire.SlotRevokeMsg)
    assert r1.reason is r2.reason is wire.SlotRevokeReason.RELEASED
    assert core.scheduler.counters.released == 1
    # the first request replayed after the release: its grant ended, nothing is taken
    late = only(send(core, a.request(H_ROUTE, 4, 0.4, request_id=req.request_id)),
                wire.SlotDenyMsg)
    assert late.reason is wire.SlotDenyReason.STALE_REQUEST  # below the refused request 2
    assert core.scheduler.counters.granted == 1


def test_refusals_name_their_reason() -> None:
    core = manager(nodes=(0, 1))
    a, b = Agent("a"), Agent("b")
    d = only(send(core, a.request(H_ROUTE, 4, 0.0)), wire.SlotDenyMsg)
    assert d.reason is wire.SlotDenyReason.NOT_MY_NODE and "[2]" in d.detail
    core = manager(ttl_s=100.0)
    only(send(core, a.request(V_ROUTE, 14, 0.0, window=0)), wire.SlotGrantMsg)
    # b is ahead of a on lane 3 (smaller key) but asks for the same single slot: none
    d = only(send(core, b.request(V_ROUTE, 14, 0.1, window=0, key=-1.0)), wire.SlotDenyMsg)
    assert d.reason is wire.SlotDenyReason.NO_SLOTS and "[14, 14]" in d.detail
    # stale: older than max_request_age_s = 5 s, or more than max_skew_s = 1 s ahead
    core.advance(10.0)
    d = only(send(core, Agent("e").request(H_ROUTE, 40, 4.0), tick=False), wire.SlotDenyMsg)
    assert d.reason is wire.SlotDenyReason.STALE_REQUEST and "[5.0, 11.0]" in d.detail
    d = only(send(core, Agent("f").request(H_ROUTE, 40, 11.5), tick=False), wire.SlotDenyMsg)
    assert d.reason is wire.SlotDenyReason.STALE_REQUEST and "t_s=11.5" in d.detail
    core.advance(3.0)  # never backwards
    assert core.now_s == 10.0
    fresh = manager()
    d = only(send(fresh, a.request(H_ROUTE, 4, 0.0), tick=False), wire.SlotDenyMsg)
    assert "clock has not started" in d.detail


def test_overloaded_manager_refuses_new_vehicles() -> None:
    core = manager(max_vehicles=2, ttl_s=100.0)
    for i, v in enumerate("ab"):
        only(send(core, Agent(v).request(H_ROUTE, 4 + 2 * i, 0.0)), wire.SlotGrantMsg)
    d = only(send(core, Agent("c").request(H_ROUTE, 10, 0.0)), wire.SlotDenyMsg)
    assert d.reason is wire.SlotDenyReason.OVERLOADED and "limit 2" in d.detail


def _valid_request_bytes() -> tuple[str, bytes]:
    msg = Agent("a").request(H_ROUTE, 4, 0.0)
    return wire.key_for(NET, msg), wire.encode(msg)


def _mutated(change: object) -> bytes:
    doc = json.loads(_valid_request_bytes()[1])
    assert callable(change)
    change(doc)
    return json.dumps(doc).encode()


HOSTILE = {
    "not_json": (b"{not json", "malformed", "payload"),
    "oversized": (b"{" + b" " * 5000 + b"}", "oversized", "limit 4096"),
    "unknown_field": (_mutated(lambda d: d.update(evil=1)), "malformed", "field evil"),
    "nan_lane_key": (_mutated(lambda d: d.update(lane_key=float("nan"))), "out_of_range",
                     "field lane_key"),
    "too_many_hops": (_mutated(lambda d: d.update(hops=d["hops"] * 11)), "out_of_range",
                      "at most 32 items"),
    "node_too_big": (_mutated(lambda d: d["hops"][1].update(node=10**7)), "out_of_range",
                     "hops.1.node=10000000: Input should be less than or equal to 1000000"),
    "window_too_wide": (_mutated(lambda d: d.update(latest_slot=10**6)), "malformed",
                        "latest_slot - earliest_slot=999996: limit 4096"),
    "broken_continuity": (_mutated(lambda d: d["hops"][1].update(max_step_slots=3)),
                          "malformed", "hops[1].max_step_slots=3: must be >= min_step_slots=10"),
    "repeated_node": (_mutated(lambda d: d["hops"][2].update(node=d["hops"][1]["node"])),
                      "malformed", "hops[2] repeats the node of hops[1]"),
    "future_version": (_mutated(lambda d: d.update(schema_version=3)), "unknown_version",
                       "schema_version=3"),
    "spoofed_sender": (_mutated(lambda d: d.update(sender_id="b")), "spoofed",
                       "sender_id='b'"),
    "wrong_manager_field": (_mutated(lambda d: d.update(manager_id="m2")), "spoofed",
                            "manager_id='m2'"),
    "bad_id": (_mutated(lambda d: d.update(vehicle_id="a/b", sender_id="a/b")), "malformed",
               "a/b"),
}


@pytest.mark.parametrize("name", sorted(HOSTILE))
def test_hostile_payload_is_refused_counted_and_named(name: str) -> None:
    payload, reason, text = HOSTILE[name]
    key, _ = _valid_request_bytes()
    core = manager()
    assert core.take(key, payload, now_s=0.0, stamp_ns=5) == []
    assert core.filter.counts[reason] == 1, core.filter.last_drop
    assert core.filter.last_drop is not None and text in core.filter.last_drop.detail
    # the manager still serves the next (valid) request
    only(send(core, Agent("z").request(H_ROUTE, 4, 0.0)), wire.SlotGrantMsg)


def test_a_route_through_a_node_twice_is_denied_by_name() -> None:
    """The wire takes a route that passes a node twice (a loop round a block, as the plant's
    wave-slot grants carry); this manager keys a route's lanes once per node, so it denies it
    with the reason named, and serves the next request."""
    key, _ = _valid_request_bytes()
    payload = _mutated(lambda d: d["hops"][2].update(node=d["hops"][0]["node"]))
    core = manager()
    deny = only(core.take(key, payload, now_s=0.0, stamp_ns=5), wire.SlotDenyMsg)
    assert deny.reason == wire.SlotDenyReason.BAD_REQUEST and "visit a node twice" in deny.detail
    only(send(core, Agent("z").request(H_ROUTE, 4, 0.0)), wire.SlotGrantMsg)


def test_unknown_key_and_foreign_kinds_never_raise() -> None:
    core = manager()
    msg = Agent("a").request(H_ROUTE, 4, 0.0)
    assert core.take("kv2x/net/slot_request/m1", wire.encode(msg), now_s=0, stamp_ns=1) == []
    assert core.filter.counts["unknown_key"] == 1
    # a manager-side message sent to the manager is screened and ignored, not answered
    m9 = manager(manager_id="m9")
    grant = only(send(m9, Agent("a").request(H_ROUTE, 4, 0.0, manager_id="m9")),
                 wire.SlotGrantMsg)
    assert send(core, grant) == [] and core.counts["not_for_manager"] == 1
    # a request to another manager (on its own key) is not answered here
    assert send(core, Agent("b").request(H_ROUTE, 4, 0.0, manager_id="m9")) == []
    assert core.counts["wrong_manager"] == 1


def test_random_streams_never_grant_conflicting_slots_closer_than_the_separation() -> None:
    """Seeded random request / confirm / release streams (development seeds 0-19) with a
    separation of 2 slots for conflicts and headway: after every step no two grants held at
    node 1 by the crossing movements, and no two stop-line slots of one lane, are under 2 slots
    apart, and every grant held is in the scheduler's holders."""
    granted = crossings_held = 0
    for seed in range(20):
        rng = random.Random(seed)
        core = manager(ttl_s=2.0, sep=SEP)
        agents = [Agent(f"v{i}") for i in range(12)]
        t = 0.0
        for _ in range(150):
            t += rng.uniform(0.0, 0.3)
            ag = rng.choice(agents)
            held = core.grant_of(ag.vehicle_id)
            roll = rng.random()
            if held is None:
                hops = H_ROUTE if rng.random() < 0.5 else V_ROUTE
                msg: wire.Message = ag.request(hops, rng.randrange(0, 40), t,
                                               window=rng.randrange(0, 12))
            elif roll < 0.5 and not held.confirmed:
                msg = ag.confirm(held.grant_id, t)
            else:
                msg = ag.release(held.grant_id, t)
            send(core, msg)
            crossings_held += _check_no_conflict(core)
        assert core.counts["handler_errors"] == 0
        granted += core.scheduler.counters.granted
    # not vacuous: many grants, and often both crossing movements held at node 1 at once
    assert granted > 500 and crossings_held > 1000, (granted, crossings_held)


SEP = 2

OPS = st.lists(st.tuples(st.integers(0, 7), st.booleans(), st.integers(0, 40),
                         st.integers(0, 10), st.floats(0.0, 0.5), st.integers(0, 2)),
               min_size=1, max_size=120)
"""(agent, horizontal route, earliest slot, window, time step [s], action when holding:
0 confirm, 1 release, 2 repeat its request)."""


@settings(max_examples=150, deadline=None)
@given(OPS)
def test_property_no_two_held_grants_closer_than_the_separation(
    ops: list[tuple[int, bool, int, int, float, int]],
) -> None:
    """Hypothesis streams of requests, confirms, releases and repeated requests (the clock
    moving on, grants expiring): the invariants of the seeded test hold after every message,
    every reply is a wire message of the slot family and nothing raises."""
    core = manager(ttl_s=1.5, sep=SEP)
    agents = [Agent(f"v{i}") for i in range(8)]
    last: dict[int, wire.SlotRequestMsg] = {}
    t = 0.0
    for who, horizontal, earliest, window, dt, action in ops:
        t += dt
        ag = agents[who]
        held = core.grant_of(ag.vehicle_id)
        if held is None or (action == 2 and who in last):
            prev = last.get(who)
            req = ag.request(H_ROUTE if horizontal else V_ROUTE, earliest, t, window=window,
                             request_id=prev.request_id if held is not None and prev else None)
            last[who] = req
            msg: wire.Message = req
        elif action == 0:
            msg = ag.confirm(held.grant_id, t)
        else:
            msg = ag.release(held.grant_id, t)
        for reply in send(core, msg):
            assert wire.parse_key(wire.key_for("net", reply)).kind in wire.SLOT_TO_AGENT
        _check_no_conflict(core)
    assert core.counts["handler_errors"] == 0 and core.filter.summary()["accepted"] == len(ops)


def _check_no_conflict(core: object) -> bool:
    from infrastructure.slots.manager_core import SlotManagerCore

    assert isinstance(core, SlotManagerCore)
    by_node: dict[int, list[tuple[int, int]]] = {n: [] for n in ALL_NODES}
    by_lane: dict[int, list[int]] = {}
    for g in core.held().values():
        for hop, slot in zip(g.hops, g.slots, strict=True):
            by_node[hop.node].append((slot, hop.movement))
            by_lane.setdefault(hop.lane, []).append(slot)
            assert (core._vehicles[g.vehicle_id].vid, hop.movement) in core.scheduler.holders(
                hop.node, slot)
    crossing = sorted(by_node[1])
    for s1, m1 in crossing:
        for s2, m2 in crossing:
            if {m1, m2} == {1, 2}:
                assert abs(s1 - s2) >= SEP, crossing
    for lane, slots in by_lane.items():
        slots.sort()
        assert all(b - a >= SEP for a, b in zip(slots, slots[1:], strict=False)), (lane, slots)
    return {m for _s, m in crossing} == {1, 2}
