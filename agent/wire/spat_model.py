"""The SPaT message model (J2735 / ETSI TS 103 301 structure), its enumerations and time marks.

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
from collections.abc import Iterable
from datetime import UTC, datetime
from enum import StrEnum
from typing import Annotated, Literal

import msgspec
from msgspec import Meta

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


class _Frozen(msgspec.Struct, frozen=True, forbid_unknown_fields=True, kw_only=True):
    """Base of the SPaT structs: frozen, unknown fields refused. msgspec checks the types and
    bounds when it decodes (the wire message :class:`agent.wire.spat_msg.SpatWireMsg` checks a
    constructed one as a receiver would; :func:`validated` checks one standing alone)."""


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



# --------------------------------------------------------------------------- message


TimeMark = Annotated[int, Meta(ge=0, le=TIME_MARK_UNKNOWN)]
"""A TimeMark [0.1 s within the UTC hour], 36000 a leap second, 36001 unknown."""


class TimeChangeDetails(_Frozen, frozen=True, kw_only=True):
    """Timing of one movement event, as TimeMarks (see module docstring)."""

    start_time: TimeMark | None = None
    min_end_time: TimeMark
    max_end_time: TimeMark | None = None
    likely_time: TimeMark | None = None
    confidence: Annotated[int, Meta(ge=0, le=15)] | None = None
    """Index into the standard's confidence table."""
    next_time: TimeMark | None = None


class MovementEvent(_Frozen, frozen=True, kw_only=True):
    """A state of one signal group and when it changes."""

    event_state: MovementPhaseState
    timing: TimeChangeDetails | None = None


class MovementState(_Frozen, frozen=True, kw_only=True):
    """All announced events of one signal group; the first is the current state."""

    signal_group: Annotated[int, Meta(ge=1, le=255)]
    movement_name: str | None = None
    state_time_speed: Annotated[tuple[MovementEvent, ...], Meta(min_length=1)]


class IntersectionReferenceId(_Frozen, frozen=True, kw_only=True):
    """J2735 IntersectionReferenceID: the road regulator's region and the intersection id."""

    region: Annotated[int, Meta(ge=0, le=65535)] | None = None
    id: Annotated[int, Meta(ge=0, le=65535)]


class IntersectionState(_Frozen, frozen=True, kw_only=True):
    """Signal state of one intersection. ``status`` is a set of flags, encoded as a JSON array
    in sorted order (the wire encoder sorts sets)."""

    name: str | None = None
    id: IntersectionReferenceId
    revision: Annotated[int, Meta(ge=0, le=MSG_COUNT_MAX)]
    status: frozenset[IntersectionStatusFlag]
    moy: Annotated[int, Meta(ge=0, le=MINUTE_OF_YEAR_MAX)] | None = None
    time_stamp: Annotated[int, Meta(ge=0, le=DSECOND_MAX)] | None = None
    states: Annotated[tuple[MovementState, ...], Meta(min_length=1)]


class SpatMessage(_Frozen, frozen=True, kw_only=True):
    """SPaT message for one or more intersections (JSON via :func:`spat_json`)."""

    schema_version: Literal[1] = SPAT_SCHEMA_VERSION
    moy: Annotated[int, Meta(ge=0, le=MINUTE_OF_YEAR_MAX)] | None = None
    name: str | None = None
    intersections: Annotated[tuple[IntersectionState, ...], Meta(min_length=1)]


_ENCODER = msgspec.json.Encoder(order="deterministic")
_DECODER = msgspec.json.Decoder(SpatMessage)


def spat_json(msg: SpatMessage) -> bytes:
    """Compact JSON of ``msg`` (fields in declaration order, ``status`` sorted)."""
    return _ENCODER.encode(msg)


def decode_spat_json(data: bytes | str) -> SpatMessage:
    """Strictly decode one SPaT message from JSON (msgspec.ValidationError/DecodeError)."""
    return _DECODER.decode(data)


def validated(msg: SpatMessage) -> SpatMessage:
    """``msg`` checked as a receiver would (types, bounds, unknown fields) and with canonical
    values (tuples, enum members): raises :class:`msgspec.ValidationError` naming the path."""
    return _DECODER.decode(_ENCODER.encode(msg))
