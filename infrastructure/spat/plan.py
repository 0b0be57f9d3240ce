"""Signal plan of the SPaT broadcaster from a design (pure): the broadcaster's timing choices
(:class:`SpatNodeConfig`), the network-wide :class:`~infrastructure.spat.windows.SpatTimingParams`
and one
:class:`~infrastructure.spat.windows.IntersectionSignalSpec` per intersection. Shared by the Zenoh
broadcaster
(:mod:`infrastructure.spat.node`) and SUMO's mixed traffic (:mod:`simulator_bridge.sumo.mixed`)."""

from __future__ import annotations

from pydantic import BaseModel, ConfigDict, Field

from agent.design.network_design import Design
from agent.scenario.model import Scenario
from infrastructure.spat.windows import IntersectionSignalSpec, SignalGroupSpec, SpatTimingParams

__all__ = ["GROUP_H", "GROUP_V", "SpatNodeConfig", "signal_specs", "timing_params"]

GROUP_H = 1
"""Signal group id of every intersection's horizontal approach."""
GROUP_V = 2
"""Signal group id of every intersection's vertical approach."""


class SpatNodeConfig(BaseModel):
    """Signal timing choices of the broadcaster (the geometry comes from the design)."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    amber_s: float = Field(default=0.1, gt=0.0, le=10.0, description="Amber duration [s]")
    min_green_s: float = Field(default=0.1, ge=0.0, le=60.0, description="Minimum green [s]")
    red_min_end_slack_s: float = Field(
        default=0.1, ge=0.0, le=1.0,
        description="Grant-derived SPaT: a red's minEndTime is announced this much before the "
        "green onset computed now (the box clock moves by a few ms a step; one 10 Hz tick) [s]",
    )
    locked_coherence: float = Field(
        default=0.99, gt=0.0, le=1.0, description="r at/above which end times are exact"
    )
    min_coherence: float = Field(
        default=0.5, ge=0.0, lt=1.0, description="r below which the failsafe is broadcast"
    )
    uncertainty_sigmas: float = Field(default=2.0, ge=0.0, le=10.0)
    region: int | None = Field(default=None, ge=0, le=65535, description="J2735 region id")


def timing_params(dsg: Design, scenario: Scenario, cfg: SpatNodeConfig) -> SpatTimingParams:
    """Network-wide SPaT timing of a design: omega, lambda, v_d, S and the vehicle body of the
    scenario, amber/green/coherence thresholds of ``cfg``. A design with per-segment
    wavelengths (``design.optimise``) is refused: the SPaT windows assume one wavelength."""
    if not dsg.uniform_wavelength:
        lams = sorted({round(float(x), 6) for x in dsg.wavelengths_m})
        raise ValueError(
            f"SPaT timing needs one wavelength; the design has per-segment wavelengths {lams} m "
            "(design.optimise); not supported yet"
        )
    return SpatTimingParams(
        omega_rad_s=dsg.omega_rad_s,
        wavelength_m=dsg.wavelength_m,
        speed_mps=dsg.speed_mps,
        safety_distance_m=scenario.design.safety_distance_m,
        vehicle_length_m=scenario.vehicle.length_m,
        vehicle_width_m=scenario.vehicle.width_m,
        amber_s=cfg.amber_s,
        min_green_s=cfg.min_green_s,
        locked_coherence=cfg.locked_coherence,
        min_coherence=cfg.min_coherence,
        uncertainty_sigmas=cfg.uncertainty_sigmas,
    )


def signal_specs(dsg: Design, *, region: int | None = None) -> tuple[IntersectionSignalSpec, ...]:
    """One :class:`IntersectionSignalSpec` per intersection of the design, in network order.

    Group :data:`GROUP_H` is the horizontal approach (``approach_h``), :data:`GROUP_V` the
    vertical one; each has the design's service phase (:meth:`Design.service_phase_rad`), the
    stop-line-to-C distance ``box / 2`` and conflicts with the other. The J2735 intersection id
    is the intersection's index + 1 (0 is reserved in the standard's examples)."""
    net = dsg.network
    out = []
    for inter in net.intersections:
        half_box_m = inter.box_m / 2.0
        groups = tuple(
            SignalGroupSpec(
                signal_group_id=gid,
                approach=net.segments[seg].id,
                service_phase_rad=dsg.service_phase_rad(seg),
                stop_line_to_conflict_m=half_box_m,
                conflicting_groups=(other,),
            )
            for gid, seg, other in (
                (GROUP_H, inter.approach_h, GROUP_V),
                (GROUP_V, inter.approach_v, GROUP_H),
            )
        )
        out.append(
            IntersectionSignalSpec(
                intersection_id=inter.id,
                j2735_id=inter.index + 1,
                region=region,
                signal_groups=groups,
            )
        )
    return tuple(out)
