"""SPaT windows that follow the slot grants of ``kuramoto-slots`` (pure: no I/O, no clock reads).

Under :class:`~agent.safety.wave_slot_reservation.WaveSlotReservation` the instants half a wave
apart at a box are slots, and each box instant is held by at most one vehicle. A traffic light
for human drivers in mixed traffic therefore shows a movement (signal group) green only around
the box instants reserved for it, instead of the fixed 0/pi arcs of
:mod:`infrastructure.spat.windows`.

Inputs
------
* ``held``: per box, instant index ``n`` -> signal group of the vehicle holding it.
* The half-wave clock (:class:`BoxClock`): the unwrapped half-wave mean phase ``Psi_h`` at a
  reference time and ``omega_h``; a vehicle granted instant ``n`` on approach ``p`` crosses the
  stop line when ``Psi_h = 2 pi n + lag_p`` (``lag_p`` is 0 on the grid, where every half-wave
  offset is 0).
* :class:`GrantTiming`: the slot period ``P = 2 pi / omega_h``, the clock's speed ``v``, the
  safety distance ``S``, amber and minimum green.

Window rule (the clearance rule of :mod:`infrastructure.spat.windows`, in time)
-----------------------------------------------------------------------------
A run of consecutive instants ``F..L`` held by group ``p`` is one window (consecutive grants
show one merged green). Its neighbours ``F - 1`` and ``L + 1`` are held by another group or
free; a free instant may still be granted to a crossing movement, so the window is bounded as
if every conflicting group ``q`` held them. With stop-line times ``s`` and conflict-point times
``c = s + A_pC / v`` (``A_pC`` the group's ``stop_line_to_conflict_m``)::

    lead = min_q min((c_F - c_q(F-1)) / 2 - S / (2 v), (s_F - s_q(F-1)) / 2)
    lag  = min_q min((c_q(L+1) - c_L) / 2 - S / (2 v), (s_q(L+1) - s_L) / 2)
    green + amber = [s_F - lead, s_L + lag),   amber = its last amber_s

the time form of ``start = phi_p - min(b^- - eta, d^-)``, ``end = phi_p + min(b^+ - eta,
d^+)``: a driver entering at ``v`` on green or amber clears the conflict point inside the
half slots of ``F..L``, before any conflicting instant. On the grid (``A_pC`` equal,
``lag = 0``) an isolated grant shows green + amber ``P - S / v`` (the design gap ``g`` on the
half-wave clock) centred on its stop-line instant, and two crossing grants at consecutive
instants are separated by an all-red ``S / v``. A group without conflicts is always green; a
group without grants stays red.

Timing (:func:`grant_events`)
-----------------------------
A grant is held until it is released or revoked, so the current window's end is known:

* green: ``minEndTime = likelyTime`` = the amber onset of the window as granted;
  ``maxEndTime`` = the amber onset if the group were also granted every free instant after
  ``L`` up to the next instant held by another group (unknown when none is held within the
  horizon);
* amber: ``minEndTime = likelyTime = maxEndTime`` = the red onset;
* red: ``likelyTime = maxEndTime`` = the green onset of the next granted window (unknown when
  none is granted); ``minEndTime`` = the green onset of the earliest instant, after the last
  window and not held by another group, whose window has not begun yet (no earlier than now):
  the earliest a grant made later could turn it green, less ``red_min_end_slack_s``: the
  windows follow the box clock (the fleet's mean phase), which moves by a few ms a step as
  vehicles enter and leave, so a green may begin a little before the onset computed a tick
  earlier; the red's lower bound allows for it (``add`` keeps it no earlier than now).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Self

from pydantic import Field, model_validator

from agent.wire.spat_model import AMBER, GREEN, RED, TWO_PI, MovementPhaseState
from infrastructure.spat.frozen_model import _Frozen
from infrastructure.spat.windows import IntersectionSignalSpec, ScheduledEvent

__all__ = [
    "BoxClock",
    "GrantTiming",
    "GrantWindow",
    "check_disjoint",
    "grant_events",
    "grant_schedule",
    "grant_windows",
    "window_bounds",
]

_EPS_S = 1e-9
"""Tolerance on derived times [s]."""
MAX_EVENTS = 16
"""Events per signal group the standard allows (J2735 / ETSI ``MovementEventList`` is 1..16)."""


class GrantTiming(_Frozen):
    """Timing of grant-derived windows (one instance for the network)."""

    slot_period_s: float = Field(
        gt=0.0, allow_inf_nan=False, description="P = 2 pi / omega_h: time between instants [s]"
    )
    speed_mps: float = Field(gt=0.0, allow_inf_nan=False, description="Clock speed v [m/s]")
    safety_distance_m: float = Field(gt=0.0, allow_inf_nan=False, description="S [m]")
    amber_s: float = Field(gt=0.0, allow_inf_nan=False, description="Amber duration [s]")
    min_green_s: float = Field(ge=0.0, allow_inf_nan=False, description="Minimum green [s]")
    red_min_end_slack_s: float = Field(
        default=0.0, ge=0.0, le=1.0, allow_inf_nan=False,
        description="A red's minEndTime is announced this much before the earliest green "
        "onset computed now: the windows follow the box clock, which moves between two "
        "messages [s]",
    )
    horizon_s: float = Field(
        default=60.0, gt=0.0, le=1800.0, allow_inf_nan=False,
        description="Announced events reach at most this far ahead when granted [s]",
    )
    max_events: int = Field(
        default=8, ge=2, le=MAX_EVENTS,
        description="Events announced per signal group (8: a two-group intersection's JSON "
        "message stays under the wire's 4096-byte payload limit; 16 exceeds it)",
    )

    @model_validator(mode="after")
    def _check(self) -> Self:
        occ = self.occupancy_s
        if occ >= self.slot_period_s:
            raise ValueError(
                f"occupancy safety_distance_m / speed_mps = {occ:.6g} s must be < "
                f"slot_period_s = {self.slot_period_s:.6g} s (no room for a window)"
            )
        return self

    @property
    def occupancy_s(self) -> float:
        """``S / v``: the time a vehicle holds the conflict point [s]."""
        return self.safety_distance_m / self.speed_mps


@dataclass(frozen=True)
class BoxClock:
    """The half-wave clock: ``Psi_h`` (unwrapped) is ``psi_ref_rad`` at ``t_ref_s`` and turns at
    ``omega_rad_s``. ``lag_rad``: per signal group, the stop-line phase of its instant ``n`` is
    ``2 pi n + lag`` (missing groups: 0)."""

    psi_ref_rad: float
    t_ref_s: float
    omega_rad_s: float
    lag_rad: Mapping[int, float] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if not (math.isfinite(self.omega_rad_s) and self.omega_rad_s > 0):
            raise ValueError(f"omega_rad_s must be finite and > 0, got {self.omega_rad_s!r}")
        if not (math.isfinite(self.psi_ref_rad) and math.isfinite(self.t_ref_s)):
            raise ValueError(
                f"psi_ref_rad={self.psi_ref_rad!r} and t_ref_s={self.t_ref_s!r} must be finite"
            )

    def stop_line_time_s(self, instant: int, group: int) -> float:
        """When a vehicle of ``group`` granted ``instant`` crosses its stop line [s]."""
        psi = TWO_PI * instant + float(self.lag_rad.get(group, 0.0))
        return self.t_ref_s + (psi - self.psi_ref_rad) / self.omega_rad_s

    def instant_at(self, t_s: float) -> float:
        """The (fractional) instant count at ``t_s`` (lag 0)."""
        return (self.psi_ref_rad + self.omega_rad_s * (t_s - self.t_ref_s)) / TWO_PI


class GrantWindow(_Frozen):
    """Green ``[green_start_s, amber_start_s)``, amber ``[amber_start_s, red_start_s)`` of one
    run of consecutive instants ``first_instant..last_instant`` held by one group."""

    signal_group_id: int
    first_instant: int
    last_instant: int
    green_start_s: float
    amber_start_s: float
    red_start_s: float


def window_bounds(
    spec: IntersectionSignalSpec, timing: GrantTiming, clock: BoxClock, group: int,
    first: int, last: int,
) -> tuple[float, float]:
    """``(green start, red start)`` of the window of ``first..last`` of ``group`` (module
    docstring); ValueError when a neighbour is too close or the green too short."""
    g = spec.group(group)
    v, half_occ = timing.speed_mps, 0.5 * timing.occupancy_s
    s_f = clock.stop_line_time_s(first, group)
    s_l = clock.stop_line_time_s(last, group)
    c_f, c_l = s_f + g.stop_line_to_conflict_m / v, s_l + g.stop_line_to_conflict_m / v
    lead = lag = math.inf
    for q in g.conflicting_groups:
        a_q = spec.group(q).stop_line_to_conflict_m / v
        s_b, s_a = clock.stop_line_time_s(first - 1, q), clock.stop_line_time_s(last + 1, q)
        lead = min(lead, 0.5 * (c_f - s_b - a_q) - half_occ, 0.5 * (s_f - s_b))
        lag = min(lag, 0.5 * (s_a + a_q - c_l) - half_occ, 0.5 * (s_a - s_l))
    for name, x in (("lead", lead), ("lag", lag)):
        if x <= 0.0:
            raise ValueError(
                f"{spec.intersection_id} signal group {group}: window {name} {x:.6g} s <= 0 at "
                f"instants {first}..{last}: a crossing instant is too close"
            )
    start, end = s_f - lead, s_l + lag
    green = end - timing.amber_s - start
    if green < timing.min_green_s - _EPS_S or green <= 0.0:
        raise ValueError(
            f"{spec.intersection_id} signal group {group}: green+amber window "
            f"{end - start:.6g} s minus amber_s={timing.amber_s} leaves green {green:.6g} s "
            f"< min_green_s={timing.min_green_s}"
        )
    return start, end


def _runs(instants: list[int]) -> list[tuple[int, int]]:
    """Sorted instants -> runs ``(first, last)`` of consecutive ones."""
    out: list[tuple[int, int]] = []
    for n in instants:
        if out and n == out[-1][1] + 1:
            out[-1] = (out[-1][0], n)
        else:
            out.append((n, n))
    return out


def grant_windows(
    spec: IntersectionSignalSpec, timing: GrantTiming, held: Mapping[int, int], clock: BoxClock
) -> dict[int, tuple[GrantWindow, ...]]:
    """Per signal group of ``spec``, its windows from the instants ``held`` (instant -> group),
    in time order (module docstring). Groups without conflicts get no windows (always green).

    Raises ValueError, naming the field and value, for a held instant of an unknown group, a
    window too short or conflicting windows that overlap (never with a valid clock)."""
    ids = {g.signal_group_id for g in spec.signal_groups}
    per: dict[int, list[int]] = {gid: [] for gid in ids}
    for n, gid in held.items():
        if gid not in ids:
            raise ValueError(
                f"{spec.intersection_id}: held instant {n} has signal group {gid}, not one of "
                f"{sorted(ids)}"
            )
        per[gid].append(int(n))
    out: dict[int, tuple[GrantWindow, ...]] = {}
    for g in spec.signal_groups:
        gid = g.signal_group_id
        if not g.conflicting_groups:
            out[gid] = ()
            continue
        wins = []
        for first, last in _runs(sorted(per[gid])):
            start, end = window_bounds(spec, timing, clock, gid, first, last)
            wins.append(
                GrantWindow(
                    signal_group_id=gid, first_instant=first, last_instant=last,
                    green_start_s=start, amber_start_s=end - timing.amber_s, red_start_s=end,
                )
            )
        out[gid] = tuple(wins)
    check_disjoint(spec, out)
    return out


def check_disjoint(
    spec: IntersectionSignalSpec, windows: Mapping[int, tuple[GrantWindow, ...]]
) -> None:
    """ValueError naming both groups and instants if windows of conflicting groups overlap."""
    for g in spec.signal_groups:
        for q in g.conflicting_groups:
            if q <= g.signal_group_id:
                continue
            for a in windows[g.signal_group_id]:
                for b in windows[q]:
                    lo = max(a.green_start_s, b.green_start_s)
                    hi = min(a.red_start_s, b.red_start_s)
                    if lo < hi - _EPS_S:
                        raise ValueError(
                            f"{spec.intersection_id}: windows of conflicting signal groups "
                            f"{g.signal_group_id} (instants {a.first_instant}..{a.last_instant}) "
                            f"and {q} (instants {b.first_instant}..{b.last_instant}) overlap "
                            f"by {hi - lo:.6g} s"
                        )


def _extended_last(held: Mapping[int, int], group: int, last: int, max_instant: int) -> int | None:
    """The last instant ``group`` could hold after ``last`` if granted every free one up to the
    next instant held by another group (None: none held up to ``max_instant``)."""
    n = last + 1
    while n <= max_instant:
        holder = held.get(n)
        if holder is not None and holder != group:
            return n - 1
        n += 1
    return None


def _earliest_free(
    held: Mapping[int, int], group: int, first_candidate: int, stop: int | None,
) -> int | None:
    """The first instant from ``first_candidate`` (before ``stop``) not held by another group."""
    n = first_candidate
    while stop is None or n < stop:
        holder = held.get(n)
        if holder is None or holder == group:
            return n
        n += 1
    return None


def grant_events(
    spec: IntersectionSignalSpec, timing: GrantTiming, held: Mapping[int, int],
    clock: BoxClock, group: int, windows: tuple[GrantWindow, ...], now_s: float,
) -> tuple[ScheduledEvent, ...]:
    """The current state of ``group`` at ``now_s`` and the following ones (at most
    ``timing.max_events``, up to ``timing.horizon_s`` ahead when granted), with the timing of
    the module docstring. ``windows`` are the group's :func:`grant_windows`."""
    if not math.isfinite(now_s):
        raise ValueError(f"now_s={now_s!r} must be finite")
    inf = math.inf
    if not spec.group(group).conflicting_groups:
        return (ScheduledEvent(signal_group_id=group, state=GREEN, start_s=-inf, end_s=inf,
                               end_min_s=inf, end_max_s=inf),)
    max_instant = math.ceil(clock.instant_at(now_s + timing.horizon_s)) + 1
    events: list[ScheduledEvent] = []

    def add(state: MovementPhaseState, start: float, end: float, lo: float, hi: float) -> None:
        events.append(ScheduledEvent(signal_group_id=group, state=state, start_s=start,
                                     end_s=end, end_min_s=max(now_s, lo), end_max_s=hi))

    def red_min_end(after: int | None, stop: int | None, likely: float) -> float:
        n0 = math.floor(clock.instant_at(now_s)) - 1
        if after is not None:
            n0 = max(n0, after + 2)  # after + 1 would extend the window before
        while True:
            n = _earliest_free(held, group, n0, stop)
            if n is None:
                return likely - timing.red_min_end_slack_s
            start, _end = window_bounds(spec, timing, clock, group, n, n)
            if start >= now_s:
                return min(start, likely) - timing.red_min_end_slack_s
            n0 = n + 1

    prev_end, prev_last = -inf, None
    cap, until = timing.max_events, now_s + timing.horizon_s
    for w in windows:
        if w.red_start_s <= now_s:
            prev_end, prev_last = w.red_start_s, w.last_instant
            continue
        if w.green_start_s > now_s or events:  # a red before this window: its end is granted
            add(RED, prev_end, w.green_start_s,
                red_min_end(prev_last, w.first_instant, w.green_start_s), w.green_start_s)
        if len(events) >= cap or w.green_start_s >= until:
            return tuple(events[:cap])
        ext = _extended_last(held, group, w.last_instant, max_instant)
        if ext is None:
            green_max = amber_max = inf
        else:
            _s, amber_max = window_bounds(spec, timing, clock, group, w.first_instant, ext)
            # a window held as shown (grant_commit) may end later than its grants now say
            amber_max = max(amber_max, w.red_start_s)
            green_max = amber_max - timing.amber_s
        if w.amber_start_s > now_s:
            add(GREEN, w.green_start_s, w.amber_start_s, w.amber_start_s, green_max)
            add(AMBER, w.amber_start_s, w.red_start_s, w.red_start_s, amber_max)
        else:
            add(AMBER, w.amber_start_s, w.red_start_s, w.red_start_s, w.red_start_s)
        prev_end, prev_last = w.red_start_s, w.last_instant
        if len(events) >= cap:
            return tuple(events[:cap])
    # the red after the last window (or the only state): no granted end
    add(RED, prev_end, inf, red_min_end(prev_last, None, inf), inf)
    return tuple(events[:cap])


def grant_schedule(
    spec: IntersectionSignalSpec, timing: GrantTiming, held: Mapping[int, int],
    clock: BoxClock, now_s: float,
) -> dict[int, tuple[ScheduledEvent, ...]]:
    """:func:`grant_events` for every group of one intersection, keyed by signal group id."""
    wins = grant_windows(spec, timing, held, clock)
    return {
        g.signal_group_id: grant_events(
            spec, timing, held, clock, g.signal_group_id, wins[g.signal_group_id], now_s
        )
        for g in spec.signal_groups
    }
