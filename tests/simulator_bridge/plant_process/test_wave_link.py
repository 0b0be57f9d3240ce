"""The plant's lockstep link to the roadside wave-slot manager without the network: the
questions the plant sends (:func:`tick_message`, :func:`admit_message`) encoded, screened and
answered by the manager's desk (:class:`infrastructure.slots.wave_desk.WaveDesk`) give, step for
step, what the plant-hosted desk of before gave (:class:`WaveGrantDesk`, the in-process order):
the same admissions, grants, scheduler state, and through the plant's mirror of the answers
(:class:`GrantMirror`) the same granted phase for the roadside misbehaviour check."""

from __future__ import annotations

import copy

import numpy as np
import pytest

from agent import wire
from agent.controller.factory import tracker_params
from agent.design.network_design import design
from agent.scenario.model import PAPER_SAFE
from infrastructure.slots.wave_desk import WaveDesk
from simulator_bridge.plant_process.plant_run import small_scenario
from simulator_bridge.plant_process.wave_grants import WaveGrantDesk
from simulator_bridge.plant_process.wave_link import GrantMirror, admit_message, tick_message
from simulator_bridge.runs.kuramoto_episode import wave_slot_design, wave_slot_reservation
from tests.helpers import FakeObs

NET = "kvwavelink"
PLANT = "plant"


class _Plant:
    """The plant's side: builds the questions with their headers (one stream each)."""

    def __init__(self) -> None:
        self.seq = {"tick": 0, "admit": 0}

    def header(self, kind: str, t_s: float) -> dict[str, object]:
        seq = self.seq[kind]
        self.seq[kind] += 1
        return {"sender_id": PLANT, "epoch": 5, "seq": seq, "stamp_ns": round(t_s * 1e9),
                "manager_id": PLANT, "plant_id": PLANT}


def _wire(msg: wire.Message, screen: wire.ReceiveFilter, kind: wire.KeyKind) -> wire.Message:
    """``msg`` as the manager receives it: encoded on its key, screened, decoded."""
    key = wire.wave_link_key(NET, kind, PLANT, PLANT)
    got = screen.accept(key, wire.encode(msg), 0)
    assert got is not None, screen.last_drop
    return got


def _state_of(wave: object) -> tuple[object, ...]:
    w = wave
    return (copy.deepcopy(w.grants), copy.deepcopy(w._lane), copy.deepcopy(w._box),  # type: ignore[attr-defined]
            copy.deepcopy(w._hop), w._psi, w._t_psi, w.report())  # type: ignore[attr-defined]


def test_the_wire_path_is_the_plant_hosted_desk_step_for_step() -> None:
    scenario, dem = small_scenario(16, scenario=PAPER_SAFE)
    clock = wave_slot_design(scenario, design(scenario))
    vids = [str(i) for i in range(dem.n)]
    tp = tracker_params(scenario)
    local = WaveGrantDesk(wave_slot_reservation(scenario, clock), dem, vids, PLANT, tp)
    remote = WaveDesk(wave_slot_reservation(scenario, clock), vids, PLANT, tp)
    mirror = GrantMirror(vids, clock.omega_rad_s)
    screen = wire.ReceiveFilter(max_age_ns=None, stream_ttl_ns=10**18,
                                max_bytes=wire.MAX_WAVE_LINK_BYTES)
    plant = _Plant()
    dt = scenario.sim.dt_s
    on: dict[int, int] = {}  # vehicle -> route hop it is on
    admitted: list[int] = []
    forgotten: set[int] = set()
    psi = 0.3
    regrants = 0
    for step in range(400):
        t = step * dt
        # the plant's observation: every admitted vehicle moves one hop every 40 steps
        entered = []
        for v in list(on):
            if (step - admitted.index(v)) % 40 == 0 and step > 0:
                h = on[v] + 1
                if h >= int((dem.routes[v] >= 0).sum()):
                    del on[v]  # left
                    continue
                on[v] = h
                entered.append(v)
        ids = np.array(sorted(on), dtype=np.int64)
        obs = FakeObs(t, ids, np.array([dem.routes[v][on[v]] for v in ids], dtype=np.int64),
                      np.isin(ids, np.array(entered + [v for v in ids if on[v] == 0
                                                        and admitted.index(v) == step - 1]),
                              assume_unique=True),
                      np.linspace(-150.0, -20.0, ids.size), np.full(ids.size, 9.5))
        gone = [v for v in admitted if v not in on and v not in forgotten]
        for v in gone:  # the episode forgets them after the plant's step, the tick carries them
            local.forget_one(v)
        forgotten.update(gone)
        # a re-grant request (a slot miss) of the first vehicle every 25 steps, and a plain
        # one (its grant again) of the last every 30, as its agent sends them
        items: list[tuple[str, bytes]] = []
        for every, row, regrant in ((25, 0, True), (30, -1, False)):
            if step % every == 5 and ids.size:
                v, seg = int(ids[row]), int(obs.seg[row])
                req = wire.SlotRequestMsg(
                    sender_id=str(v), epoch=11, seq=step, stamp_ns=round(t * 1e9),
                    vehicle_id=str(v), manager_id=PLANT, request_id=step,
                    hops=(wire.SlotHopWire(node=seg, movement=-1, lane=seg),),
                    earliest_slot=0, latest_slot=0, t_s=t, lane_key=0.0, regrant=regrant)
                key = wire.slot_key(NET, wire.KeyKind.SLOT_REQUEST, PLANT, str(v))
                items.append((key, wire.encode(req)))
                regrants += int(regrant)
        # today: the plant-hosted desk, then the observation of the mean phase
        want = local.step(obs, local.requests(items, round(t * 1e9)))  # type: ignore[arg-type]
        psi += 0.05
        local.wave.observe(t + dt, psi)
        # the process path: the tick on the wire, answered by the manager's desk
        tick = _wire(tick_message(plant.header("tick", t), obs, step, t + dt, psi, gone),  # type: ignore[arg-type]
                     screen, wire.KeyKind.WAVE_TICK)
        assert isinstance(tick, wire.WaveTickMsg)
        got, fields = remote.tick(tick, items, round(t * 1e9))
        ack = remote.ack(tick, step, **fields)
        mirror.take(ack, ids.tolist(), obs.seg.tolist())
        assert [(v, m.hops, m.slots, m.take_hop, m.clock_t_s, m.clock_psi_rad, m.grant_id)
                for v, m in got] == \
            [(v, m.hops, m.slots, m.take_hop, m.clock_t_s, m.clock_psi_rad, m.grant_id)
             for v, m in want], step
        assert dict(ack.granted) == {v: m.grant_id for v, m in want}
        for j, v in enumerate(ids.tolist()):  # the misbehaviour check's granted phase
            assert mirror.expected_phase(v, int(obs.seg[j]), t) == \
                local.wave.phase(v, int(obs.seg[j]), t), (step, v)
        # the plant's step: the entry gate asks for the next arrival (one per 12 steps)
        v_next = len(admitted)
        if step % 12 == 0 and v_next < dem.n:
            t1 = t + dt
            ok = local.admit(v_next, dem.routes[v_next], dem.route_moves[v_next], t1)
            ask = _wire(admit_message(plant.header("admit", t1), step + 1, v_next,
                                      dem.routes[v_next], dem.route_moves[v_next], t1),
                        screen, wire.KeyKind.WAVE_ADMIT)
            assert isinstance(ask, wire.WaveAdmitMsg)
            assert remote.ask(ask) == ok
            if ok:
                admitted.append(v_next)
                on[v_next] = 0
        assert _state_of(remote.wave) == _state_of(local.wave), step
    assert len(admitted) >= 10 and regrants >= 5
    assert remote.counters == local.counters
    assert remote.counters["regrants_served"] >= 5 and remote.counters["grants_sent"] > 20


def test_an_answer_names_one_slot_per_row_and_the_clock_once_started() -> None:
    scenario, dem = small_scenario(4, scenario=PAPER_SAFE)
    clock = wave_slot_design(scenario, design(scenario))
    desk = WaveDesk(wave_slot_reservation(scenario, clock), ["0", "1", "2", "3"], PLANT,
                    tracker_params(scenario))
    plant = _Plant()
    obs = FakeObs(0.0, np.array([0]), np.array([dem.routes[0][0]]), np.array([False]),
                  np.array([-100.0]), np.array([10.0]))
    _grants, fields = desk.tick(tick_message(plant.header("tick", 0.0), obs, 0, 0.1, None, []),  # type: ignore[arg-type]
                                [], 0)
    assert fields["slots"] == (None,) and fields["clock_t_s"] is None
    assert desk.admit(0, dem.routes[0], dem.route_moves[0], 0.1)
    obs1 = FakeObs(0.1, np.array([0]), np.array([dem.routes[0][0]]), np.array([True]),
                   np.array([-100.0]), np.array([10.0]))
    grants, fields = desk.tick(tick_message(plant.header("tick", 0.1), obs1, 1, 0.2, 1.0, []),  # type: ignore[arg-type]
                               [], 0)
    assert [v for v, _ in grants] == ["0"]
    assert fields["slots"] == (desk.wave.grants[0][0][1],)
    assert fields["clock_t_s"] == pytest.approx(0.2) and fields["clock_psi_rad"] is not None
    ack = desk.ack(tick_message(plant.header("tick", 0.1), obs1, 1, 0.2, 1.0, []), 0, **fields)  # type: ignore[arg-type]
    assert ack.granted == (("0", grants[0][1].grant_id),) and not ack.admit
