"""Wire protocol of kuramoto-v2x: key expressions, message models, encode/decode, receive filter.

Pure module (pydantic and the standard library only; no zenoh import), so the agent core, the
in-process simulator and the tests can use it where zenoh is absent.

Key expressions
---------------
All keys live under ``kv2x/<network>/``. ``<network>``, ``<intersection>``, ``<vehicle>``,
``<role>`` and ``<id>`` are *ids*: 1..64 characters, none of ``/ * $ # ?`` nor whitespace
(see :func:`validate_id`).

=================================================  =========  ================  =============  =====
Key expression                                     Kind       Payload model     Direction      Bound
=================================================  =========  ================  =============  =====
``kv2x/<network>/phase/<intersection>/<vehicle>``  phase      ``PhaseMsg``      agent->all     S V I
``kv2x/<network>/state/<vehicle>``                 state      ``StateMsg``      plant->agent   V
``kv2x/<network>/cmd/<vehicle>``                   cmd        ``CmdMsg``        agent->plant   S V
``kv2x/<network>/spat/<intersection>``             spat       (SPaT module)     SPaT->all      --
``kv2x/<network>/aggregate/<intersection>``        aggregate  ``AggregateMsg``  roadside->all  I
``kv2x/<network>/design``                          design     (design owner)    queryable      --
``kv2x/<network>/alive/<role>/<id>``               alive      none (token)      liveliness     --
=================================================  =========  ================  =============  =====

Bound: S = ``sender_id`` must equal the vehicle id of the key; V = ``vehicle_id`` must equal it;
I = ``intersection_id`` must equal the intersection of the key. A mismatch is
:attr:`DropReason.SPOOFED`. SPaT and design models are registered by their owners with
:func:`register`; until then their payloads decode as UNKNOWN_KEY.

The intersection level of phase keys lets a topology become a subscription:
``kv2x/<net>/phase/I11/*`` (corridor/local: peers approaching I11), ``kv2x/<net>/phase/**``
(all-to-all); see :func:`phase_subscription`.

Streams and sequence numbers
----------------------------
A *stream* is ``(kind, sender_id, subject)`` where the subject is the vehicle (phase, state, cmd)
or intersection (aggregate, spat) of the key. A sender numbers each stream's messages ``seq`` =
0, 1, 2, ... and stamps them with its clock ``stamp_ns`` [ns since the Unix epoch]. A vehicle's
phase stream keeps counting when its phase key moves to the next intersection.

Angles: every ``*_rad`` phase field is wrapped to ``[0, 2pi)`` on construction and decode.
Units are in the field names (``_m``, ``_mps``, ``_mps2``, ``_mps3``, ``_s``, ``_ns``, ``_rad``).
"""

from __future__ import annotations

import math
import re
import threading
from collections import Counter
from collections.abc import Mapping
from dataclasses import dataclass, field
from enum import StrEnum
from typing import Annotated, Any, Final, Literal

import numpy as np
import pydantic
from numpy.typing import NDArray
from pydantic import AfterValidator, BaseModel, ConfigDict, Field, model_validator

__all__ = [
    "ALIVE_ROLES",
    "MAX_ACTIVE_IDS",
    "MAX_ID_LEN",
    "MAX_PAYLOAD_BYTES",
    "MAX_PLAN_LEN",
    "SCHEMA_VERSION",
    "TWO_PI",
    "AggregateMsg",
    "CmdMsg",
    "DropReason",
    "InvalidIdError",
    "KeyBinding",
    "KeyKind",
    "Message",
    "MessageHeader",
    "ParsedKey",
    "PhaseMsg",
    "ReceiveFilter",
    "Registry",
    "StateMsg",
    "TrackerPath",
    "WireError",
    "advance_phase",
    "advance_phases",
    "aggregate_key",
    "aggregate_subscription",
    "alive_key",
    "alive_subscription",
    "cmd_key",
    "decode",
    "design_key",
    "encode",
    "key_for",
    "parse_key",
    "phase_key",
    "phase_subscription",
    "register",
    "spat_key",
    "state_key",
    "validate_id",
    "wrap_phase",
]

SCHEMA_VERSION: Final = 1
"""Current wire schema version; messages carrying another version are UNKNOWN_VERSION."""

PREFIX: Final = "kv2x"
MAX_ID_LEN: Final = 64
"""Maximum length of any id in a key expression or id field [characters]."""
MAX_PAYLOAD_BYTES: Final = 4096
"""Default payload limit [bytes], checked before parsing (a PhaseMsg is about 300 bytes)."""

TWO_PI: Final = 2.0 * math.pi
MAX_ABS_PHASE_RAD: Final = 1.0e6
"""Phases are wrapped; values beyond this magnitude lose too much precision to wrap [rad]."""
MAX_SPEED_MPS: Final = 100.0
MAX_ABS_S_M: Final = 1.0e5
MAX_ABS_ACCEL_MPS2: Final = 30.0
MAX_ABS_JERK_MPS3: Final = 100.0
MAX_ABS_OMEGA_RAD_S: Final = 100.0
MAX_GAP_M: Final = 1.0e5
MAX_T_S: Final = 1.0e9
MAX_INT64: Final = 2**63 - 1

_FORBIDDEN_ID_CHARS: Final = frozenset("/*$#?")
_WHITESPACE = re.compile(r"\s")


# --------------------------------------------------------------------------------------------
# Ids and angles
# --------------------------------------------------------------------------------------------


class InvalidIdError(ValueError):
    """An id that cannot be a key-expression chunk."""


def validate_id(value: str, what: str = "id") -> str:
    """Return ``value`` if it is a valid id, else raise :class:`InvalidIdError`.

    Valid: a ``str`` of 1..:data:`MAX_ID_LEN` characters without ``/ * $ # ?`` or whitespace.
    """
    if not isinstance(value, str):
        raise InvalidIdError(f"{what} must be a str, got {type(value).__name__} {value!r}")
    if not value:
        raise InvalidIdError(f"{what} must not be empty")
    if len(value) > MAX_ID_LEN:
        raise InvalidIdError(
            f"{what} {value[:MAX_ID_LEN]!r}... has {len(value)} characters, limit {MAX_ID_LEN}"
        )
    bad = sorted(set(value) & _FORBIDDEN_ID_CHARS)
    if bad:
        raise InvalidIdError(
            f"{what} {value!r} contains forbidden character(s) {''.join(bad)!r} "
            f"(forbidden: / * $ # ? and whitespace)"
        )
    if _WHITESPACE.search(value):
        raise InvalidIdError(f"{what} {value!r} contains whitespace")
    return value


def _id_field(value: str) -> str:
    return validate_id(value, "id")


def wrap_phase(phase_rad: float) -> float:
    """Wrap an angle to ``[0, 2pi)`` [rad]; never returns 2pi (float rounding is folded to 0)."""
    wrapped = math.fmod(phase_rad, TWO_PI)
    if wrapped < 0.0:
        wrapped += TWO_PI
    if wrapped >= TWO_PI:  # e.g. fmod(-1e-20) + 2pi rounds to 2pi
        wrapped = 0.0
    return wrapped + 0.0  # folds -0.0 to 0.0


Id = Annotated[str, AfterValidator(_id_field)]
Seq = Annotated[int, Field(ge=0, le=MAX_INT64)]
StampNs = Annotated[int, Field(ge=0, le=MAX_INT64)]
PhaseRad = Annotated[
    float,
    Field(allow_inf_nan=False, ge=-MAX_ABS_PHASE_RAD, le=MAX_ABS_PHASE_RAD),
    AfterValidator(wrap_phase),
]
"""A finite phase [rad], wrapped to [0, 2pi) on validation."""
UnwrappedRad = Annotated[
    float, Field(allow_inf_nan=False, ge=-MAX_ABS_PHASE_RAD, le=MAX_ABS_PHASE_RAD)
]
SpeedMps = Annotated[float, Field(allow_inf_nan=False, ge=0.0, le=MAX_SPEED_MPS)]
PositionM = Annotated[float, Field(allow_inf_nan=False, ge=-MAX_ABS_S_M, le=MAX_ABS_S_M)]
AccelMps2 = Annotated[
    float, Field(allow_inf_nan=False, ge=-MAX_ABS_ACCEL_MPS2, le=MAX_ABS_ACCEL_MPS2)
]
JerkMps3 = Annotated[float, Field(allow_inf_nan=False, ge=-MAX_ABS_JERK_MPS3, le=MAX_ABS_JERK_MPS3)]
OmegaRadS = Annotated[
    float, Field(allow_inf_nan=False, ge=-MAX_ABS_OMEGA_RAD_S, le=MAX_ABS_OMEGA_RAD_S)
]
GapM = Annotated[float, Field(allow_inf_nan=False, ge=0.0, le=MAX_GAP_M)]
MAX_PLAN_LEN: Final = 200
"""Most positions a :attr:`PhaseMsg.plan_s_m` may carry (a 5 s horizon at 0.1 s is 50)."""
MAX_ACTIVE_IDS: Final = 512
"""Most vehicle ids a :attr:`StateMsg.active_ids` may carry (the payload limit binds first for
long ids)."""
StepIndex = Annotated[int, Field(ge=0, le=MAX_INT64)]


# --------------------------------------------------------------------------------------------
# Messages
# --------------------------------------------------------------------------------------------


class MessageHeader(BaseModel):
    """Common header of every message."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    schema_version: Literal[1] = SCHEMA_VERSION
    sender_id: Id
    """Id of the sending process (vehicle id for agents)."""
    seq: Seq
    """Per-stream sequence number, 0, 1, 2, ... (see module docstring)."""
    stamp_ns: StampNs
    """Sender's clock when the message was made [ns since the Unix epoch]."""


class PhaseMsg(MessageHeader):
    """Phase beacon of one vehicle (agent -> peers), key ``kv2x/<net>/phase/<I>/<vehicle>``.

    Carries what a peer needs for the order parameter (eq. r: ``phase_rad``), latency
    compensation (``omega_rad_s``) and the spacing reset (eq. resetting: the leader's unwrapped
    phase, whose nearest mean-phase projection Psi_j must be compared on the segment's axis).
    """

    vehicle_id: Id
    intersection_id: Id
    """Upcoming intersection, the one whose offset the phase tracks."""
    segment_id: Id
    """Road segment the vehicle is on."""
    phase_rad: PhaseRad
    """Kuramoto phase theta_i [rad], wrapped to [0, 2pi)."""
    phase_unwrapped_rad: UnwrappedRad | None = None
    """Unwrapped phase on the segment mapping g_p (eq. grDef) [rad]; None if not tracked.
    Needed by the spacing reset (eq. resetting), which works on the unwrapped axis."""
    omega_rad_s: OmegaRadS
    """Instantaneous phase rate d(theta_i)/dt [rad/s], used to extrapolate over latency."""
    speed_mps: SpeedMps
    """Vehicle speed [m/s]."""
    s_m: PositionM
    """Position along the path relative to the stop line [m], negative before it."""
    step: StepIndex | None = None
    """Plant step this phase belongs to (lockstep barrier: the phase *at* that step, after the
    phase selection of eq. grDef and before the spacing reset); None outside lockstep."""
    plan_s_m: Annotated[tuple[PositionM, ...], Field(max_length=MAX_PLAN_LEN)] | None = None
    """The vehicle's last applied plan: predicted positions at ``t + k dt``, k = 1..H, in its
    segment frame at planning time [m]; a follower predicts this vehicle as its leader with it
    (as the in-process controller does). None if the vehicle has not planned yet."""
    x_m: PositionM | None = None
    """Cartesian position [m] (distance-based topologies); None if unknown."""
    y_m: PositionM | None = None
    """Cartesian position [m]; set iff ``x_m`` is."""
    wall_ns: StampNs | None = None
    """Sender's wall clock at publish [ns since the Unix epoch], for latency measurement only
    (``stamp_ns`` is the simulation clock in lockstep)."""

    @model_validator(mode="after")
    def _unwrapped_consistent(self) -> PhaseMsg:
        if self.phase_unwrapped_rad is not None:
            wrapped = wrap_phase(self.phase_unwrapped_rad)
            diff = abs(wrapped - self.phase_rad)
            if min(diff, TWO_PI - diff) > 1e-6:
                raise ValueError(
                    f"phase_unwrapped_rad={self.phase_unwrapped_rad!r} wraps to {wrapped!r}, "
                    f"not phase_rad={self.phase_rad!r} (tolerance 1e-6 rad)"
                )
        if (self.x_m is None) != (self.y_m is None):
            raise ValueError(f"x_m={self.x_m!r} and y_m={self.y_m!r} must be both set or both None")
        return self


class StateMsg(MessageHeader):
    """Sensed state of one vehicle (plant -> agent), key ``kv2x/<net>/state/<vehicle>``.

    Events are flags on the state of the step where they happen. State messages can be lost, so
    a receiver should also detect a segment change from ``segment_id``.
    """

    vehicle_id: Id
    step: Annotated[int, Field(ge=0, le=MAX_INT64)]
    """Plant step index."""
    t_s: Annotated[float, Field(allow_inf_nan=False, ge=0.0, le=MAX_T_S)]
    """Simulation time of this state [s]."""
    segment_id: Id
    s_m: PositionM
    """Position relative to the stop line of the segment's downstream intersection [m]."""
    speed_mps: SpeedMps
    accel_mps2: AccelMps2
    leader_id: Id | None = None
    """Vehicle ahead on the same path, None if free road."""
    leader_gap_m: GapM | None = None
    """Bumper-to-bumper gap to the leader [m]; set iff ``leader_id`` is."""
    leader_speed_mps: SpeedMps | None = None
    """Leader speed [m/s]; optional, only with ``leader_id``."""
    entered_network: bool = False
    """The vehicle entered the network at this step."""
    entered_segment: bool = False
    """The vehicle entered ``segment_id`` at this step (also true on entering the network)."""
    left_network: bool = False
    """The vehicle left the network at this step (last state of this vehicle)."""
    leader_s_m: PositionM | None = None
    """Leader position in this vehicle's segment frame [m] (exact; ``leader_gap_m`` is the
    bumper gap); optional, only with ``leader_id``."""
    leader_accel_mps2: AccelMps2 | None = None
    """Leader acceleration [m/s^2]; optional, only with ``leader_id``."""
    leader_same_segment: bool | None = None
    """The leader is on this vehicle's segment (else on the next one of its route); optional,
    only with ``leader_id``."""
    x_m: PositionM | None = None
    """Cartesian position [m]; optional."""
    y_m: PositionM | None = None
    """Cartesian position [m]; set iff ``x_m`` is."""
    active_ids: Annotated[tuple[Id, ...], Field(max_length=MAX_ACTIVE_IDS)] | None = None
    """Vehicles active at this step whose agents are alive, in the plant's order: the lockstep
    barrier (an agent computes step ``step`` with the phases of exactly these peers). None:
    no barrier."""

    @model_validator(mode="after")
    def _leader_consistent(self) -> StateMsg:
        if (self.leader_id is None) != (self.leader_gap_m is None):
            raise ValueError(
                f"leader_id={self.leader_id!r} and leader_gap_m={self.leader_gap_m!r} "
                "must be both set or both None"
            )
        if self.leader_id is None:
            for name in ("leader_speed_mps", "leader_s_m", "leader_accel_mps2",
                         "leader_same_segment"):
                if getattr(self, name) is not None:
                    raise ValueError(f"{name}={getattr(self, name)!r} without leader_id")
        if (self.x_m is None) != (self.y_m is None):
            raise ValueError(f"x_m={self.x_m!r} and y_m={self.y_m!r} must be both set or both None")
        if self.leader_id == self.vehicle_id:
            raise ValueError(f"leader_id={self.leader_id!r} is the vehicle itself")
        if self.entered_network and not self.entered_segment:
            raise ValueError("entered_network=True requires entered_segment=True")
        return self


class TrackerPath(StrEnum):
    """Which tracker produced a jerk command."""

    QP = "qp"
    """OSQP model-predictive tracker, solved."""
    QUINTIC = "quintic"
    """Unconstrained minimum-jerk (quintic) solution, eq. unconstrainedSol."""
    FALLBACK = "fallback"
    """Safe fallback after a failed solve."""
    HOLD = "hold"
    """No new solution: previous command held (e.g. no fresh state)."""


class CmdMsg(MessageHeader):
    """Jerk command for one vehicle (agent -> plant), key ``kv2x/<net>/cmd/<vehicle>``."""

    vehicle_id: Id
    step: Annotated[int, Field(ge=0, le=MAX_INT64)]
    """Plant step index of the state this command answers."""
    jerk_mps3: JerkMps3
    """Jerk to hold over the next step [m/s^3]."""
    tracker: TrackerPath
    """Tracker path that produced ``jerk_mps3``."""


class AggregateMsg(MessageHeader):
    """Roadside order parameter of one intersection, key ``kv2x/<net>/aggregate/<I>``.

    ``sum_cos + i sum_sin = sum_j exp(i theta_j)`` over the ``n_vehicles`` phases of the
    vehicles approaching the intersection (phase key ``phase/<I>/*``) received in the window
    ``[window_start_ns, window_end_ns]``; ``r exp(i psi) = (sum_cos + i sum_sin) / n_vehicles``
    (eq. r). The sums are what a receiver adds up over intersections to get the network mean
    field (:func:`core.topology.mean_field_from_sums`); ``r``/``psi_rad`` are the local view.

    In lockstep ``step`` is the plant step of the phases and ``complete`` says the aggregator
    held the step's phase of every active vehicle (``StateMsg.active_ids``) when it published;
    an aggregator publishes one message per intersection and step, also with no vehicles.
    """

    intersection_id: Id
    r: Annotated[float, Field(allow_inf_nan=False, ge=0.0, le=1.0)]
    """Coherence, 0..1."""
    psi_rad: PhaseRad
    """Mean phase [rad], wrapped to [0, 2pi)."""
    n_vehicles: Annotated[int, Field(ge=0, le=1_000_000)]
    window_start_ns: StampNs
    window_end_ns: StampNs
    sum_cos: Annotated[float, Field(allow_inf_nan=False, ge=-1_000_000, le=1_000_000)] = 0.0
    """Sum of cos(theta_j) over the vehicles (dimensionless, |.| <= n_vehicles)."""
    sum_sin: Annotated[float, Field(allow_inf_nan=False, ge=-1_000_000, le=1_000_000)] = 0.0
    """Sum of sin(theta_j) over the vehicles (dimensionless, |.| <= n_vehicles)."""
    step: StepIndex | None = None
    """Plant step of the aggregated phases (lockstep); None outside lockstep."""
    complete: bool = True
    """Every active vehicle's phase of ``step`` was in (else the aggregator's deadline hit)."""
    wall_ns: StampNs | None = None
    """Aggregator's wall clock at publish [ns since the Unix epoch], for latency measurement
    only (``stamp_ns`` is the simulation clock in lockstep)."""

    @model_validator(mode="after")
    def _window_consistent(self) -> AggregateMsg:
        if self.window_start_ns > self.window_end_ns:
            raise ValueError(
                f"window_start_ns={self.window_start_ns} is after "
                f"window_end_ns={self.window_end_ns}"
            )
        if self.n_vehicles == 0 and self.r != 0.0:
            raise ValueError(f"r={self.r!r} with n_vehicles=0 (must be 0)")
        norm = math.hypot(self.sum_cos, self.sum_sin)
        if norm > self.n_vehicles * (1.0 + 1e-9) + 1e-9:
            raise ValueError(
                f"|(sum_cos, sum_sin)|={norm!r} exceeds n_vehicles={self.n_vehicles} "
                "(each phase adds a unit vector)"
            )
        return self


Message = MessageHeader
"""Base type of every wire message; models registered by other modules derive from it too."""


# --------------------------------------------------------------------------------------------
# Key expressions
# --------------------------------------------------------------------------------------------


class KeyKind(StrEnum):
    """The third chunk of a key expression."""

    PHASE = "phase"
    STATE = "state"
    CMD = "cmd"
    SPAT = "spat"
    AGGREGATE = "aggregate"
    DESIGN = "design"
    ALIVE = "alive"


_KEY_FIELDS: Final[Mapping[KeyKind, tuple[str, ...]]] = {
    KeyKind.PHASE: ("intersection", "vehicle"),
    KeyKind.STATE: ("vehicle",),
    KeyKind.CMD: ("vehicle",),
    KeyKind.SPAT: ("intersection",),
    KeyKind.AGGREGATE: ("intersection",),
    KeyKind.DESIGN: (),
    KeyKind.ALIVE: ("role", "id"),
}
"""Id chunks after ``kv2x/<network>/<kind>`` for every kind."""

ALIVE_ROLES: Final = frozenset({"agent", "plant", "router", "spat", "roadside", "design"})
"""Conventional liveliness roles (any valid id is accepted)."""


def _key(network: str, kind: KeyKind, *ids: tuple[str, str]) -> str:
    chunks = [PREFIX, validate_id(network, "network id"), kind.value]
    chunks.extend(validate_id(value, what) for what, value in ids)
    return "/".join(chunks)


def phase_key(network: str, intersection_id: str, vehicle_id: str) -> str:
    """``kv2x/<network>/phase/<intersection>/<vehicle>``."""
    return _key(
        network,
        KeyKind.PHASE,
        ("intersection id", intersection_id),
        ("vehicle id", vehicle_id),
    )


def phase_subscription(network: str, intersection_id: str | None = None) -> str:
    """Phase subscription: one intersection's approaching vehicles, or all (``None``)."""
    base = f"{PREFIX}/{validate_id(network, 'network id')}/{KeyKind.PHASE.value}"
    if intersection_id is None:
        return base + "/**"
    return f"{base}/{validate_id(intersection_id, 'intersection id')}/*"


def state_key(network: str, vehicle_id: str) -> str:
    """``kv2x/<network>/state/<vehicle>``."""
    return _key(network, KeyKind.STATE, ("vehicle id", vehicle_id))


def cmd_key(network: str, vehicle_id: str) -> str:
    """``kv2x/<network>/cmd/<vehicle>``."""
    return _key(network, KeyKind.CMD, ("vehicle id", vehicle_id))


def spat_key(network: str, intersection_id: str) -> str:
    """``kv2x/<network>/spat/<intersection>``."""
    return _key(network, KeyKind.SPAT, ("intersection id", intersection_id))


def aggregate_key(network: str, intersection_id: str) -> str:
    """``kv2x/<network>/aggregate/<intersection>``."""
    return _key(network, KeyKind.AGGREGATE, ("intersection id", intersection_id))


def aggregate_subscription(network: str) -> str:
    """``kv2x/<network>/aggregate/*``: every intersection's roadside aggregate."""
    return f"{PREFIX}/{validate_id(network, 'network id')}/{KeyKind.AGGREGATE.value}/*"


def design_key(network: str) -> str:
    """``kv2x/<network>/design`` (queryable)."""
    return _key(network, KeyKind.DESIGN)


def alive_key(network: str, role: str, node_id: str) -> str:
    """``kv2x/<network>/alive/<role>/<id>`` (liveliness token)."""
    return _key(network, KeyKind.ALIVE, ("role", role), ("id", node_id))


def alive_subscription(network: str, role: str | None = None) -> str:
    """Liveliness subscription for one role, or every role (``None``)."""
    base = f"{PREFIX}/{validate_id(network, 'network id')}/{KeyKind.ALIVE.value}"
    if role is None:
        return base + "/**"
    return f"{base}/{validate_id(role, 'role')}/*"


@dataclass(frozen=True, slots=True)
class ParsedKey:
    """A concrete key expression split into its parts."""

    network: str
    kind: KeyKind
    ids: Mapping[str, str]
    """Id chunks by name (``intersection``, ``vehicle``, ``role``, ``id``)."""


def parse_key(key_expr: str) -> ParsedKey:
    """Split a concrete key expression; raise :class:`WireError` (UNKNOWN_KEY) if not ours."""
    if not isinstance(key_expr, str):
        raise WireError(DropReason.UNKNOWN_KEY, f"key expression {key_expr!r} is not a str")
    chunks = key_expr.split("/")
    if len(chunks) < 3 or chunks[0] != PREFIX:
        raise WireError(
            DropReason.UNKNOWN_KEY, f"key expression {key_expr!r} is not kv2x/<network>/<kind>/..."
        )
    try:
        kind = KeyKind(chunks[2])
    except ValueError:
        raise WireError(
            DropReason.UNKNOWN_KEY,
            f"key expression {key_expr!r}: unknown kind {chunks[2]!r} "
            f"(known: {', '.join(k.value for k in KeyKind)})",
        ) from None
    names = _KEY_FIELDS[kind]
    values = chunks[3:]
    if len(values) != len(names):
        layout = "/".join([PREFIX, "<network>", kind.value, *(f"<{n}>" for n in names)])
        raise WireError(
            DropReason.UNKNOWN_KEY, f"key expression {key_expr!r} does not match {layout}"
        )
    try:
        validate_id(chunks[1], "network id")
        for name, value in zip(names, values, strict=True):
            validate_id(value, f"{name} id")
    except InvalidIdError as exc:
        raise WireError(DropReason.UNKNOWN_KEY, f"key expression {key_expr!r}: {exc}") from None
    return ParsedKey(chunks[1], kind, dict(zip(names, values, strict=True)))


def key_for(network: str, msg: Message) -> str:
    """The key expression a built-in message is published on."""
    if isinstance(msg, PhaseMsg):
        return phase_key(network, msg.intersection_id, msg.vehicle_id)
    if isinstance(msg, StateMsg):
        return state_key(network, msg.vehicle_id)
    if isinstance(msg, CmdMsg):
        return cmd_key(network, msg.vehicle_id)
    if isinstance(msg, AggregateMsg):
        return aggregate_key(network, msg.intersection_id)
    raise TypeError(f"no built-in key for {type(msg).__name__}; build it with the *_key helpers")


# --------------------------------------------------------------------------------------------
# Errors and drop reasons
# --------------------------------------------------------------------------------------------


class DropReason(StrEnum):
    """Why a received payload was dropped (decode reasons first, then receive-filter reasons)."""

    MALFORMED = "malformed"
    """Not JSON, wrong structure or types, or a validation failure other than a range."""
    OVERSIZED = "oversized"
    """Payload above the byte limit (checked before parsing)."""
    UNKNOWN_VERSION = "unknown_version"
    """schema_version is an int other than :data:`SCHEMA_VERSION`."""
    OUT_OF_RANGE = "out_of_range"
    """A number outside its bounds (NaN/inf, negative speed, ...)."""
    SPOOFED = "spoofed"
    """An id in the payload differs from the id in the key expression."""
    UNKNOWN_KEY = "unknown_key"
    """Key expression not ours, or a kind with no registered model."""
    STALE = "stale"
    """stamp_ns older than now - max_age_ns, or ahead of now by more than max_skew_ns."""
    DUPLICATE = "duplicate"
    """Same seq as the last accepted message of the stream."""
    OUT_OF_ORDER = "out_of_order"
    """seq lower than the last accepted message of the stream."""


class WireError(Exception):
    """A payload that cannot become a message; ``reason`` says why, ``detail`` names the field,
    the value and the limit."""

    def __init__(self, reason: DropReason, detail: str) -> None:
        super().__init__(f"{reason.value}: {detail}")
        self.reason = reason
        self.detail = detail


# --------------------------------------------------------------------------------------------
# Registry
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class KeyBinding:
    """How a key kind maps to a model.

    ``fields`` maps a key chunk name (``vehicle``, ``intersection``) to the payload field that
    must hold the same id; ``sender`` names the key chunk that ``sender_id`` must equal (None:
    any sender); ``subject`` names the key chunk that identifies the stream (see module doc).
    """

    model: type[Message]
    fields: Mapping[str, str] = field(default_factory=dict)
    sender: str | None = None
    subject: str | None = None


class Registry:
    """Key kind -> :class:`KeyBinding`. The default instance is :data:`REGISTRY`."""

    def __init__(self, bindings: Mapping[KeyKind, KeyBinding] | None = None) -> None:
        self._lock = threading.Lock()
        self._bindings: dict[KeyKind, KeyBinding] = dict(bindings or {})

    def register(
        self,
        kind: KeyKind | str,
        model: type[Message],
        *,
        fields: Mapping[str, str] | None = None,
        sender: str | None = None,
        subject: str | None = None,
        replace: bool = False,
    ) -> KeyBinding:
        """Bind ``kind`` to ``model`` (a frozen subclass of :data:`MessageHeader`).

        Example (SPaT module): ``register("spat", SpatMsg, fields={"intersection":
        "intersection_id"}, subject="intersection")``.
        """
        kind = KeyKind(kind)
        if not (isinstance(model, type) and issubclass(model, MessageHeader)):
            raise TypeError(f"model {model!r} must subclass wire.MessageHeader")
        if kind is KeyKind.ALIVE:
            raise ValueError("alive keys are liveliness tokens and carry no payload model")
        names = set(_KEY_FIELDS[kind])
        binding = KeyBinding(model, dict(fields or {}), sender, subject)
        for chunk, attr in binding.fields.items():
            if chunk not in names:
                raise ValueError(f"{kind.value} keys have no chunk {chunk!r} (have {names})")
            if attr not in model.model_fields:
                raise ValueError(f"{model.__name__} has no field {attr!r}")
        for named in (sender, subject):
            if named is not None and named not in names:
                raise ValueError(f"{kind.value} keys have no chunk {named!r} (have {names})")
        with self._lock:
            existing = self._bindings.get(kind)
            if existing is not None and existing != binding and not replace:
                raise ValueError(
                    f"{kind.value} already bound to {existing.model.__name__}; pass replace=True"
                )
            self._bindings[kind] = binding
        return binding

    def get(self, kind: KeyKind) -> KeyBinding | None:
        """The binding of ``kind``, or None."""
        with self._lock:
            return self._bindings.get(kind)

    def kinds(self) -> frozenset[KeyKind]:
        """Registered kinds."""
        with self._lock:
            return frozenset(self._bindings)


REGISTRY: Final = Registry()
REGISTRY.register(
    KeyKind.PHASE,
    PhaseMsg,
    fields={"vehicle": "vehicle_id", "intersection": "intersection_id"},
    sender="vehicle",
    subject="vehicle",
)
REGISTRY.register(KeyKind.STATE, StateMsg, fields={"vehicle": "vehicle_id"}, subject="vehicle")
REGISTRY.register(
    KeyKind.CMD, CmdMsg, fields={"vehicle": "vehicle_id"}, sender="vehicle", subject="vehicle"
)
REGISTRY.register(
    KeyKind.AGGREGATE,
    AggregateMsg,
    fields={"intersection": "intersection_id"},
    subject="intersection",
)


def register(kind: KeyKind | str, model: type[Message], **kwargs: Any) -> KeyBinding:
    """Register ``model`` for ``kind`` in the default :data:`REGISTRY` (see
    :meth:`Registry.register`)."""
    return REGISTRY.register(kind, model, **kwargs)


# --------------------------------------------------------------------------------------------
# Encode / decode
# --------------------------------------------------------------------------------------------

_RANGE_ERRORS: Final = frozenset(
    {
        "finite_number",
        "greater_than",
        "greater_than_equal",
        "less_than",
        "less_than_equal",
        "too_long",
        "too_short",
    }
)


def encode(msg: Message) -> bytes:
    """Compact JSON bytes of ``msg`` (UTF-8, no whitespace)."""
    return msg.model_dump_json().encode("utf-8")


def _short(value: Any, limit: int = 60) -> str:
    text = repr(value)
    return text if len(text) <= limit else text[: limit - 3] + "..."


def _classify(model: type[Message], exc: pydantic.ValidationError) -> WireError:
    errors = exc.errors(include_url=False)
    parts = []
    for err in errors[:3]:
        loc = ".".join(str(p) for p in err["loc"]) or "<payload>"
        if err["type"] == "json_invalid":
            parts.append(f"payload: {err['msg']}")
        else:
            parts.append(f"field {loc}={_short(err.get('input'))}: {err['msg']}")
    more = f" (+{len(errors) - 3} more)" if len(errors) > 3 else ""
    detail = f"{model.__name__}: " + "; ".join(parts) + more
    for err in errors:
        if err["loc"] == ("schema_version",) and type(err.get("input")) is int:
            return WireError(
                DropReason.UNKNOWN_VERSION,
                f"{model.__name__}: field schema_version={err.get('input')!r}, "
                f"supported {SCHEMA_VERSION}",
            )
    if all(err["type"] in _RANGE_ERRORS for err in errors):
        return WireError(DropReason.OUT_OF_RANGE, detail)
    return WireError(DropReason.MALFORMED, detail)


def decode(
    key_expr: str,
    payload: bytes | bytearray | memoryview,
    *,
    registry: Registry = REGISTRY,
    max_bytes: int = MAX_PAYLOAD_BYTES,
) -> Message:
    """Parse ``payload`` received on ``key_expr`` into its registered model.

    Raises :class:`WireError` with the :class:`DropReason`: OVERSIZED (checked before parsing),
    UNKNOWN_KEY, MALFORMED, UNKNOWN_VERSION, OUT_OF_RANGE, SPOOFED.
    """
    return _decode(key_expr, payload, registry, max_bytes)[0]


def _decode(
    key_expr: str,
    payload: bytes | bytearray | memoryview,
    registry: Registry,
    max_bytes: int,
) -> tuple[Message, ParsedKey, KeyBinding]:
    size = len(payload)
    if size > max_bytes:
        raise WireError(
            DropReason.OVERSIZED, f"payload on {key_expr!r} is {size} bytes, limit {max_bytes}"
        )
    parsed = parse_key(key_expr)
    binding = registry.get(parsed.kind)
    if binding is None:
        raise WireError(
            DropReason.UNKNOWN_KEY, f"no model registered for kind {parsed.kind.value!r}"
        )
    try:
        msg = binding.model.model_validate_json(bytes(payload), strict=True)
    except pydantic.ValidationError as exc:
        raise _classify(binding.model, exc) from None
    for chunk, attr in binding.fields.items():
        value = getattr(msg, attr)
        if value != parsed.ids[chunk]:
            raise WireError(
                DropReason.SPOOFED,
                f"field {attr}={_short(value)} differs from {chunk} {parsed.ids[chunk]!r} "
                f"in key {key_expr!r}",
            )
    if binding.sender is not None and msg.sender_id != parsed.ids[binding.sender]:
        raise WireError(
            DropReason.SPOOFED,
            f"field sender_id={msg.sender_id!r} differs from {binding.sender} "
            f"{parsed.ids[binding.sender]!r} in key {key_expr!r}",
        )
    return msg, parsed, binding


# --------------------------------------------------------------------------------------------
# Receive filter
# --------------------------------------------------------------------------------------------


@dataclass(slots=True)
class _StreamState:
    seq: int
    stamp_ns: int


class ReceiveFilter:
    """Decode and screen received payloads; never raises.

    Per stream ``(kind, sender_id, subject)`` it drops STALE (``stamp_ns`` older than
    ``now_ns - max_age_ns`` or later than ``now_ns + max_skew_ns``), DUPLICATE (``seq`` equal
    to the last accepted) and OUT_OF_ORDER (``seq`` lower than the last accepted). A stream whose
    last accepted message is itself stale is forgotten, so a restarted sender (seq back to 0) is
    accepted again, while replays of its old messages are STALE.

    ``counts`` holds one counter per :class:`DropReason` value plus ``"accepted"``; their sum is
    the number of :meth:`accept` calls. Owned by one thread (the control loop); not locked.
    """

    ACCEPTED: Final = "accepted"

    def __init__(
        self,
        *,
        max_age_ns: int,
        max_skew_ns: int = 50_000_000,
        max_bytes: int = MAX_PAYLOAD_BYTES,
        registry: Registry = REGISTRY,
        max_streams: int = 100_000,
    ) -> None:
        if max_age_ns <= 0 or max_skew_ns < 0 or max_bytes <= 0 or max_streams <= 0:
            raise ValueError(
                f"need max_age_ns > 0, max_skew_ns >= 0, max_bytes > 0, max_streams > 0; got "
                f"{max_age_ns}, {max_skew_ns}, {max_bytes}, {max_streams}"
            )
        self.max_age_ns = max_age_ns
        self.max_skew_ns = max_skew_ns
        self.max_bytes = max_bytes
        self.max_streams = max_streams
        self._registry = registry
        self._streams: dict[tuple[str, str, str], _StreamState] = {}
        self.counts: Counter[str] = Counter({r.value: 0 for r in DropReason})
        self.counts[self.ACCEPTED] = 0
        self.last_drop: WireError | None = None
        """The last drop, for logs (reason and detail)."""

    @property
    def total(self) -> int:
        """Number of :meth:`accept` calls so far."""
        return sum(self.counts.values())

    def summary(self) -> dict[str, int]:
        """A plain copy of the counters (for a process summary)."""
        return dict(self.counts)

    def _drop(self, reason: DropReason, detail: str) -> None:
        self.counts[reason.value] += 1
        self.last_drop = WireError(reason, detail)

    def accept(self, key_expr: str, payload: bytes, now_ns: int) -> Message | None:
        """The decoded message if it passes every check, else None (and one counter bumped)."""
        try:
            return self._accept(key_expr, payload, now_ns)
        except WireError as exc:
            self.counts[exc.reason.value] += 1
            self.last_drop = exc
        except Exception as exc:  # the receive path must never raise
            self._drop(DropReason.MALFORMED, f"unexpected {type(exc).__name__}: {exc}")
        return None

    def _accept(self, key_expr: str, payload: bytes, now_ns: int) -> Message | None:
        msg, parsed, binding = _decode(key_expr, payload, self._registry, self.max_bytes)
        age = now_ns - msg.stamp_ns
        if age > self.max_age_ns:
            self._drop(
                DropReason.STALE,
                f"field stamp_ns={msg.stamp_ns} is {age} ns old, limit {self.max_age_ns}",
            )
            return None
        if -age > self.max_skew_ns:
            self._drop(
                DropReason.STALE,
                f"field stamp_ns={msg.stamp_ns} is {-age} ns ahead, limit {self.max_skew_ns}",
            )
            return None
        subject = parsed.ids[binding.subject] if binding.subject else ""
        stream = (parsed.kind.value, msg.sender_id, subject)
        state = self._streams.get(stream)
        if state is not None and now_ns - state.stamp_ns > self.max_age_ns:
            state = None  # expired: sender may have restarted; older messages are stale anyway
        if state is not None:
            if msg.seq == state.seq:
                self._drop(DropReason.DUPLICATE, f"field seq={msg.seq} already accepted")
                return None
            if msg.seq < state.seq:
                self._drop(
                    DropReason.OUT_OF_ORDER,
                    f"field seq={msg.seq} below last accepted seq {state.seq}",
                )
                return None
        if state is None and len(self._streams) >= self.max_streams:
            self.prune(now_ns)
        self._streams[stream] = _StreamState(msg.seq, msg.stamp_ns)
        self.counts[self.ACCEPTED] += 1
        return msg

    def prune(self, now_ns: int) -> int:
        """Forget streams whose last accepted message is stale; return how many."""
        expired = [k for k, s in self._streams.items() if now_ns - s.stamp_ns > self.max_age_ns]
        for k in expired:
            del self._streams[k]
        return len(expired)


# --------------------------------------------------------------------------------------------
# Latency compensation
# --------------------------------------------------------------------------------------------


def advance_phase(
    phase_rad: float,
    stamp_ns: int,
    now_ns: int,
    omega_rad_s: float,
    max_age_ns: int,
    *,
    max_skew_ns: int | None = None,
) -> float | None:
    """Extrapolate a received phase to ``now_ns``: ``wrap(phase + omega * (now - stamp))``.

    Returns None if the phase is stale (older than ``max_age_ns``) or stamped more than
    ``max_skew_ns`` (default ``max_age_ns``) in the future. A future stamp within the skew bound
    is clock skew, not latency: the phase is returned wrapped but not moved backwards.
    """
    skew = max_age_ns if max_skew_ns is None else max_skew_ns
    age_ns = now_ns - stamp_ns
    if age_ns > max_age_ns or -age_ns > skew:
        return None
    if not (math.isfinite(phase_rad) and math.isfinite(omega_rad_s)):
        return None
    return wrap_phase(phase_rad + omega_rad_s * (max(age_ns, 0) * 1e-9))


def advance_phases(
    phases_rad: NDArray[np.float64],
    stamps_ns: NDArray[np.int64],
    now_ns: int,
    omegas_rad_s: NDArray[np.float64] | float,
    max_age_ns: int,
    *,
    max_skew_ns: int | None = None,
) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
    """Array form of :func:`advance_phase`: ``(advanced phases in [0, 2pi), valid mask)``.

    Invalid (stale, too far ahead or non-finite) entries are NaN in the first array.
    """
    skew = max_age_ns if max_skew_ns is None else max_skew_ns
    phases = np.asarray(phases_rad, dtype=np.float64)
    age_ns = now_ns - np.asarray(stamps_ns, dtype=np.int64)
    omegas = np.broadcast_to(np.asarray(omegas_rad_s, dtype=np.float64), phases.shape)
    valid = (age_ns <= max_age_ns) & (-age_ns <= skew) & np.isfinite(phases) & np.isfinite(omegas)
    advanced = phases + omegas * (np.maximum(age_ns, 0) * 1e-9)
    out = np.mod(advanced, TWO_PI)
    out = np.where(out >= TWO_PI, 0.0, out)
    out = np.where(valid, out, np.nan)
    return out, valid
