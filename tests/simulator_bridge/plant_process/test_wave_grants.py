"""The plant node's half-wave slot manager on the wire (no zenoh): grants out, re-grants in, and
the agent's side (:class:`agent.onboard.crest_grants.CrestGrants`) taking them; against the
scheduler driven directly, as the in-process run drives it."""

from __future__ import annotations

import copy
import math

import numpy as np
import pytest

from agent import wire
from agent.controller.factory import tracker_params
from agent.coordination.phase import TWO_PI
from agent.design.network_design import design
from agent.onboard.crest_grants import CrestGrants
from agent.scenario.model import PAPER_SAFE
from agent.wire.slot_msgs import SlotGrantMsg
from simulator_bridge.plant_process.plant_run import small_scenario
from simulator_bridge.plant_process.wave_grants import WaveGrantDesk
from simulator_bridge.runs.kuramoto_episode import (
    regrant_missed,
    wave_slot_design,
    wave_slot_reservation,
)
from tests.helpers import FakeObs

NET = "kvwave"
PLANT = "plant"


def _setup() -> tuple[WaveGrantDesk, list[int], float, dict[str, int], list[str]]:
    """A desk on paper-safe's half-wave clock with two vehicles admitted on one entry one crest
    apart (``t = 0`` and one period later); their ids, the period, segment index by id, ids."""
    scenario, dem = small_scenario(16, scenario=PAPER_SAFE)
    clock = wave_slot_design(scenario, design(scenario))
    vids = [str(i) for i in range(dem.n)]
    desk = WaveGrantDesk(wave_slot_reservation(scenario, clock), dem, vids, PLANT,
                         tracker_params(scenario))
    first = 0
    second = next(i for i in range(1, dem.n) if np.array_equal(dem.routes[i], dem.routes[0]))
    period = TWO_PI / desk.wave.omega_rad_s
    assert desk.wave.admit(first, dem.routes[first], dem.route_moves[first], 0.0)
    assert desk.wave.admit(second, dem.routes[second], dem.route_moves[second], period)
    seg_index = {s.id: s.index for s in clock.network.segments}
    seg_ids = [s.id for s in clock.network.segments]
    return desk, [first, second], period, seg_index, seg_ids


def _state(vid: str, step: int, t_s: float, seg_id: str, *, entered: bool,
           grant_id: int | None = None) -> wire.StateMsg:
    return wire.StateMsg(
        sender_id=PLANT, epoch=1, seq=step, stamp_ns=round(t_s * 1e9), vehicle_id=vid,
        step=step, t_s=t_s, segment_id=seg_id, s_m=-100.0, speed_mps=10.0, accel_mps2=0.0,
        entered_network=entered, entered_segment=entered, grant_id=grant_id,
    )


def _payloads(msgs: list[tuple[str, SlotGrantMsg]], vid: str) -> list[tuple[str, bytes]]:
    key = wire.slot_key(NET, wire.KeyKind.SLOT_GRANT, PLANT, vid)
    return [(key, wire.encode(m)) for v, m in msgs if v == vid]


def test_entry_grants_give_the_in_process_crests() -> None:
    desk, (a, b), period, seg_index, seg_ids = _setup()
    twin = copy.deepcopy(desk.wave)  # driven as follow_grants does in-process
    entry = int(desk.demand.routes[a][0])
    dt = desk.wave.dt_s
    obs = FakeObs(period, np.array([a, b]), np.array([entry, entry]), np.array([True, True]))
    out = desk.step(obs, {})  # type: ignore[arg-type]
    assert [v for v, _ in out] == [str(a), str(b)]
    for vid in (a, b):
        twin.enter(vid, entry)
    for vid, msg in out:
        assert msg.take_hop == 0 and msg.confirmed and msg.manager_id == PLANT
        assert [(h.lane, k) for h, k in zip(msg.hops, msg.slots, strict=True)] == \
            twin.grants[int(vid)]
        crests = CrestGrants(vid, PLANT, desk.wave.omega_rad_s, seg_index, epoch=7)
        crests.take(_payloads(out, vid), 0)
        st = _state(vid, 1, period + dt, seg_ids[entry], entered=False, grant_id=msg.grant_id)
        assert not crests.waiting_for(st)
        theta = crests.apply(st, st.t_s)
        want = twin.phase(int(vid), entry, period + dt)
        assert theta is not None and want is not None
        assert theta == pytest.approx(want, abs=1e-9)
        assert not crests.ungranted
    # the second vehicle rides one crest behind the first (the same lane)
    assert out[1][1].slots[0] == out[0][1].slots[0] + desk.wave.lane_sep


def test_regrant_moves_the_vehicle_and_its_follower() -> None:
    desk, (a, b), period, seg_index, seg_ids = _setup()
    entry = int(desk.demand.routes[a][0])
    obs = FakeObs(period, np.array([a, b]), np.array([entry, entry]), np.array([True, True]))
    first = dict(desk.step(obs, {}))  # type: ignore[arg-type]
    twin = copy.deepcopy(desk.wave)
    crests = CrestGrants(str(a), PLANT, desk.wave.omega_rad_s, seg_index, epoch=7)
    crests.take(_payloads(list(first.items()), str(a)), 0)
    t1 = period + desk.wave.dt_s
    crests.apply(_state(str(a), 1, t1, seg_ids[entry], entered=False), t1)
    # its slot check flagged a miss: the request, sent before its command
    req = crests.regrant_request(_state(str(a), 1, t1, seg_ids[entry], entered=False))
    assert req is not None and req.regrant and req.hops[0].lane == entry
    assert req.earliest_slot == first[str(a)].slots[0] + 1
    assert crests.ungranted  # it holds until the answer is in
    key = wire.slot_key(NET, wire.KeyKind.SLOT_REQUEST, PLANT, str(a))
    forged = wire.slot_key(NET, wire.KeyKind.SLOT_REQUEST, PLANT, str(b))  # sender is not b
    regrants = desk.requests([(key, wire.encode(req)), (forged, wire.encode(req))], 0)
    assert regrants == {a: (entry, True)} and desk.counters["requests_dropped"] == 1
    obs1 = FakeObs(t1, np.array([a, b]), np.array([entry, entry]), np.array([False, False]))
    out = dict(desk.step(obs1, regrants))  # type: ignore[arg-type]
    # what the in-process run does (follow_grants)
    assert regrant_missed(twin, tracker_params(PAPER_SAFE), obs1, 0) == [a, b]  # type: ignore[arg-type]
    assert set(out) == {str(a), str(b)}
    for vid, msg in out.items():
        assert [(h.lane, k) for h, k in zip(msg.hops, msg.slots, strict=True)] == \
            twin.grants[int(vid)]
    assert out[str(a)].slots[0] > first[str(a)].slots[0]
    assert out[str(b)].slots[0] >= max(first[str(b)].slots[0],
                                       out[str(a)].slots[0] + desk.wave.lane_sep)
    crests.take(_payloads(list(out.items()), str(a)), 0)
    t2 = t1 + desk.wave.dt_s
    st2 = _state(str(a), 2, t2, seg_ids[entry], entered=False, grant_id=out[str(a)].grant_id)
    theta = crests.apply(st2, t2)
    assert theta == pytest.approx(twin.phase(a, entry, t2), abs=1e-9)
    assert not crests.ungranted
    # a late request (the vehicle is on another segment by now) is dropped, nothing moves
    other = int(desk.demand.routes[a][1])
    obs2 = FakeObs(t2, np.array([a]), np.array([other]), np.array([False]))
    assert desk.step(obs2, {a: (entry, True)}) == []  # type: ignore[arg-type]
    assert desk.counters["requests_dropped"] == 2


def test_an_agent_without_its_grant_holds() -> None:
    desk, (a, _b), period, seg_index, seg_ids = _setup()
    entry = int(desk.demand.routes[a][0])
    crests = CrestGrants(str(a), PLANT, desk.wave.omega_rad_s, seg_index, epoch=7)
    seg = seg_ids[entry]
    crests.apply(_state(str(a), 0, 0.0, seg, entered=True), 0.0)
    assert not crests.ungranted  # the entry step rides the selected crest, as in-process
    # the grant of the entry is lost: the next step holds
    crests.apply(_state(str(a), 1, 0.1, seg, entered=False, grant_id=3), 0.1)
    assert crests.ungranted and crests.counters["missing"] == 1
    # it arrives late (one step): taken at the next step, at the crest of that time
    obs = FakeObs(period, np.array([a]), np.array([entry]), np.array([True]))
    out = desk.step(obs, {})  # type: ignore[arg-type]
    crests.take(_payloads(out, str(a)), 0)
    gid = out[0][1].grant_id
    t = period + 0.3
    theta = crests.apply(_state(str(a), 2, t, seg, entered=False, grant_id=gid), t)
    k = out[0][1].slots[0]
    psi = desk.wave.psi_at(t)
    assert theta is not None and psi is not None
    assert math.isclose(theta, psi - TWO_PI * k, abs_tol=1e-9)
    assert not crests.ungranted
    # a grant for a segment it has left is dropped; on the next segment it holds without one
    nxt = seg_ids[int(desk.demand.routes[a][1])]
    crests = CrestGrants(str(a), PLANT, desk.wave.omega_rad_s, seg_index, epoch=7)
    crests.take(_payloads(out, str(a)), 0)
    assert crests.apply(_state(str(a), 3, t + 0.1, nxt, entered=True, grant_id=gid),
                        t + 0.1) is None
    assert crests.counters["stale"] == 1
    crests.apply(_state(str(a), 4, t + 0.2, nxt, entered=False, grant_id=gid), t + 0.2)
    assert crests.ungranted


def test_agent_run_holds_its_vehicle_without_a_grant() -> None:
    from agent.onboard.control import AgentRun
    from agent.runtime.process_config import AgentConfig

    agent = AgentRun(AgentConfig(vehicle="0", connect=("tcp/127.0.0.1:7447",),
                                 controller="kuramoto-slots"), PAPER_SAFE)
    assert agent.crests is not None
    assert agent.dsg.wavelength_m == pytest.approx(design(PAPER_SAFE).wavelength_m / 2)
    net = agent.dsg.network
    seg = net.segments[net.entries[0]]
    s0 = -seg.length_m + 5.0
    for step in range(3):
        st = wire.StateMsg(
            sender_id=PLANT, epoch=1, seq=step, stamp_ns=round(step * 0.1 * 1e9),
            vehicle_id="0", step=step, t_s=step * 0.1, segment_id=seg.id,
            s_m=s0 + step, speed_mps=10.0, accel_mps2=0.0,
            entered_network=step == 0, entered_segment=step == 0,
        )
        _phase, cmd = agent.on_state(st)
        assert math.isfinite(cmd.jerk_mps3)
    assert agent.step_errors == 0
    assert agent.crests.counters["hold_steps"] == 2  # steps 1 and 2: no grant taken
    assert agent.crests.counters["resend_requests"] == 1  # asked again at step 1
    assert agent.slot_request is None or not agent.slot_request.regrant
    assert agent.report()["crest_grants"]["hold_steps"] == 2


def test_a_held_vehicle_asks_for_its_grant_again() -> None:
    """A restarted agent (or one whose grant was lost) holds and asks for its grant anew; the
    manager sends the current one again and the vehicle rides it."""
    from agent.onboard.crest_grants import RESEND_EVERY_STEPS

    desk, (a, _b), period, seg_index, seg_ids = _setup()
    entry = int(desk.demand.routes[a][0])
    seg = seg_ids[entry]
    obs = FakeObs(period, np.array([a]), np.array([entry]), np.array([True]))
    sent = desk.step(obs, {})  # type: ignore[arg-type]  # its grant: never received
    crests = CrestGrants(str(a), PLANT, desk.wave.omega_rad_s, seg_index, epoch=9)
    gid = sent[0][1].grant_id
    asks = []
    for step in range(1, RESEND_EVERY_STEPS + 2):
        t = period + 0.1 * step
        crests.apply(_state(str(a), step, t, seg, entered=False, grant_id=gid), t)
        assert crests.ungranted
        asks.append(crests.resend_request(_state(str(a), step, t, seg, entered=False)))
    assert [m is not None for m in asks] == [True] + [False] * (RESEND_EVERY_STEPS - 1) + [True]
    req = asks[0]
    assert req is not None and not req.regrant
    key = wire.slot_key(NET, wire.KeyKind.SLOT_REQUEST, PLANT, str(a))
    requests = desk.requests([(key, wire.encode(req))], 0)
    assert requests == {a: (entry, False)} and desk.counters["resend_requests"] == 1
    t = period + 0.1 * (RESEND_EVERY_STEPS + 1)
    before = list(desk.wave.grants[a])
    again = desk.step(FakeObs(t, np.array([a]), np.array([entry]), np.array([False])),  # type: ignore[arg-type]
                      requests)
    assert [v for v, _ in again] == [str(a)] and desk.wave.grants[a] == before  # no new slots
    crests.take(_payloads(again, str(a)), 0)
    t2 = t + 0.1
    theta = crests.apply(
        _state(str(a), 99, t2, seg, entered=False, grant_id=again[0][1].grant_id), t2)
    assert theta == pytest.approx(desk.wave.phase(a, entry, t2), abs=1e-9)
    assert not crests.ungranted
