"""The half-wave clock of ``--controller kuramoto-slots`` (pure): the paper's design on half
its wave (:func:`half_wave_design`), the fastest such clock for a design gap
(:func:`fastest_half_wave_design`, :func:`slot_clock`: ``g`` is a design input and the gap
formula fixes only the ratio of wave and speed) and how many crests apart two vehicles of one
lane ride (:func:`lane_separation`), and the kinematics of a slow crossing
(:func:`speed_up_distance_m`, :func:`slow_crossing_extra`). The scheduler on this clock is
:mod:`agent.safety.wave_slot_reservation`; the agent process and the in-process run build the
clock here alike."""

from __future__ import annotations

import dataclasses
import math
from typing import TYPE_CHECKING

import numpy as np

from agent.coordination.phase import TWO_PI
from agent.design.network_design import Design, mapping_origin_spacing_m
from agent.design.operating_point import (
    SPEED_TIE_RATIO,
    candidate_wavelengths,
    max_speed_for_gap,
)

if TYPE_CHECKING:
    from agent.scenario.model import Scenario


#: Least bumper-to-bumper time gap of two vehicles of one lane at the design speed [s]: a
#: follower at 0.55 s (the paper's lambda/2 = 10 m at 10 m/s) is slowed by the car-following
#: rule whenever its leader slows, and misses its crest.
LANE_TIME_GAP_S = 1.0

#: Share by which ``kuramoto-slots`` lowers the design speed on its half-wave clock, so that
#: the crossing gap ``(lambda/2 - S)/v`` has a tracking margin over ``g``. Chosen on
#: calibration seeds 1000003-1000006 (``bench/tune_wave_slots.py``, docs/results/wave_slots.md):
#: least interpolated PET 1.016 / 1.031 / 1.030 s at 0.02 / 0.03 / 0.04 on paper-safe (g = 1 s;
#: 0.99 s on some seeds at 0.01-0.02), 0.399 / 0.408 / 0.411 s at 0 / 0.02 / 0.03 on paper
#: (g = 0.4 s); the smallest margin that kept g with room on both. Here (not in
#: simulator_bridge.runs.kuramoto_episode) so that the agent process builds the same clock.
WAVE_SLOT_SPEED_MARGIN = 0.03
#: The margin for a scenario that asks the design for a gap (``design.target_gap_s``, as
#: paper-safe), apart from the paper preset's so that either can change without the other.
#: Calibration seeds 1000003-1000010 of paper-safe with three link waves and a 1 m/s^2 reach
#: (docs/results/wave_slots.md, "Session 12 (u17)"): entry delay 4.90 / 4.98 / 5.11 s, fuel
#: 11.82 / 11.88 / 11.94 g, least PET 1.008 / 1.011 / 1.014 s at 0.005 / 0.0075 / 0.01; a link
#: wait's tracked arrival fits its slot (:func:`slot_arrival_tolerance_s`, 2.5 ms at 0.005;
#: tests/agent/safety/test_wave_slot_box.py) with the tracker driven as the controller drives
#: it (0.04 ms, 5 mm/s; the 5.8 ms once measured came from a test loop that held the time to
#: go at ``min_time_to_go_s``). Development seeds 0-9: see the results file.
GAP_DESIGN_SPEED_MARGIN = 0.005


def scenario_speed_margin(scenario: Scenario) -> float:
    """The tracking margin of ``scenario``'s half-wave clock: :data:`GAP_DESIGN_SPEED_MARGIN`
    if it asks the design for a gap, else :data:`WAVE_SLOT_SPEED_MARGIN`."""
    gap = scenario.design.target_gap_s
    return WAVE_SLOT_SPEED_MARGIN if gap is None else GAP_DESIGN_SPEED_MARGIN


def half_wave_design(dsg: Design, speed_margin: float = 0.0) -> Design:
    """``dsg`` on the half-wave clock: wavelengths halved, ``omega_n`` doubled, offsets doubled
    (mod 2 pi); with ``speed_margin`` > 0 the design speed (and ``omega_n``) lowered by that
    share, which widens the crossing gap ``(lambda/2 - S)/v`` by ``1/(1 - margin)``."""
    if not (0.0 <= speed_margin < 0.5):
        raise ValueError(f"speed_margin must be in [0, 0.5), got {speed_margin!r}")
    lams = None if dsg.segment_wavelengths_m is None else dsg.segment_wavelengths_m / 2.0
    scale = 1.0 - speed_margin
    return dataclasses.replace(
        dsg,
        wavelength_m=dsg.wavelength_m / 2.0,
        speed_mps=dsg.speed_mps * scale,
        omega_rad_s=2.0 * dsg.omega_rad_s * scale,
        offsets_rad=np.mod(2.0 * np.asarray(dsg.offsets_rad, dtype=np.float64), TWO_PI),
        segment_wavelengths_m=lams,
    )


#: Speed headroom of a faster ``kuramoto-slots`` clock below the speed limit, for a scenario
#: that asks the design for a gap (``design.target_gap_s``): with a value the clock is
#: :func:`fastest_half_wave_design` at most ``limit / (1 + headroom)`` (before
#: :data:`WAVE_SLOT_SPEED_MARGIN`); None: the design's own wave halved. None, as measured on
#: calibration seeds 1000003-1000006 of paper-safe (``bench/tune_wave_slots.py --headroom 0
#: 0.05 0.1 0.2 0.3``, docs/results/wave_slots.md): 0 / 0.05 / 0.1 (lambda/2 = 20 m at 13.5 /
#: 12.8 / 12.2 m/s) had 85 / 70 / 8 collisions, conflicts and headway violations, 0.2 (11.2
#: m/s) none but a least PET of 0.30 s and more delay (46.6 s/km against 44.1); 0.3 gives the
#: design's own clock (16.7 m at 10.35 m/s). The tracker's 13.89 m/s top speed leaves a
#: faster clock too little room to catch a crest.
WAVE_SLOT_SPEED_HEADROOM: float | None = None


def _rescalable(dsg: Design) -> bool:
    """The half-wave clock of ``dsg`` may take another wavelength: one wavelength everywhere
    and every doubled offset 0 (mod 2 pi), as on a grid with the paper's 0 / pi offsets, so
    continuity asks only that a whole number of half waves fit between mapping origins."""
    if not dsg.uniform_wavelength:
        return False
    doubled = np.mod(2.0 * np.asarray(dsg.offsets_rad, dtype=np.float64), TWO_PI)
    return bool(np.all(np.minimum(doubled, TWO_PI - doubled) <= 1e-9))


def fastest_half_wave_design(
    dsg: Design, *, speed_limit_mps: float, target_gap_s: float, spacing_m: float,
    speed_margin: float = 0.0, headroom_ratio: float = 0.0,
) -> Design:
    """The fastest half-wave clock for the gap ``target_gap_s`` (issue 22: ``g`` is a design
    input, the gap formula fixes only the ratio of wave and speed): the half wavelength
    ``spacing_m / n`` (whole half waves between mapping origins) whose speed
    ``min(limit / (1 + headroom), (lambda/2 - S) / g)`` is the highest, ties (the operating
    point's :data:`~agent.design.operating_point.SPEED_TIE_RATIO`) to the shortest slot period
    ``(lambda/2) / v``; then lowered by
    ``speed_margin`` as :func:`half_wave_design`. Designs whose half-wave clock cannot be
    rescaled (per-segment wavelengths, offsets other than 0 / pi) get :func:`half_wave_design`.
    Raises ValueError when no half wave is longer than ``S``."""
    for name, val in (("speed_limit_mps", speed_limit_mps), ("target_gap_s", target_gap_s),
                      ("spacing_m", spacing_m)):
        if not (math.isfinite(val) and val > 0):
            raise ValueError(f"{name} must be finite and > 0, got {val!r}")
    if not (math.isfinite(headroom_ratio) and headroom_ratio >= 0):
        raise ValueError(f"headroom_ratio must be finite and >= 0, got {headroom_ratio!r}")
    if not _rescalable(dsg):
        return half_wave_design(dsg, speed_margin)
    s_m = dsg.safety_distance_m
    v_top = speed_limit_mps / (1.0 + headroom_ratio)
    # (speed, half wavelength) of every half wave spacing/n longer than S; a half wave is the
    # full wave 2 lambda/2 of the operating point's gap formula
    cands = [(min(v_top, max_speed_for_gap(2.0 * half, s_m, target_gap_s)), half)
             for half in candidate_wavelengths(spacing_m, s_m, spacing_m, max_divisor=999)
             if half > s_m]
    if not cands:
        raise ValueError(
            f"no half wave spacing_m / n = {spacing_m} / n is longer than S = {s_m} m"
        )
    v_best = max(v for v, _ in cands)
    v, half = min(((v, h) for v, h in cands if v >= v_best * (1 - SPEED_TIE_RATIO) - 1e-12),
                  key=lambda c: c[1] / c[0])
    base = half_wave_design(dsg, speed_margin)
    speed = v * (1.0 - speed_margin)
    return dataclasses.replace(
        base,
        wavelength_m=half,
        speed_mps=speed,
        omega_rad_s=TWO_PI * speed / half,
        capacity_veh_h=3600.0 * speed / half,
        # the gap the design guarantees (the supervisor keeps it less a step), not the wider
        # crest gap (lambda/2 - S)/v: the difference is the tracking margin
        safety_gap_s=target_gap_s,
    )


def slot_clock(scenario: Scenario, dsg: Design) -> Design:
    """The half-wave clock ``kuramoto-slots`` runs on, in-process and in every agent process:
    the design's own wave halved (:func:`half_wave_design`; the paper preset keeps the paper's
    lambda and ``v_d``), or with :data:`WAVE_SLOT_SPEED_HEADROOM` set and a scenario that asks
    the design for a gap (``design.target_gap_s``) the fastest one at that headroom
    (:func:`fastest_half_wave_design`); both lowered by :func:`scenario_speed_margin`."""
    gap = scenario.design.target_gap_s
    margin = scenario_speed_margin(scenario)
    if gap is None or WAVE_SLOT_SPEED_HEADROOM is None:
        return half_wave_design(dsg, margin)
    return fastest_half_wave_design(
        dsg, speed_limit_mps=scenario.speed_limit_mps, target_gap_s=gap,
        spacing_m=mapping_origin_spacing_m(dsg.network), speed_margin=margin,
        headroom_ratio=WAVE_SLOT_SPEED_HEADROOM,
    )


def slot_arrival_tolerance_s(
    half_wavelength_m: float, safety_distance_m: float, speed_mps: float, gap_s: float
) -> float:
    """How far off its instant [s] each vehicle of a crossing pair on consecutive half-wave
    instants may cross and the pair still keep ``gap_s``. Consecutive instants are
    ``(lambda/2)/v`` apart and a crossing at ``v`` holds the conflict zone for at most ``S/v``
    (the zone is ``L + W <= S`` long), so the pair's PET is at least ``(lambda/2 - S)/v`` less
    the first one's lateness and the second one's earliness: each may be off by half of
    ``(lambda/2 - S)/v - g`` (paper-safe's clock: ``(16.667 - 6)/10.347 - 1 = 0.0309`` s, so
    0.0155 s each). Raises ValueError for a clock whose crest gap is under ``gap_s``."""
    for name, val in (("half_wavelength_m", half_wavelength_m), ("speed_mps", speed_mps),
                      ("gap_s", gap_s), ("safety_distance_m", safety_distance_m)):
        if not (math.isfinite(val) and val > 0):
            raise ValueError(f"{name} must be finite and > 0, got {val!r}")
    spare = (half_wavelength_m - safety_distance_m) / speed_mps - gap_s
    if spare < 0:
        raise ValueError(f"the crest gap (lambda/2 - S)/v = {spare + gap_s:.4f} s is under "
                         f"gap_s = {gap_s} s")
    return 0.5 * spare


def box_instant(offset_rad: float, slot: int) -> int:
    """The box instant (crest count of the half-wave clock) at which slot ``slot`` of a segment
    whose offset is ``offset_rad`` crosses its stop line: ``round(offset / 2 pi + slot)``. The
    scheduler and every reader of its grants (the grant-derived SPaT) count instants with it."""
    return int(round(float(offset_rad) / TWO_PI + slot))


def lane_separation(
    half_wavelength_m: float, vehicle_length_m: float, headway_m: float, gap_s: float,
    speed_mps: float,
) -> int:
    """Crests between two vehicles of one lane: the fewest ``k`` whose spacing ``k lambda/2``
    (front to front) keeps the headway ``headway_m`` and a bumper-to-bumper time gap at the
    design speed of at least :data:`LANE_TIME_GAP_S` and the design gap
    (``k lambda/2 - length >= max(1 s, g) v_d``)."""
    if half_wavelength_m <= 0:
        raise ValueError(f"half_wavelength_m must be > 0, got {half_wavelength_m!r}")
    need = max(headway_m, vehicle_length_m + max(LANE_TIME_GAP_S, gap_s) * speed_mps)
    return max(1, math.ceil(need / half_wavelength_m - 1e-9))


def scenario_lane_sep(scenario: Scenario, dsg_half: Design) -> int:
    """:func:`lane_separation` of ``scenario`` on its half-wave clock ``dsg_half``: the
    scheduler's (``infrastructure.slots.wave_assembly``) and the agents' box hold alike."""
    return lane_separation(
        dsg_half.wavelength_m, scenario.vehicle.length_m, scenario.design.safety_distance_m,
        dsg_half.safety_gap_s, dsg_half.speed_mps,
    )


def speed_up_distance_m(
    v_from_mps: float, v_to_mps: float, accel_mps2: float, jerk_mps3: float
) -> float:
    """Shortest distance [m] in which a vehicle at ``v_from_mps`` with no acceleration reaches
    ``v_to_mps`` with no acceleration again (the tracker's terminal state at a stop line, ``a =
    0``): acceleration ramped up at ``jerk_mps3`` to at most ``accel_mps2``, held, ramped down
    (0 if it is already that fast)."""
    if accel_mps2 <= 0 or jerk_mps3 <= 0:
        raise ValueError(f"accel_mps2={accel_mps2!r} and jerk_mps3={jerk_mps3!r} must be > 0")
    v0, dv = max(0.0, float(v_from_mps)), float(v_to_mps) - max(0.0, float(v_from_mps))
    if dv <= 0.0:
        return 0.0
    a_p = min(float(accel_mps2), math.sqrt(dv * jerk_mps3))  # each ramp gains a_p^2 / 2j
    t_r = a_p / jerk_mps3
    t_h = (dv - a_p * t_r) / a_p
    t = 2.0 * t_r + t_h  # the speed is symmetric about the middle of the profile
    return (v0 + 0.5 * dv) * t


def slow_crossing_extra(
    dist_m: float, v_mps: float, accel_mps2: float, clear_m: float, speed_mps: float,
    period_s: float,
) -> int:
    """Box instants after its own that a vehicle ``dist_m`` before its stop line at ``v_mps``,
    too close to reach the design speed ``speed_mps`` there, must hold too. It is taken to
    start from ``v_mps`` and accelerate at ``accel_mps2`` all the way (the same comfortable
    half limit as the scheduler's ``earliest_slot``); it then needs ``t`` to clear
    ``clear_m`` past its stop line (the box and a vehicle length) instead of ``clear_m /
    speed_mps``, and it may reach its line up to one period ``period_s`` late (it keeps its
    crest while it can reach the one after, the scheduler's ``regrant``): a crossing
    vehicle ``j`` instants later keeps the design gap while ``j`` periods cover both."""
    if accel_mps2 <= 0 or speed_mps <= 0 or period_s <= 0:
        raise ValueError(f"accel_mps2={accel_mps2!r}, speed_mps={speed_mps!r} and "
                         f"period_s={period_s!r} must be > 0")
    d, v = max(0.0, float(dist_m)), max(0.0, float(v_mps))
    v_e = min(float(speed_mps), math.sqrt(v * v + 2.0 * accel_mps2 * d))
    t = (-v_e + math.sqrt(v_e * v_e + 2.0 * accel_mps2 * float(clear_m))) / accel_mps2
    late = t - float(clear_m) / float(speed_mps) + float(period_s)
    return max(1, math.ceil(late / float(period_s) - 1e-9))


__all__ = [
    "GAP_DESIGN_SPEED_MARGIN", "LANE_TIME_GAP_S", "WAVE_SLOT_SPEED_HEADROOM",
    "WAVE_SLOT_SPEED_MARGIN", "box_instant", "fastest_half_wave_design", "half_wave_design",
    "lane_separation", "scenario_lane_sep", "scenario_speed_margin", "slot_arrival_tolerance_s",
    "slot_clock",
    "slow_crossing_extra", "speed_up_distance_m",
]
