"""The proxy family: the roadside's stand-in for a vehicle without its agent (:class:`ProxyMsg`).

A vehicle whose agent is gone (liveliness token withdrawn, or too many missed deadlines) is
*orphaned* by the plant and driven by its fallback driver. It sends no phase and follows no
slot, so every other agent must plan around it as a *non-cooperating vehicle*. The roadside
(the plant node: it holds every vehicle's perceived state) publishes one :class:`ProxyMsg` per
orphan and step on ``kv2x/<net>/proxy/<vehicle>``, before the step's states, for as long as
the vehicle is orphaned (until its restarted agent takes it back, it is towed or it leaves).
"""

from __future__ import annotations

from enum import StrEnum

from agent.wire.header import MessageHeader
from agent.wire.struct_units import AccelMps2, Id, PositionM, SpeedMps, StepIndex, TimeS


class ProxyReason(StrEnum):
    """Why the vehicle has no agent (the plant's orphan reasons)."""

    LIVELINESS = "liveliness"
    """The agent's liveliness token is gone (crashed, killed, disconnected)."""
    MISSED_DEADLINES = "missed_deadlines"
    """The agent is alive but missed too many deadlines in a row."""


class ProxyMsg(MessageHeader, frozen=True, kw_only=True):
    """Perceived state of a non-cooperating vehicle (roadside -> all agents), key
    ``kv2x/<net>/proxy/<vehicle>``.

    Carries no phase: a proxy never enters a mean field. Receivers predict its motion from the
    perceived state alone (:func:`agent.safety.noncooperative.predict_positions`) and yield to it at
    the
    boxes; its leader role in a lane is in the followers' :class:`~wire.StateMsg` already.
    """

    vehicle_id: Id
    step: StepIndex
    """Plant step of this perceived state."""
    t_s: TimeS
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
    orphaned_step: StepIndex
    """Plant step at which the vehicle lost its agent."""

    def _consistent(self) -> None:
        if self.orphaned_step > self.step:
            raise ValueError(
                f"orphaned_step={self.orphaned_step} is after step={self.step}"
            )


__all__ = ["ProxyMsg", "ProxyReason"]
