"""Scenario files: frozen pydantic models validated with ``extra="forbid"``.

A scenario is TOML or JSON. Every field has units in its name. A misspelt key or an out-of-range
value raises :class:`ScenarioError` naming the key (dotted path), the value and the limit.
The paper's scenario (Section IV) is the preset :data:`PAPER`.
"""

from __future__ import annotations

import hashlib
import json
import math
import tomllib
from pathlib import Path
from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from core.tracker_params import TrackerParams


class ScenarioError(ValueError):
    """A scenario could not be read or failed validation."""


class _Frozen(BaseModel):
    # strict: a string or a boolean where a number is expected is refused (no coercion of
    # "20" or true); an int is still a valid float.
    model_config = ConfigDict(frozen=True, extra="forbid", strict=True)


class GridSpec(_Frozen):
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


class DesignSpec(_Frozen):
    """Design variables of the phase mapping (paper Sections II.B and III)."""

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
            "constraints (core.operating_point)"
        ),
    )
    optimise: bool = Field(
        default=False,
        description=(
            "true = choose the offsets and per-segment wavelengths by the mixed-integer program "
            "of core.design_opt (servicing and continuity exact where the network allows, else "
            "the smallest worst residual); the per-axis offsets are then not used, except "
            "horizontal_offset_rad (null = 0) as the offset of the first segment"
        ),
    )
    wavelength_band_ratio: float = Field(
        default=0.25,
        ge=0.0,
        lt=1.0,
        description=(
            "With optimise: a segment's wavelength may differ from wavelength_m by at most this "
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


class VehicleSpec(_Frozen):
    """Vehicle body used by the safety monitors (and by the fuel model's geometry)."""

    length_m: float = Field(default=4.0, gt=0, le=25, description="Body length [m]")
    width_m: float = Field(default=1.8, gt=0, le=3.5, description="Body width [m]")


class DemandSpec(_Frozen):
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


class SimSpec(_Frozen):
    """Time stepping of the plant."""

    dt_s: float = Field(default=0.1, gt=0, le=1.0, description="Plant and control step [s]")
    drain_s: float = Field(
        default=300.0,
        ge=0,
        le=86400,
        description="Extra time after injection for vehicles to finish [s]",
    )


class MetricsSpec(_Frozen):
    """Which vehicles are counted (paper: the 100th to the 600th by entry order)."""

    first_vehicle: int = Field(default=100, ge=1, description="First counted vehicle (1-based)")
    last_vehicle: int = Field(
        default=600, ge=1, description="Last counted vehicle (1-based, inclusive)"
    )

    @model_validator(mode="after")
    def _order(self) -> MetricsSpec:
        if self.last_vehicle < self.first_vehicle:
            raise ValueError(
                f"last_vehicle={self.last_vehicle} must be >= first_vehicle={self.first_vehicle}"
            )
        return self


class BaselineSpec(_Frozen):
    """Signalised human-driver baselines: the fixed-time plan and its design inputs.

    ``plan = "webster"`` (default): cycle and splits from Webster's method for the scenario's
    demand, offsets searched on a calibration seed (:mod:`simulator_bridge.signal_plan`).
    ``plan = "paper"``: the paper's plan (``cycle_s``, ``green_s`` for both flows, offsets for a
    green wave along the horizontal roads only). ``amber_s``/``all_red_s`` serve both plans and
    the actuated controller.
    """

    plan: Literal["webster", "paper"] = Field(
        default="webster",
        description="webster: Webster cycle/splits + optimised offsets; paper: the paper's plan",
    )
    cycle_s: float = Field(default=60.0, gt=0, le=600, description="Paper plan: cycle [s]")
    green_s: float = Field(default=25.0, gt=0, le=300, description="Paper plan: green per flow [s]")
    amber_s: float = Field(default=3.0, ge=0, le=20, description="Amber after each green [s]")
    all_red_s: float = Field(default=2.0, ge=0, le=60, description="All-red after each amber [s]")
    saturation_flow_veh_h: float = Field(
        default=1800.0,
        gt=0,
        le=3600,
        description="Webster: saturation flow per lane [veh/h of green] (single-lane approaches)",
    )
    lost_time_per_phase_s: float = Field(
        default=4.0,
        ge=0,
        le=30,
        description=(
            "Webster: lost time per phase [s] (start-up + clearance loss; effective green = "
            "green + amber + all-red - lost time)"
        ),
    )
    min_cycle_s: float = Field(default=40.0, gt=0, le=600, description="Webster: shortest cycle")
    max_cycle_s: float = Field(
        default=120.0, gt=0, le=600, description="Webster: longest cycle (C0 is capped here)"
    )
    min_green_s: float = Field(
        default=7.0, gt=0, le=120, description="Webster: shortest green of a phase [s]"
    )
    offset_step_s: float = Field(
        default=0.0,
        ge=0,
        le=60,
        description="Offset search: grid step [s]; 0 = cycle / 12",
    )
    offset_sweeps: int = Field(
        default=2, ge=0, le=10, description="Offset search: coordinate-descent sweeps (0 = none)"
    )
    calibration_seed: int = Field(
        default=1_000_003,
        ge=0,
        description=(
            "Demand seed of the offset search; never an evaluation seed (a run with "
            "demand.seed equal to it is refused)"
        ),
    )
    calibration_duration_s: float | None = Field(
        default=None,
        gt=0,
        le=86400,
        description=(
            "Offset search: demand duration of each calibration run [s]; null = the "
            "scenario's demand.duration_s"
        ),
    )

    @model_validator(mode="after")
    def _cycle(self) -> BaselineSpec:
        total = 2 * (self.green_s + self.amber_s + self.all_red_s)
        if abs(total - self.cycle_s) > 1e-9:
            raise ValueError(
                f"cycle_s={self.cycle_s} must equal 2*(green_s+amber_s+all_red_s)={total}"
            )
        if self.max_cycle_s < self.min_cycle_s:
            raise ValueError(
                f"max_cycle_s={self.max_cycle_s} must be >= min_cycle_s={self.min_cycle_s}"
            )
        return self


class ActuatedSpec(_Frozen):
    """Vehicle-actuated two-phase lights (gap-out / max-out), bundled plant and SUMO.

    One detector per approach ``detector_distance_m`` upstream of the stop line. After
    ``min_green_s`` a green ends when no vehicle has crossed the detector for ``passage_s``
    (gap-out) or at ``max_green_s`` (max-out); then amber + all-red (``baseline.amber_s``,
    ``baseline.all_red_s``) and the other approach's green.
    """

    detector_distance_m: float = Field(
        default=30.0, gt=0, le=500, description="Detector distance upstream of the stop line [m]"
    )
    passage_s: float = Field(
        default=3.0, gt=0, le=20, description="Passage (gap-out) time, SUMO max-gap [s]"
    )
    min_green_s: float = Field(default=7.0, gt=0, le=120, description="Minimum green [s]")
    max_green_s: float = Field(default=45.0, gt=0, le=300, description="Maximum green [s]")

    @model_validator(mode="after")
    def _greens(self) -> ActuatedSpec:
        if self.max_green_s < self.min_green_s:
            raise ValueError(
                f"max_green_s={self.max_green_s} must be >= min_green_s={self.min_green_s}"
            )
        return self


class SupervisorSpec(_Frozen):
    """The Kuramoto vehicles' safety supervisor (:mod:`core.supervisor`): box admission with the
    design gap and the car-following stopping invariant, with these braking limits."""

    enabled: bool = Field(default=True, description="Run the supervisor after the tracker")
    box_admission: bool = Field(
        default=False,
        description=(
            "Also admit vehicles into boxes by predicted occupancy (experimental: off by "
            "default, it congests the paper grid, see core/supervisor.py)"
        ),
    )
    emergency_decel_mps2: float = Field(
        default=6.0, gt=0, le=12, description="Emergency deceleration [m/s^2]"
    )
    emergency_jerk_mps3: float = Field(
        default=10.0, gt=0, le=100, description="Jerk of an emergency brake application [m/s^3]"
    )
    comfort_decel_mps2: float = Field(
        default=3.0, gt=0, le=12, description="Deceleration of a comfortable hold [m/s^2]"
    )
    comfort_jerk_mps3: float = Field(
        default=3.0, gt=0, le=100, description="Jerk of a comfortable hold [m/s^3]"
    )
    merge_projection: bool = Field(
        default=False,
        description="Project merging vehicles onto the exit lane (experimental, off by default)",
    )
    entry_metering: bool = Field(
        default=False,
        description=(
            "Admit a vehicle into the coordinated network only when a wave crest passes its "
            "entry point (core.entry_meter): one vehicle per wave from the start, the excess "
            "waits outside, its wait counted as delay and idle fuel (experimental, in-process "
            "only: off by default, it did not make paper-safe safe, see core/entry_meter.py)"
        ),
    )
    gap_s: float | None = Field(
        default=None, ge=0, le=10,
        description=(
            "Gap kept between occupancies of a crossing point [s] (None: the design gap less "
            "one control step, the resolution at which the monitor measures it)"
        ),
    )
    hold_margin_m: float = Field(
        default=0.5, ge=0, le=10, description="A held vehicle stops this far before the line [m]"
    )

    @model_validator(mode="after")
    def _decels(self) -> SupervisorSpec:
        if self.comfort_decel_mps2 > self.emergency_decel_mps2:
            raise ValueError(
                f"comfort_decel_mps2={self.comfort_decel_mps2} must be <= "
                f"emergency_decel_mps2={self.emergency_decel_mps2}"
            )
        return self


class Scenario(_Frozen):
    """A whole scenario: network, design, vehicles, demand, stepping and metrics."""

    schema_version: Literal[1] = 1
    name: str = Field(default="paper", min_length=1, max_length=100)
    speed_limit_mps: float = Field(
        default=13.89,
        gt=0,
        le=40,
        description=(
            "Road speed limit [m/s] (13.89 = 50 km/h): the free-flow reference of the delay "
            "metric, the human drivers' desired speed and the tracker's v_max"
        ),
    )
    grid: GridSpec = GridSpec()
    design: DesignSpec = DesignSpec()
    vehicle: VehicleSpec = VehicleSpec()
    demand: DemandSpec = DemandSpec()
    sim: SimSpec = SimSpec()
    metrics: MetricsSpec = MetricsSpec()
    tracker: TrackerParams = TrackerParams()
    baseline: BaselineSpec = BaselineSpec()
    actuated: ActuatedSpec = ActuatedSpec()
    supervisor: SupervisorSpec = SupervisorSpec()

    @model_validator(mode="after")
    def _design_speed(self) -> Scenario:
        if self.design.speed_mps > self.speed_limit_mps:
            raise ValueError(
                f"design.speed_mps={self.design.speed_mps} must be <= "
                f"speed_limit_mps={self.speed_limit_mps}"
            )
        return self


#: The paper's scenario: 3x3 grid, 24 one-way segments, lambda = 20 m, offsets 0 / pi,
#: 750 veh/h per entry, 20 % right turns, 600 s. Its design gap is small:
#: g = (lambda/2 - S)/v_d = (10 - 6)/10 = 0.4 s (2 m bumper to bumper in a crossing).
PAPER = Scenario()

#: The same network and demand designed for a safety gap G = 1.0 s (a post-encroachment time
#: under about 1 s is a serious conflict in practice): lambda and v_d are chosen by
#: :func:`core.operating_point.choose_operating_point`.
PAPER_SAFE = Scenario(name="paper-safe", design=DesignSpec(target_gap_s=1.0))

#: Presets accepted wherever a scenario is named (``--scenario``).
PRESETS: dict[str, Scenario] = {"paper": PAPER, "paper-safe": PAPER_SAFE}


def with_target_gap(
    scenario: Scenario, target_gap_s: float, capacity_margin: float | None = None
) -> Scenario:
    """``scenario`` with ``design.target_gap_s`` (and optionally the margin) set, validated."""
    data = scenario.model_dump()
    data["design"]["target_gap_s"] = target_gap_s
    if capacity_margin is not None:
        data["design"]["capacity_margin"] = capacity_margin
    return scenario_from_mapping(data, "--target-gap-s")


def _format_validation_error(err: ValidationError, source: str) -> str:
    """One line: every bad field with its value, the rule and the limit."""
    lines = []
    for e in err.errors():
        loc = ".".join(str(p) for p in e["loc"]) or "<root>"
        value = e.get("input")
        msg = e["msg"]
        ctx = e.get("ctx") or {}
        limit = ", ".join(f"{k}={v}" for k, v in ctx.items() if k != "error")
        extra = f" (limit: {limit})" if limit else ""
        shown = repr(value)
        lines.append(f"{loc} = {shown[:60] + '...' if len(shown) > 60 else shown}: {msg}{extra}")
    return f"invalid scenario {source}: " + "; ".join(lines)


def scenario_from_mapping(data: dict[str, Any], source: str = "<mapping>") -> Scenario:
    """Validate a mapping (parsed TOML/JSON) into a :class:`Scenario`."""
    try:
        return Scenario.model_validate(data)
    except ValidationError as err:
        raise ScenarioError(_format_validation_error(err, source)) from None


def load_scenario(name_or_path: str) -> Scenario:
    """Load a preset (``paper``, ``paper-safe``) or a ``.toml`` / ``.json`` scenario file."""
    if name_or_path in PRESETS:
        return PRESETS[name_or_path]
    path = Path(name_or_path)
    if path.exists() and not path.is_file():
        raise ScenarioError(f"scenario file {name_or_path!r} is not a regular file")
    if not path.is_file():
        raise ScenarioError(
            f"scenario file not found: {name_or_path!r} (or use a preset: {', '.join(PRESETS)})"
        )
    try:
        text = path.read_text(encoding="utf-8")
    except UnicodeDecodeError as err:
        raise ScenarioError(
            f"scenario file {path} is not UTF-8 text (byte {err.start}: {err.reason})"
        ) from None
    except OSError as err:
        raise ScenarioError(f"cannot read scenario file {path}: {err.strerror or err}") from None
    try:
        if path.suffix.lower() == ".toml":
            data = tomllib.loads(text)
        elif path.suffix.lower() == ".json":
            data = json.loads(text)
        else:
            raise ScenarioError(f"scenario file {path} must end in .toml or .json")
    except (tomllib.TOMLDecodeError, json.JSONDecodeError) as err:
        raise ScenarioError(f"cannot parse scenario file {path}: {err}") from None
    if not isinstance(data, dict):
        raise ScenarioError(f"scenario file {path} must hold a table/object at the top level")
    return scenario_from_mapping(data, str(path))


def scenario_json(scenario: Scenario) -> str:
    """Canonical JSON of ``scenario``: every field (defaults included), keys sorted, no
    whitespace; equal scenarios give equal text, and :func:`scenario_from_mapping` of its
    ``json.loads`` gives ``scenario`` back."""
    return json.dumps(
        scenario.model_dump(mode="json"), sort_keys=True, separators=(",", ":"),
        allow_nan=False,
    )


def scenario_sha256(scenario: Scenario) -> str:
    """Content hash of ``scenario``: hex sha256 of :func:`scenario_json` (what the plant
    publishes on the design key and every process compares before its first step)."""
    return hashlib.sha256(scenario_json(scenario).encode("utf-8")).hexdigest()


def scenario_tracker_params(scenario: Scenario) -> TrackerParams:
    """The tracker settings a scenario runs with, in-process and in every agent process alike:
    the scenario's ``tracker`` block with the design's safety distance as headway, the plant's
    control step and ``v_max`` = the road's speed limit."""
    data = scenario.tracker.model_dump()
    data["headway_m"] = scenario.design.safety_distance_m
    data["v_max_mps"] = scenario.speed_limit_mps
    data["dt_s"] = scenario.sim.dt_s
    return TrackerParams.model_validate(data)
