"""Scenario files: frozen pydantic models validated with ``extra="forbid"``.

A scenario is TOML or JSON. Every field has units in its name. A misspelt key or an out-of-range
value raises :class:`ScenarioError` naming the key (dotted path), the value and the limit.
The paper's scenario (Section IV) is the preset :data:`PAPER`.
"""

from __future__ import annotations

import json
import tomllib
from pathlib import Path
from typing import Any, Literal

from pydantic import Field, ValidationError

from agent.scenario.canonical import scenario_json, scenario_sha256, scenario_tracker_params
from agent.scenario.controllers import ActuatedSpec, BaselineSpec, SupervisorSpec
from agent.scenario.specs import (
    DemandSpec,
    DesignSpec,
    FrozenSpec,
    GridSpec,
    MetricsSpec,
    SimSpec,
    VehicleSpec,
)
from agent.tracker.params import TrackerParams

__all__ = [
    "PAPER", "PAPER_SAFE", "PRESETS", "Scenario", "ScenarioError", "load_scenario",
    "scenario_from_mapping", "scenario_json", "scenario_sha256", "scenario_tracker_params",
    "with_target_gap",
]


class ScenarioError(ValueError):
    """A scenario could not be read or failed validation."""


class Scenario(FrozenSpec):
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


#: The paper's scenario: 3x3 grid, 24 one-way segments, lambda = 20 m, offsets 0 / pi,
#: 750 veh/h per entry, 20 % right turns, 600 s. Its design gap is small:
#: g = (lambda/2 - S)/v_d = (10 - 6)/10 = 0.4 s (2 m bumper to bumper in a crossing). Our
#: safety layer on top of the paper's method: the supervisor's car-following rule and the route
#: slot reservation at the entries (``supervisor.slot_reservation``,
#: :mod:`agent.safety.slot_reservation`),
#: which keeps the design gap (less one step) where the paper's method alone did not (measured
#: on development seeds 11-14: minimum gap 0.1, 0.3, -0.9, 0.1 s without, 0.3 s on each with;
#: seed 13 had 3 conflicts without; sampled occupancy). On interpolated zone entry and exit
#: times (simulator_bridge/evaluation/zone_crossings.py) the minimum PET of seed 1 is 0.388 s: short
#: of g by
#: 0.012 s. ``supervisor.slot_reservation = false`` in a scenario file
#: gives the method without it (a scenario file starts from the defaults, which have it off).
PAPER = Scenario(supervisor=SupervisorSpec(slot_reservation=True))

#: The same network and demand designed for a safety gap G = 1.0 s (a post-encroachment time
#: under about 1 s is a serious conflict in practice): lambda and v_d are chosen by
#: :func:`agent.design.operating_point.choose_operating_point`. Its busiest segment runs at 81 % of
#: the
#: design's capacity, where right turns merging into taken waves made the network congest and
#: crossing conflicts follow; so its vehicles enter only into waves whose slots along their whole
#: route are free (``supervisor.slot_reservation``, :mod:`agent.safety.slot_reservation`).
PAPER_SAFE = Scenario(
    name="paper-safe",
    design=DesignSpec(target_gap_s=1.0),
    supervisor=SupervisorSpec(slot_reservation=True),
)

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
