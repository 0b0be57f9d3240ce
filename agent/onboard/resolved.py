"""The onboard agent process as ``kv2x up`` starts it: ``python -m agent.onboard.resolved
PAYLOAD``, with settings and scenario already resolved and validated by the launcher, so that
the process imports no pydantic (about 14 MB resident per agent: ``python
bench/agent_memory.py --floor``).

The launcher validates what users write with the pydantic models (``AgentConfig`` for flags,
variables and files; :class:`agent.scenario.model.Scenario` for the scenario file) and hands
the agent one JSON object, :func:`encode_payload`::

    {"payload_version": 1, "settings": {<AgentConfig as JSON>}, "scenario": {<canonical scenario>}}

This module decodes it strictly without pydantic (:func:`decode_payload`): unknown keys refused
at every level, the settings by :class:`agent.runtime.agent_settings.AgentSettings`, the
scenario by its generated msgspec twin (:mod:`agent.scenario.lean`), types, bounds and the
rules across fields checked; a refusal is one line naming the setting or scenario field, the
value and the limit (exit 2, no step). Then the agent runs as ``kv2x agent`` does
(:func:`agent.onboard.node.run_agent`). ``kv2x agent`` itself, given flags, variables or a file,
still validates them with pydantic (:mod:`agent.onboard.node`).
"""

from __future__ import annotations

import json
import sys
import threading
from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING, Any, Final, cast

from agent.onboard.node import run_agent
from agent.runtime.agent_settings import AgentSettings, SettingsError, agent_settings
from agent.runtime.settings_errors import ConfigError

if TYPE_CHECKING:
    from agent.scenario import lean
    from agent.scenario.model import Scenario

__all__ = ["PAYLOAD_VERSION", "decode_payload", "encode_payload", "main"]

PAYLOAD_VERSION: Final = 1
"""Version of the payload's layout (refused if another)."""
_KEYS: Final = ("payload_version", "settings", "scenario")
SOURCE: Final = "resolved payload"
"""Where a refused setting came from, in :class:`ConfigError` messages."""


def encode_payload(settings: Mapping[str, Any], scenario_json: str) -> str:
    """The payload of one agent: ``settings`` (an ``AgentConfig``'s ``model_dump(mode="json")``)
    and the canonical JSON of its scenario (:func:`agent.scenario.canonical.scenario_json`)."""
    return json.dumps(
        {"payload_version": PAYLOAD_VERSION, "settings": dict(settings),
         "scenario": json.loads(scenario_json)},
        separators=(",", ":"), allow_nan=False,
    )


def decode_payload(text: str | bytes) -> tuple[AgentSettings, lean.Scenario]:
    """The settings and scenario of a payload; :class:`ConfigError` naming the setting (or
    ``scenario.<field>``), the value and the limit of the first fault."""
    import msgspec

    from agent.scenario.canonical import decode_scenario
    from agent.scenario.lean_base import LeanScenarioError

    try:
        doc = msgspec.json.decode(text)
    except msgspec.DecodeError as exc:
        raise ConfigError("payload", SOURCE, f"not JSON: {exc}") from None
    if not isinstance(doc, dict):
        raise ConfigError("payload", SOURCE, f"expected a JSON object, got {type(doc).__name__}")
    unknown = sorted(set(doc) - set(_KEYS))
    missing = [k for k in _KEYS if k not in doc]
    if unknown or missing:
        raise ConfigError("payload", SOURCE, f"keys must be {', '.join(_KEYS)}; unknown "
                          f"{unknown or 'none'}, missing {missing or 'none'}")
    version = doc["payload_version"]
    if type(version) is not int or version != PAYLOAD_VERSION:
        raise ConfigError("payload_version", SOURCE,
                          f"{version!r} refused: this agent reads version {PAYLOAD_VERSION}")
    if not isinstance(doc["settings"], dict):
        raise ConfigError("settings", SOURCE, f"expected an object, got {doc['settings']!r}")
    try:
        cfg = agent_settings(doc["settings"])
    except SettingsError as exc:
        raise ConfigError(exc.setting or "settings", SOURCE, str(exc)) from None
    try:
        scenario = decode_scenario(msgspec.json.encode(doc["scenario"]))
    except LeanScenarioError as exc:
        raise ConfigError(f"scenario.{exc.field}" if exc.field else "scenario", SOURCE,
                          str(exc)) from None
    return cfg, scenario


def _body(scenario: lean.Scenario) -> Any:
    def body(cfg: AgentSettings, stop: threading.Event) -> dict[str, Any]:
        # the twin has the model's fields, types and rules (generated, tested): the maths
        # reads only those
        return run_agent(cfg, stop, cast("Scenario", scenario), own_process=True)

    return body


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m agent.onboard.resolved PAYLOAD``: run the agent; exit 2 with one line on a
    refused payload or design."""
    from agent.runtime.node_main import run_node

    args = list(sys.argv[1:] if argv is None else argv)
    if len(args) != 1:
        print("usage: python -m agent.onboard.resolved PAYLOAD (the JSON of encode_payload; "
              "kv2x up writes it)", file=sys.stderr)
        return 2
    decoded: list[Any] = []

    def load() -> AgentSettings:
        cfg, scenario = decode_payload(args[0])
        decoded.append(scenario)
        return cfg

    return run_node(
        "agent", "agent", load, lambda cfg, stop: _body(decoded[0])(cfg, stop),
        report_path=lambda cfg: cfg.report,
    )


if __name__ == "__main__":
    from agent.runtime.process import exit_now

    exit_now(main())
