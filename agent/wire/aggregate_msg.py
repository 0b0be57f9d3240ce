"""The aggregate family: the roadside mean field of one intersection (:class:`AggregateMsg`)."""

from __future__ import annotations

import math
from typing import ClassVar

from agent.wire.header import MessageHeader
from agent.wire.struct_units import Count, Id, PhaseRad, StampNs, StepIndex, Unit, UnitSum


class AggregateMsg(MessageHeader, frozen=True, kw_only=True):
    """Roadside order parameter of one intersection, key ``kv2x/<net>/aggregate/<I>``.

    ``sum_cos + i sum_sin = sum_j exp(i theta_j)`` over the ``n_vehicles`` phases of the
    vehicles approaching the intersection (phase key ``phase/<I>/*``) received in the window
    ``[window_start_ns, window_end_ns]``; ``r exp(i psi) = (sum_cos + i sum_sin) / n_vehicles``
    (eq. r). The sums are what a receiver adds up over intersections to get the network mean
    field (:func:`agent.coordination.communication.mean_field_from_sums`); ``r``/``psi_rad`` are the
    local view.

    In lockstep ``step`` is the plant step of the phases and ``complete`` says the aggregator
    held the step's phase of every active vehicle (``StateMsg.active_ids``) when it published;
    an aggregator publishes one message per intersection and step, also with no vehicles.
    """

    PHASE_FIELDS: ClassVar[tuple[str, ...]] = ("psi_rad",)

    intersection_id: Id
    r: Unit
    """Coherence, 0..1."""
    psi_rad: PhaseRad
    """Mean phase [rad], wrapped to [0, 2pi)."""
    n_vehicles: Count
    window_start_ns: StampNs
    window_end_ns: StampNs
    sum_cos: UnitSum = 0.0
    """Sum of cos(theta_j) over the vehicles (dimensionless, |.| <= n_vehicles)."""
    sum_sin: UnitSum = 0.0
    """Sum of sin(theta_j) over the vehicles (dimensionless, |.| <= n_vehicles)."""
    step: StepIndex | None = None
    """Plant step of the aggregated phases (lockstep); None outside lockstep."""
    complete: bool = True
    """Every active vehicle's phase of ``step`` was in (else the aggregator's deadline hit)."""
    wall_ns: StampNs | None = None
    """Aggregator's wall clock at publish [ns since the Unix epoch], for latency measurement
    only (``stamp_ns`` is the simulation clock in lockstep)."""

    def _consistent(self) -> None:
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
