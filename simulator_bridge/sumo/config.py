"""Choices of the SUMO export that our scenario does not fix (:class:`SumoExportConfig`)."""

from __future__ import annotations

from pydantic import BaseModel, ConfigDict, Field

from simulator_bridge.plant.gipps import GIPPS_1981


class SumoExportConfig(BaseModel):
    """Choices of the SUMO export that our scenario does not fix."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    lane_width_m: float = Field(default=3.2, gt=0, le=10, description="SUMO lane width [m]")
    edge_speed_mps: float | None = Field(
        default=None,
        gt=0,
        le=60,
        description="Edge speed limit [m/s]; null = the scenario's speed_limit_mps",
    )
    sigma: float = Field(default=0.5, ge=0, le=1, description="Krauss driver imperfection [-]")
    tau_s: float = Field(
        default=GIPPS_1981.reaction_time_s,
        gt=0,
        le=5,
        description="Krauss reaction time [s] (SUMO's default is 1 s; ours: the Gipps driver's)",
    )
    accel_mps2: float = Field(
        default=GIPPS_1981.max_accel_mps2, gt=0, le=10, description="Max acceleration [m/s^2]"
    )
    decel_mps2: float = Field(
        default=-GIPPS_1981.max_braking_mps2, gt=0, le=10, description="Desired max braking"
    )
    min_gap_m: float = Field(
        default=GIPPS_1981.min_gap_m, ge=0, le=20, description="Standstill gap back-to-front [m]"
    )
    emission_class: str = Field(
        default="HBEFA4/PC_petrol_Euro-4", description="SUMO emission class (HBEFA)"
    )
    limit_turn_speed: bool = Field(
        default=False,
        description="Let netconvert cap speeds on turning internal lanes (ours has no cap)",
    )
    length_tolerance_m: float = Field(
        default=0.01, gt=0, description="Geometry vs model length difference forced away [m]"
    )
    time_to_teleport_s: float = Field(
        default=300.0, description="SUMO --time-to-teleport [s] (<= 0 disables teleports)"
    )
    seed: int = Field(default=42, ge=0, description="SUMO random seed (Krauss dawdling)")


__all__ = [
    "SumoExportConfig",
]
