"""The scenario's setting: road grid, phase-mapping design, vehicle body, demand, stepping and
the counted vehicles (frozen pydantic models, ``extra="forbid"``; parts of
:class:`agent.scenario.model.Scenario`).
"""

from __future__ import annotations

import math
from typing import Literal, Self

from pydantic import BaseModel, ConfigDict, Field, model_validator

from agent.scenario.rules import check_rule


class FrozenSpec(BaseModel):
    """Base of every scenario part: frozen, unknown keys refused, no type coercion."""

    # strict: a string or a boolean where a number is expected is refused (no coercion of
    # "20" or true); an int is still a valid float.
    model_config = ConfigDict(frozen=True, extra="forbid", strict=True, allow_inf_nan=False)

    @model_validator(mode="after")
    def _rule_across_fields(self) -> Self:
        """The part's rule across fields (:func:`agent.scenario.rules.check_rule`), the one its
        msgspec twin runs."""
        check_rule(self)
        return self


class GridSpec(FrozenSpec):
    """Grid of one-way single-lane roads (paper Section IV, Fig. networkDiagram)."""

    rows: int = Field(
        default=3, ge=1, le=20, description="Horizontal roads (rows of intersections)"
    )
    cols: int = Field(
        default=3, ge=1, le=20, description="Vertical roads (columns of intersections)"
    )
    link_length_m: float = Field(
        default=90.0, gt=0, le=5000, description="Road between two boxes [m]"
    )
    box_length_m: float = Field(
        default=10.0, gt=0, le=100, description="Side of an intersection box [m]"
    )
    entry_length_m: float = Field(default=200.0, gt=0, le=5000, description="Entry road length [m]")
    exit_length_m: float = Field(default=90.0, gt=0, le=5000, description="Exit road length [m]")
    directions: Literal["alternating", "uniform"] = Field(
        default="alternating",
        description=(
            "alternating: rows run E, W, E, ... and columns S, N, S, ... (every intersection has "
            "one right turn and turning flows are spread over all roads); uniform: all rows E, "
            "all columns S"
        ),
    )
    link_length_overrides_m: dict[str, float] = Field(
        default_factory=dict,
        description="Per-segment length overrides [m], keyed by segment id (e.g. 'H0-1')",
    )


class DesignSpec(FrozenSpec):
    """Design variables of the phase mapping (paper Sections II.B and III)."""

    @model_validator(mode="before")
    @classmethod
    def _legacy_optimise(cls, data: object) -> object:
        """``optimise = true|false`` (before ``offsets``) reads as ``offsets = "optimise"|"paper"``;
        giving both is refused."""
        if isinstance(data, dict) and "optimise" in data:
            data = dict(data)
            legacy = data.pop("optimise")
            if not isinstance(legacy, bool):
                raise ValueError(f"design.optimise = {legacy!r}: expected true or false "
                                 "(or use design.offsets = 'auto' | 'paper' | 'optimise')")
            if "offsets" in data:
                raise ValueError("design.optimise and design.offsets both given: keep offsets")
            data["offsets"] = "optimise" if legacy else "paper"
        return data

    wavelength_m: float = Field(default=20.0, gt=0, le=1000, description="Wavelength lambda [m]")
    speed_mps: float = Field(default=10.0, gt=0, le=40, description="Desired speed v_d [m/s]")
    safety_distance_m: float = Field(
        default=6.0, gt=0, le=100, description="Safety distance S >= vehicle length + width [m]"
    )
    coupling_rad_s: float | None = Field(
        default=None,
        ge=0,
        le=100,
        description=(
            "Kuramoto coupling K [rad/s]; null = K = omega_n, so a phase error relaxes with the "
            "time constant 1/omega_n (1/2pi of a cycle) and the mean phase follows omega_n t"
        ),
    )
    reset_epsilon_rad: float = Field(
        default=math.pi / 8,
        gt=0,
        lt=math.pi / 2,
        description=(
            "Margin epsilon of eq. resetting [rad]: a reset phase starts this far inside its new "
            "beacon's basin (a tiny epsilon leaves it near the unstable equilibrium for "
            "ln(2/epsilon)/(rK) s)"
        ),
    )
    horizontal_offset_rad: float | None = Field(
        default=0.0, description="Offset of horizontal roads; null = computed by the offset design"
    )
    vertical_offset_rad: float | None = Field(
        default=math.pi,
        description="Offset of vertical roads; null = computed by the offset design",
    )
    tolerance_rad: float = Field(
        default=1e-9, gt=0, le=1.0, description="Constraint residual tolerance"
    )
    target_gap_s: float | None = Field(
        default=None,
        gt=0,
        le=10,
        description=(
            "Designed safety gap G [s]; null = use wavelength_m and speed_mps as given. When set, "
            "the design chooses lambda and v_d: the fastest v_d <= speed_limit_mps with "
            "(lambda/2 - S)/v_d >= G and 3600 v_d/lambda >= capacity_margin x the busiest "
            "segment's demand, over the wavelengths that satisfy the servicing/continuity "
            "constraints (agent.design.operating_point)"
        ),
    )
    offsets: Literal["auto", "paper", "optimise"] = Field(
        default="auto",
        description=(
            "How the offsets are designed. 'paper': the paper's servicing and continuity offsets "
            "on a spanning tree (or the fixed per-axis offsets), refused if a constraint fails; "
            "'optimise': offsets and per-segment wavelengths by the mixed-integer program of "
            "agent.design.milp (the per-axis offsets are then not used, except "
            "horizontal_offset_rad (null = 0) as the offset of the first segment); 'auto' "
            "(default): the paper's offsets where they satisfy every constraint, else the "
            "mixed-integer program"
        ),
    )
    wavelength_band_ratio: float = Field(
        default=0.25,
        ge=0.0,
        lt=1.0,
        description=(
            "When the MILP designs (offsets = 'optimise', or 'auto' where the paper's offsets "
            "fail): a segment's wavelength may differ from wavelength_m by at most this "
            "ratio (its desired speed v_p = omega_n lambda_p / 2 pi changes with it), within the "
            "speed limit and with a gap of at least target_gap_s (null: the nominal design's gap)"
        ),
    )
    capacity_margin: float = Field(
        default=1.1,
        ge=1.0,
        le=5.0,
        description=(
            "Required ratio capacity / busiest segment demand when target_gap_s chooses the "
            "operating point (1.1 = 10 % reserve for Poisson bunching)"
        ),
    )
    speed_headroom_ratio: float = Field(
        default=0.3,
        ge=0.0,
        le=2.0,
        description=(
            "When target_gap_s chooses the operating point: v_d <= speed_limit_mps / (1 + this), "
            "so the tracker (v_max = the speed limit) can still catch up a vehicle behind its "
            "slot (0.3: 30 %; the paper's own v_d = 10 m/s at 50 km/h has 39 %)"
        ),
    )


class VehicleSpec(FrozenSpec):
    """Vehicle body used by the safety monitors (and by the fuel model's geometry)."""

    length_m: float = Field(default=4.0, gt=0, le=25, description="Body length [m]")
    width_m: float = Field(default=1.8, gt=0, le=3.5, description="Body width [m]")


class DemandSpec(FrozenSpec):
    """Poisson demand on every entry road (paper Section IV.B)."""

    rate_veh_h: float = Field(
        default=750.0, gt=0, le=10000, description="Arrival rate per entry [veh/h]"
    )
    right_turn_share: float = Field(
        default=0.2,
        ge=0,
        le=1,
        description="Probability of turning right where a right turn exists",
    )
    duration_s: float = Field(default=600.0, gt=0, le=86400, description="Injection period [s]")
    seed: int = Field(default=1, ge=0, description="Seed of the arrival and route draws")
    entry_clearance_m: float = Field(
        default=15.0,
        gt=0,
        le=1000,
        description="Free road needed at an entry before a vehicle enters [m]",
    )
    entry_link_length_m: float = Field(
        default=1000.0,
        ge=0,
        le=20000,
        description=(
            "Upstream entry link of the in-process run [m]: vehicles appear at its start at "
            "their demand time and queue on it behind the admission point "
            "(simulator_bridge.plant.entry_link); 0 = the old point queue outside the network"
        ),
    )


class SimSpec(FrozenSpec):
    """Time stepping of the plant."""

    dt_s: float = Field(default=0.1, gt=0, le=1.0, description="Plant and control step [s]")
    drain_s: float = Field(
        default=300.0,
        ge=0,
        le=86400,
        description="Extra time after injection for vehicles to finish [s]",
    )


class MetricsSpec(FrozenSpec):
    """Which vehicles are counted (paper: the 100th to the 600th by entry order)."""

    first_vehicle: int = Field(default=100, ge=1, description="First counted vehicle (1-based)")
    last_vehicle: int = Field(
        default=600, ge=1, description="Last counted vehicle (1-based, inclusive)"
    )

