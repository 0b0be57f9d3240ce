"""TEST ORACLE: the pydantic wire models and JSON codec that ``wire`` used before msgspec.

A frozen copy (as of main 01ffcb3) of ``wire/{header,phase_msg,lockstep_msgs,aggregate_msg,
spat_msg,proxy_msg,misbehaviour_msg,design}.py`` and of the decode path of ``agent/wire/codec.py``,
kept only so that tests can check that the msgspec codec refuses and accepts exactly what this
one did (``tests/agent/wire/test_codec_oracle.py``) and ``bench/bench_codec.py`` can time both. Not
imported by any production module. ``decode`` here takes the model instead of a key (the key
checks are shared code in :mod:`agent.wire.codec` and are not what this oracle is for).
"""

# ruff: noqa: D101, D102, D105, D107, E501
from __future__ import annotations

import math
import secrets
from enum import StrEnum
from typing import Annotated, Any, Final, Literal

import pydantic
from pydantic import BaseModel, ConfigDict, Field, StringConstraints, model_validator

from agent.wire.errors import DropReason, WireError
from agent.wire.units import (
    MAX_ACTIVE_IDS,
    MAX_INT64,
    MAX_PAYLOAD_BYTES,
    MAX_PLAN_LEN,
    MAX_T_S,
    SCHEMA_VERSION,
    TWO_PI,
    AccelMps2,
    Epoch,
    GapM,
    Id,
    JerkMps3,
    OmegaRadS,
    PhaseRad,
    PositionM,
    Seq,
    SpeedMps,
    StampNs,
    StepIndex,
    UnwrappedRad,
    wrap_phase,
)
from infrastructure.spat.signals import SpatMessage


# --- was agent/wire/header.py ---------------------------------------------------------
def new_epoch() -> int:
    """A fresh sender epoch: a random 62-bit session id, drawn once per process start (so a
    restarted sender opens new streams; see :class:`wire.ReceiveFilter`)."""
    return secrets.randbits(62)


class MessageHeader(BaseModel):
    """Common header of every message."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    schema_version: Literal[2] = SCHEMA_VERSION
    sender_id: Id
    """Id of the sending process (vehicle id for agents)."""
    epoch: Epoch
    """Sender's session id (:func:`new_epoch`, new on every process start); a stream is
    ``(kind, sender_id, subject, epoch)``."""
    seq: Seq
    """Per-stream sequence number, 0, 1, 2, ... (see module docstring)."""
    stamp_ns: StampNs
    """Sender's clock when the message was made [ns since the Unix epoch]."""


Message = MessageHeader
"""Base type of every wire message; models registered by other modules derive from it too."""


# --- was agent/wire/phase_msg.py ------------------------------------------------------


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


# --- was agent/wire/lockstep_msgs.py --------------------------------------------------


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
    next_segment_id: Id | None = None
    """Next segment of the vehicle's route after the downstream box (None on an exit segment
    or not sent): with ``segment_id`` it names the movement the vehicle will take."""
    active_ids: Annotated[tuple[Id, ...], Field(max_length=MAX_ACTIVE_IDS)] | None = None
    """Vehicles active at this step whose agents are alive, in the plant's order: the lockstep
    barrier (an agent computes step ``step`` with the phases of exactly these peers). None:
    no barrier."""
    grant_id: Annotated[int, Field(ge=1, le=2**63 - 1)] | None = None
    """The newest slot grant sent to this vehicle before this state (kuramoto-slots)."""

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
    phase_next_rad: PhaseRad | None = None
    """The vehicle's phase after this step's Kuramoto update [rad] (None: not computed, e.g. a
    held command). The plant's route slot reservation follows the mean phase from it."""


# --- was agent/wire/aggregate_msg.py --------------------------------------------------
class AggregateMsg(MessageHeader):
    """Roadside order parameter of one intersection, key ``kv2x/<net>/aggregate/<I>``.

    ``sum_cos + i sum_sin = sum_j exp(i theta_j)`` over the ``n_vehicles`` phases of the
    vehicles approaching the intersection (phase key ``phase/<I>/*``) received in the window
    ``[window_start_ns, window_end_ns]``; ``r exp(i psi) = (sum_cos + i sum_sin) / n_vehicles``
    (eq. r). The sums are what a receiver adds up over intersections to get the network mean
    field (:func:`agent.coordination.communication.mean_field_from_sums`); ``r``/``psi_rad`` are the local view.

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


# --- was agent/wire/spat_msg.py -------------------------------------------------------
class SpatWireMsg(MessageHeader):
    """SPaT of one intersection on ``kv2x/<net>/spat/<intersection>``.

    ``spat`` holds exactly that intersection (J2735-style :class:`~infrastructure.spat.signals.SpatMessage`); the
    other fields are diagnostics of the mean field it was derived from."""

    intersection_id: Id
    failsafe: bool
    """True when ``spat`` is the flashing-red failsafe."""
    coherence_r: float = Field(allow_inf_nan=False, ge=0.0, le=1.0)
    """Network coherence r used (0 when no phase is valid)."""
    mean_phase_rad: PhaseRad
    """Network mean phase Psi at ``stamp_ns``, wrapped to [0, 2pi) [rad]."""
    n_phases: int = Field(ge=0, le=1_000_000)
    """Vehicles whose phases formed the mean field."""
    spat: SpatMessage


# --- was agent/wire/proxy_msg.py ------------------------------------------------------
class ProxyReason(StrEnum):
    """Why the vehicle has no agent (the plant's orphan reasons)."""

    LIVELINESS = "liveliness"
    """The agent's liveliness token is gone (crashed, killed, disconnected)."""
    MISSED_DEADLINES = "missed_deadlines"
    """The agent is alive but missed too many deadlines in a row."""


class ProxyMsg(MessageHeader):
    """Perceived state of a non-cooperating vehicle (roadside -> all agents), key
    ``kv2x/<net>/proxy/<vehicle>``.

    Carries no phase: a proxy never enters a mean field. Receivers predict its motion from the
    perceived state alone (:func:`agent.safety.noncooperative.predict_positions`) and yield to it at the
    boxes; its leader role in a lane is in the followers' :class:`~wire.StateMsg` already.
    """

    vehicle_id: Id
    step: Annotated[int, Field(ge=0, le=MAX_INT64)]
    """Plant step of this perceived state."""
    t_s: Annotated[float, Field(allow_inf_nan=False, ge=0.0, le=MAX_T_S)]
    """Simulation time of this state [s]."""
    segment_id: Id
    s_m: PositionM
    """Position relative to the stop line of the segment's downstream intersection [m] (in
    the box leading into ``segment_id`` while ``s_m < -length`` and ``from_segment_id`` is
    set)."""
    speed_mps: SpeedMps
    accel_mps2: AccelMps2
    from_segment_id: Id | None = None
    """The segment it entered ``segment_id`` from (None on an entry segment)."""
    next_segment_id: Id | None = None
    """Next segment of its route after the downstream box (None on an exit segment)."""
    reason: ProxyReason
    orphaned_step: Annotated[int, Field(ge=0, le=MAX_INT64)]
    """Plant step at which the vehicle lost its agent."""

    @model_validator(mode="after")
    def _consistent(self) -> ProxyMsg:
        if self.orphaned_step > self.step:
            raise ValueError(
                f"orphaned_step={self.orphaned_step} is after step={self.step}"
            )
        return self


# --- was agent/wire/misbehaviour_msg.py -----------------------------------------------
ReasonName = Literal["position", "rate"]


class MisbehaviourReport(MessageHeader):
    """Roadside verdict on one vehicle's phase claims (roadside -> every agent)."""

    vehicle_id: Id
    flagged: bool
    """True: the vehicle is reported (exclude it from the mean field, plan around its perceived
    state); False: cleared (its claims are consistent again)."""
    step: StepIndex
    """Plant step of the verdict."""
    t_s: Annotated[float, Field(allow_inf_nan=False, ge=0.0, le=MAX_T_S)]
    """Simulation time of the verdict [s]."""
    since_step: StepIndex
    """First step of the run of failing (flagged) or passing (cleared) claims that decided it."""
    reasons: Annotated[tuple[ReasonName, ...], Field(max_length=2)] = ()
    """Checks that failed during the run (``position``: claimed vs perceived phase; ``rate``:
    phase rate out of the kinematic band); empty for a clearing."""

    @model_validator(mode="after")
    def _consistent(self) -> MisbehaviourReport:
        if self.since_step > self.step:
            raise ValueError(f"since_step={self.since_step} is after step={self.step}")
        if self.flagged != bool(self.reasons):
            raise ValueError(f"flagged={self.flagged} needs reasons, a clearing none "
                             f"(reasons={self.reasons!r})")
        return self




# --- was agent/wire/design.py ---------------------------------------------------------
MAX_DESIGN_BYTES: Final = 65_536
"""Payload limit of a design message (it carries a whole scenario; decode with
``max_bytes=MAX_DESIGN_BYTES``)."""

Sha256Hex = Annotated[str, StringConstraints(pattern=r"^[0-9a-f]{64}$")]


class DesignMsg(MessageHeader):
    """The plant's scenario (plant -> every process, on query)."""

    scenario_sha256: Sha256Hex
    """Hex sha256 of the scenario's canonical JSON (:func:`agent.scenario.model.scenario_sha256`),
    before the plant's vehicle cap and drain are applied."""
    scenario_name: str = Field(min_length=1, max_length=100)
    scenario_json: str = Field(min_length=2, max_length=MAX_DESIGN_BYTES - 1024)
    """The scenario's canonical JSON (:func:`agent.scenario.model.scenario_json`)."""
    vehicles: int = Field(ge=1, le=1_000_000)
    """The plant's vehicle cap (the first N arrivals of the scenario's demand)."""
    drain_s: float = Field(ge=0.0, le=86_400.0, allow_inf_nan=False)
    """The plant's drain after the last arrival [s]."""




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


def decode(model: Any, payload: bytes, max_bytes: int = MAX_PAYLOAD_BYTES) -> Any:
    """Validate ``payload`` as ``model`` exactly as ``wire.decode`` did before msgspec (size
    checked first; no key checks); raises :class:`WireError` with ``errors``, the number of
    faults pydantic found (0: oversized)."""
    size = len(payload)
    if size > max_bytes:
        err = WireError(DropReason.OVERSIZED, f"payload is {size} bytes, limit {max_bytes}")
        err.errors = 0  # type: ignore[attr-defined]
        raise err
    try:
        return model.model_validate_json(bytes(payload), strict=True)
    except pydantic.ValidationError as exc:
        err = _classify(model, exc)
        err.errors = exc.error_count()  # type: ignore[attr-defined]
        raise err from None


MODELS: Final[dict[str, Any]] = {
    "PhaseMsg": PhaseMsg,
    "StateMsg": StateMsg,
    "CmdMsg": CmdMsg,
    "AggregateMsg": AggregateMsg,
    "SpatWireMsg": SpatWireMsg,
    "ProxyMsg": ProxyMsg,
    "MisbehaviourReport": MisbehaviourReport,
    "DesignMsg": DesignMsg,
}
"""Oracle model by the name of its ``wire`` counterpart."""
