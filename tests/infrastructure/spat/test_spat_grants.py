"""SPaT that follows the slot grants (infrastructure/spat/grant_windows.py, grant_commit.py,
grant_build.py) against hand-computed windows, and a property test over random grants.

Clock of the tests: slot period P = 2 s (omega_h = pi rad/s, Psi_h = 0 at t = 0), so instant n
crosses the stop line at t = 2 n s; v = 10 m/s, S = 6 m (the conflict point is held S/v =
0.6 s); A_pC = 5 m for both groups, amber 0.1 s. An isolated grant shows green + amber of half
width h = P/2 - S/(2 v) = 0.7 s around its stop-line instant; two crossing grants at
consecutive instants are separated by the all-red S/v = 0.6 s."""

from __future__ import annotations

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from pydantic import ValidationError

from agent import wire
from agent.wire.spat_model import AMBER, FLASHING_RED, GREEN, RED, to_time_mark
from infrastructure.spat.check import conflicting_green_pairs
from infrastructure.spat.grant_build import GrantSpatBroadcaster, build_grant_spat
from infrastructure.spat.grant_commit import CommitCounts, hold_committed
from infrastructure.spat.grant_windows import (
    MAX_EVENTS,
    BoxClock,
    GrantTiming,
    GrantWindow,
    grant_events,
    grant_schedule,
    grant_windows,
)
from infrastructure.spat.windows import IntersectionSignalSpec, SignalGroupSpec

ATOL_S = 1e-9
"""Absolute tolerance on derived times [s]."""
UTC0 = 1_700_000_000.0
"""UTC of clock time 0 [s]: 800 s into the hour (TimeMark 8000)."""
H = 0.7
"""Half width of an isolated window [s]."""

SPEC = IntersectionSignalSpec(
    intersection_id="I0",
    j2735_id=1,
    signal_groups=(
        SignalGroupSpec(signal_group_id=1, approach="h", service_phase_rad=0.0,
                        stop_line_to_conflict_m=5.0, conflicting_groups=(2,)),
        SignalGroupSpec(signal_group_id=2, approach="v", service_phase_rad=math.pi,
                        stop_line_to_conflict_m=5.0, conflicting_groups=(1,)),
    ),
)
TIMING = GrantTiming(slot_period_s=2.0, speed_mps=10.0, safety_distance_m=6.0, amber_s=0.1,
                     min_green_s=0.1, horizon_s=60.0)
CLOCK = BoxClock(psi_ref_rad=0.0, t_ref_s=0.0, omega_rad_s=math.pi)


def _bounds(w: object) -> tuple[float, float, float]:
    return (w.green_start_s, w.amber_start_s, w.red_start_s)  # type: ignore[attr-defined]


def test_crossing_grants_at_consecutive_instants_do_not_overlap() -> None:
    wins = grant_windows(SPEC, TIMING, {5: 1, 6: 2}, CLOCK)
    (w1,), (w2,) = wins[1], wins[2]
    assert _bounds(w1) == pytest.approx((10.0 - H, 10.0 + H - 0.1, 10.0 + H), abs=ATOL_S)
    assert _bounds(w2) == pytest.approx((12.0 - H, 12.0 + H - 0.1, 12.0 + H), abs=ATOL_S)
    # the all-red between them is the clearance S / v of the fixed windows
    assert w2.green_start_s - w1.red_start_s == pytest.approx(0.6, abs=ATOL_S)
    # green + amber of an isolated grant: the gap P - S/v (the design gap on this clock)
    assert w1.red_start_s - w1.green_start_s == pytest.approx(2.0 - 0.6, abs=ATOL_S)


def test_consecutive_grants_of_one_movement_show_one_merged_green() -> None:
    wins = grant_windows(SPEC, TIMING, {5: 1, 6: 1, 7: 1, 9: 2}, CLOCK)
    (w1,) = wins[1]
    assert (w1.first_instant, w1.last_instant) == (5, 7)
    assert _bounds(w1) == pytest.approx((10.0 - H, 14.0 + H - 0.1, 14.0 + H), abs=ATOL_S)
    ev = grant_events(SPEC, TIMING, {5: 1, 6: 1, 7: 1, 9: 2}, CLOCK, 1, wins[1], 11.0)
    assert [e.state for e in ev] == [GREEN, AMBER, RED]
    assert ev[0].end_s == pytest.approx(14.6, abs=ATOL_S)  # one green, to the end of 7
    # instant 8 is free and 9 held by the crossing group: the green could last through 8
    assert ev[0].end_max_s == pytest.approx(16.0 + H - 0.1, abs=ATOL_S)


def test_an_idle_approach_stays_red() -> None:
    held = {5: 1, 6: 1}
    sched = grant_schedule(SPEC, TIMING, held, CLOCK, 9.0)
    (red,) = sched[2]
    assert red.state == RED and red.end_s == math.inf and red.end_max_s == math.inf
    # the earliest a later grant could turn it green: instant 7 (5 and 6 are held), at 14 - h
    assert red.end_min_s == pytest.approx(14.0 - H, abs=ATOL_S)
    assert grant_windows(SPEC, TIMING, {}, CLOCK) == {1: (), 2: ()}
    (only,) = grant_schedule(SPEC, TIMING, {}, CLOCK, 3.0)[1]
    assert only.state == RED and only.start_s == -math.inf


def test_a_green_only_inside_the_reserved_slots() -> None:
    # instants 5 and 7 for group 1, 6 free: two windows, red around the free instant
    wins = grant_windows(SPEC, TIMING, {5: 1, 7: 1}, CLOCK)
    assert [(w.first_instant, w.last_instant) for w in wins[1]] == [(5, 5), (7, 7)]
    ev = grant_events(SPEC, TIMING, {5: 1, 7: 1}, CLOCK, 1, wins[1], 9.0)
    assert [e.state for e in ev] == [RED, GREEN, AMBER, RED, GREEN, AMBER, RED]
    red_between = ev[3]
    assert (red_between.start_s, red_between.end_s) == pytest.approx((10.7, 13.3), abs=ATOL_S)
    # a grant of 6 would merge with 5 (red starts later), not end this red: min = likely
    assert red_between.end_min_s == pytest.approx(13.3, abs=ATOL_S)
    assert red_between.end_max_s == pytest.approx(13.3, abs=ATOL_S)
    # nothing held by the crossing group up to the horizon: the green's latest end is unknown
    assert ev[1].end_max_s == math.inf


def test_a_reds_min_end_allows_for_the_clock_moving() -> None:
    """With ``red_min_end_slack_s`` a red's minEndTime is announced that much before the green
    onset computed now (its likely and latest end unchanged), so a green that begins a few ms
    earlier because the box clock moved keeps the red's promise; never before now."""
    slack = TIMING.model_copy(update={"red_min_end_slack_s": 0.1})
    held = {5: 1, 7: 1}
    for timing, lower in ((TIMING, 0.0), (slack, 0.1)):
        ev = grant_events(SPEC, timing, held, CLOCK, 1, grant_windows(SPEC, timing, held,
                                                                      CLOCK)[1], 9.0)
        red_between = ev[3]
        assert red_between.end_min_s == pytest.approx(13.3 - lower, abs=ATOL_S)
        assert red_between.end_s == red_between.end_max_s == pytest.approx(13.3, abs=ATOL_S)
        (idle,) = grant_schedule(SPEC, timing, {5: 1, 6: 1}, CLOCK, 9.0)[2]
        assert idle.end_min_s == pytest.approx(14.0 - H - lower, abs=ATOL_S)
    # a red about to end: its lower bound is now, never in the past
    ev = grant_events(SPEC, slack, {5: 1}, CLOCK, 1, grant_windows(SPEC, slack, {5: 1},
                                                                    CLOCK)[1], 10.0 - H - 0.05)
    assert ev[0].state == RED and ev[0].end_min_s == pytest.approx(10.0 - H - 0.05)
    with pytest.raises(ValueError, match="red_min_end_slack_s"):
        GrantTiming(slot_period_s=2.0, speed_mps=10.0, safety_distance_m=6.0, amber_s=0.1,
                    min_green_s=0.1, red_min_end_slack_s=2.0)


@pytest.mark.parametrize(
    ("t", "s1", "s2"),
    [(9.2, RED, RED), (9.3, GREEN, RED), (10.65, AMBER, RED), (11.0, RED, RED),
     (11.3, RED, GREEN), (12.65, RED, AMBER), (12.7, RED, RED)],
)
def test_states_of_two_crossing_grants_over_time(t: float, s1: object, s2: object) -> None:
    sched = grant_schedule(SPEC, TIMING, {5: 1, 6: 2}, CLOCK, t)
    assert (sched[1][0].state, sched[2][0].state) == (s1, s2)


def test_message_timing_fields() -> None:
    msg = build_grant_spat([SPEC], TIMING, {"I0": {5: 1, 6: 2}}, {"I0": CLOCK}, 10.0, 3,
                           utc_offset_s=UTC0)
    (ist,) = msg.intersections
    assert ist.revision == 3
    g1, g2 = ist.states
    green, amber, _red = g1.state_time_speed
    assert green.event_state == GREEN
    assert green.timing.min_end_time == to_time_mark(UTC0 + 10.6)  # type: ignore[union-attr]
    assert green.timing.likely_time == to_time_mark(UTC0 + 10.6)  # type: ignore[union-attr]
    assert green.timing.start_time == to_time_mark(UTC0 + 9.3)  # type: ignore[union-attr]
    # 6 is held by the crossing group: no extension, max = min = likely
    assert green.timing.max_end_time == to_time_mark(UTC0 + 10.6)  # type: ignore[union-attr]
    assert amber.timing.min_end_time == to_time_mark(UTC0 + 10.7)  # type: ignore[union-attr]
    assert [e.event_state for e in g2.state_time_speed] == [RED, GREEN, AMBER, RED]
    assert g2.state_time_speed[0].timing.likely_time == to_time_mark(  # type: ignore[union-attr]
        UTC0 + 11.3)
    assert conflicting_green_pairs(msg, [SPEC]) == []


@pytest.mark.parametrize("max_events", [2, 3, 8, MAX_EVENTS])
def test_many_grants_stay_within_the_event_limit_and_pass_the_check(max_events: int) -> None:
    held = {n: 1 + (n % 3 == 0) for n in range(0, 60)}
    timing = TIMING.model_copy(update={"max_events": max_events})
    sched = grant_schedule(SPEC, timing, held, CLOCK, 1.0)
    assert all(1 <= len(v) <= max_events for v in sched.values())
    assert max(len(v) for v in sched.values()) == max_events
    msg = build_grant_spat([SPEC], timing, {"I0": held}, {"I0": CLOCK}, 1.0, 0)
    assert conflicting_green_pairs(msg, [SPEC]) == []


def test_default_message_fits_the_wire_payload_limit() -> None:
    held = {n: 1 + (n % 3 == 0) for n in range(0, 60)}
    b = GrantSpatBroadcaster([SPEC], TIMING, utc_offset_s=UTC0)
    (m,) = b.tick(1.0, {"I0": held}, {"I0": CLOCK})
    assert len(wire.encode(m)) <= wire.MAX_PAYLOAD_BYTES
    assert b.report()["audit"]["undecodable"] == 0


def test_windows_follow_the_clock_reference_and_lag() -> None:
    # Psi_h = 3 pi at t = 100 s: instant 1 crossed at 99 s; group 2 lags by -0.2 pi (0.2 s)
    clock = BoxClock(psi_ref_rad=3 * math.pi, t_ref_s=100.0, omega_rad_s=math.pi,
                     lag_rad={2: -0.2 * math.pi})
    assert clock.stop_line_time_s(1, 1) == pytest.approx(99.0, abs=ATOL_S)
    assert clock.stop_line_time_s(2, 2) == pytest.approx(100.8, abs=ATOL_S)
    wins = grant_windows(SPEC, TIMING, {1: 1, 2: 2}, clock)
    (w1,), (w2,) = wins[1], wins[2]
    # half the 1.8 s between the two conflict-point times, minus S/(2 v): 0.9 - 0.3 = 0.6 s
    assert w1.red_start_s == pytest.approx(99.6, abs=ATOL_S)
    assert w2.green_start_s == pytest.approx(100.2, abs=ATOL_S)


def test_bad_inputs_name_the_field() -> None:
    with pytest.raises(ValidationError, match="slot_period_s"):
        GrantTiming(slot_period_s=0.5, speed_mps=10.0, safety_distance_m=6.0, amber_s=0.1,
                    min_green_s=0.1)
    with pytest.raises(ValueError, match="signal group 7"):
        grant_windows(SPEC, TIMING, {4: 7}, CLOCK)
    with pytest.raises(ValueError, match="omega_rad_s"):
        BoxClock(psi_ref_rad=0.0, t_ref_s=0.0, omega_rad_s=0.0)
    with pytest.raises(ValueError, match="min_green_s"):
        grant_windows(SPEC, TIMING.model_copy(update={"amber_s": 1.35}), {4: 1}, CLOCK)


def test_broadcaster_audits_its_messages_and_falls_back_to_the_failsafe() -> None:
    b = GrantSpatBroadcaster([SPEC], TIMING, utc_offset_s=UTC0)
    for k in range(60):
        t = 0.1 * k + 9.0
        (m,) = b.tick(t, {"I0": {5: 1, 6: 2, 7: 2}}, {"I0": CLOCK})
        assert not m.failsafe
        wire.decode(wire.spat_key("grid", "I0"), wire.encode(m))
    (m,) = b.tick(20.0, {"I0": {5: 1}}, {})  # no clock: the failsafe
    assert m.failsafe
    assert m.spat.intersections[0].states[0].state_time_speed[0].event_state == FLASHING_RED
    (m,) = b.tick(20.0, {"I0": {5: 9}}, {"I0": CLOCK})  # a bad grant: counted, failsafe
    assert m.failsafe
    rep = b.report()
    assert rep["counts"] == {"ticks": 62, "normal": 60, "failsafe": 2, "refused": 0, "errors": 1}
    assert "signal group 9" in rep["first_error"]
    audit = rep["audit"]
    assert audit["messages"] == 62 and audit["conflicting_green_messages"] == 0
    assert audit["all_red_flash"] == 2 and audit["undecodable"] == 0


# --------------------------------------------------------------------------- a shown green is held


def _win(gid: int, first: int, last: int) -> GrantWindow:
    return GrantWindow(signal_group_id=gid, first_instant=first, last_instant=last,
                       green_start_s=2.0 * first - H, amber_start_s=2.0 * last + H - 0.1,
                       red_start_s=2.0 * last + H)


def test_a_released_green_is_kept_and_a_conflicting_regrant_is_suppressed() -> None:
    cw = _win(1, 5, 5)
    counts = CommitCounts()
    fresh = grant_windows(SPEC, TIMING, {}, CLOCK)  # the grant of instant 5 was released
    shown = hold_committed(SPEC, TIMING, CLOCK, fresh, {1: cw}, 10.0, counts)
    assert shown == {1: (cw,), 2: ()} and counts.kept == 1
    fresh = grant_windows(SPEC, TIMING, {5: 2}, CLOCK)  # ... and given to the crossing group
    shown = hold_committed(SPEC, TIMING, CLOCK, fresh, {1: cw}, 10.0, counts)
    assert shown == {1: (cw,), 2: ()} and counts.suppressed == 1
    # a committed window that has ended holds nothing
    shown = hold_committed(SPEC, TIMING, CLOCK, fresh, {1: cw}, 10.7, CommitCounts())
    assert shown == fresh


def test_a_green_extends_but_an_amber_never_turns_green_again() -> None:
    cw = _win(1, 5, 5)
    fresh = grant_windows(SPEC, TIMING, {5: 1, 6: 1}, CLOCK)  # instant 6 granted later
    shown = hold_committed(SPEC, TIMING, CLOCK, fresh, {1: cw}, 10.0, CommitCounts())
    assert [_bounds(w) for w in shown[1]] == [pytest.approx((9.3, 12.6, 12.7), abs=ATOL_S)]
    # in its amber at 10.65 s: it ends as shown, instant 6 gets its own window after S / v
    shown = hold_committed(SPEC, TIMING, CLOCK, fresh, {1: cw}, 10.65, CommitCounts())
    assert [_bounds(w) for w in shown[1]] == [
        pytest.approx((9.3, 10.6, 10.7), abs=ATOL_S), pytest.approx((11.3, 12.6, 12.7), abs=ATOL_S)
    ]


def test_broadcaster_ends_a_released_green_through_its_amber() -> None:
    b = GrantSpatBroadcaster([SPEC], TIMING, utc_offset_s=UTC0)
    states = []
    for k, held in enumerate([{5: 1}] * 5 + [{5: 2}] * 20):  # released at 10.0 s, re-granted
        t = 9.5 + 0.1 * k
        (m,) = b.tick(t, {"I0": held}, {"I0": CLOCK})
        states.append(tuple(ms.state_time_speed[0].event_state for ms in m.spat.intersections[0]
                            .states))
    assert states[4] == (GREEN, RED) and states[10] == (GREEN, RED)  # 10.5 s: still green
    assert states[11] == (AMBER, RED) and states[12] == (RED, RED)  # 10.6 amber, 10.7 red
    assert all(s2 == RED for _s1, s2 in states)  # the conflicting re-grant is never shown
    # held on the 7 ticks 10.0 .. 10.6 s, the crossing group's window dropped on each
    assert b.report()["commit"] == {"kept": 7, "stretched": 0, "max_stretch_s": 0.0,
                                    "suppressed": 7}
    assert b.report()["audit"]["conflicting_green_messages"] == 0


def test_a_shortened_green_is_shown_to_its_announced_end() -> None:
    cw = _win(1, 5, 6)  # shown green for instants 5 and 6; 6 is then released
    counts = CommitCounts()
    fresh = grant_windows(SPEC, TIMING, {5: 1}, CLOCK)
    shown = hold_committed(SPEC, TIMING, CLOCK, fresh, {1: cw}, 10.0, counts)
    assert [_bounds(w) for w in shown[1]] == [pytest.approx((9.3, 12.6, 12.7), abs=ATOL_S)]
    assert counts.stretched == 1 and counts.max_stretch_s == pytest.approx(2.0, abs=ATOL_S)


def test_an_amber_after_a_clock_jump_keeps_the_next_instant() -> None:
    # shown: instant 5 [9.3, 10.7), in amber at 10.65 s; the clock then jumps 0.6 s early, so
    # the fresh window of instant 6 (group 1 too) overlaps it: 6 keeps a window, after S / v
    cw = _win(1, 5, 5)
    jumped = BoxClock(psi_ref_rad=0.6 * math.pi, t_ref_s=0.0, omega_rad_s=math.pi)
    fresh = grant_windows(SPEC, TIMING, {6: 1}, jumped)
    assert fresh[1][0].green_start_s == pytest.approx(10.7, abs=ATOL_S)
    jumped2 = BoxClock(psi_ref_rad=0.8 * math.pi, t_ref_s=0.0, omega_rad_s=math.pi)
    fresh = grant_windows(SPEC, TIMING, {6: 1}, jumped2)  # 0.8 s early: [10.5, 11.9)
    shown = hold_committed(SPEC, TIMING, jumped2, fresh, {1: cw}, 10.65, CommitCounts())
    assert [_bounds(w) for w in shown[1]] == [
        pytest.approx((9.3, 10.6, 10.7), abs=ATOL_S), pytest.approx((11.3, 11.8, 11.9), abs=ATOL_S)
    ]
    assert [w.first_instant for w in shown[1]] == [5, 6]


@settings(max_examples=200, deadline=None)
@given(
    held=st.dictionaries(st.integers(0, 40), st.sampled_from([1, 2]), max_size=30),
    lag2=st.floats(-0.3, 0.3),
    now=st.floats(0.0, 90.0),
)
def test_property_greens_only_around_own_instants(
    held: dict[int, int], lag2: float, now: float
) -> None:
    """Random grants (group 2's stop line up to 0.3 rad off the instant): conflicting windows
    never overlap, each held instant's stop-line time is inside its group's green or amber, no
    window covers the stop-line time of an instant held by the other group, and the message
    passes the conflicting-green check."""
    clock = BoxClock(psi_ref_rad=0.0, t_ref_s=0.0, omega_rad_s=math.pi, lag_rad={2: lag2})
    wins = grant_windows(SPEC, TIMING, held, clock)
    for n, gid in held.items():
        t = clock.stop_line_time_s(n, gid)
        assert any(w.green_start_s < t < w.red_start_s for w in wins[gid])
        other = 3 - gid
        assert not any(w.green_start_s <= clock.stop_line_time_s(n, other) < w.red_start_s
                       for w in wins[other])
    for a in wins[1]:
        for b in wins[2]:
            assert min(a.red_start_s, b.red_start_s) <= max(a.green_start_s, b.green_start_s)
    msg = build_grant_spat([SPEC], TIMING, {"I0": held}, {"I0": clock}, now, 0)
    assert conflicting_green_pairs(msg, [SPEC]) == []
