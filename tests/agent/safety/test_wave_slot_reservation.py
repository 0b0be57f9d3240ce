"""The half-wave slot scheduler (agent/safety/wave_slot_reservation.py) against hand-computed
schedules on the paper-safe grid.

Half-wave clock of paper-safe: lambda/2 = 50/3 m, so the 200 m entry segment is 12 waves, a
straight hop (10 m box + 90 m link) 6 waves and a right turn (7.854 m + 90 m) 5.871, nearest 6;
every offset doubles to 0 (mod 2 pi), so a slot k on a segment crosses its box at instant k.
Road H0 is segments 0 -> 1 -> 2 -> 3 (boxes 0, 1, 2), road V0 is 12 -> 13 -> 14 -> 15 (boxes 0,
3, 6); they cross in box 0."""

from __future__ import annotations

import functools
import math
import random

import numpy as np
import pytest

from agent.coordination.phase import TWO_PI
from agent.design.network_design import Design, design
from agent.safety.wave_clock import (
    WAVE_SLOT_SPEED_MARGIN,
    fastest_half_wave_design,
    half_wave_design,
    lane_separation,
    scenario_speed_margin,
    slot_clock,
    slow_crossing_extra,
    speed_up_distance_m,
)
from agent.safety.wave_slot_reservation import WaveSlotReservation
from agent.scenario.model import PAPER, PAPER_SAFE
from tests.helpers import granted_crests_by_segment

H0 = np.array([0, 1, 2, 3])
H0_MOVES = np.array([-1, 0, 3, 6])
V0 = np.array([12, 13, 14, 15])


@functools.cache
def _half() -> Design:
    return half_wave_design(design(PAPER_SAFE))


def _moves(route: np.ndarray) -> np.ndarray:
    net = _half().network
    out = [-1]
    for p, r in zip(route[:-1].tolist(), route[1:].tolist(), strict=True):
        m = [mv.index for mv in net.movements if mv.from_segment == p and mv.to_segment == r]
        out.append(m[0])
    return np.array(out)


def _gate(lane_sep: int = 1, defer: int = 5, admit_rule: str | None = None,
          admit_lead: int | None = None, reach: float | None = 0.0) -> WaveSlotReservation:
    """The scheduler on the half-wave clock; ``reach`` 0 (the schedules below): the head's first
    candidate is the crest at its position (``admit_lead``), None: the shipped reach rule."""
    h = _half()
    g = WaveSlotReservation(h.network, h.offsets_rad, h.wavelengths_m, h.omega_rad_s, 0.1,
                            lane_sep=lane_sep, max_defer_waves=defer, admit_rule=admit_rule,
                            admit_lead=admit_lead, admit_reach_mps=reach)
    g.observe(0.0, 0.0)
    return g


def _block(g: WaveSlotReservation, *keys: tuple[int, int]) -> None:
    """Box instants held by a vehicle that is not in the test (id -1)."""
    for key in keys:
        g._box[key] = (-1, 0)


def test_half_wave_design_halves_the_wave_and_doubles_the_clock() -> None:
    d = design(PAPER_SAFE)
    h = half_wave_design(d)
    assert h.wavelength_m == pytest.approx(d.wavelength_m / 2)
    assert h.omega_rad_s == pytest.approx(2 * d.omega_rad_s)
    assert h.speed_mps == pytest.approx(d.speed_mps)  # omega lambda / 2 pi unchanged
    assert set(np.round(d.offsets_rad, 9).tolist()) == {0.0, round(math.pi, 9)}
    assert np.all(h.offsets_rad == 0.0)  # 0 and pi both double to 0 (mod 2 pi)
    assert h.safety_gap_s == d.safety_gap_s  # the design gap g stays the measure
    m = half_wave_design(d, 0.02)
    assert m.speed_mps == pytest.approx(0.98 * d.speed_mps)
    # the crossing gap (lambda/2 - S)/v widens by 1/0.98: 1.0 s -> 1.0204 s
    assert (m.wavelength_m * 2 / 2 - 6.0) / m.speed_mps == pytest.approx(1.0 / 0.98)
    with pytest.raises(ValueError, match="speed_margin"):
        half_wave_design(d, 0.6)


def test_fastest_half_wave_design_hand_computed() -> None:
    # paper-safe: S = 6 m, g = 1 s, limit 13.89 m/s, 100 m between mapping origins. Half waves
    # 100/n: n = 4 (25 m) and 5 (20 m) both allow the limit ((25-6)/1 = 19, (20-6)/1 = 14 m/s),
    # n = 6 (16.67 m) only 10.67 m/s; the tie goes to the shorter slot period 20 m / 13.89 m/s.
    d = design(PAPER_SAFE)
    limit = PAPER_SAFE.speed_limit_mps
    f = fastest_half_wave_design(d, speed_limit_mps=limit, target_gap_s=1.0, spacing_m=100.0)
    assert f.wavelength_m == pytest.approx(20.0)
    assert f.speed_mps == pytest.approx(limit)
    assert f.omega_rad_s == pytest.approx(TWO_PI * limit / 20.0)
    assert f.safety_gap_s == 1.0  # the guaranteed gap; crests are (20 - 6)/13.89 = 1.008 s apart
    assert np.all(f.offsets_rad == 0.0)
    # a margin lowers the speed as half_wave_design does; a headroom caps it below the limit
    m = fastest_half_wave_design(d, speed_limit_mps=limit, target_gap_s=1.0, spacing_m=100.0,
                                 speed_margin=0.03, headroom_ratio=0.2)
    assert m.wavelength_m == pytest.approx(20.0)  # 16.67 m gives 10.67 < 11.57 m/s
    assert m.speed_mps == pytest.approx(0.97 * limit / 1.2)
    # g = 2 s: 20 m allows 7 m/s, 25 m 9.5, 33.3 m 13.67 (under the limit), 50 m the limit
    two = fastest_half_wave_design(d, speed_limit_mps=limit, target_gap_s=2.0, spacing_m=100.0)
    assert two.wavelength_m == pytest.approx(50.0)
    assert two.speed_mps == pytest.approx(limit)
    with pytest.raises(ValueError, match="target_gap_s"):
        fastest_half_wave_design(d, speed_limit_mps=limit, target_gap_s=0.0, spacing_m=100.0)
    with pytest.raises(ValueError, match="longer than S"):
        fastest_half_wave_design(d, speed_limit_mps=limit, target_gap_s=1.0, spacing_m=5.0)


def test_slot_clock_halves_the_design_wave_unless_a_headroom_is_set(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    import agent.safety.wave_clock as wave_clock

    paper = slot_clock(PAPER, design(PAPER))
    assert paper.wavelength_m == pytest.approx(10.0)  # the paper's lambda = 20 m, halved
    assert paper.speed_mps == pytest.approx(10.0 * (1 - WAVE_SLOT_SPEED_MARGIN))
    d = design(PAPER_SAFE)
    safe = slot_clock(PAPER_SAFE, d)
    assert safe.wavelength_m == pytest.approx(d.wavelength_m / 2)
    assert safe.speed_mps == pytest.approx(d.speed_mps * (1 - scenario_speed_margin(PAPER_SAFE)))
    # the paper preset (no design gap) and paper-safe (a design gap) have a margin each
    monkeypatch.setattr(wave_clock, "GAP_DESIGN_SPEED_MARGIN", 0.0125)
    assert slot_clock(PAPER_SAFE, d).speed_mps == pytest.approx(d.speed_mps * (1 - 0.0125))
    assert slot_clock(PAPER, design(PAPER)).speed_mps == pytest.approx(paper.speed_mps)
    monkeypatch.setattr(wave_clock, "WAVE_SLOT_SPEED_HEADROOM", 0.2)
    fast = slot_clock(PAPER_SAFE, d)  # 13.89/1.2 = 11.57 m/s on lambda/2 = 20 m, less 1.25 %
    assert fast.wavelength_m == pytest.approx(20.0)
    assert fast.speed_mps == pytest.approx(PAPER_SAFE.speed_limit_mps / 1.2 * (1 - 0.0125))
    assert slot_clock(PAPER, design(PAPER)).wavelength_m == pytest.approx(10.0)  # no target


def test_lane_separation_closed_form() -> None:
    # paper: lambda/2 = 10 m, need max(6, 4 + max(1, 0.4) * 10) = 14 m -> 2 crests
    assert lane_separation(10.0, 4.0, 6.0, 0.4, 10.0) == 2
    # paper-safe: lambda/2 = 16.67 m, need max(6, 4 + 1.0 * 10.67) = 14.67 m -> 1 crest
    assert lane_separation(50.0 / 3.0, 4.0, 6.0, 1.0, 32.0 / 3.0) == 1
    # a 2 s gap at 10 m/s: 24 m on 10 m crests -> 3
    assert lane_separation(10.0, 4.0, 6.0, 2.0, 10.0) == 3
    # exactly one crest of room is enough (slow: the 6 m headway binds)
    assert lane_separation(10.0, 4.0, 10.0, 0.0, 6.0) == 1
    with pytest.raises(ValueError, match="half_wavelength_m"):
        lane_separation(0.0, 4.0, 6.0, 1.0, 10.0)


def test_crossing_vehicle_takes_the_next_instant_of_the_box() -> None:
    g = _gate()
    # Psi = 0 at t = 0: a crest is at every entry start; entry slot 12 (200 m = 12 waves)
    assert g.admit(0, H0, H0_MOVES, 0.0)
    assert g.grants[0] == [(0, 12), (1, 18), (2, 24), (3, 30)]
    assert g.box_taken == {(0, 12), (1, 18), (2, 24)}
    g.enter(0, 0)
    # V0 also reaches box 0 at instant 12: shifted by one crest, it crosses at 13
    assert g.admit(1, V0, _moves(V0), 0.0)
    assert g.grants[1] == [(12, 13), (13, 19), (14, 25), (15, 31)]
    assert g.report()["deferred"] == 1
    # the controller is given the granted crest: theta = Psi(t) - 2 pi k
    g.enter(1, 12)
    assert g.phase(1, 12, 0.1) == pytest.approx(g.omega_rad_s * 0.1 - TWO_PI * 13)
    assert g.phase(1, 13, 0.1) == pytest.approx(g.omega_rad_s * 0.1 - TWO_PI * 19)
    assert g.phase(1, 0, 0.1) is None  # not on its route


def test_follower_on_an_entry_never_gets_a_crest_before_its_leader() -> None:
    g = _gate()
    for vid in (10, 11, 12):  # three V0 vehicles at t = 0: crests 12, 13, 14 (FIFO on V0-0)
        assert g.admit(vid, V0, _moves(V0), 0.0)
    assert [g.grants[v][0] for v in (10, 11, 12)] == [(12, 12), (12, 13), (12, 14)]
    # an H0 vehicle finds box 0 taken at 12, 13 and 14: crest 15
    assert g.admit(0, H0, H0_MOVES, 0.0)
    assert g.grants[0][0] == (0, 15)
    # the next H0 vehicle at the next crest (t = one crest period): its own crest 13 is taken
    # in box 0; the first after its leader is 16
    period = TWO_PI / g.omega_rad_s
    g.observe(period, 0.0)  # Psi = 2 pi, wrapped
    assert g.admit(1, H0, H0_MOVES, period)
    assert g.grants[1][0] == (0, 16)


def test_order_rule_stops_an_overtaking_grant() -> None:
    # H0's leader was deferred to crest 15 by a busy box; a follower whose own crest (13) has
    # segment 0 and box 0 free must still come after it (single lane): 16, not 13.
    g = _gate()
    _block(g, (0, 12), (0, 13), (0, 14))  # box 0 busy at 12-14
    assert g.admit(0, H0, H0_MOVES, 0.0)
    assert g.grants[0][0] == (0, 15)
    del g._box[(0, 13)]  # instant 13 frees up (e.g. another route's grant ended)
    period = TWO_PI / g.omega_rad_s
    g.observe(period, 0.0)
    assert g.admit(1, H0, H0_MOVES, period)
    assert g.grants[1][0] == (0, 16)


def test_no_free_shift_waits_outside() -> None:
    g = _gate(defer=2, admit_rule="crest")
    _block(g, (0, 12), (0, 13), (0, 14))
    assert not g.admit(0, H0, H0_MOVES, 0.0)
    assert g.report()["refused_slot_taken"] == 1 and 0 not in g.grants
    assert not g.admit(0, H0, H0_MOVES, 0.05)  # no crest half a step from t = 0.05 s
    assert g.report()["refused_no_crest"] == 1


def test_on_the_wave_a_head_between_crests_takes_the_crest_ahead_of_or_behind_it() -> None:
    """``admit_rule="wave"``: asked at t = 0.3 periods (Psi = 0.6 pi), the crest that passed
    H0's entry start last is 0.3 of a wave past it, just ahead of the head: slot 12 (the 200 m
    segment is 12 waves); ``admit_lead`` counts crests from that one (1: 11 further ahead; -1:
    13, the crest behind); the route follows (+6 a straight hop). The crest rule refuses the
    same ask (no crest within half a step of the start)."""
    period = TWO_PI / _half().omega_rad_s
    t = 0.3 * period
    for rule, lead, want in (("wave", 0, 12), ("wave", 1, 11), ("wave", -1, 13),
                             ("crest", 0, None)):
        g = _gate(admit_rule=rule, admit_lead=lead)
        g.observe(t, 0.6 * math.pi)
        assert g.admit(0, H0, H0_MOVES, t) is (want is not None), rule
        got = g.grants.get(0)
        assert got == (None if want is None else [(0, want), (1, want + 6), (2, want + 12),
                                                  (3, want + 18)]), (rule, lead)
    # exactly on a crest: that crest (t = 0: slot 12) for lead 0, as under the crest rule
    g = _gate(admit_rule="wave", admit_lead=0)
    assert g.wave_slots(H0, H0_MOVES, 0.0)[0] == 12
    assert g.wave_slots(H0, H0_MOVES, -1e-3)[0] == 11  # just before it: the one ahead
    # a box instant taken: shifted as under the crest rule (12 -> 13)
    _block(g, (0, 12))
    g.observe(t, 0.6 * math.pi)
    assert g.admit(1, H0, H0_MOVES, t) and g.grants[1][0] == (0, 13)
    with pytest.raises(ValueError, match="admit_rule"):
        _gate(admit_rule="behind")
    with pytest.raises(ValueError, match="admit_lead"):
        _gate(admit_lead=-2)


def test_shipped_admission_is_on_the_wave_onto_the_first_crest_it_reaches() -> None:
    """The shipped default (chosen on calibration seeds, docs/results/wave_slots.md): a head
    asking between crests is admitted at once, onto the first crest it reaches at its stop
    line at up to the 13.89 m/s limit and 0.75 m/s^2 (tests/agent/safety/test_entry_reach.py):
    from v_d = 32/3 m/s, 4.296 s up and 4.296 s down over 52.75 m each, 94.5 m at the limit
    (6.804 s), 15.397 s = 9.854 crest periods, so it reaches the line 0.3 + 9.854 = 10.154
    crests on: crest 11, one ahead of the crest at its position (12, the lead rule's). The old
    rule (only while a crest passes the head) refused it."""
    period = TWO_PI / _half().omega_rad_s
    g = _gate(reach=None)
    g.observe(0.3 * period, 0.6 * math.pi)
    assert g.admit(0, H0, H0_MOVES, 0.3 * period)
    assert g.grants[0][0] == (0, 11)
    assert g.report()["admit_on_wave"] == 1 and g.report()["admit_lead"] == 0


def test_lane_separation_keeps_crests_apart_on_a_segment() -> None:
    g = _gate(lane_sep=2)
    assert g.admit(0, H0, H0_MOVES, 0.0)
    period = TWO_PI / g.omega_rad_s
    g.observe(period, 0.0)
    assert g.admit(1, H0, H0_MOVES, period)  # own crest 13 is 1 after 12: shifted to 14
    assert g.grants[1][0] == (0, 14)


def test_random_request_streams_never_share_a_box_instant_or_break_the_lane_rules() -> None:
    """Property over seeded random streams: every box instant is granted at most once (two
    crossings of one box are at least one crest apart, i.e. the design gap g), segment slots of
    one lane are at least ``lane_sep`` apart, and each entry grants its crests in arrival
    order; under the lead rule and the reach admission alike."""
    from simulator_bridge.plant.demand import generate_demand

    h = _half()
    dem = generate_demand(h.network, PAPER_SAFE.demand)
    period = TWO_PI / h.omega_rad_s
    for seed, sep, reach in ((1, 1, 0.0), (2, 1, 0.0), (3, 2, 0.0), (4, 1, None), (5, 2, None)):
        rng = random.Random(seed)
        g = _gate(lane_sep=sep, defer=4, reach=reach)  # None: the shipped reach admission
        order: dict[int, list[int]] = {}
        for step in range(400):
            t = step * period
            g.observe(t, 0.0)
            for v in rng.sample(range(dem.n), 4):
                if v in g.grants:
                    continue
                if g.admit(v, dem.routes[v], dem.route_moves[v], t):
                    order.setdefault(int(dem.routes[v][0]), []).append(v)
        instants = [(int(g._downstream[s]), g.instant(s, k))
                    for sl in g.grants.values() for s, k in sl if g._downstream[s] >= 0]
        assert g.box_taken <= set(instants)  # less the records pruned as past
        assert len(instants) == len(set(instants)) > 100
        for ks in granted_crests_by_segment(g.grants).values():
            assert all(b - a >= sep for a, b in zip(ks, ks[1:], strict=False))
        for entry, vids in order.items():
            ks = [g.grants[v][0][1] for v in vids]
            assert ks == sorted(ks) and ks[0] >= 0, entry


def test_paper_half_clock_keeps_the_papers_lane_spacing() -> None:
    # the paper preset: lambda/2 = 10 m is short of 4 m + 1 s x 10 m/s: one vehicle per two
    # crests on a lane (the paper's one per wave), while boxes still take every crest
    d = half_wave_design(design(PAPER))
    assert lane_separation(d.wavelength_m, PAPER.vehicle.length_m,
                           PAPER.design.safety_distance_m, d.safety_gap_s, d.speed_mps) == 2


def test_a_missed_crest_is_regranted_with_the_lane_behind_it() -> None:
    """A (H0, crest 12) misses its crest on segment 0; B follows it on H0 (13) and C (V0)
    holds box 0 at 14. A takes the next crest 13 (freed by B), B must stay behind A and
    cannot have 14 (box 0 taken by C): 15; box instants stay unique and every later hop
    moves with its first one (straight: +6 each)."""
    g = _gate()
    assert g.admit(0, H0, H0_MOVES, 0.0)
    g.enter(0, 0)
    period = TWO_PI / g.omega_rad_s
    g.observe(period, 0.0)
    assert g.admit(1, H0, H0_MOVES, period)
    g.enter(1, 0)
    _block(g, (0, 14))
    assert [k for _, k in g.grants[1]] == [13, 19, 25, 31]
    assert g.regrant(0, 0) == [0, 1]
    assert [k for _, k in g.grants[0]] == [13, 19, 25, 31]
    assert [k for _, k in g.grants[1]] == [15, 21, 27, 33]
    assert g.box_taken == {(0, 13), (1, 19), (2, 25), (0, 15), (1, 21), (2, 27), (0, 14)}
    assert g.report()["regrants"] == 1 and g.report()["regranted_vehicles"] == 1
    # the new crest is what the controller is given: one period later than before
    assert g.phase(0, 0, period) == pytest.approx(-TWO_PI * 13 + TWO_PI)
    # a segment not on the vehicle's route: nothing to re-grant
    assert g.regrant(0, 12) == []


def test_hops_follow_segment_entries_and_forget_frees_the_records() -> None:
    g = _gate()
    assert g.admit(0, H0, H0_MOVES, 0.0)
    g.enter(0, 0)
    assert g.slot_of(0, 0) == 12
    g.enter(0, 1)
    assert g.slot_of(0, 0) is None  # behind it now
    assert g.slot_of(0, 1) == 18 and g.slot_of(0, 3) == 30
    g.forget(0)
    assert g.box_taken == set() and g.grants == {}
    assert g.admit(5, V0, _moves(V0), 0.0)  # box 0 at 12 is free again
    assert g.grants[5][0] == (12, 12)


def test_speed_up_distance_closed_form() -> None:
    # 0 -> 10 m/s, a <= 2 m/s^2, jerk 3 m/s^3, a = 0 at both ends: ramps of 2/3 s, a hold of
    # (10 - 4/3)/2 s, 17/3 s in all at a mean speed of 5 m/s (the profile is symmetric): 85/3 m
    assert speed_up_distance_m(0.0, 10.0, 2.0, 3.0) == pytest.approx(85.0 / 3.0)
    # 1 m/s more never reaches the limit: a peak of sqrt(3), two ramps of 1/sqrt(3) s at 0.5 m/s
    assert speed_up_distance_m(0.0, 1.0, 2.0, 3.0) == pytest.approx(1.0 / math.sqrt(3.0))
    assert speed_up_distance_m(4.0, 5.0, 2.0, 3.0) == pytest.approx(9.0 / math.sqrt(3.0))
    assert speed_up_distance_m(11.0, 10.0, 2.0, 3.0) == 0.0  # already that fast
    with pytest.raises(ValueError, match="jerk_mps3"):
        speed_up_distance_m(0.0, 10.0, 2.0, 0.0)


def test_slow_crossing_extra_closed_form() -> None:
    # from standstill 16 m before the line at 1 m/s^2: sqrt(32) m/s at the line, 8 - sqrt(32)
    # = 2.343 s to clear 16 m more against 16/10 = 1.6 s at 10 m/s: 0.743 s late, plus one
    # period of 1.6 s of lateness at the line: two periods cover 2.343 s
    assert slow_crossing_extra(16.0, 0.0, 1.0, 16.0, 10.0, 1.6) == 2
    # from standstill at the line: sqrt(32) = 5.657 s, 4.057 s + 1.6 s late: four periods
    assert slow_crossing_extra(0.0, 0.0, 1.0, 16.0, 10.0, 1.6) == 4
    # at 10 m/s at the line and accelerating it clears 16 m in sqrt(132) - 10 = 1.489 s, early;
    # the period of lateness: one
    assert slow_crossing_extra(100.0, 9.0, 1.0, 16.0, 10.0, 1.6) == 1


def test_a_slow_crossing_holds_the_next_instant_and_keeps_its_crest() -> None:
    """A (H0, crest 12) is too close to its stop line to reach the design speed: re-granted
    with one extra instant it takes 13 and holds box 0 at 13 and 14, so C (V0), asking for a
    crest whose box-0 instant is 14, is shifted to 15. Missing again while it can still reach
    its line by 14 it keeps 13 (the stall: a re-grant one crest later on every miss); once it
    cannot, it moves on with both instants; forget frees them."""
    g = _gate()
    assert g.admit(0, H0, H0_MOVES, 0.0)
    g.enter(0, 0)
    assert g.regrant(0, 0, None, extra=1, reach=12) == [0]
    assert g.grants[0][0] == (0, 13) and {(0, 13), (0, 14)} <= g.box_taken
    period = TWO_PI / g.omega_rad_s
    g.observe(2 * period, 0.0)  # the crest passing V0's entry start now: box-0 instant 14
    assert g.admit(5, V0, _moves(V0), 2 * period)
    assert g.grants[5][0] == (12, 15)
    for reach in (12, 13, 13, 14, 14):  # flagged again and again: it can reach 13 or 14
        assert g.regrant(0, 0, 13, extra=1, reach=reach) == [0]
    assert g.grants[0][0] == (0, 13) and g.report()["regrants"] == 1
    assert g.report()["slow_crossings_kept"] == 5
    # not even the crest after its own within reach: a real re-grant
    assert g.regrant(0, 0, 14, extra=1, reach=15) == [0]
    assert g.grants[0][0] == (0, 16)  # 14 and 15 are C's, 16 and 17 free
    assert (0, 13) not in g.box_taken and {(0, 16), (0, 17)} <= g.box_taken
    g.forget(0)
    assert not {(0, 16), (0, 17)} & g.box_taken


def test_a_slow_crossing_on_an_exit_segment_is_kept_too() -> None:
    """Segment 3 (H0's last) ends at the network's edge, no box: nothing more to hold, but a
    repeated miss keeps the grant all the same (else the re-grant loop of the stall)."""
    g = _gate()
    assert g.admit(0, H0, H0_MOVES, 0.0)
    for seg in H0.tolist():
        g.enter(0, seg)
    assert g.slot_of(0, 3) == 30
    before = set(g.box_taken)
    assert g.regrant(0, 3, None, extra=2, reach=30) == [0]
    assert g.slot_of(0, 3) == 31 and g.box_taken == before
    assert g.regrant(0, 3, 31, extra=2, reach=32) == [0]
    assert g.slot_of(0, 3) == 31 and g.report()["slow_crossings_kept"] == 1


def test_reach_acceleration_is_the_scenarios_and_checked() -> None:
    """The scheduler takes its reach acceleration from the scenario (paper: the module's,
    paper-safe: the design-gap one) and refuses a non-positive one, naming the field."""
    from agent.safety import wave_slot_reservation as wsrv
    from infrastructure.slots.wave_assembly import wave_slot_reservation

    for sc, want in ((PAPER, wsrv.ADMIT_REACH_ACCEL_MPS2),
                     (PAPER_SAFE, wsrv.GAP_DESIGN_REACH_ACCEL_MPS2)):
        half = slot_clock(sc, design(sc))
        wave = wave_slot_reservation(sc, half)
        assert wave.admit_reach is not None and wave.admit_reach[1] == pytest.approx(want)
        assert wsrv.scenario_reach_accel_mps2(sc) == pytest.approx(want)
    half = slot_clock(PAPER_SAFE, design(PAPER_SAFE))
    with pytest.raises(ValueError, match="admit_reach_accel_mps2"):
        WaveSlotReservation(half.network, half.offsets_rad, half.wavelengths_m,
                            half.omega_rad_s, 0.1, admit_reach_accel_mps2=0.0)
