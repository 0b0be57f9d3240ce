"""Signal Phase and Timing (SPaT) derived from the Kuramoto mean phase.

Locked vehicles sit on the beacons ``Psi + 2 pi k`` of the network mean phase ``Psi`` (paper
Sec. II.A), which advances at ``omega_n`` [rad/s]. On approach ``p`` a vehicle is at the stop
line when its phase equals the road offset ``phi_p`` and at the conflict point C when it equals
the *service phase* ``sigma_p = phi_p + 2 pi A_pC / lambda`` (Sec. II.B). A traffic light that
shows this schedule to human drivers is therefore a pure function of ``Psi``: this module turns
``(Psi, r, t_now)`` into per-signal-group states and switch times, and packs them into a message
whose fields follow the SAE J2735 / ETSI TS 103 301 (ISO TS 19091) SPaT structure.

Windowing rule
--------------
All windows are arcs of the mean phase ``Psi``, so a cycle lasts ``T = 2 pi / omega_n`` and the
light at wall time ``t`` shows the state of the arc containing ``Psi(t)``.

* Conflict-point ownership ``O_p``: the arc around ``sigma_p`` bounded by the midpoints to the
  nearest conflicting service phases behind (``2 b_p^-``) and ahead (``2 b_p^+``). With the
  servicing constraint (two crossing approaches ``pi`` apart) every group owns C for a half
  cycle, ``b^- = b^+ = pi/2``. Ownership arcs of conflicting groups never overlap.
* Display ownership ``D_p``: the same construction around the stop-line phases
  ``phi_p = sigma_p - 2 pi A_pC / lambda`` (half-widths ``d_p^-``, ``d_p^+``). Display arcs of
  conflicting groups never overlap, so no two conflicting groups are ever green/amber at the
  same instant, whatever the geometry.
* A vehicle crossing the stop line at speed ``v_d`` while ``Psi = psi`` occupies C for the
  phase interval ``psi + 2 pi A_pC/lambda +- eta`` with ``eta = pi S / lambda`` (half of the
  occupied wave portion ``S``, i.e. ``S / v_d`` seconds centred on the beacon). It clears C
  inside ``O_p`` iff ``psi`` lies in the entry arc ``[phi_p - b^- + eta, phi_p + b^+ - eta]``.
* Green + amber is the intersection of the entry arc and ``D_p``::

      start = phi_p - min(b^- - eta, d^-)        end = phi_p + min(b^+ - eta, d^+)

  amber is its last ``amber_s`` seconds, green the rest (``>= min_green_s``), red/all-red the
  rest of the cycle. Any vehicle entering on green *or amber* at ``v_d`` reaches and clears C
  before the crossing group's ownership begins. For two approaches ``pi`` apart with equal
  ``A_pC`` this gives green + amber = ``g = (lambda/2 - S)/v_d`` (the paper's safety gap),
  centred on the instant the locked vehicles cross the stop line, and an all-red of ``S / v_d``
  at each change-over. Groups without conflicts are permanently green.
* Timing uncertainty: with coherence ``r >= locked_coherence`` (or a phase error bound of 0)
  ``minEndTime = maxEndTime = likelyTime``. Otherwise a phase band ``delta`` (the given bound,
  or ``uncertainty_sigmas * sqrt(-2 ln r)``, the circular standard deviation implied by ``r``;
  capped at ``pi``) widens them to ``likely -+ delta / omega_n`` (``min`` never before now).
  Below ``min_coherence`` :func:`build_spat` returns the flashing-red failsafe instead.

Mapping to the standard (our wire name -> J2735 / TS 103 301 name)
----------------------------------------------------------------
==========================================  =============================================
``SpatMessage.schema_version``               (ours, not in the standard)
``SpatMessage.moy``                          ``SPAT.timeStamp`` (MinuteOfTheYear)
``SpatMessage.name``                         ``SPAT.name``
``SpatMessage.intersections``                ``SPAT.intersections`` (IntersectionStateList)
``IntersectionState.name``                   ``IntersectionState.name``
``IntersectionState.id``                     ``IntersectionState.id`` (IntersectionReferenceID)
``IntersectionReferenceId.region`` / ``id``  ``IntersectionReferenceID.region`` / ``id``
``IntersectionState.revision``               ``IntersectionState.revision`` (MsgCount)
``IntersectionState.status``                 ``IntersectionState.status``
                                             (IntersectionStatusObject; set of named bits)
``IntersectionState.moy``                    ``IntersectionState.moy``
``IntersectionState.time_stamp``             ``IntersectionState.timeStamp`` (DSecond)
``IntersectionState.states``                 ``IntersectionState.states`` (MovementList)
``MovementState.movement_name``              ``MovementState.movementName``
``MovementState.signal_group``               ``MovementState.signalGroup`` (SignalGroupID)
``MovementState.state_time_speed``           ``MovementState.state-time-speed``
``MovementEvent.event_state``                ``MovementEvent.eventState`` (MovementPhaseState)
``MovementEvent.timing``                     ``MovementEvent.timing`` (TimeChangeDetails)
``TimeChangeDetails.start_time``             ``TimeChangeDetails.startTime`` (TimeMark)
``TimeChangeDetails.min_end_time``           ``TimeChangeDetails.minEndTime`` (TimeMark)
``TimeChangeDetails.max_end_time``           ``TimeChangeDetails.maxEndTime`` (TimeMark)
``TimeChangeDetails.likely_time``            ``TimeChangeDetails.likelyTime`` (TimeMark)
``TimeChangeDetails.confidence``             ``TimeChangeDetails.confidence``
``TimeChangeDetails.next_time``              ``TimeChangeDetails.nextTime`` (TimeMark)
==========================================  =============================================

Semantics we use: the first ``MovementEvent`` of a group is its state now, each later one
starts when the previous one ends; ``startTime`` is when the state began / begins,
``likelyTime`` when it ends, ``nextTime`` when the same state starts again one cycle later.
A TimeMark is tenths of a second within the current UTC hour (0..35999), 36000 marks a leap
second and 36001 means unknown. ``moy`` is the minute of the UTC year, ``time_stamp`` the
milliseconds within that minute. Enumerations (MovementPhaseState values, status bit names)
reuse the standard's identifiers; descriptions here are our own.

All functions are pure: no I/O, no clock reads, no zenoh.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from datetime import UTC, datetime
from enum import StrEnum
from typing import Literal, Self

import numpy as np
from numpy.typing import ArrayLike, NDArray
from pydantic import BaseModel, ConfigDict, Field, field_serializer, model_validator

TWO_PI = 2.0 * math.pi

SPAT_SCHEMA_VERSION: Literal[1] = 1
TIME_MARK_MAX = 35999
"""Largest regular TimeMark: 3599.9 s into the hour."""
TIME_MARK_LEAP_SECOND = 36000
TIME_MARK_UNKNOWN = 36001
MSG_COUNT_MAX = 127
MINUTE_OF_YEAR_MAX = 527040
DSECOND_MAX = 65535
_PHASE_EPS = 1e-9
"""Tolerance on phases [rad] when comparing arc boundaries."""


class _Frozen(BaseModel):
    model_config = ConfigDict(frozen=True, extra="forbid")


# --------------------------------------------------------------------------- enumerations


class MovementPhaseState(StrEnum):
    """Signal state of one signal group (values are the standard's MovementPhaseState names)."""

    UNAVAILABLE = "unavailable"
    DARK = "dark"
    STOP_THEN_PROCEED = "stop-Then-Proceed"
    """Flashing red: stop, then proceed when safe. Our failsafe."""
    STOP_AND_REMAIN = "stop-And-Remain"
    """Steady red."""
    PRE_MOVEMENT = "pre-Movement"
    PERMISSIVE_MOVEMENT_ALLOWED = "permissive-Movement-Allowed"
    PROTECTED_MOVEMENT_ALLOWED = "protected-Movement-Allowed"
    """Green; conflicting movements are stopped (Kuramoto serves conflicts exclusively)."""
    PERMISSIVE_CLEARANCE = "permissive-clearance"
    PROTECTED_CLEARANCE = "protected-clearance"
    """Amber after a protected green."""
    CAUTION_CONFLICTING_TRAFFIC = "caution-Conflicting-Traffic"


GREEN = MovementPhaseState.PROTECTED_MOVEMENT_ALLOWED
AMBER = MovementPhaseState.PROTECTED_CLEARANCE
RED = MovementPhaseState.STOP_AND_REMAIN
FLASHING_RED = MovementPhaseState.STOP_THEN_PROCEED

PROCEED_STATES: frozenset[MovementPhaseState] = frozenset(
    {
        MovementPhaseState.PERMISSIVE_MOVEMENT_ALLOWED,
        MovementPhaseState.PROTECTED_MOVEMENT_ALLOWED,
        MovementPhaseState.PERMISSIVE_CLEARANCE,
        MovementPhaseState.PROTECTED_CLEARANCE,
        MovementPhaseState.CAUTION_CONFLICTING_TRAFFIC,
    }
)
"""States in which a vehicle may enter the intersection (green, amber, flashing amber)."""

STATE_CODE_GREEN, STATE_CODE_AMBER, STATE_CODE_RED = 0, 1, 2
STATE_BY_CODE: tuple[MovementPhaseState, ...] = (GREEN, AMBER, RED)
"""Index = code returned by :func:`state_codes`."""


class IntersectionStatusFlag(StrEnum):
    """Named bits of the standard's IntersectionStatusObject (value = bit name)."""

    MANUAL_CONTROL_IS_ENABLED = "manualControlIsEnabled"
    STOP_TIME_IS_ACTIVATED = "stopTimeIsActivated"
    """Times are frozen: the current state will not end as announced."""
    FAILURE_FLASH = "failureFlash"
    """Controller is flashing because of a failure."""
    PREEMPT_IS_ACTIVE = "preemptIsActive"
    SIGNAL_PRIORITY_IS_ACTIVE = "signalPriorityIsActive"
    FIXED_TIME_OPERATION = "fixedTimeOperation"
    TRAFFIC_DEPENDENT_OPERATION = "trafficDependentOperation"
    """Timing follows the traffic (here: the vehicles' mean phase)."""
    STANDBY_OPERATION = "standbyOperation"
    FAILURE_MODE = "failureMode"
    """Controller has a fault; timing information is not reliable."""
    OFF = "off"
    RECENT_MAP_MESSAGE_UPDATE = "recentMAPmessageUpdate"
    RECENT_CHANGE_IN_MAP_ASSIGNED_LANES_IDS_USED = "recentChangeInMAPassignedLanesIDsUsed"
    NO_VALID_MAP_IS_AVAILABLE_AT_THIS_TIME = "noValidMAPisAvailableAtThisTime"
    NO_VALID_SPAT_IS_AVAILABLE_AT_THIS_TIME = "noValidSPATisAvailableAtThisTime"


STATUS_BIT_INDEX: dict[IntersectionStatusFlag, int] = {
    flag: i for i, flag in enumerate(IntersectionStatusFlag)
}
"""Named-bit number of each flag (declaration order of the standard's bit string)."""

NORMAL_STATUS: frozenset[IntersectionStatusFlag] = frozenset(
    {IntersectionStatusFlag.TRAFFIC_DEPENDENT_OPERATION}
)
FAILSAFE_STATUS: frozenset[IntersectionStatusFlag] = frozenset(
    {IntersectionStatusFlag.FAILURE_FLASH, IntersectionStatusFlag.FAILURE_MODE}
)


def status_bits(flags: Iterable[IntersectionStatusFlag]) -> int:
    """Integer with bit ``STATUS_BIT_INDEX[f]`` set for every flag ``f`` (not the UPER order)."""
    out = 0
    for flag in flags:
        out |= 1 << STATUS_BIT_INDEX[IntersectionStatusFlag(flag)]
    return out


def flags_from_bits(bits: int) -> frozenset[IntersectionStatusFlag]:
    """Inverse of :func:`status_bits`."""
    if not 0 <= bits < 1 << len(STATUS_BIT_INDEX):
        raise ValueError(f"status bits {bits} outside 0..{(1 << len(STATUS_BIT_INDEX)) - 1}")
    return frozenset(f for f, i in STATUS_BIT_INDEX.items() if bits >> i & 1)


# --------------------------------------------------------------------------- time helpers


def to_time_mark(utc_epoch_s: float) -> int:
    """TimeMark [0.1 s within the UTC hour] of an instant, rounded to the nearest tenth.

    An instant that rounds up to the next full hour gives 0 (the hour wraps)."""
    if not math.isfinite(utc_epoch_s):
        raise ValueError(f"utc_epoch_s={utc_epoch_s!r} must be finite")
    tenths = math.floor(utc_epoch_s * 10.0 + 0.5)
    return int(tenths % 36000)


def from_time_mark(mark: int, reference_epoch_s: float) -> float | None:
    """UTC epoch [s] of TimeMark ``mark``: the instant closest to ``reference_epoch_s``.

    The hour is taken from the reference, shifted by one if that brings the result nearer
    (so references up to 30 min away resolve correctly across the hour wrap). Returns ``None``
    for 36001 (unknown); 36000 (leap second) maps to the end of the reference hour."""
    if mark == TIME_MARK_UNKNOWN:
        return None
    if not 0 <= mark <= TIME_MARK_LEAP_SECOND:
        raise ValueError(f"time mark {mark} outside 0..{TIME_MARK_UNKNOWN}")
    hour_start = math.floor(reference_epoch_s / 3600.0) * 3600.0
    if mark == TIME_MARK_LEAP_SECOND:
        return hour_start + 3600.0
    candidates = [hour_start + k * 3600.0 + mark / 10.0 for k in (-1, 0, 1)]
    return min(candidates, key=lambda t: abs(t - reference_epoch_s))


def minute_of_year(utc_epoch_s: float) -> int:
    """MinuteOfTheYear of an instant (0 = the first minute of 1 January, UTC)."""
    now = datetime.fromtimestamp(utc_epoch_s, tz=UTC)
    year_start = datetime(now.year, 1, 1, tzinfo=UTC).timestamp()
    return int(math.floor((utc_epoch_s - year_start) / 60.0))


def dsecond(utc_epoch_s: float) -> int:
    """DSecond of an instant: milliseconds within the UTC minute (0..59999)."""
    return min(int(math.floor((utc_epoch_s % 60.0) * 1000.0)), 59999)


def next_revision(revision: int) -> int:
    """MsgCount after ``revision`` (wraps 127 -> 0); bump it whenever the schedule changes."""
    return (revision + 1) % (MSG_COUNT_MAX + 1)


def wrap_2pi(x: ArrayLike) -> NDArray[np.float64]:
    """Wrap phases [rad] to [0, 2 pi)."""
    out = np.mod(np.asarray(x, dtype=np.float64), TWO_PI)
    return np.where(out >= TWO_PI, 0.0, out)


def service_phase_rad(
    offset_rad: float, stop_line_to_conflict_m: float, wavelength_m: float
) -> float:
    """Service phase ``phi_p + 2 pi A_pC / lambda`` [rad], wrapped to [0, 2 pi)."""
    return float(wrap_2pi(offset_rad + TWO_PI * stop_line_to_conflict_m / wavelength_m))


# --------------------------------------------------------------------------- inputs


class SignalGroupSpec(_Frozen):
    """One signal group = the movement of one approach road through the conflict point C."""

    signal_group_id: int = Field(ge=1, le=255, description="J2735 SignalGroupID")
    approach: str = Field(min_length=1, description="Approach / road segment name")
    service_phase_rad: float = Field(
        allow_inf_nan=False,
        description="Mean phase at which this approach's locked vehicles are at C [rad]",
    )
    stop_line_to_conflict_m: float = Field(
        ge=0.0, allow_inf_nan=False, description="Distance A_pC from the stop line to C [m]"
    )
    conflicting_groups: tuple[int, ...] = Field(
        description="Signal groups that must never be green/amber together with this one"
    )


class IntersectionSignalSpec(_Frozen):
    """Signal groups of one intersection. Conflicts must be listed symmetrically."""

    intersection_id: str = Field(min_length=1)
    j2735_id: int = Field(ge=0, le=65535, description="IntersectionReferenceID.id")
    region: int | None = Field(default=None, ge=0, le=65535)
    signal_groups: tuple[SignalGroupSpec, ...] = Field(min_length=1)

    @model_validator(mode="after")
    def _check_groups(self) -> Self:
        ids = [g.signal_group_id for g in self.signal_groups]
        if len(set(ids)) != len(ids):
            raise ValueError(f"signal_groups: duplicate signal_group_id in {ids}")
        by_id = {g.signal_group_id: g for g in self.signal_groups}
        for g in self.signal_groups:
            for c in g.conflicting_groups:
                if c == g.signal_group_id:
                    raise ValueError(f"signal group {c}: conflicting_groups lists itself")
                if c not in by_id:
                    raise ValueError(
                        f"signal group {g.signal_group_id}: conflicting group {c} not in {ids}"
                    )
                if g.signal_group_id not in by_id[c].conflicting_groups:
                    raise ValueError(
                        f"conflicting_groups not symmetric: {g.signal_group_id} lists {c} "
                        f"but {c} does not list {g.signal_group_id}"
                    )
                sep = abs(_signed_arc(by_id[c].service_phase_rad - g.service_phase_rad))
                if sep < 1e-6:
                    raise ValueError(
                        f"signal groups {g.signal_group_id} and {c} conflict but share "
                        f"service_phase_rad (separation {sep:.3g} rad, limit 1e-06)"
                    )
        return self

    def group(self, signal_group_id: int) -> SignalGroupSpec:
        for g in self.signal_groups:
            if g.signal_group_id == signal_group_id:
                return g
        raise KeyError(f"{self.intersection_id}: no signal group {signal_group_id}")


class SpatTimingParams(_Frozen):
    """Network-wide timing parameters (one instance shared by every intersection)."""

    omega_rad_s: float = Field(gt=0.0, allow_inf_nan=False, description="omega_n [rad/s]")
    wavelength_m: float = Field(gt=0.0, allow_inf_nan=False, description="lambda [m]")
    speed_mps: float = Field(gt=0.0, allow_inf_nan=False, description="v_d [m/s]")
    safety_distance_m: float = Field(gt=0.0, allow_inf_nan=False, description="S [m]")
    vehicle_length_m: float = Field(gt=0.0, allow_inf_nan=False, description="L [m]")
    vehicle_width_m: float = Field(gt=0.0, allow_inf_nan=False, description="W [m]")
    amber_s: float = Field(gt=0.0, allow_inf_nan=False, description="Amber duration [s]")
    min_green_s: float = Field(ge=0.0, allow_inf_nan=False, description="Minimum green [s]")
    locked_coherence: float = Field(
        gt=0.0, le=1.0, description="r at/above which min = max = likely end time"
    )
    min_coherence: float = Field(
        ge=0.0, lt=1.0, description="r below which build_spat falls back to the failsafe"
    )
    uncertainty_sigmas: float = Field(
        ge=0.0, allow_inf_nan=False, description="Band = this many circular std devs of r"
    )

    @model_validator(mode="after")
    def _check_consistency(self) -> Self:
        omega = TWO_PI * self.speed_mps / self.wavelength_m
        if not math.isclose(self.omega_rad_s, omega, rel_tol=1e-9):
            raise ValueError(
                f"omega_rad_s={self.omega_rad_s} != 2 pi speed_mps / wavelength_m = {omega} "
                "(rel_tol 1e-09)"
            )
        occupied = self.vehicle_length_m + self.vehicle_width_m
        if self.safety_distance_m < occupied:
            raise ValueError(
                f"safety_distance_m={self.safety_distance_m} < vehicle_length_m + "
                f"vehicle_width_m = {occupied}"
            )
        if self.safety_distance_m >= self.wavelength_m / 2.0:
            raise ValueError(
                f"safety_distance_m={self.safety_distance_m} must be < wavelength_m / 2 = "
                f"{self.wavelength_m / 2.0} (safety gap would be <= 0)"
            )
        if self.min_coherence >= self.locked_coherence:
            raise ValueError(
                f"min_coherence={self.min_coherence} must be < locked_coherence="
                f"{self.locked_coherence}"
            )
        return self

    @property
    def cycle_s(self) -> float:
        """Cycle ``T = 2 pi / omega_n`` [s]."""
        return TWO_PI / self.omega_rad_s

    @property
    def safety_gap_s(self) -> float:
        """Paper's gap ``g = (lambda/2 - S) / v_d`` [s]."""
        return (self.wavelength_m / 2.0 - self.safety_distance_m) / self.speed_mps

    @property
    def occupancy_half_rad(self) -> float:
        """``eta = pi S / lambda`` [rad]: half the phase span during which a vehicle holds C."""
        return math.pi * self.safety_distance_m / self.wavelength_m


# --------------------------------------------------------------------------- windows


def _signed_arc(x: float) -> float:
    """Wrap to (-pi, pi]."""
    y = math.remainder(x, TWO_PI)
    return math.pi if y == -math.pi else y


def _half_widths(own: float, others: Sequence[float]) -> tuple[float, float]:
    """Half the arc to the nearest other phase behind and ahead of ``own`` [rad]."""
    behind = min(float(wrap_2pi(own - o)) or TWO_PI for o in others)
    ahead = min(float(wrap_2pi(o - own)) or TWO_PI for o in others)
    return behind / 2.0, ahead / 2.0


class GroupWindow(_Frozen):
    """One signal group's cycle as arcs of the mean phase.

    Green for ``Psi`` in ``[green_start_rad, +green_rad)``, then amber for ``amber_rad``, then
    red for ``red_rad``; the three sum to ``2 pi``. ``green_start_rad`` is wrapped to
    [0, 2 pi). ``always_green`` groups have no conflicts and never change."""

    signal_group_id: int
    green_start_rad: float
    green_rad: float
    amber_rad: float
    red_rad: float
    always_green: bool

    @property
    def amber_start_rad(self) -> float:
        return self.green_start_rad + self.green_rad

    @property
    def red_start_rad(self) -> float:
        return self.green_start_rad + self.green_rad + self.amber_rad


def derive_windows(
    spec: IntersectionSignalSpec, timing: SpatTimingParams
) -> tuple[GroupWindow, ...]:
    """Green/amber/red arcs of every signal group (rule in the module docstring).

    Raises ValueError, naming the group, the value and the limit, when a vehicle cannot fit
    in its C ownership arc or the green would be shorter than ``min_green_s``."""
    eta = timing.occupancy_half_rad
    omega = timing.omega_rad_s
    by_id = {g.signal_group_id: g for g in spec.signal_groups}

    def stop_line_phase(g: SignalGroupSpec) -> float:
        return g.service_phase_rad - TWO_PI * g.stop_line_to_conflict_m / timing.wavelength_m

    out: list[GroupWindow] = []
    for g in spec.signal_groups:
        if not g.conflicting_groups:
            out.append(
                GroupWindow(
                    signal_group_id=g.signal_group_id,
                    green_start_rad=0.0,
                    green_rad=TWO_PI,
                    amber_rad=0.0,
                    red_rad=0.0,
                    always_green=True,
                )
            )
            continue
        conflicts = [by_id[c] for c in g.conflicting_groups]
        b_behind, b_ahead = _half_widths(
            g.service_phase_rad, [c.service_phase_rad for c in conflicts]
        )
        phi = stop_line_phase(g)
        d_behind, d_ahead = _half_widths(phi, [stop_line_phase(c) for c in conflicts])
        for name, b in (("behind", b_behind), ("ahead", b_ahead)):
            if b <= eta + _PHASE_EPS:
                raise ValueError(
                    f"{spec.intersection_id} signal group {g.signal_group_id}: C ownership "
                    f"half-arc {name} = {b:.6g} rad <= occupancy half-span pi S / lambda = "
                    f"{eta:.6g} rad; separate the conflicting service phases further"
                )
        lead = min(b_behind - eta, d_behind)
        lag = min(b_ahead - eta, d_ahead)
        total = lead + lag
        amber = timing.amber_s * omega
        green = total - amber
        if green < timing.min_green_s * omega - _PHASE_EPS or green <= 0.0:
            raise ValueError(
                f"{spec.intersection_id} signal group {g.signal_group_id}: green+amber window "
                f"{total / omega:.6g} s minus amber_s={timing.amber_s} leaves green "
                f"{green / omega:.6g} s < min_green_s={timing.min_green_s}"
            )
        out.append(
            GroupWindow(
                signal_group_id=g.signal_group_id,
                green_start_rad=float(wrap_2pi(phi - lead)),
                green_rad=green,
                amber_rad=amber,
                red_rad=TWO_PI - total,
                always_green=False,
            )
        )
    return tuple(out)


def _position_in_cycle(window: GroupWindow, psi_rad: ArrayLike) -> NDArray[np.float64]:
    return wrap_2pi(np.asarray(psi_rad, dtype=np.float64) - window.green_start_rad)


def state_codes(window: GroupWindow, psi_rad: ArrayLike) -> NDArray[np.int8]:
    """Vectorised state of one group for mean phases ``psi_rad`` (wrapped or unwrapped).

    Codes index :data:`STATE_BY_CODE`: 0 green, 1 amber, 2 red. Arcs are half-open, so a
    phase exactly on a boundary already shows the next state."""
    x = _position_in_cycle(window, psi_rad)
    if window.always_green:
        return np.zeros(x.shape, dtype=np.int8)
    codes = np.full(x.shape, STATE_CODE_RED, dtype=np.int8)
    codes[x < window.green_rad + window.amber_rad] = STATE_CODE_AMBER
    codes[x < window.green_rad] = STATE_CODE_GREEN
    return codes


def state_at(window: GroupWindow, psi_rad: float) -> MovementPhaseState:
    """State of one group at mean phase ``psi_rad``."""
    return STATE_BY_CODE[int(state_codes(window, psi_rad))]


class ScheduledEvent(_Frozen):
    """One state interval of one group in UTC epoch seconds.

    ``end_s`` is the likely end; ``end_min_s`` / ``end_max_s`` the uncertainty band
    (``math.inf`` for a group that never changes)."""

    signal_group_id: int
    state: MovementPhaseState
    start_s: float
    end_s: float
    end_min_s: float
    end_max_s: float


def group_events(
    window: GroupWindow,
    timing: SpatTimingParams,
    psi_rad: float,
    now_s: float,
    *,
    horizon_s: float | None = None,
    band_s: float = 0.0,
) -> tuple[ScheduledEvent, ...]:
    """Current state and the following ones until at least ``now_s + horizon_s``.

    ``psi_rad`` is the mean phase at ``now_s``; ``horizon_s`` defaults to one cycle. The first
    event starts when the current state began (before ``now_s``)."""
    if not math.isfinite(psi_rad) or not math.isfinite(now_s):
        raise ValueError(f"psi_rad={psi_rad!r} and now_s={now_s!r} must be finite")
    if window.always_green:
        return (
            ScheduledEvent(
                signal_group_id=window.signal_group_id,
                state=GREEN,
                start_s=-math.inf,
                end_s=math.inf,
                end_min_s=math.inf,
                end_max_s=math.inf,
            ),
        )
    omega = timing.omega_rad_s
    horizon = timing.cycle_s if horizon_s is None else horizon_s
    bounds = (window.green_rad, window.green_rad + window.amber_rad, TWO_PI)
    x = float(_position_in_cycle(window, psi_rad))
    code = int(state_codes(window, psi_rad))
    start = now_s - (x - (0.0, bounds[0], bounds[1])[code]) / omega
    end = now_s + (bounds[code] - x) / omega
    durations = (window.green_rad / omega, window.amber_rad / omega, window.red_rad / omega)
    events: list[ScheduledEvent] = []
    while True:
        events.append(
            ScheduledEvent(
                signal_group_id=window.signal_group_id,
                state=STATE_BY_CODE[code],
                start_s=start,
                end_s=end,
                end_min_s=max(now_s, end - band_s),
                end_max_s=end + band_s,
            )
        )
        if end >= now_s + horizon:
            return tuple(events)
        code = (code + 1) % 3
        start, end = end, end + durations[code]


def phase_uncertainty_rad(r: float, timing: SpatTimingParams) -> float:
    """Phase band [rad] implied by coherence ``r``: 0 when locked, else
    ``uncertainty_sigmas * sqrt(-2 ln r)`` (circular std dev), capped at ``pi``."""
    if not 0.0 <= r <= 1.0:
        raise ValueError(f"coherence r={r!r} outside [0, 1]")
    if r >= timing.locked_coherence:
        return 0.0
    if r == 0.0:
        return math.pi
    return min(math.pi, timing.uncertainty_sigmas * math.sqrt(-2.0 * math.log(r)))


def intersection_schedule(
    spec: IntersectionSignalSpec,
    timing: SpatTimingParams,
    psi_rad: float,
    now_s: float,
    *,
    horizon_s: float | None = None,
    band_s: float = 0.0,
) -> dict[int, tuple[ScheduledEvent, ...]]:
    """:func:`group_events` for every group of one intersection, keyed by signal group id."""
    return {
        w.signal_group_id: group_events(
            w, timing, psi_rad, now_s, horizon_s=horizon_s, band_s=band_s
        )
        for w in derive_windows(spec, timing)
    }


# --------------------------------------------------------------------------- message


TimeMark = int


class TimeChangeDetails(_Frozen):
    """Timing of one movement event, as TimeMarks (see module docstring)."""

    start_time: TimeMark | None = Field(default=None, ge=0, le=TIME_MARK_UNKNOWN)
    min_end_time: TimeMark = Field(ge=0, le=TIME_MARK_UNKNOWN)
    max_end_time: TimeMark | None = Field(default=None, ge=0, le=TIME_MARK_UNKNOWN)
    likely_time: TimeMark | None = Field(default=None, ge=0, le=TIME_MARK_UNKNOWN)
    confidence: int | None = Field(
        default=None, ge=0, le=15, description="Index into the standard's confidence table"
    )
    next_time: TimeMark | None = Field(default=None, ge=0, le=TIME_MARK_UNKNOWN)


class MovementEvent(_Frozen):
    """A state of one signal group and when it changes."""

    event_state: MovementPhaseState
    timing: TimeChangeDetails | None = None


class MovementState(_Frozen):
    """All announced events of one signal group; the first is the current state."""

    signal_group: int = Field(ge=1, le=255)
    movement_name: str | None = None
    state_time_speed: tuple[MovementEvent, ...] = Field(min_length=1)


class IntersectionReferenceId(_Frozen):
    region: int | None = Field(default=None, ge=0, le=65535)
    id: int = Field(ge=0, le=65535)


class IntersectionState(_Frozen):
    """Signal state of one intersection."""

    name: str | None = None
    id: IntersectionReferenceId
    revision: int = Field(ge=0, le=MSG_COUNT_MAX)
    status: frozenset[IntersectionStatusFlag]
    moy: int | None = Field(default=None, ge=0, le=MINUTE_OF_YEAR_MAX)
    time_stamp: int | None = Field(default=None, ge=0, le=DSECOND_MAX)
    states: tuple[MovementState, ...] = Field(min_length=1)

    @field_serializer("status")
    def _serialize_status(self, status: frozenset[IntersectionStatusFlag]) -> list[str]:
        return [f.value for f in sorted(status, key=STATUS_BIT_INDEX.__getitem__)]


class SpatMessage(_Frozen):
    """SPaT message for one or more intersections (JSON via ``model_dump_json``)."""

    schema_version: Literal[1] = SPAT_SCHEMA_VERSION
    moy: int | None = Field(default=None, ge=0, le=MINUTE_OF_YEAR_MAX)
    name: str | None = None
    intersections: tuple[IntersectionState, ...] = Field(min_length=1)


def _mark_or_unknown(t_s: float) -> TimeMark:
    return to_time_mark(t_s) if math.isfinite(t_s) else TIME_MARK_UNKNOWN


def _movement_state(events: Sequence[ScheduledEvent], name: str, cycle_s: float) -> MovementState:
    out = []
    for ev in events:
        out.append(
            MovementEvent(
                event_state=ev.state,
                timing=TimeChangeDetails(
                    start_time=_mark_or_unknown(ev.start_s),
                    min_end_time=_mark_or_unknown(ev.end_min_s),
                    max_end_time=_mark_or_unknown(ev.end_max_s),
                    likely_time=_mark_or_unknown(ev.end_s),
                    next_time=_mark_or_unknown(ev.start_s + cycle_s),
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
            _movement_state(schedule[g.signal_group_id], g.approach, timing.cycle_s)
            for g in spec.signal_groups
        )
        intersections.append(
            IntersectionState(
                name=spec.intersection_id,
                id=IntersectionReferenceId(region=spec.region, id=spec.j2735_id),
                revision=revision,
                status=NORMAL_STATUS,
                moy=moy,
                time_stamp=ts,
                states=states,
            )
        )
    return SpatMessage(moy=moy, intersections=tuple(intersections))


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
            IntersectionState(
                name=spec.intersection_id,
                id=IntersectionReferenceId(region=spec.region, id=spec.j2735_id),
                revision=revision,
                status=FAILSAFE_STATUS,
                moy=moy,
                time_stamp=ts,
                states=tuple(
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


# --------------------------------------------------------------------------- safety check


class ConflictFinding(_Frozen):
    """Two conflicting groups announced in proceed states over the same interval.

    Times are seconds relative to the intersection's ``moy``/``time_stamp``."""

    intersection_id: int
    signal_group_a: int
    signal_group_b: int
    state_a: MovementPhaseState
    state_b: MovementPhaseState
    from_s: float
    to_s: float


class ConflictingGreensError(AssertionError):
    """Raised by :func:`assert_no_conflicting_greens`."""


def _message_tenths(ist: IntersectionState, msg: SpatMessage) -> int | None:
    moy = ist.moy if ist.moy is not None else msg.moy
    if moy is None or ist.time_stamp is None:
        return None
    return (moy % 60) * 600 + min(ist.time_stamp, 59999) // 100


def _relative_tenths(mark: int | None, now_tenths: int) -> float | None:
    """TimeMark relative to the message time [0.1 s] in [-18000, 18000); None if absent."""
    if mark is None:
        return None
    if mark == TIME_MARK_UNKNOWN:
        return math.inf
    return float((mark - now_tenths + 18000) % 36000 - 18000)


def _intervals(
    ms: MovementState, now_tenths: int | None, conservative: bool
) -> list[tuple[float, float, MovementPhaseState]]:
    """Announced ``[from, to)`` of each event [0.1 s from message time]."""
    out: list[tuple[float, float, MovementPhaseState]] = []
    prev_min = prev_likely = 0.0
    for i, ev in enumerate(ms.state_time_speed):
        t = ev.timing
        if now_tenths is None or t is None:
            end_likely = end_min = end_max = math.inf
        else:
            end_min = float(_relative_tenths(t.min_end_time, now_tenths) or 0.0)
            lik = _relative_tenths(t.likely_time, now_tenths)
            end_likely = end_min if lik is None else lik
            mx = _relative_tenths(t.max_end_time, now_tenths)
            end_max = end_likely if mx is None else mx
        if conservative:
            start = 0.0 if i == 0 else prev_min
            out.append((start, end_max, ev.event_state))
        else:
            start = 0.0 if i == 0 else prev_likely
            out.append((start, end_likely, ev.event_state))
        prev_min, prev_likely = end_min, end_likely
        if math.isinf(end_likely) and not conservative:
            break
    return out


def conflicting_green_pairs(
    msg: SpatMessage,
    specs: Sequence[IntersectionSignalSpec],
    *,
    conservative: bool = False,
    proceed_states: frozenset[MovementPhaseState] = PROCEED_STATES,
) -> list[ConflictFinding]:
    """Every interval (now or announced) in which two conflicting groups may both proceed.

    Intervals run from the previous event's likely end (``conservative``: earliest end) to
    this event's likely end (``conservative``: latest end); unknown ends extend to infinity.
    Intersections are matched to ``specs`` by J2735 id; unknown ones are skipped."""
    by_id = {s.j2735_id: s for s in specs}
    findings: list[ConflictFinding] = []
    for ist in msg.intersections:
        spec = by_id.get(ist.id.id)
        if spec is None:
            continue
        now_tenths = _message_tenths(ist, msg)
        ivs = {
            ms.signal_group: [
                iv for iv in _intervals(ms, now_tenths, conservative) if iv[2] in proceed_states
            ]
            for ms in ist.states
        }
        for g in spec.signal_groups:
            for c in g.conflicting_groups:
                if c <= g.signal_group_id or g.signal_group_id not in ivs or c not in ivs:
                    continue
                for a0, a1, sa in ivs[g.signal_group_id]:
                    for b0, b1, sb in ivs[c]:
                        lo, hi = max(a0, b0), min(a1, b1)
                        if lo < hi:
                            findings.append(
                                ConflictFinding(
                                    intersection_id=ist.id.id,
                                    signal_group_a=g.signal_group_id,
                                    signal_group_b=c,
                                    state_a=sa,
                                    state_b=sb,
                                    from_s=lo / 10.0,
                                    to_s=hi / 10.0,
                                )
                            )
    return findings


def assert_no_conflicting_greens(
    msg: SpatMessage, specs: Sequence[IntersectionSignalSpec], *, conservative: bool = False
) -> None:
    """Raise :class:`ConflictingGreensError` listing every conflict found."""
    found = conflicting_green_pairs(msg, specs, conservative=conservative)
    if found:
        lines = "; ".join(
            f"intersection {f.intersection_id}: groups {f.signal_group_a} ({f.state_a}) and "
            f"{f.signal_group_b} ({f.state_b}) from {f.from_s:+.1f} s to {f.to_s:+.1f} s"
            for f in found
        )
        raise ConflictingGreensError(lines)
