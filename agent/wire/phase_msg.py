"""The phase family: the beacon an agent sends its peers (:class:`PhaseMsg`)."""

from __future__ import annotations

from typing import Annotated, ClassVar

import msgspec

from agent.wire.header import MessageHeader
from agent.wire.struct_units import (
    Id,
    OmegaRadS,
    PhaseRad,
    PositionM,
    SpeedMps,
    StampNs,
    StepIndex,
    UnwrappedRad,
)
from agent.wire.units import MAX_PLAN_LEN, TWO_PI, wrap_phase


class PhaseMsg(MessageHeader, frozen=True, kw_only=True):
    """Phase beacon of one vehicle (agent -> peers), key ``kv2x/<net>/phase/<I>/<vehicle>``.

    Carries what a peer needs for the order parameter (eq. r: ``phase_rad``), latency
    compensation (``omega_rad_s``) and the spacing reset (eq. resetting: the leader's unwrapped
    phase, whose nearest mean-phase projection Psi_j must be compared on the segment's axis).
    """

    PHASE_FIELDS: ClassVar[tuple[str, ...]] = ("phase_rad",)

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
    plan_s_m: Annotated[tuple[PositionM, ...], msgspec.Meta(max_length=MAX_PLAN_LEN)] | None = None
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

    def _consistent(self) -> None:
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
