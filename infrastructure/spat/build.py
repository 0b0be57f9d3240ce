"""The SPaT message of the mean phase (:func:`build_spat`) and the flashing-red failsafe
(:func:`failsafe_spat`). Pure."""

from __future__ import annotations

import math
from collections.abc import Sequence

from agent.wire.spat_model import (
    FAILSAFE_STATUS,
    FLASHING_RED,
    NORMAL_STATUS,
    TIME_MARK_UNKNOWN,
    IntersectionReferenceId,
    IntersectionState,
    IntersectionStatusFlag,
    MovementEvent,
    MovementState,
    SpatMessage,
    TimeChangeDetails,
    TimeMark,
    dsecond,
    minute_of_year,
    to_time_mark,
)
from infrastructure.spat.windows import (
    IntersectionSignalSpec,
    ScheduledEvent,
    SpatTimingParams,
    intersection_schedule,
    phase_uncertainty_rad,
)


def _mark_or_unknown(t_s: float) -> TimeMark:
    return to_time_mark(t_s) if math.isfinite(t_s) else TIME_MARK_UNKNOWN


def movement_state(
    events: Sequence[ScheduledEvent], name: str, cycle_s: float | None, offset_s: float = 0.0
) -> MovementState:
    """One movement's SPaT state from its scheduled events, their times shifted by
    ``offset_s`` (the grant-derived SPaT: simulation to UTC time); with a cycle ``cycle_s``
    each event's ``next_time`` is one cycle after its start (none without a cycle)."""
    out = []
    for ev in events:
        nxt = None if cycle_s is None else _mark_or_unknown(ev.start_s + cycle_s)
        out.append(
            MovementEvent(
                event_state=ev.state,
                timing=TimeChangeDetails(
                    start_time=_mark_or_unknown(ev.start_s + offset_s),
                    min_end_time=_mark_or_unknown(ev.end_min_s + offset_s),
                    max_end_time=_mark_or_unknown(ev.end_max_s + offset_s),
                    likely_time=_mark_or_unknown(ev.end_s + offset_s),
                    next_time=nxt,
                ),
            )
        )
    return MovementState(
        signal_group=events[0].signal_group_id, movement_name=name, state_time_speed=tuple(out)
    )


def build_spat(
    specs: Sequence[IntersectionSignalSpec],
    timing: SpatTimingParams,
    psi_rad: float,
    r: float,
    now_utc_s: float,
    revision: int,
    *,
    phase_error_bound_rad: float | None = None,
) -> SpatMessage:
    """SPaT for every intersection at ``now_utc_s`` given the mean phase and coherence.

    ``psi_rad`` may be wrapped or unwrapped. ``phase_error_bound_rad``, when given, replaces
    the band derived from ``r``. If ``r < timing.min_coherence`` the schedule is not trusted
    and :func:`failsafe_spat` is returned instead."""
    if not 0.0 <= r <= 1.0:
        raise ValueError(f"coherence r={r!r} outside [0, 1]")
    if r < timing.min_coherence:
        return failsafe_spat(specs, now_utc_s, revision)
    if phase_error_bound_rad is None:
        band_rad = phase_uncertainty_rad(r, timing)
    elif phase_error_bound_rad >= 0.0 and math.isfinite(phase_error_bound_rad):
        band_rad = min(math.pi, phase_error_bound_rad)
    else:
        raise ValueError(f"phase_error_bound_rad={phase_error_bound_rad!r} must be >= 0")
    band_s = band_rad / timing.omega_rad_s
    moy, ts = minute_of_year(now_utc_s), dsecond(now_utc_s)
    intersections = []
    for spec in specs:
        schedule = intersection_schedule(spec, timing, psi_rad, now_utc_s, band_s=band_s)
        states = tuple(
            movement_state(schedule[g.signal_group_id], g.approach, timing.cycle_s)
            for g in spec.signal_groups
        )
        intersections.append(_intersection_state(spec, revision, NORMAL_STATUS, moy, ts, states))
    return SpatMessage(moy=moy, intersections=tuple(intersections))


def _intersection_state(
    spec: IntersectionSignalSpec,
    revision: int,
    status: frozenset[IntersectionStatusFlag],
    moy: int,
    time_stamp: int,
    states: tuple[MovementState, ...],
) -> IntersectionState:
    """The J2735 ``IntersectionState`` of ``spec`` with these status, times and states."""
    return IntersectionState(
        name=spec.intersection_id,
        id=IntersectionReferenceId(region=spec.region, id=spec.j2735_id),
        revision=revision,
        status=status,
        moy=moy,
        time_stamp=time_stamp,
        states=states,
    )


def failsafe_spat(
    specs: Sequence[IntersectionSignalSpec], now_utc_s: float, revision: int
) -> SpatMessage:
    """All groups flashing red (stop-Then-Proceed), failureFlash + failureMode, times unknown."""
    unknown = TimeChangeDetails(
        start_time=TIME_MARK_UNKNOWN,
        min_end_time=TIME_MARK_UNKNOWN,
        max_end_time=TIME_MARK_UNKNOWN,
        likely_time=TIME_MARK_UNKNOWN,
    )
    moy, ts = minute_of_year(now_utc_s), dsecond(now_utc_s)
    return SpatMessage(
        moy=moy,
        intersections=tuple(
            _intersection_state(
                spec,
                revision,
                FAILSAFE_STATUS,
                moy,
                ts,
                tuple(
                    MovementState(
                        signal_group=g.signal_group_id,
                        movement_name=g.approach,
                        state_time_speed=(MovementEvent(event_state=FLASHING_RED, timing=unknown),),
                    )
                    for g in spec.signal_groups
                ),
            )
            for spec in specs
        ),
    )
