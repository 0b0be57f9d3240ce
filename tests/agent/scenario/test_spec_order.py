"""Every "one field not below another" rule of the scenario parts, refused with both names and
values, and its boundary (equal values) accepted."""

from __future__ import annotations

from typing import Any

import pytest
from pydantic import ValidationError

from agent.scenario.controllers import ActuatedSpec, BaselineSpec, SupervisorSpec
from agent.scenario.lean_gen import models
from agent.scenario.rules import RULES
from agent.scenario.specs import FrozenSpec, MetricsSpec

ORDER_RULES = [
    (BaselineSpec, "search_max_cycle_s", "search_min_cycle_s", 40.0, 50.0),
    (BaselineSpec, "max_cycle_s", "min_cycle_s", 40.0, 50.0),
    (ActuatedSpec, "max_green_s", "min_green_s", 10.0, 12.0),
    (SupervisorSpec, "emergency_decel_mps2", "comfort_decel_mps2", 4.0, 5.0),
    (MetricsSpec, "last_vehicle", "first_vehicle", 10, 20),
]


@pytest.mark.parametrize(("model", "high", "low", "small", "large"), ORDER_RULES)
def test_a_high_field_below_its_low_field_is_refused_by_name_and_value(
    model: type[FrozenSpec], high: str, low: str, small: Any, large: Any
) -> None:
    with pytest.raises(ValidationError) as err:
        model(**{high: small, low: large})
    assert f"{high}={small} must be >= {low}={large}" in str(err.value)


@pytest.mark.parametrize(("model", "high", "low", "small", "large"), ORDER_RULES)
def test_equal_high_and_low_fields_are_accepted(
    model: type[FrozenSpec], high: str, low: str, small: Any, large: Any
) -> None:
    spec = model(**{high: large, low: large})
    assert getattr(spec, high) == getattr(spec, low) == large


def test_every_rule_names_a_part_of_the_scenario() -> None:
    """A part's rule is found by its class name (:func:`agent.scenario.rules.check_rule`), for
    the model and its twin: a renamed part must not silently lose its rule."""
    names = {m.__name__ for m in models()}
    assert set(RULES) <= names, sorted(set(RULES) - names)
    assert {"Scenario", "BaselineSpec", "MetricsSpec"} <= set(RULES)
