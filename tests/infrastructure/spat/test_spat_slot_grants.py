"""The grant-derived SPaT read off the half-wave slot scheduler of kuramoto-slots
(infrastructure/spat/slot_grants.py) on the paper-safe grid, against the hand-computed grants
of tests/agent/safety/test_wave_slot_reservation.py: an H0 vehicle admitted at t = 0 holds box
0 at instant 12 (then boxes 1 and 2 at 18 and 24), a V0 vehicle admitted at t = 0 finds 12
taken and holds box 0 at 13 (then boxes 3 and 6 at 19 and 25)."""

from __future__ import annotations

import functools

import msgspec
import numpy as np
import pytest

from agent.coordination.phase import TWO_PI
from agent.design.network_design import Design, design
from agent.safety.wave_clock import half_wave_design
from agent.safety.wave_slot_reservation import WaveSlotReservation
from agent.scenario.model import PAPER_SAFE
from agent.wire.slot_msgs import SlotGrantMsg, SlotHopWire, SlotRevokeMsg, SlotRevokeReason
from agent.wire.spat_model import GREEN, RED
from infrastructure.spat.check import conflicting_green_pairs
from infrastructure.spat.grant_build import build_grant_spat
from infrastructure.spat.grant_ledger import GrantLedger
from infrastructure.spat.grant_windows import grant_schedule, grant_windows
from infrastructure.spat.plan import GROUP_H, GROUP_V, SpatNodeConfig, signal_specs
from infrastructure.spat.slot_grants import box_clocks, grant_timing, held_instants

ATOL_S = 1e-9
H0, H0_MOVES = np.array([0, 1, 2, 3]), np.array([-1, 0, 3, 6])
V0 = np.array([12, 13, 14, 15])


@functools.cache
def _designs() -> tuple[Design, Design]:
    d = design(PAPER_SAFE)
    return d, half_wave_design(d)


def _moves(route: np.ndarray) -> np.ndarray:
    net = _designs()[1].network
    out = [-1]
    for p, r in zip(route[:-1].tolist(), route[1:].tolist(), strict=True):
        out.append(next(m.index for m in net.movements
                        if m.from_segment == p and m.to_segment == r))
    return np.array(out)


def _gate() -> WaveSlotReservation:
    h = _designs()[1]
    # the crest at the head (the lead rule), not the reach admission: crests 12 and 13 below
    g = WaveSlotReservation(h.network, h.offsets_rad, h.wavelengths_m, h.omega_rad_s, 0.1,
                            admit_reach_mps=0.0)
    g.observe(0.0, 0.0)
    assert g.admit(0, H0, H0_MOVES, 0.0)
    assert g.admit(1, V0, _moves(V0), 0.0)
    return g


def test_held_instants_and_clock_of_the_scheduler() -> None:
    d, h = _designs()
    net = h.network
    g = _gate()
    held = held_instants(g, net)
    ids = [i.id for i in net.intersections]
    assert held[ids[0]] == {12: GROUP_H, 13: GROUP_V}
    assert held[ids[1]] == {18: GROUP_H} and held[ids[2]] == {24: GROUP_H}
    assert held[ids[3]] == {19: GROUP_V} and held[ids[6]] == {25: GROUP_V}
    assert all(not held[i] for i in (ids[4], ids[5], ids[7], ids[8]))
    clocks = box_clocks(g, net, 5.0)
    period = TWO_PI / h.omega_rad_s
    # every half-wave offset of the grid is 0: instant n crosses the stop line at n P
    assert clocks[ids[0]].stop_line_time_s(12, GROUP_H) == pytest.approx(12 * period, abs=ATOL_S)
    assert clocks[ids[0]].stop_line_time_s(13, GROUP_V) == pytest.approx(13 * period, abs=ATOL_S)
    # the two crossing grants of box 0: windows around 12 P and 13 P, all-red S / v between
    timing = grant_timing(h, PAPER_SAFE, SpatNodeConfig())
    spec = signal_specs(d)[0]
    wins = grant_windows(spec, timing, held[ids[0]], clocks[ids[0]])
    (wh,), (wv,) = wins[GROUP_H], wins[GROUP_V]
    half = (period - 6.0 / h.speed_mps) / 2.0
    assert wh.green_start_s == pytest.approx(12 * period - half, abs=ATOL_S)
    assert wh.red_start_s == pytest.approx(12 * period + half, abs=ATOL_S)
    assert wv.green_start_s - wh.red_start_s == pytest.approx(6.0 / h.speed_mps, abs=ATOL_S)
    sched = grant_schedule(spec, timing, held[ids[0]], clocks[ids[0]], 12 * period)
    assert (sched[GROUP_H][0].state, sched[GROUP_V][0].state) == (GREEN, RED)


def test_grant_spat_of_the_whole_grid_passes_the_check() -> None:
    d, h = _designs()
    g = _gate()
    specs = signal_specs(d)
    timing = grant_timing(h, PAPER_SAFE, SpatNodeConfig())
    period = TWO_PI / h.omega_rad_s
    held = held_instants(g, h.network)
    for t in np.arange(0.0, 30 * period, 0.1):
        msg = build_grant_spat(specs, timing, held, box_clocks(g, h.network, float(t)),
                               float(t), 0)
        assert conflicting_green_pairs(msg, specs) == []
    # the idle intersection 4 shows red to both approaches, its red of unknown end
    msg = build_grant_spat(specs, timing, held, box_clocks(g, h.network, 0.0), 0.0, 0)
    ist = msg.intersections[4]
    assert all(len(ms.state_time_speed) == 1 and ms.state_time_speed[0].event_state == RED
               for ms in ist.states)


def test_no_clock_before_the_scheduler_observed_a_phase() -> None:
    h = _designs()[1]
    g = WaveSlotReservation(h.network, h.offsets_rad, h.wavelengths_m, h.omega_rad_s, 0.1)
    assert box_clocks(g, h.network, 0.0) == {}
    assert all(not v for v in held_instants(g, h.network).values())


def test_one_box_instant_held_twice_is_refused() -> None:
    h = _designs()[1]
    g = _gate()
    g.grants[7] = [(12, 12)]  # a V0 record at box 0's instant 12, already H0's (never granted)
    with pytest.raises(ValueError, match="instant 12 held by vehicles 0 and 7"):
        held_instants(g, h.network)


# --------------------------------------------------------------------------- grants on the wire


def _grant_msg(g: WaveSlotReservation, vid: int, grant_id: int, t_s: float,
               slots: list[int] | None = None) -> SlotGrantMsg:
    """The plant node's message of ``vid``'s grant (simulator_bridge/plant_process/wave_grants)."""
    seq = g.grants[vid]
    hops = tuple(SlotHopWire(node=s, movement=-1 if h == 0 else 0, lane=s,
                             min_step_slots=0 if h == 0 else 1, max_step_slots=0 if h == 0 else 99)
                 for h, (s, _k) in enumerate(seq))
    return SlotGrantMsg(
        sender_id="plant", epoch=1, seq=grant_id, stamp_ns=round(t_s * 1e9),
        vehicle_id=f"v{vid}", manager_id="plant", request_id=0, grant_id=grant_id, hops=hops,
        slots=tuple(slots or [k for _s, k in seq]), issued_s=t_s, expires_s=t_s,
        confirmed=True, take_hop=0, clock_t_s=t_s, clock_psi_rad=g.psi_at(t_s),
    )


def test_ledger_of_wire_grants_agrees_with_the_scheduler() -> None:
    h = _designs()[1]
    net = h.network
    g = _gate()
    led = GrantLedger(net, h.offsets_rad, h.omega_rad_s)
    assert led.held(0.0) == {i.id: {} for i in net.intersections} and led.clocks(0.0) == {}
    assert led.take(_grant_msg(g, 0, 1, 0.0)) and led.take(_grant_msg(g, 1, 2, 0.0))
    assert led.held(1.0) == held_instants(g, net)
    assert led.clocks(3.0) == box_clocks(g, net, 3.0)
    # an older grant of a vehicle is ignored, a newer one (a re-grant) replaces it
    assert not led.take(_grant_msg(g, 0, 1, 0.0))
    later = [k + 2 for _s, k in g.grants[0]]
    assert led.take(_grant_msg(g, 0, 3, 0.5, later))
    i0 = net.intersections[0].id
    assert led.held(1.0)[i0] == {14: GROUP_H, 13: GROUP_V}
    # a revoke of another grant id does nothing; of the held one drops it
    revoke = SlotRevokeMsg(sender_id="plant", epoch=1, seq=9, stamp_ns=10**9, vehicle_id="v1",
                           manager_id="plant", grant_id=1, reason=SlotRevokeReason.REVOKED,
                           t_s=1.0)
    assert not led.revoke(revoke)
    assert led.revoke(msgspec.structs.replace(revoke, grant_id=2))
    assert led.held(1.0)[i0] == {14: GROUP_H}
    # forgotten once its last box instant is keep_s in the past
    period = TWO_PI / h.omega_rad_s
    assert led.held(later[-2] * period + 59.0)[i0] == {14: GROUP_H}
    assert led.held(later[-2] * period + 61.0)[i0] == {}
    assert led.counts == {"grants": 3, "stale": 1, "revoked": 1, "refused": 0, "forgotten": 1}


def test_ledger_refuses_hops_that_are_not_segments() -> None:
    h = _designs()[1]
    g = _gate()
    led = GrantLedger(h.network, h.offsets_rad, h.omega_rad_s)
    msg = _grant_msg(g, 0, 1, 0.0)
    bad = msgspec.structs.replace(
        msg, hops=(msgspec.structs.replace(msg.hops[0], node=5), *msg.hops[1:]))
    assert not led.take(bad) and led.counts["refused"] == 1
