"""The wave-slot scheduler (infrastructure/slots/wave_slots.py) against schedules computed by
hand, plus a
property test over random request streams.

Hand geometry (paper grid at lambda = 20 m, v_d = 10 m/s): a slot is half a wave, T/2 = 1 s;
100 m from one stop line to the next is 10 half waves at v_d (``min_step_slots = 10``), 20
at half of it (``max_step_slots = 20``). A crossing occupies the conflict zone for S / v_d =
0.6 s, so the design gap g = 0.4 s needs crossings of conflicting movements one slot apart
(``conflict_sep_slots = 1``: 1 s - 0.6 s = 0.4 s), and one slot (10 m) keeps the 6 m headway.
"""

from __future__ import annotations

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from agent.wire.slot_msgs import SlotHopWire
from infrastructure.slots.wave_slots import SchedulerCounters, SlotRequest, WaveSlotScheduler

HALF_PERIOD_S = 1.0
OCCUPANCY_S = 0.6
GAP_S = 0.4
HEADWAY_S = 0.6  # 6 m at 10 m/s

# Corridor: lane 0 (entry) -> node 0 -> lane 1 -> node 1 -> lane 2 (exit) -> node 2.
# Crossing flow at node 1: lane 3 (entry) -> node 1 -> lane 4 (exit) -> node 3.
# Movements: 0 = node 0 straight, 1 = node 1 horizontal straight, 2 = node 1 vertical straight.
H_ROUTE = (
    SlotHopWire(node=0, movement=0, lane=0),
    SlotHopWire(node=1, movement=1, lane=1, min_step_slots=10, max_step_slots=20),
    SlotHopWire(node=2, movement=-1, lane=2, min_step_slots=6, max_step_slots=12),
)
V_ROUTE = (
    SlotHopWire(node=1, movement=2, lane=3),
    SlotHopWire(node=3, movement=-1, lane=4, min_step_slots=6, max_step_slots=12),
)


def hop(node: int, movement: int, lane: int, lo: int = 0, hi: int = 0) -> SlotHopWire:
    """A hop of ``node``, ``movement`` and ``lane`` with the step window ``lo``..``hi``."""
    return SlotHopWire(node=node, movement=movement, lane=lane, min_step_slots=lo,
                       max_step_slots=hi)


def scheduler(ttl_s: float = 1.0) -> WaveSlotScheduler:
    return WaveSlotScheduler([(1, 2)], conflict_sep_slots=1, headway_sep_slots=1,
                             grant_ttl_s=ttl_s)


def req(vid: int, hops: tuple[SlotHopWire, ...], earliest: int, t: float = 0.0,
        window: int = 30, key: float | None = None) -> SlotRequest:
    return SlotRequest(vid, hops, earliest, earliest + window, t, t if key is None else key)


def test_two_box_corridor_with_one_crossing_flow() -> None:
    s = scheduler()
    a = s.request(req(1, H_ROUTE, 4))
    assert a is not None and a.slots == (4, 14, 20)  # nominal speed all the way
    # The crossing vehicle wants node 1 at slot 14, taken by the conflicting movement: 15.
    b = s.request(req(2, V_ROUTE, 14, t=0.1))
    assert b is not None and b.slots == (15, 21)
    # A second horizontal vehicle wanting node 0 at slot 5 would reach node 1 at 15, held by
    # the crossing flow: it slows to 16 on its link (11 half waves instead of 10).
    c = s.request(req(3, H_ROUTE, 5, t=0.2))
    assert c is not None and c.slots == (5, 16, 22)


def test_one_flow_takes_consecutive_slots_while_the_other_is_idle() -> None:
    s = scheduler()
    got = [s.request(req(v, H_ROUTE, 4, t=0.1 * v)) for v in (1, 2, 3)]
    assert [g.slots for g in got if g is not None] == [(4, 14, 20), (5, 15, 21), (6, 16, 22)]
    # The crossing flow, idle until now, gets the first slot the corridor left free.
    late = s.request(req(9, V_ROUTE, 14, t=1.0))
    assert late is not None and late.slots == (17, 23)


def test_follower_forced_one_slot_later_by_headway() -> None:
    s = scheduler()
    lead = s.request(req(1, V_ROUTE, 14, t=0.0))
    assert lead is not None and lead.slots == (14, 20)
    # Its follower on lane 3 could make slot 14 too, but must stay behind: 15, and 21 at the end.
    fol = s.request(req(2, V_ROUTE, 14, t=0.5))
    assert fol is not None and fol.slots == (15, 21)
    # A vehicle on the lane that is *ahead* (smaller key) must be before both: none free.
    assert s.request(req(3, V_ROUTE, 14, t=-1.0, window=3)) is None


def test_merge_into_one_lane_keeps_headway_at_the_box() -> None:
    # Two movements of node 0 into lane 5 (a straight one from lane 0, a right turn from
    # lane 6): they do not cross, but they may not enter lane 5 in the same slot.
    s = scheduler()
    r1 = (hop(0, 0, 0), hop(7, -1, 5, 10, 20))
    r2 = (hop(0, 3, 6), hop(7, -1, 5, 10, 20))
    a = s.request(req(1, r1, 4))
    b = s.request(req(2, r2, 4, t=0.1))
    assert a is not None and b is not None
    assert a.slots == (4, 14) and b.slots == (5, 15)


def test_never_one_slot_twice_to_conflicting_movements() -> None:
    s = scheduler()
    for v in range(20):
        hops = H_ROUTE if v % 2 else V_ROUTE
        g = s.request(req(v, hops, 14 if hops is V_ROUTE else 4, t=0.01 * v))
        assert g is not None
    for slot in range(0, 80):
        movements = [mv for _v, mv in s.holders(1, slot)]
        assert not (1 in movements and 2 in movements)
        assert len(movements) <= 1


def test_revoked_grant_frees_its_slots() -> None:
    s = scheduler()
    a = s.request(req(1, H_ROUTE, 4))
    assert a is not None and s.holders(1, 14) == [(1, 1)]
    rec = s.revoke(1, "slot missed", 0.5)
    assert rec is not None and rec.grant_id == a.grant_id and rec.reason == "slot missed"
    assert s.holders(1, 14) == [] and s.grant_of(1) is None
    b = s.request(req(2, V_ROUTE, 14, t=0.6))
    assert b is not None and b.slots == (14, 20)
    assert s.revoke(1, "again", 0.7) is None


def test_unconfirmed_grant_expires_and_frees_its_slots() -> None:
    s = scheduler(ttl_s=0.5)
    a = s.request(req(1, H_ROUTE, 4, t=0.0))
    assert a is not None and a.expires_s == 0.5
    assert s.expire(0.4) == []
    gone = s.expire(0.5)
    assert [(r.vehicle, r.reason) for r in gone] == [(1, "expired")]
    b = s.request(req(2, V_ROUTE, 14, t=0.6))
    assert b is not None and b.slots == (14, 20)


def test_confirmed_grant_is_held_until_released() -> None:
    s = scheduler(ttl_s=0.5)
    a = s.request(req(1, H_ROUTE, 4, t=0.0))
    assert a is not None and s.confirm(1, a.grant_id)
    assert not s.confirm(1, a.grant_id + 1)
    assert s.expire(10.0) == []
    b = s.request(req(2, V_ROUTE, 14, t=10.0))
    assert b is not None and b.slots == (15, 21)
    rel = s.release(1, 11.0)
    assert rel is not None and rel.grant_id == a.grant_id and s.holders(1, 14) == []


def test_bad_requests_name_the_field() -> None:
    s = scheduler()
    with pytest.raises(ValueError, match="latest_slot"):
        s.request(SlotRequest(1, H_ROUTE, 5, 4, 0.0, 0.0))
    with pytest.raises(ValueError, match=r"hops\[1\].max_step_slots"):
        s.request(SlotRequest(1, (hop(0, 0, 0), hop(1, 1, 1, 5, 4)), 0, 1, 0.0, 0.0))
    with pytest.raises(ValueError, match="hops must"):
        s.request(SlotRequest(1, (), 0, 1, 0.0, 0.0))
    # the wire's own checks (agent.wire.slot_msgs.check_hops, check_slot_window), one form
    with pytest.raises(ValueError, match=r"request\.hops\[1\]\.min_step_slots=0"):
        s.request(SlotRequest(1, (hop(0, 0, 0), hop(1, 1, 1, 0, 4)), 0, 1, 0.0, 0.0))
    with pytest.raises(ValueError, match=r"request\.hops nodes=\[0, 0\]"):
        s.request(SlotRequest(1, (hop(0, 0, 0), hop(0, 1, 1, 1, 4)), 0, 1, 0.0, 0.0))
    with pytest.raises(ValueError, match="request.latest_slot - earliest_slot=4097: limit 4096"):
        s.request(SlotRequest(1, H_ROUTE, 0, 4097, 0.0, 0.0))
    s.request(req(1, H_ROUTE, 4))
    with pytest.raises(ValueError, match="already holds"):
        s.request(req(1, H_ROUTE, 4))


# --- property test ---------------------------------------------------------------------------
# A 2x2 grid of one-way roads: horizontal lanes h0 (row 0) and h1 (row 1), vertical v0 (col 0)
# and v1 (col 1). Box (r, c) = node 2 r + c; its horizontal straight movement 10 + node, its
# vertical one 20 + node; right turns 30 + node (horizontal into vertical) merge into the vertical
# exit lane. Lanes: the horizontal lane ending at box (r, c) is 100 + node, the vertical one
# 200 + node; exit lanes 300 + k end at exit nodes 10 + k.


def _route(kind: int, line: int, turn_at: int | None) -> tuple[SlotHopWire, ...]:
    hops: list[SlotHopWire] = []
    if kind == 0:  # horizontal along row ``line``
        boxes = [2 * line, 2 * line + 1]
        for i, b in enumerate(boxes):
            if turn_at == i:
                hops.append(hop(b, 30 + b, 100 + b, 10, 20) if hops
                            else hop(b, 30 + b, 100 + b))
                col = b % 2
                below = [n for n in (b + 2,) if n < 4]
                for n in below:
                    hops.append(hop(n, 20 + n, 200 + n, 10, 20))
                hops.append(hop(10 + 4 + col, -1, 300 + 4 + col, 10, 20))
                return tuple(hops)
            hops.append(hop(b, 10 + b, 100 + b, 10, 20) if hops
                        else hop(b, 10 + b, 100 + b))
        hops.append(hop(10 + line, -1, 300 + line, 10, 20))
    else:  # vertical down column ``line``
        for i, b in enumerate([line, line + 2]):
            hops.append(hop(b, 20 + b, 200 + b, 10, 20) if i else hop(b, 20 + b, 200 + b))
        hops.append(hop(10 + 4 + line, -1, 300 + 4 + line, 10, 20))
    return tuple(hops)


CONFLICTS = [(10 + b, 20 + b) for b in range(4)] + [(30 + b, 20 + b) for b in range(4)]
# A right turn into the vertical exit of its box merges with that box's vertical straight flow
# (lane rule), and does not cross it; listing the pair as conflicting is stricter still.

request_st = st.tuples(
    st.integers(0, 1), st.integers(0, 1), st.sampled_from([None, 0, 1]),
    st.integers(0, 40), st.integers(0, 12), st.sampled_from([None, None, 2, 3]),
)
op_st = st.one_of(
    st.tuples(st.just("req"), request_st),
    st.tuples(st.just("release"), st.integers(0, 60)),
    st.tuples(st.just("revoke"), st.integers(0, 60)),
    st.tuples(st.just("confirm"), st.integers(0, 60)),
    st.tuples(st.just("tick"), st.floats(0.0, 2.0)),
)


@settings(max_examples=150, deadline=None)
@given(st.lists(op_st, min_size=1, max_size=60), st.integers(1, 2), st.integers(1, 2))
def test_random_streams_keep_gap_and_headway(ops: list, csep: int, hsep: int) -> None:
    s = WaveSlotScheduler(CONFLICTS, conflict_sep_slots=csep, headway_sep_slots=hsep,
                          grant_ttl_s=1.0)
    t = 0.0
    vid = 0
    conf = {frozenset(p) for p in CONFLICTS}
    for op in ops:
        kind, arg = op
        if kind == "req":
            k, line, turn, earliest, window, first_sep = arg
            t += 0.01
            s.request(SlotRequest(vid, _route(k, line, turn if k == 0 else None), earliest,
                                  earliest + window, t, t, first_conflict_sep_slots=first_sep))
            vid += 1
        elif kind == "release":
            s.release(arg, t)
        elif kind == "revoke":
            s.revoke(arg, "test", t)
        elif kind == "confirm":
            g = s.grant_of(arg)
            if g is not None:
                s.confirm(arg, g.grant_id)
        else:
            t += arg
            s.expire(t)
        grants = [g for g in (s.grant_of(v) for v in range(vid)) if g is not None]
        for g in grants:  # continuity windows respected
            for i, h in enumerate(g.hops[1:], start=1):
                assert h.min_step_slots <= g.slots[i] - g.slots[i - 1] <= h.max_step_slots
        for ia, a in enumerate(grants):
            for b in grants[ia + 1:]:
                for i, (ha, ja) in enumerate(zip(a.hops, a.slots, strict=True)):
                    for jb_i, (hb, jb) in enumerate(zip(b.hops, b.slots, strict=True)):
                        if ha.node == hb.node and frozenset((ha.movement, hb.movement)) in conf:
                            pet = abs(ja - jb) * HALF_PERIOD_S - OCCUPANCY_S
                            assert pet >= csep * HALF_PERIOD_S - OCCUPANCY_S - 1e-9
                            assert pet >= GAP_S - 1e-9
                            wide = [g.first_conflict_sep_slots for g, n in ((a, i), (b, jb_i))
                                    if n == 0 and g.first_conflict_sep_slots is not None]
                            assert abs(ja - jb) >= max([csep, *wide])
                        if ha.lane == hb.lane:
                            assert abs(ja - jb) >= hsep
                            assert abs(ja - jb) * HALF_PERIOD_S >= HEADWAY_S
                            if i and jb_i:  # both entered the lane through a box: same order
                                ka, kb = a.slots[i - 1], b.slots[jb_i - 1]
                                assert abs(ka - kb) >= hsep
                                assert (ka < kb) == (ja < jb)
                            elif not i and not jb_i:  # entry lane: entry order
                                assert (a.lane_key <= b.lane_key) == (ja < jb)
    assert math.isfinite(t)


def test_slow_crossing_asks_a_wider_separation() -> None:
    # A vehicle that will cross node 1 slowly (occupying the zone 2 slots) keeps 2 slots from
    # both sides; others keep theirs from it too.
    s = scheduler()
    a = s.request(req(1, H_ROUTE, 4))
    assert a is not None and a.slots[1] == 14
    slow = SlotRequest(2, V_ROUTE, 14, 40, 0.1, 0.1, first_conflict_sep_slots=2)
    b = s.request(slow)
    assert b is not None and b.slots == (16, 22)
    c = s.request(req(3, H_ROUTE, 7, t=0.2))  # wants 17 at node 1: within 2 of the slow one
    assert c is not None and c.slots == (7, 18, 24)  # it slows one slot on its link


def test_search_is_cut_at_max_checks() -> None:
    s = WaveSlotScheduler([(1, 2)], 1, 1, 1.0, max_checks=3)
    for v in range(3):
        assert s.request(req(v, V_ROUTE, 14, t=0.1 * v)) is not None or v
    assert s.request(req(9, V_ROUTE, 14, t=1.0, window=100)) is None
    assert s.counters.search_cut >= 1


def test_counter_keys_are_the_summarys() -> None:
    """The scheduler's counters in the manager's summary (agent.counters.Counters)."""
    c = SchedulerCounters(granted=5, expired=1)
    assert list(c.as_dict().items()) == [("granted", 5), ("refused", 0), ("search_cut", 0),
                                         ("released", 0), ("revoked", 0), ("expired", 1)]
