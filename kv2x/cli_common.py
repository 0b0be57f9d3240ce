"""Argument handling shared by the in-process ``kv2x`` subcommands (simulate, sweep, sumo)."""

from __future__ import annotations

import sys
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from core.scenario import Scenario


def scenario_or_none(command: str, name: str) -> Scenario | None:
    """The scenario ``name`` (a preset or a .toml/.json file), or ``None`` once a bad one is
    reported as ``kv2x <command>: <error>`` on stderr."""
    from core.scenario import ScenarioError, load_scenario

    try:
        return load_scenario(name)
    except ScenarioError as err:
        print(f"kv2x {command}: {err}", file=sys.stderr)
        return None
