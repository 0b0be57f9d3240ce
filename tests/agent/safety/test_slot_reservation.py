"""Route slot reservation (agent/safety/slot_reservation.py) against closed-form cases on the paper
grid geometry: links of 90 m, boxes of 10 m (a right turn 5 pi / 2 m), lambda = 100/3 m,
offsets 0 on horizontal and pi on vertical roads."""

from __future__ import annotations

import math

import numpy as np
import pytest

from agent.coordination.phase import TWO_PI
from agent.safety.slot_reservation import SlotReservation, next_slot, route_slots

LAM = 100.0 / 3.0
TURN = 10.0 * math.pi / 4.0  # quarter circle of radius 5 m
DT = 0.1
V_D = 32.0 / 3.0
OMEGA = TWO_PI * V_D / LAM


def test_next_slot_straight_is_three_waves_on() -> None:
    # 10 m of box + 90 m of link = 3 wavelengths, same offset: k + 3.
    assert next_slot(7, 0.0, 0.0, 100.0, LAM) == 10
    assert next_slot(7, math.pi, math.pi, 100.0, LAM) == 10


def test_next_slot_right_turn_takes_the_nearest_wave() -> None:
    # 0 -> pi road: 2.9356 waves of travel against a half-wave offset: the nearest slot is
    # 2 waves on (it catches up half a wave); pi -> 0: 3 waves on (it falls back half a wave).
    d = TURN + 90.0
    assert (d / LAM - 0.5) == pytest.approx(2.4356, abs=1e-4)
    assert next_slot(0, 0.0, math.pi, d, LAM) == 2
    assert next_slot(0, math.pi, 0.0, d, LAM) == 3


def _geometry() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    # segments 0 (entry, 200 m, horizontal), 1 (link, 90 m, horizontal), 2 (link, vertical)
    offsets = np.array([0.0, 0.0, math.pi])
    seg_len = np.array([200.0, 90.0, 90.0])
    move_len = np.array([10.0, TURN])  # move 0: straight 0 -> 1, move 1: right 0 -> 2
    return offsets, seg_len, move_len


def test_route_slots_chain() -> None:
    offsets, seg_len, move_len = _geometry()
    got = route_slots(6, np.array([0, 1, -1]), np.array([-1, 0, -1]), offsets, LAM, seg_len,
                      move_len)
    assert got == [(0, 6), (1, 9)]
    got = route_slots(6, np.array([0, 2]), np.array([-1, 1]), offsets, LAM, seg_len, move_len)
    assert got == [(0, 6), (2, 8)]


def test_route_slots_count_each_segment_in_its_own_waves() -> None:
    # segment 1 with lambda_1 = 25 m: 10 m box + 90 m link = 4 of its waves (not 3 of lambda)
    offsets, seg_len, move_len = _geometry()
    lams = np.array([LAM, 25.0, LAM])
    got = route_slots(6, np.array([0, 1]), np.array([-1, 0]), offsets, lams, seg_len, move_len)
    assert got == [(0, 6), (1, 10)]
    # one wavelength per segment, all equal: the scalar's slots
    same = route_slots(6, np.array([0, 2]), np.array([-1, 1]), offsets, np.full(3, LAM),
                       seg_len, move_len)
    assert same == route_slots(6, np.array([0, 2]), np.array([-1, 1]), offsets, LAM, seg_len,
                               move_len)
    # the entry's crest is on its own wavelength: 200 m at lambda_0 = 25 m is 8 whole waves, so
    # a crest passes the entry start when the mean phase is at the entry's offset
    g = SlotReservation(offsets, np.array([25.0, LAM, LAM]), seg_len, move_len,
                        TWO_PI * V_D / 25.0, DT)
    g.observe(0.0, 0.0)
    assert g.entry_slot(0, 0.0) == 8


def _gate(defer: int = 0) -> SlotReservation:
    offsets, seg_len, move_len = _geometry()
    return SlotReservation(offsets, LAM, seg_len, move_len, OMEGA, DT, defer)


def test_crest_and_entry_slot() -> None:
    g = _gate()
    # Psi = the phase of a vehicle at the entry start (-200 m = -6 waves): a crest now.
    g.observe(0.0, 0.0)
    assert g.entry_slot(0, 0.0) == 6  # it crosses the stop line 6 waves on
    # A quarter period later no crest passes; one full period later the next one does.
    period = TWO_PI / OMEGA
    assert g.entry_slot(0, period / 4) is None
    assert g.entry_slot(0, period) == 7


def test_observe_unwraps_by_continuity() -> None:
    g = _gate()
    g.observe(0.0, 3.0)
    # 0.1 s later Psi moved by omega dt and wrapped to the negative side: unwrapped it grows.
    psi = 3.0 + OMEGA * DT
    g.observe(DT, psi - TWO_PI)
    assert g.psi_at(DT) == pytest.approx(psi)


def test_second_vehicle_on_a_taken_slot_is_refused_or_falls_back() -> None:
    route = np.array([0, 1])
    moves = np.array([-1, 0])
    g = _gate()
    g.observe(0.0, 0.0)
    assert g.admit(1, route, moves, 0.0)
    assert not g.admit(2, route, moves, 0.0)  # same crest, same slots
    assert g.slot_taken == 1
    assert not g.admit(3, route, moves, 1.0)  # between crests
    assert g.no_crest == 1
    g2 = _gate(defer=2)
    g2.observe(0.0, 0.0)
    assert g2.admit(1, route, moves, 0.0) and g2.take_deferral(1) == 0
    assert g2.admit(2, route, moves, 0.0) and g2.take_deferral(2) == 1
    assert g2.admit(4, route, moves, 0.0) and g2.take_deferral(4) == 2
    assert not g2.admit(5, route, moves, 0.0)
    assert g2.take_deferral(2) == 0  # handed out once
    assert {(0, 6), (0, 7), (0, 8), (1, 9), (1, 10), (1, 11)} == g2.taken


def test_a_turn_and_a_through_vehicle_landing_on_one_slot() -> None:
    # Segment 2 (vertical) fed by a right turn from entry 0 (horizontal, +2 waves) and straight
    # from entry 1 (vertical, +3). Psi = 0 at t = 0 (a crest of entry 0: slot 6 on it).
    offsets = np.array([0.0, math.pi, math.pi])
    seg_len = np.array([200.0, 200.0, 90.0])
    move_len = np.array([TURN, 10.0])  # move 0: 0 -> 2 right, move 1: 1 -> 2 straight
    g = SlotReservation(offsets, LAM, seg_len, move_len, OMEGA, DT)
    g.observe(0.0, 0.0)
    period = TWO_PI / OMEGA
    # Entry 1's crest half a period later: Psi = pi = its phase at -200 m (pi - 12 pi) mod 2 pi;
    # it crosses its stop line when Psi = 13 pi, slot (13 pi - pi) / 2 pi = 6; on 2: 6 + 3 = 9.
    assert g.entry_slot(1, period / 2) == 6
    assert g.admit(1, np.array([1, 2]), np.array([-1, 1]), period / 2)
    assert g.taken == {(1, 6), (2, 9)}
    # The turner of entry 0's next crest (slot 7) would land on 2 in slot 7 + 2 = 9: refused.
    assert not g.admit(2, np.array([0, 2]), np.array([-1, 0]), period)
    # The one of the crest after (slot 8 -> 10) enters.
    assert g.admit(3, np.array([0, 2]), np.array([-1, 0]), 2 * period)
    assert (2, 10) in g.taken


def test_presets() -> None:
    from agent.scenario.model import PAPER, PAPER_SAFE, Scenario

    for preset in (PAPER, PAPER_SAFE):
        assert preset.supervisor.slot_reservation
        assert preset.supervisor.slot_reservation_defer_waves == 0
    assert not Scenario().supervisor.slot_reservation  # a scenario file starts without it


def test_in_process_only_rules_are_named_for_the_distributed_runs() -> None:
    from agent.scenario.controllers import in_process_only_rules
    from agent.scenario.model import PAPER, PAPER_SAFE

    assert in_process_only_rules(PAPER.supervisor) == ["slot_reservation"]
    assert in_process_only_rules(PAPER_SAFE.supervisor) == ["slot_reservation"]
    off = PAPER_SAFE.supervisor.model_copy(update={"enabled": False})
    assert in_process_only_rules(off) == []
