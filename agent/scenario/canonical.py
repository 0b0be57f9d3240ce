"""What every process computes from a scenario, for its pydantic model
(:class:`agent.scenario.model.Scenario`) and its msgspec twin (:class:`agent.scenario.lean.
Scenario`) alike, without importing pydantic: the canonical JSON and its hash (equal for a
scenario and its twin: tested), the tracker settings a scenario runs with, and the strict
decoding of a resolved scenario into the twin (what an onboard agent process runs on).
"""

from __future__ import annotations

import json
from typing import TYPE_CHECKING, Any, cast

import msgspec

try:  # hashlib's own SHA-256, without OpenSSL: hashlib maps libcrypto (about 4 MB resident in
    # every agent process); the same digest (tests/agent/scenario)
    from _sha256 import sha256 as _sha256  # Python 3.11
except ImportError:  # pragma: no cover - the module's name in Python 3.12+, else hashlib's
    try:
        from _sha2 import sha256 as _sha256
    except ImportError:
        from hashlib import sha256 as _sha256

if TYPE_CHECKING:
    from agent.scenario import lean
    from agent.tracker.params import TrackerParams

Scenario = Any
"""A scenario: :class:`agent.scenario.model.Scenario` or its twin :class:`agent.scenario.lean.
Scenario` (not imported: the model imports this module)."""

__all__ = ["decode_scenario", "scenario_json", "scenario_sha256", "scenario_tracker_params"]


def _plain(part: Any) -> dict[str, Any]:
    """A scenario part (pydantic model or msgspec twin) as JSON values, every field included."""
    if isinstance(part, msgspec.Struct):
        out: dict[str, Any] = msgspec.to_builtins(part)
        return out
    return dict(part.model_dump(mode="json"))


def scenario_json(scenario: Scenario) -> str:
    """Canonical JSON of ``scenario``: every field (defaults included), keys sorted, no
    whitespace; equal scenarios give equal text, and
    :func:`agent.scenario.model.scenario_from_mapping` of its ``json.loads`` gives
    ``scenario`` back."""
    return json.dumps(_plain(scenario), sort_keys=True, separators=(",", ":"), allow_nan=False)


def scenario_sha256(scenario: Scenario) -> str:
    """Content hash of ``scenario``: hex sha256 of :func:`scenario_json` (what the plant
    publishes on the design key and every process compares before its first step)."""
    return _sha256(scenario_json(scenario).encode("utf-8")).hexdigest()


def scenario_tracker_params(scenario: Scenario) -> TrackerParams:
    """The tracker settings a scenario runs with, in-process and in every agent process alike:
    the scenario's ``tracker`` block with the design's safety distance as headway, the plant's
    control step and ``v_max`` = the road's speed limit (validated again, by the block's own
    type: the pydantic model or the msgspec twin)."""
    tracker: Any = scenario.tracker
    data = _plain(tracker)
    data["headway_m"] = scenario.design.safety_distance_m
    data["v_max_mps"] = scenario.speed_limit_mps
    data["dt_s"] = scenario.sim.dt_s
    if isinstance(tracker, msgspec.Struct):
        from agent.scenario.lean_base import LeanScenarioError

        try:
            return cast("TrackerParams", msgspec.convert(data, type(tracker), strict=True))
        except msgspec.ValidationError as exc:
            raise LeanScenarioError("tracker", str(exc)) from None
    return cast("TrackerParams", type(tracker).model_validate(data))


def decode_scenario(data: bytes | str) -> lean.Scenario:
    """The msgspec twin of a resolved scenario's JSON (e.g. :func:`scenario_json` of a validated
    scenario): strict, :class:`agent.scenario.lean_base.LeanScenarioError` naming the field, the
    value and the limit."""
    from agent.scenario.lean import Scenario as LeanScenario
    from agent.scenario.lean_base import decode_lean

    return decode_lean(data, LeanScenario)
