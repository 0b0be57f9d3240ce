"""The lockstep family: plant -> agent states (:class:`StateMsg`) and agent -> plant commands
(:class:`CmdMsg`, with the :class:`TrackerPath` that produced them)."""

from __future__ import annotations

from enum import StrEnum
from typing import Annotated, ClassVar

import msgspec

from agent.wire.header import MessageHeader
from agent.wire.slot_msgs import GrantId
from agent.wire.struct_units import (
    AccelMps2,
    GapM,
    Id,
    JerkMps3,
    PhaseRad,
    PositionM,
    SpeedMps,
    StepIndex,
    TimeS,
)
from agent.wire.units import MAX_ACTIVE_IDS


class StateMsg(MessageHeader, frozen=True, kw_only=True):
    """Sensed state of one vehicle (plant -> agent), key ``kv2x/<net>/state/<vehicle>``.

    Events are flags on the state of the step where they happen. State messages can be lost, so
    a receiver should also detect a segment change from ``segment_id``.
    """

    vehicle_id: Id
    step: StepIndex
    """Plant step index."""
    t_s: TimeS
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
    from_segment_id: Id | None = None
    """The segment it left through the box behind it into ``segment_id`` (None on an entry
    segment or not sent): with ``segment_id`` it names the movement it is crossing that box
    on (``kuramoto-slots``' box hold, :class:`agent.safety.wave_slot_box.BoxHold`)."""
    active_ids: Annotated[tuple[Id, ...], msgspec.Meta(max_length=MAX_ACTIVE_IDS)] | None = None
    """Vehicles active at this step whose agents are alive, in the plant's order: the lockstep
    barrier (an agent computes step ``step`` with the phases of exactly these peers). None:
    no barrier."""
    grant_id: GrantId | None = None
    """``kuramoto-slots``: the newest :class:`~agent.wire.slot_msgs.SlotGrantMsg` the plant's
    slot manager sent this vehicle (sent before this state); the agent waits for it before the
    step and holds its vehicle while it lacks it. None: no grant yet, or no slot manager."""
    entry_phase_lag_rad: PhaseRad | None = None
    """Only with ``entered_network``: the vehicle was admitted from an entry link slower than
    the crests (:mod:`simulator_bridge.plant.entry_link`), so the crest its admission chose lies
    this far [rad] behind its position; its agent sets its phase that far back after the entry
    step, as the in-process controller does. None: no lag."""

    def _consistent(self) -> None:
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
        if self.from_segment_id is not None and self.from_segment_id == self.segment_id:
            raise ValueError(f"from_segment_id={self.from_segment_id!r} is segment_id itself")
        if self.entered_network and not self.entered_segment:
            raise ValueError("entered_network=True requires entered_segment=True")
        if self.entry_phase_lag_rad is not None and not self.entered_network:
            raise ValueError(
                f"entry_phase_lag_rad={self.entry_phase_lag_rad!r} requires entered_network=True"
            )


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


class CmdMsg(MessageHeader, frozen=True, kw_only=True):
    """Jerk command for one vehicle (agent -> plant), key ``kv2x/<net>/cmd/<vehicle>``."""

    PHASE_FIELDS: ClassVar[tuple[str, ...]] = ("phase_next_rad",)

    vehicle_id: Id
    step: StepIndex
    """Plant step index of the state this command answers."""
    jerk_mps3: JerkMps3
    """Jerk to hold over the next step [m/s^3]."""
    tracker: TrackerPath
    """Tracker path that produced ``jerk_mps3``."""
    phase_next_rad: PhaseRad | None = None
    """The vehicle's phase after this step's Kuramoto update [rad] (None: not computed, e.g. a
    held command). The plant's route slot reservation follows the mean phase from it."""
