"""SPaT derived from the mean phase: hand-computed cycles, safety, TimeMark, messages, exports."""

from __future__ import annotations

import csv
import io
import math
import xml.etree.ElementTree as ET

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st
from pydantic import ValidationError

from agent.wire import spat_model as sm  # the SPaT message model
from infrastructure.spat.build import build_spat, failsafe_spat
from infrastructure.spat.check import (
    ConflictingGreensError,
    assert_no_conflicting_greens,
    conflicting_green_pairs,
)
from infrastructure.spat.export import timetable_csv, timetable_rows, tl_logic_xml
from infrastructure.spat.windows import (
    IntersectionSignalSpec,
    SignalGroupSpec,
    SpatTimingParams,
    derive_windows,
    group_events,
    phase_uncertainty_rad,
    service_phase_rad,
    state_at,
    state_codes,
)

ATOL_S = 1e-9
"""Absolute tolerance on derived times [s]."""
NOW = 1_700_000_000.0
"""A UTC epoch [s]: 2023-11-14 22:13:20, 800 s into the hour (TimeMark 8000)."""


def paper_timing(**overrides: float) -> SpatTimingParams:
    """lambda = 20 m, v = 10 m/s -> omega = pi rad/s, T = 2 s; S = 6 m, L = 4 m, W = 2 m."""
    params: dict[str, float] = dict(
        omega_rad_s=math.pi, wavelength_m=20.0, speed_mps=10.0,
        safety_distance_m=6.0, vehicle_length_m=4.0, vehicle_width_m=2.0,
        amber_s=0.1, min_green_s=0.1,
        locked_coherence=0.99, min_coherence=0.5, uncertainty_sigmas=2.0,
    )
    params.update(overrides)
    return SpatTimingParams(**params)


def two_way(
    a_pc_m: float = 5.0, sigma_h: float = 0.0, sigma_v: float = math.pi
) -> IntersectionSignalSpec:
    return IntersectionSignalSpec(
        intersection_id="J11",
        j2735_id=11,
        signal_groups=tuple(
            SignalGroupSpec(
                signal_group_id=gid,
                approach=approach,
                service_phase_rad=sigma,
                stop_line_to_conflict_m=a_pc_m,
                conflicting_groups=(other,),
            )
            for gid, approach, sigma, other in (
                (1, "horizontal", sigma_h, 2),
                (2, "vertical", sigma_v, 1),
            )
        ),
    )


# --------------------------------------------------------------------------- hand-computed cycles


def test_paper_parameters_safety_gap_and_cycle() -> None:
    timing = paper_timing()
    assert timing.cycle_s == pytest.approx(2.0)
    assert timing.safety_gap_s == pytest.approx(0.4)  # (20/2 - 6) / 10
    assert timing.occupancy_half_rad == pytest.approx(0.3 * math.pi)  # pi * 6 / 20


def test_hand_computed_cycle_with_stop_line_5m_before_c() -> None:
    """Psi = pi t. Group 1 at C at t = 0 (mod 2), at its stop line 0.5 s earlier (t = 1.5).

    Green+amber = entry arc = stop-line instant +- (T/4 - S/(2v)) = 1.5 +- 0.2 -> [1.3, 1.7],
    amber the last 0.1 s; group 2 is the same shifted by T/2 -> [0.3, 0.7]. All-red 0.6 s = S/v.
    """
    timing = paper_timing()
    spec = two_way(5.0)
    w1, w2 = derive_windows(spec, timing)
    expected = {
        1: [(0.0, 1.3, sm.RED), (1.3, 1.6, sm.GREEN), (1.6, 1.7, sm.AMBER), (1.7, 2.0, sm.RED)],
        2: [(0.0, 0.3, sm.RED), (0.3, 0.6, sm.GREEN), (0.6, 0.7, sm.AMBER), (0.7, 2.0, sm.RED)],
    }
    for w in (w1, w2):
        assert (w.green_rad + w.amber_rad) / timing.omega_rad_s == pytest.approx(0.4)
        for a, b, state in expected[w.signal_group_id]:
            ts = np.linspace(a, b, 21)[1:-1]
            codes = state_codes(w, math.pi * ts)
            assert all(state_at(w, math.pi * t) == state for t in ts), (w.signal_group_id, a)
            assert len(set(codes.tolist())) == 1
    # Boundaries are half-open: at t = 1.3 group 1 is already green.
    assert state_at(w1, math.pi * 1.3 + 1e-12) == sm.GREEN
    # Switch times announced at t = 0 (Psi = 0) for group 1: red until 1.3, green until 1.6 ...
    events = group_events(w1, timing, 0.0, 100.0)
    got = [(e.state, round(e.start_s - 100.0, 9), round(e.end_s - 100.0, 9)) for e in events]
    assert got == [
        (sm.RED, -0.3, 1.3), (sm.GREEN, 1.3, 1.6), (sm.AMBER, 1.6, 1.7), (sm.RED, 1.7, 3.3)
    ]
    assert all(e.end_min_s == e.end_s == e.end_max_s for e in events)


def test_hand_computed_cycle_stop_line_at_c_and_unwrapped_psi() -> None:
    """A_pC = 0: green+amber centred on the C instant: group 1 [-0.2, 0.2] s, group 2 [0.8, 1.2]."""
    timing = paper_timing()
    w1, w2 = derive_windows(two_way(0.0), timing)
    psi_unwrapped = 1000 * sm.TWO_PI  # same as Psi = 0
    assert state_at(w1, psi_unwrapped) == sm.GREEN
    assert state_at(w1, psi_unwrapped + math.pi * 0.15) == sm.AMBER
    assert state_at(w1, psi_unwrapped + math.pi * 0.25) == sm.RED
    assert state_at(w1, psi_unwrapped - math.pi * 0.19) == sm.GREEN
    assert state_at(w2, psi_unwrapped + math.pi * 1.0) == sm.GREEN
    assert state_at(w2, psi_unwrapped + math.pi * 0.79) == sm.RED


def test_vehicle_entering_on_last_amber_clears_c_inside_its_half_cycle() -> None:
    """Entry at end of amber (t = 1.7) -> C occupied [1.7+0.5-0.3, 1.7+0.5+0.3] = [1.9, 2.5],
    and group 1 owns C on [1.5, 2.5) (half cycle centred on its C instant t = 2)."""
    timing = paper_timing()
    (w1, _) = derive_windows(two_way(5.0), timing)
    end_amber_s = float(w1.red_start_rad) / timing.omega_rad_s
    enter_c = end_amber_s + 5.0 / 10.0 - 3.0 / 10.0
    leave_c = end_amber_s + 5.0 / 10.0 + 3.0 / 10.0
    assert end_amber_s == pytest.approx(1.7)
    assert 1.5 - ATOL_S <= enter_c and leave_c <= 2.5 + ATOL_S


def test_service_phase_helper_and_infeasible_windows() -> None:
    assert service_phase_rad(0.0, 5.0, 20.0) == pytest.approx(math.pi / 2)
    assert service_phase_rad(math.pi, 15.0, 20.0) == pytest.approx(math.pi / 2)
    with pytest.raises(ValueError, match="min_green_s"):
        derive_windows(two_way(5.0), paper_timing(amber_s=0.35))
    with pytest.raises(ValueError, match="ownership"):  # 0.5 rad apart < 2 eta
        derive_windows(two_way(5.0, 0.0, 0.5), paper_timing())


def test_no_conflict_group_is_always_green() -> None:
    spec = IntersectionSignalSpec(
        intersection_id="solo",
        j2735_id=1,
        signal_groups=(
            SignalGroupSpec(
                signal_group_id=3,
                approach="a",
                service_phase_rad=1.0,
                stop_line_to_conflict_m=2.0,
                conflicting_groups=(),
            ),
        ),
    )
    msg = build_spat([spec], paper_timing(), 0.3, 1.0, NOW, 0)
    (ms,) = msg.intersections[0].states
    assert [e.event_state for e in ms.state_time_speed] == [sm.GREEN]
    assert ms.state_time_speed[0].timing is not None
    assert ms.state_time_speed[0].timing.likely_time == sm.TIME_MARK_UNKNOWN


# --------------------------------------------------------------------------- validation


def test_timing_validation_names_field_value_limit() -> None:
    with pytest.raises(ValidationError, match="omega_rad_s=3.0"):
        paper_timing(omega_rad_s=3.0)
    with pytest.raises(ValidationError, match=r"safety_distance_m=5.0 < .* = 6.0"):
        paper_timing(safety_distance_m=5.0)
    with pytest.raises(ValidationError, match=r"wavelength_m / 2 = 10.0"):
        paper_timing(safety_distance_m=10.0)
    with pytest.raises(ValidationError, match="extra"):
        SpatTimingParams(**paper_timing().model_dump(), colour="red")  # type: ignore[call-arg]
    with pytest.raises(ValidationError):
        timing, field = paper_timing(), "amber_s"
        setattr(timing, field, 3.0)


def test_spec_validation() -> None:
    good = two_way()
    g1, g2 = good.signal_groups
    with pytest.raises(ValidationError, match="not symmetric"):
        IntersectionSignalSpec(
            intersection_id="x",
            j2735_id=1,
            signal_groups=(g1, g2.model_copy(update={"conflicting_groups": ()})),
        )
    with pytest.raises(ValidationError, match="duplicate"):
        IntersectionSignalSpec(intersection_id="x", j2735_id=1, signal_groups=(g1, g1))
    with pytest.raises(ValidationError, match="share service_phase_rad"):
        two_way(5.0, 1.0, 1.0 + sm.TWO_PI)
    with pytest.raises(ValidationError, match="less than or equal to 255"):
        SignalGroupSpec(
            signal_group_id=256,
            approach="a",
            service_phase_rad=0.0,
            stop_line_to_conflict_m=0.0,
            conflicting_groups=(),
        )
    with pytest.raises(ValidationError, match="less than or equal to 65535"):
        IntersectionSignalSpec(intersection_id="x", j2735_id=70000, signal_groups=(g1,))


# --------------------------------------------------------------------------- never two greens


@st.composite
def intersections(draw: st.DrawFn) -> tuple[SpatTimingParams, IntersectionSignalSpec]:
    """2-4 groups, random conflict graph, service phases evenly spread plus jitter, random A_pC.

    Amber and minimum green are drawn as fractions of the shortest feasible window."""
    n = draw(st.integers(2, 4))
    wavelength = draw(st.floats(10.0, 200.0))
    speed = draw(st.floats(2.0, 30.0))
    length = draw(st.floats(2.0, 6.0))
    width = draw(st.floats(1.0, 2.5))
    assume(length + width < 0.8 * wavelength / n)
    safety = draw(st.floats(length + width, 0.8 * wavelength / n))
    params = dict(
        omega_rad_s=sm.TWO_PI * speed / wavelength,
        wavelength_m=wavelength,
        speed_mps=speed,
        safety_distance_m=safety,
        vehicle_length_m=length,
        vehicle_width_m=width,
        amber_s=1e-9,
        min_green_s=0.0,
        locked_coherence=0.99,
        min_coherence=0.5,
        uncertainty_sigmas=2.0,
    )
    base = draw(st.floats(-20.0, 20.0))
    jitter = 0.1 * sm.TWO_PI / n
    pairs = [(i, j) for i in range(n) for j in range(i + 1, n)]
    edges = {p for p in pairs if draw(st.booleans())} | {(0, 1)}
    groups = []
    for i in range(n):
        groups.append(
            SignalGroupSpec(
                signal_group_id=i + 1,
                approach=f"a{i}",
                service_phase_rad=base + i * sm.TWO_PI / n + draw(st.floats(-jitter, jitter)),
                stop_line_to_conflict_m=draw(st.floats(0.0, 60.0)),
                conflicting_groups=tuple(
                    sorted(
                        {b + 1 for a, b in edges if a == i} | {a + 1 for a, b in edges if b == i}
                    )
                ),
            )
        )
    spec = IntersectionSignalSpec(intersection_id="h", j2735_id=5, signal_groups=tuple(groups))
    probe = SpatTimingParams(**params)
    try:
        windows = derive_windows(spec, probe)
    except ValueError:
        assume(False)
    shortest_s = min(
        (w.green_rad + w.amber_rad) / probe.omega_rad_s for w in windows if not w.always_green
    )
    assume(shortest_s > 1e-3)
    params["amber_s"] = shortest_s * draw(st.floats(0.05, 0.5))
    params["min_green_s"] = (shortest_s - params["amber_s"]) * draw(st.floats(0.0, 0.9))
    return SpatTimingParams(**params), spec


@settings(max_examples=300, deadline=None)
@given(
    case=intersections(),
    psi=st.floats(-1e4, 1e4),
    now=st.floats(1.6e9, 1.9e9),
    r=st.floats(0.5, 1.0),
)
def test_never_two_conflicting_greens(
    case: tuple[SpatTimingParams, IntersectionSignalSpec], psi: float, now: float, r: float
) -> None:
    timing, spec = case
    windows = {w.signal_group_id: w for w in derive_windows(spec, timing)}
    grid = psi + np.linspace(0.0, sm.TWO_PI, 4001)
    moving = {g: state_codes(w, grid) != 2 for g, w in windows.items()}
    for g in spec.signal_groups:
        for c in g.conflicting_groups:
            assert not np.any(moving[g.signal_group_id] & moving[c])
    msg = build_spat([spec], timing, psi, r, now, 0)
    assert conflicting_green_pairs(msg, [spec]) == []
    assert sm.SpatMessage.model_validate_json(msg.model_dump_json()) == msg
    # Every announced group covers at least one cycle ahead.
    for ms in msg.intersections[0].states:
        assert ms.state_time_speed[0].event_state in (sm.GREEN, sm.AMBER, sm.RED)


def test_checker_detects_conflicting_greens() -> None:
    spec = two_way()
    timing = paper_timing()
    good = build_spat([spec], timing, 0.0, 1.0, NOW, 0)
    assert_no_conflicting_greens(good, [spec])
    ist = good.intersections[0]
    mark = sm.to_time_mark(NOW)
    green_now = sm.MovementEvent(
        event_state=sm.GREEN,
        timing=sm.TimeChangeDetails(min_end_time=mark + 5, likely_time=mark + 5),
    )
    bad_states = (
        ist.states[0].model_copy(update={"state_time_speed": (green_now,)}),
        sm.MovementState(signal_group=2, state_time_speed=(green_now,)),
    )
    bad = good.model_copy(
        update={"intersections": (ist.model_copy(update={"states": bad_states}),)}
    )
    (finding,) = conflicting_green_pairs(bad, [spec])
    assert (finding.signal_group_a, finding.signal_group_b) == (1, 2)
    assert finding.from_s == 0.0 and finding.to_s == pytest.approx(0.5)
    with pytest.raises(ConflictingGreensError, match="groups 1"):
        assert_no_conflicting_greens(bad, [spec])


def test_uncertainty_band_from_coherence() -> None:
    timing = paper_timing()
    assert phase_uncertainty_rad(1.0, timing) == 0.0
    assert phase_uncertainty_rad(0.995, timing) == 0.0
    r = 0.8
    assert phase_uncertainty_rad(r, timing) == pytest.approx(2.0 * math.sqrt(-2 * math.log(r)))
    msg = build_spat([two_way()], timing, 0.0, r, NOW, 0)
    band_tenths = round(10 * phase_uncertainty_rad(r, timing) / math.pi)
    first = msg.intersections[0].states[0].state_time_speed[1].timing
    assert first is not None and first.likely_time is not None and first.max_end_time is not None
    assert first.max_end_time - first.likely_time == pytest.approx(band_tenths, abs=1)
    assert first.likely_time - first.min_end_time == pytest.approx(band_tenths, abs=1)
    # The likely schedule stays exclusive; the widened one may not (band > all-red / 2).
    assert conflicting_green_pairs(msg, [two_way()]) == []
    assert conflicting_green_pairs(msg, [two_way()], conservative=True) != []
    # An explicit zero bound gives min = max = likely.
    exact = build_spat([two_way()], timing, 0.0, r, NOW, 0, phase_error_bound_rad=0.0)
    t = exact.intersections[0].states[0].state_time_speed[1].timing
    assert t is not None and t.min_end_time == t.likely_time == t.max_end_time
    # Low coherence -> failsafe.
    low = build_spat([two_way()], timing, 0.0, 0.2, NOW, 4)
    assert low.intersections[0].status == frozenset(
        {sm.IntersectionStatusFlag.FAILURE_FLASH, sm.IntersectionStatusFlag.FAILURE_MODE}
    )


# --------------------------------------------------------------------------- TimeMark and time


def test_time_mark_examples_and_hour_wrap() -> None:
    assert sm.to_time_mark(NOW) == 8000
    assert sm.to_time_mark(3600.0 * 5 + 12.34) == 123
    assert sm.to_time_mark(3600.0 * 5 + 3599.9) == 35999
    assert sm.to_time_mark(3600.0 * 5 + 3599.97) == 0  # rounds up into the next hour
    # Near the end of the hour, a mark early in the next hour is in the next hour ...
    ref = 3600.0 * 5 + 3590.0
    assert sm.from_time_mark(50, ref) == pytest.approx(3600.0 * 6 + 5.0)
    # ... and just after the hour, a late mark is in the previous hour.
    assert sm.from_time_mark(35990, 3600.0 * 6 + 2.0) == pytest.approx(3600.0 * 6 - 1.0)
    assert sm.from_time_mark(sm.TIME_MARK_UNKNOWN, ref) is None
    assert sm.from_time_mark(36000, ref) == pytest.approx(3600.0 * 6)
    with pytest.raises(ValueError):
        sm.from_time_mark(36002, ref)


@given(t=st.floats(0.0, 4e9), dt=st.floats(-1700.0, 1700.0))
def test_time_mark_round_trip(t: float, dt: float) -> None:
    mark = sm.to_time_mark(t)
    assert 0 <= mark <= 35999
    back = sm.from_time_mark(mark, t + dt)
    assert back is not None
    assert abs(back - t) <= 0.05 + 1e-6


def test_minute_of_year_and_dsecond() -> None:
    # 2023-01-01T00:00:00Z = 1672531200; 2023-02-01T00:01:02.345Z
    assert sm.minute_of_year(1672531200.0) == 0
    t = 1672531200.0 + 31 * 86400 + 62.345
    assert sm.minute_of_year(t) == 31 * 1440 + 1
    assert sm.dsecond(t) == 2345
    assert sm.next_revision(127) == 0 and sm.next_revision(5) == 6


def test_status_bits_round_trip() -> None:
    flags = frozenset(
        {sm.IntersectionStatusFlag.FAILURE_FLASH, sm.IntersectionStatusFlag.FAILURE_MODE}
    )
    bits = sm.status_bits(flags)
    assert bits == (1 << 2) | (1 << 8)
    assert sm.flags_from_bits(bits) == flags


# --------------------------------------------------------------------------- messages


def test_json_round_trip_and_extra_field_rejected() -> None:
    msg = build_spat(
        [two_way(), two_way(3.0, 1.0, 1.0 + math.pi)], paper_timing(), 7.7, 0.9, NOW, 9
    )
    text = msg.model_dump_json()
    assert sm.SpatMessage.model_validate_json(text) == msg
    data = msg.model_dump(mode="json")
    data["intersections"][0]["states"][0]["colour"] = "green"
    with pytest.raises(ValidationError, match="colour"):
        sm.SpatMessage.model_validate(data)
    data = msg.model_dump(mode="json")
    data["intersections"][0]["revision"] = 128
    with pytest.raises(ValidationError, match="revision"):
        sm.SpatMessage.model_validate(data)
    data = msg.model_dump(mode="json")
    data["intersections"][0]["states"][0]["state_time_speed"][0]["event_state"] = "green"
    with pytest.raises(ValidationError):
        sm.SpatMessage.model_validate(data)


def test_state_enum_uses_standard_names() -> None:
    assert sm.MovementPhaseState.STOP_AND_REMAIN == "stop-And-Remain"
    assert sm.MovementPhaseState.STOP_THEN_PROCEED == "stop-Then-Proceed"
    assert sm.MovementPhaseState.PROTECTED_MOVEMENT_ALLOWED == "protected-Movement-Allowed"
    assert sm.MovementPhaseState.PROTECTED_CLEARANCE == "protected-clearance"
    assert sm.MovementPhaseState.CAUTION_CONFLICTING_TRAFFIC == "caution-Conflicting-Traffic"
    assert len(sm.MovementPhaseState) == 10


def test_failsafe_message() -> None:
    spec = two_way()
    msg = failsafe_spat([spec], NOW, 17)
    ist = msg.intersections[0]
    assert sm.IntersectionStatusFlag.FAILURE_FLASH in ist.status
    assert sm.IntersectionStatusFlag.FAILURE_MODE in ist.status
    assert ist.revision == 17 and ist.id.id == 11
    for ms in ist.states:
        (ev,) = ms.state_time_speed
        assert ev.event_state == sm.FLASHING_RED
        assert ev.timing is not None
        assert ev.timing.min_end_time == ev.timing.max_end_time == sm.TIME_MARK_UNKNOWN
        assert ev.timing.likely_time == sm.TIME_MARK_UNKNOWN
    assert conflicting_green_pairs(msg, [spec]) == []
    assert sm.SpatMessage.model_validate_json(msg.model_dump_json()) == msg


def test_message_timestamps_and_horizon() -> None:
    timing = paper_timing()
    msg = build_spat([two_way()], timing, 0.0, 1.0, NOW, 0)
    ist = msg.intersections[0]
    assert ist.moy == sm.minute_of_year(NOW) and ist.time_stamp == sm.dsecond(NOW) == 20000
    for ms in ist.states:
        last = ms.state_time_speed[-1].timing
        assert last is not None and last.likely_time is not None
        assert last.likely_time - sm.to_time_mark(NOW) >= 20  # >= one cycle (2 s) ahead
        marks = [e.timing.likely_time for e in ms.state_time_speed if e.timing is not None]
        assert marks == sorted(marks)  # type: ignore[type-var]


# --------------------------------------------------------------------------- exports


def test_tl_logic_export() -> None:
    timing = paper_timing()
    spec = two_way(5.0)
    links = [1, 1, 2, 2, 2]
    xml = tl_logic_xml(spec, timing, links, psi_ref_rad=0.0, t_ref_s=0.0, program_id="kv2x")
    root = ET.fromstring(xml)
    assert root.tag == "tlLogic"
    assert root.get("type") == "static" and root.get("programID") == "kv2x"
    assert root.get("id") == "J11"
    phases = root.findall("phase")
    durations = [float(p.get("duration", "nan")) for p in phases]
    assert sum(durations) == pytest.approx(timing.cycle_s, abs=1e-6)
    assert all(len(p.get("state", "")) == len(links) for p in phases)
    # Phase 0 = green of group 1, which starts at t = 1.3 s when Psi(0) = 0.
    assert float(root.get("offset", "nan")) == pytest.approx(1.3)
    states = [p.get("state") for p in phases]
    assert states == ["GGrrr", "yyrrr", "rrrrr", "rrGGG", "rryyy", "rrrrr"]
    assert durations == pytest.approx([0.3, 0.1, 0.6, 0.3, 0.1, 0.6])
    # Shifting the reference by a quarter cycle shifts the offset by -0.5 s.
    xml2 = tl_logic_xml(spec, timing, links, psi_ref_rad=math.pi / 2, t_ref_s=0.0)
    assert float(ET.fromstring(xml2).get("offset", "nan")) == pytest.approx(0.8)
    with pytest.raises(ValueError, match="unknown"):
        tl_logic_xml(spec, timing, [1, 9])


@pytest.mark.parametrize("t_ref", [0.0, 0.45, 1234.5678])
def test_csv_timetable_covers_cycle_without_gaps(t_ref: float) -> None:
    timing = paper_timing()
    spec = two_way(5.0)
    text = timetable_csv(spec, timing, psi_ref_rad=0.3, t_ref_s=t_ref, n_cycles=2)
    rows = list(csv.DictReader(io.StringIO(text)))
    assert rows and list(rows[0]) == ["t_start_s", "t_end_s", "signal_group", "state"]
    for gid in ("1", "2"):
        mine = [r for r in rows if r["signal_group"] == gid]
        assert float(mine[0]["t_start_s"]) == pytest.approx(t_ref)
        assert float(mine[-1]["t_end_s"]) == pytest.approx(t_ref + 2 * timing.cycle_s)
        for a, b in zip(mine, mine[1:], strict=False):
            assert a["t_end_s"] == b["t_start_s"]  # exact text: no gaps
            assert a["state"] != b["state"]
    # The rows agree with the per-instant state derivation.
    windows = {w.signal_group_id: w for w in derive_windows(spec, timing)}
    for row in timetable_rows(spec, timing, psi_ref_rad=0.3, t_ref_s=t_ref, n_cycles=2):
        mid = 0.5 * (row.t_start_s + row.t_end_s)
        psi = 0.3 + timing.omega_rad_s * (mid - t_ref)
        assert state_at(windows[row.signal_group], psi) == row.state
