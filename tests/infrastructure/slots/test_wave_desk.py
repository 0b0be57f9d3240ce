"""The wave-slot desk's messages and screening (no zenoh): the plant's lockstep link
(``wave_tick``, ``wave_admit``, ``wave_ack``) is strict (unknown fields refused, rows that do not
line up refused, the ids bound to the key), and the desk counts what it drops or answers late."""

from __future__ import annotations

import numpy as np
import pytest

from agent import wire
from agent.controller.factory import tracker_params
from agent.design.network_design import design
from agent.safety.wave_clock import slot_clock
from agent.scenario.model import PAPER_SAFE
from infrastructure.slots.wave_assembly import wave_slot_reservation
from infrastructure.slots.wave_desk import TickRows, WaveDesk

NET = "kvdesk"
HEAD = {"sender_id": "plant", "epoch": 1, "seq": 0, "stamp_ns": 0, "manager_id": "plant",
        "plant_id": "plant"}


def _tick(**kw: object) -> wire.WaveTickMsg:
    return wire.WaveTickMsg(**{**HEAD, "step": 0, "t_s": 0.0, "t_next_s": 0.1, **kw})  # type: ignore[arg-type]


def test_a_tick_whose_rows_do_not_line_up_is_refused_naming_the_field() -> None:
    with pytest.raises(ValueError, match="seg has 1 items, ids 2"):
        _tick(ids=(1, 2), seg=(3,), s_m=(-1.0, -2.0), v_mps=(1.0, 1.0))
    with pytest.raises(ValueError, match="entered"):
        _tick(ids=(1,), seg=(3,), s_m=(-1.0,), v_mps=(1.0,), entered=(2,))
    with pytest.raises(ValueError, match="t_next_s"):
        _tick(t_s=1.0, t_next_s=0.5)
    with pytest.raises(ValueError, match="v_mps"):
        _tick(ids=(1,), seg=(3,), s_m=(-1.0,), v_mps=(-1.0,))  # speeds are >= 0
    with pytest.raises(ValueError, match="route_moves"):
        wire.WaveAdmitMsg(**HEAD, step=0, t_s=0.0, vehicle=0, route=(1, 2), route_moves=(-1,))  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="clock"):
        wire.WaveAckMsg(**HEAD, step=0, reply_seq=0, clock_t_s=1.0)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="admission"):
        wire.WaveAckMsg(**HEAD, step=0, reply_seq=0, admit=True, granted=(("0", 1),))  # type: ignore[arg-type]


def test_the_link_is_strict_on_the_wire() -> None:
    key = wire.wave_link_key(NET, wire.KeyKind.WAVE_TICK, "plant", "plant")
    ok = wire.encode(_tick(ids=(1,), seg=(3,), s_m=(-1.5,), v_mps=(2.0,), entered=(1,)))
    screen = wire.ReceiveFilter(max_age_ns=None, stream_ttl_ns=10**18,
                                max_bytes=wire.MAX_WAVE_LINK_BYTES)
    assert isinstance(screen.accept(key, ok, 0), wire.WaveTickMsg)
    assert screen.accept(key, ok, 0) is None  # the same seq again: a duplicate
    unknown = ok.replace(b'"step"', b'"extra":1,"step"')
    with pytest.raises(wire.WireError, match="extra"):
        wire.decode(key, unknown)
    # the key names the manager and the plant: another plant's id in the payload is spoofed
    other = wire.wave_link_key(NET, wire.KeyKind.WAVE_TICK, "plant", "plant-2")
    with pytest.raises(wire.WireError) as err:
        wire.decode(other, ok)
    assert err.value.reason is wire.DropReason.SPOOFED
    rows = TickRows.of(wire.decode(key, ok))  # type: ignore[arg-type]
    assert rows.entered.tolist() == [True] and rows.s_m.tolist() == [-1.5]
    assert rows.ids.dtype == np.int64 and rows.seg.dtype == np.int64


def test_the_desk_drops_foreign_requests_and_counts_late_ones() -> None:
    clock = slot_clock(PAPER_SAFE, design(PAPER_SAFE))
    desk = WaveDesk(wave_slot_reservation(PAPER_SAFE, clock), ["0", "1"], "plant",
                    tracker_params(PAPER_SAFE))

    def req(vid: str, manager: str, stamp_ns: int, seq: int) -> tuple[str, bytes]:
        msg = wire.SlotRequestMsg(
            sender_id=vid, epoch=2, seq=seq, stamp_ns=stamp_ns, vehicle_id=vid,
            manager_id=manager, request_id=seq,
            hops=(wire.SlotHopWire(node=4, movement=-1, lane=4),), earliest_slot=0,
            latest_slot=0, t_s=stamp_ns / 1e9, lane_key=0.0, regrant=True)
        return wire.slot_key(NET, wire.KeyKind.SLOT_REQUEST, manager, vid), wire.encode(msg)

    got = desk.requests([req("0", "plant", 200_000_000, 0), req("1", "plant", 100_000_000, 0),
                         req("7", "plant", 200_000_000, 0), req("0", "other", 200_000_000, 1),
                         (req("1", "plant", 0, 1)[0], b"not json")], 200_000_000)
    assert got == {0: (4, True), 1: (4, True)}
    c = desk.counters
    assert c["regrant_requests"] == 2 and c["requests_late"] == 1
    assert c["requests_dropped"] == 3  # vehicle 7 unknown, another manager, malformed
