"""The scenario parts' rules across fields, without pydantic: :func:`check_rule` runs a part's
rule (:data:`RULES`) for its pydantic model (the validator of
:class:`agent.scenario.specs.FrozenSpec`) and for the model's msgspec twin in
:mod:`agent.scenario.lean` (:class:`agent.scenario.lean_base.LeanSpec`), so that a rule is
written once and found one way. Each raises ValueError naming the fields, their
values and the rule."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, Final

from agent.tracker.param_rules import check_tracker_params

__all__ = ["RULES", "check_rule", "require_not_below"]


def require_not_below(spec: Any, high: str, low: str) -> None:
    """Refuse ``spec.<high> < spec.<low>``, naming both fields and their values."""
    high_value, low_value = getattr(spec, high), getattr(spec, low)
    if high_value < low_value:
        raise ValueError(f"{high}={high_value} must be >= {low}={low_value}")


def check_metrics(spec: Any) -> None:
    """MetricsSpec: the last counted vehicle is not before the first."""
    require_not_below(spec, "last_vehicle", "first_vehicle")


def check_baseline(spec: Any) -> None:
    """BaselineSpec: the cycle is two phases of green, amber and all-red; bounds in order."""
    total = 2 * (spec.green_s + spec.amber_s + spec.all_red_s)
    if abs(total - spec.cycle_s) > 1e-9:
        raise ValueError(f"cycle_s={spec.cycle_s} must equal 2*(green_s+amber_s+all_red_s)={total}")
    require_not_below(spec, "search_max_cycle_s", "search_min_cycle_s")
    require_not_below(spec, "max_cycle_s", "min_cycle_s")


def check_actuated(spec: Any) -> None:
    """ActuatedSpec: the longest green is not shorter than the shortest."""
    require_not_below(spec, "max_green_s", "min_green_s")


def check_supervisor(spec: Any) -> None:
    """SupervisorSpec: the emergency deceleration is not below the comfortable one."""
    require_not_below(spec, "emergency_decel_mps2", "comfort_decel_mps2")


def check_scenario(scenario: Any) -> None:
    """Scenario: the design speed is within the speed limit."""
    if scenario.design.speed_mps > scenario.speed_limit_mps:
        raise ValueError(
            f"design.speed_mps={scenario.design.speed_mps} must be <= "
            f"speed_limit_mps={scenario.speed_limit_mps}"
        )


RULES: Final[dict[str, Callable[[Any], None]]] = {
    "MetricsSpec": check_metrics,
    "BaselineSpec": check_baseline,
    "ActuatedSpec": check_actuated,
    "SupervisorSpec": check_supervisor,
    "Scenario": check_scenario,
    "TrackerParams": check_tracker_params,
}
"""The rule across fields of each scenario part, by class name (a part without one is absent)."""


def check_rule(spec: Any) -> None:
    """Run the rule across fields of ``spec``'s part (:data:`RULES`, by its class name), if it
    has one: what a pydantic model's validator and its msgspec twin's decode both call."""
    rule = RULES.get(type(spec).__name__)
    if rule is not None:
        rule(spec)
