"""The roadside wave-slot manager over Zenoh (infrastructure/slots/wave_node.py): a router on
127.0.0.1 (port picked per test, multicast scouting off), the manager in a thread of this
process, the plant's side of the link (:class:`WaveLink`) and an agent's grant inbox on a test
session that also serves the plant's design. An admission and a tick are answered as the
plant-hosted desk answered them (the grant reaches the agent before the answer reaches the
plant); hostile, unknown-field and replayed questions are counted and the manager keeps serving;
a manager that does not answer is timed out, counted and, after three, lost: nobody is
admitted. A re-grant request an agent sends before its command is answered in the tick the
plant sends once it has the command. Every wait is on an event with a timeout; everything
started is stopped."""

from __future__ import annotations

import contextlib
import threading
from collections.abc import Iterator
from typing import Any

import numpy as np
import pytest
import zenoh

from agent import wire
from agent.controller.factory import tracker_params
from agent.design.network_design import design
from agent.runtime.design_check import design_msg, serve_design
from agent.runtime.zenoh_io import ZenohNode, make_config
from agent.scenario.model import PAPER_SAFE
from infrastructure.slots.wave_config import WaveSlotsConfig
from infrastructure.slots.wave_desk import WaveDesk
from infrastructure.slots.wave_node import run_wave_manager
from simulator_bridge.plant_process.plant_run import small_scenario
from simulator_bridge.plant_process.wave_link import WAVE_MANAGER_ROLE, WaveLink
from simulator_bridge.runs.kuramoto_episode import wave_slot_design, wave_slot_reservation
from tests.helpers import RouterProc

NET = "kvwavenode"
PLANT = "plant"
N = 4
WAIT_S = 10.0

pytestmark = pytest.mark.network


class _Obs:
    def __init__(self, t_s: float, ids: list[int], seg: list[int], entered: list[bool]) -> None:
        self.t_s = t_s
        self.ids = np.asarray(ids, dtype=np.int64)
        self.seg = np.asarray(seg, dtype=np.int64)
        self.entered = np.asarray(entered, dtype=bool)
        self.s_m = np.full(len(ids), -120.0)
        self.v_mps = np.full(len(ids), 10.0)


def _twin_header(seq: int) -> dict[str, Any]:
    """The header of a tick given to the test's own desk (not on the wire)."""
    return {"sender_id": PLANT, "epoch": 1, "seq": seq, "stamp_ns": 0, "manager_id": PLANT,
            "plant_id": PLANT}


@contextlib.contextmanager
def _manager(endpoint: str) -> Iterator[tuple[threading.Event, dict[str, Any]]]:
    """The wave-slot manager in a thread of this process; stopped (and joined) on exit."""
    opts = WaveSlotsConfig(connect=(endpoint,), network=NET, scenario="paper-safe",
                           node_id=PLANT, plant_id=PLANT, vehicles=N, idle_timeout_s=0.05,
                           startup_timeout_s=WAIT_S)
    stop = threading.Event()
    result: dict[str, Any] = {}
    thread = threading.Thread(target=lambda: result.update(run_wave_manager(opts, stop)),
                              name="wave-slots", daemon=True)
    thread.start()
    try:
        yield stop, result
    finally:
        stop.set()
        thread.join(WAIT_S)
        assert not thread.is_alive(), "wave-slot manager did not stop"


def test_the_manager_answers_as_the_desk_and_survives_hostile_questions() -> None:
    scenario, dem = small_scenario(N, scenario=PAPER_SAFE)
    clock = wave_slot_design(scenario, design(scenario))
    twin = WaveDesk(wave_slot_reservation(scenario, clock), [str(i) for i in range(N)], PLANT,
                    tracker_params(scenario))
    with RouterProc() as router, \
            ZenohNode(make_config("client", connect=[router.endpoint])) as node, \
            ZenohNode(make_config("client", connect=[router.endpoint])) as agent:
        serve_design(node.session, NET, design_msg(PAPER_SAFE, vehicles=N, drain_s=200.0))
        grants = node.inbox(wire.slot_vehicle_subscription(NET, wire.KeyKind.SLOT_GRANT, "0"),
                            keep_all=True)
        link = WaveLink(node, NET, PLANT, PLANT, [str(i) for i in range(N)],
                        clock.omega_rad_s, timeout_s=WAIT_S)
        # the agent's request and command publishers, declared up front (as an agent does)
        req_pub = agent.publisher(
            wire.slot_key(NET, wire.KeyKind.SLOT_REQUEST, PLANT, "0"),
            congestion_control=zenoh.CongestionControl.BLOCK,
            priority=zenoh.Priority.INTERACTIVE_HIGH, express=True)
        cmd_pub = agent.publisher(
            wire.cmd_key(NET, "0"), congestion_control=zenoh.CongestionControl.BLOCK,
            priority=zenoh.Priority.INTERACTIVE_HIGH, express=True)
        cmds = node.inbox(wire.cmd_key(NET, "0"), keep_all=True)
        with _manager(router.endpoint) as (stop, result):
            link.wait_ready(WAIT_S)
            assert req_pub.wait_matching(WAIT_S) and cmd_pub.wait_matching(WAIT_S)
            # hostile questions first: junk, an unknown field, a foreign plant's tick
            link.tick_pub.put(b'{"schema_version":2,"bad":1}')
            good = link._header("tick", 0.0)
            raw = wire.encode(wire.WaveTickMsg(**good, step=0, t_s=0.0, t_next_s=0.1))
            link.tick_pub.put(raw.replace(b'"step"', b'"extra":1,"step"'))
            assert link.admit(0, dem.routes[0], dem.route_moves[0], 0.1)
            assert twin.admit(0, dem.routes[0], dem.route_moves[0], 0.1)
            entry = int(dem.routes[0][0])
            obs = _Obs(0.1, [0], [entry], [True])
            link.tick(obs, 1, 0.2, 0.7)  # type: ignore[arg-type]
            want, _fields = twin.tick(wire.WaveTickMsg(
                **_twin_header(1), step=1, t_s=0.1, t_next_s=0.2, ids=(0,),
                seg=(entry,), s_m=(-120.0,), v_mps=(10.0,), entered=(0,), psi_rad=0.7), [], 0)
            # the grant is at the agent when the plant has the answer (it was sent first)
            assert grants.wait_for_arrival(WAIT_S)
            got = [wire.decode(i.key_expr, i.payload) for i in grants.drain()]
            assert len(got) == 1 and isinstance(got[0], wire.SlotGrantMsg)
            assert (got[0].hops, got[0].slots, got[0].clock_psi_rad) == \
                (want[0][1].hops, want[0][1].slots, want[0][1].clock_psi_rad)
            assert link.last_grant == {0: got[0].grant_id}
            assert link.expected_phase(0, entry, 0.1) == twin.wave.phase(0, entry, 0.1)
            # a re-grant request (a slot miss) sent by the agent before its command, which the
            # plant waits for before its tick: answered in that tick, as by the desk
            req = wire.SlotRequestMsg(
                sender_id="0", epoch=3, seq=0, stamp_ns=200_000_000, vehicle_id="0",
                manager_id=PLANT, request_id=0,
                hops=(wire.SlotHopWire(node=entry, movement=-1, lane=entry),),
                earliest_slot=got[0].slots[0] + 1, latest_slot=got[0].slots[0] + 400,
                t_s=0.2, lane_key=0.0, regrant=True)
            req_pub.publish(req)
            cmd_pub.publish(wire.CmdMsg(sender_id="0", epoch=3, seq=0, stamp_ns=200_000_000,
                                        vehicle_id="0", step=2, jerk_mps3=0.0,
                                        tracker=wire.TrackerPath.QP))
            assert cmds.wait_for_arrival(WAIT_S)  # the plant has the command: tick
            # a replayed question (the seq of the tick just answered) is dropped; the plant's
            # next one is still answered (sent on the ticks' publisher, so the manager takes it
            # before the next tick: it was counted after the run's stop before, a flaky count)
            replay = wire.WaveTickMsg(**{**good, "seq": 1}, step=1, t_s=0.1, t_next_s=0.2)
            link.tick_pub.put(wire.encode(replay))
            obs2 = _Obs(0.2, [0], [entry], [False])
            link.tick(obs2, 2, 0.3, 0.8)  # type: ignore[arg-type]
            key = wire.slot_key(NET, wire.KeyKind.SLOT_REQUEST, PLANT, "0")
            want2, _f = twin.tick(wire.WaveTickMsg(
                **_twin_header(2), step=2, t_s=0.2, t_next_s=0.3, ids=(0,),
                seg=(entry,), s_m=(-120.0,), v_mps=(10.0,), entered=(), psi_rad=0.8),
                [(key, wire.encode(req))], 0)
            assert twin.counters["regrants_served"] == 1
            assert grants.wait_for_arrival(WAIT_S)
            again = [wire.decode(i.key_expr, i.payload) for i in grants.drain()]
            assert len(again) == 1 and isinstance(again[0], wire.SlotGrantMsg)
            assert again[0].slots == want2[0][1].slots
            assert again[0].slots[0] > got[0].slots[0]  # a later crest
            assert link.last_grant == {0: again[0].grant_id}
            assert link.admit(1, dem.routes[1], dem.route_moves[1], 0.3) == \
                twin.admit(1, dem.routes[1], dem.route_moves[1], 0.3)
            assert link.counters["ack_timeouts"] == 0 and link.counters["admit_timeouts"] == 0
            stop.set()
            # its token goes with it: the plant stops asking, admits nobody
            assert link.presence.wait_until(
                lambda keys: not any(k.endswith("/" + PLANT) for k in keys), timeout_s=WAIT_S)
            assert not link.admit(2, dem.routes[2], dem.route_moves[2], 0.3)
            assert link.lost and link.counters["admits_refused_manager_lost"] == 1
    rep = result["node"]
    assert rep["errors"] == 0
    assert rep["ticks"] == 2 and rep["admits"] == 2
    assert result["slot_reservation"]["wire"]["regrants_served"] == 1
    assert rep["dropped"] == 3, rep  # junk, the unknown field, the replay
    assert result["slot_reservation"]["admitted"] == twin.wave.admitted


def test_an_unanswered_question_times_out_and_three_lose_the_manager() -> None:
    _scenario, dem = small_scenario(N, scenario=PAPER_SAFE)
    with RouterProc() as router, \
            ZenohNode(make_config("client", connect=[router.endpoint])) as plant, \
            ZenohNode(make_config("client", connect=[router.endpoint])) as mute:
        # a "manager" that is alive and subscribed but never answers
        boxes = [mute.inbox(wire.wave_link_key(NET, k, "mute", PLANT), keep_all=True)
                 for k in (wire.KeyKind.WAVE_TICK, wire.KeyKind.WAVE_ADMIT)]
        mute.token(wire.alive_key(NET, WAVE_MANAGER_ROLE, "mute"))
        link = WaveLink(plant, NET, PLANT, "mute", [str(i) for i in range(N)], 1.0,
                        timeout_s=0.2)
        link.wait_ready(WAIT_S)
        obs = _Obs(0.0, [], [], [])
        link.tick(obs, 0, 0.1, None)  # type: ignore[arg-type]
        assert not link.admit(0, dem.routes[0], dem.route_moves[0], 0.1)  # safety first
        assert not link.lost
        link.tick(obs, 1, 0.2, None)  # type: ignore[arg-type]
        assert link.lost and link.lost_step == 1
        assert link.first_unanswered_step == 0
        assert not link.admit(0, dem.routes[0], dem.route_moves[0], 0.2)
        link.tick(obs, 2, 0.3, None)  # type: ignore[arg-type]
        c = link.counters
        assert (c["ack_timeouts"], c["admit_timeouts"]) == (2, 1)
        assert c["admits_refused_manager_lost"] == 1 and c["steps_without_manager"] == 1
        assert c["admitted"] == 0
        assert sum(b.pending() for b in boxes) == 3  # they were sent, never answered
