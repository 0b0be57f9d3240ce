"""Argument handling and summary blocks shared by the in-process ``kv2x`` subcommands (simulate,
sweep, sumo)."""

from __future__ import annotations

import json
import os
import sys
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, ParamSpec, TypeVar

if TYPE_CHECKING:
    from agent.scenario.model import Scenario

_P = ParamSpec("_P")
_T = TypeVar("_T")


def reported(
    command: str, errors: tuple[type[Exception], ...], fn: Callable[_P, _T],
    *args: _P.args, **kwargs: _P.kwargs,
) -> _T | None:
    """``fn(*args, **kwargs)``, or ``None`` once one of the ``errors`` it raised is reported as
    ``kv2x <command>: <error>`` on stderr (the command then exits with status 2); ``fn`` itself
    never returns None."""
    try:
        return fn(*args, **kwargs)
    except errors as err:
        print(f"kv2x {command}: {err}", file=sys.stderr)
        return None


def scenario_or_none(command: str, name: str) -> Scenario | None:
    """The scenario ``name`` (a preset or a .toml/.json file), or ``None`` once a bad one is
    reported as ``kv2x <command>: <error>`` on stderr."""
    from agent.scenario.model import ScenarioError, load_scenario

    return reported(command, (ScenarioError,), load_scenario, name)


def out_dir_problem(path: Path) -> str | None:
    """Create the directory ``path`` and check that it is writable; the problem in words, or
    None if it is fine (shared by every command that takes ``--out``)."""
    try:
        path.mkdir(parents=True, exist_ok=True)
        probe = path / f".kv2x-{os.getpid()}-write-check"
        probe.write_bytes(b"")
        probe.unlink()
    except OSError as exc:
        return f"cannot create or write the output directory: {exc.strerror or exc}"
    return None


def out_dir_or_none(command: str, path: str | Path, flag: str = "--out") -> Path | None:
    """The output directory ``path``, created and checked writable, or ``None`` once the
    problem is reported on stderr as one line (``kv2x <command>: error: flag --out='...':
    cannot create or write the output directory: ...``), before any work starts."""
    out = Path(path)
    problem = out_dir_problem(out)
    if problem is not None:
        print(f"kv2x {command}: error: flag {flag}={str(path)!r}: {problem}", file=sys.stderr)
        return None
    return out


def sumo_summary_head(scenario: object, cfg: object, **first: object) -> dict[str, object]:
    """The first keys of a SUMO run's summary: schema, plant, ``first``, scenario, config."""
    return {
        "schema_version": 1,
        "plant": "sumo",
        **first,
        "scenario": json.loads(scenario.model_dump_json()),  # type: ignore[attr-defined]
        "sumo_config": json.loads(cfg.model_dump_json()),  # type: ignore[attr-defined]
    }


def design_block(dsg: object) -> dict[str, object]:
    """``summary['design']``: the operating point actually simulated."""
    return {
        "wavelength_m": round(dsg.wavelength_m, 6),  # type: ignore[attr-defined]
        "speed_mps": round(dsg.speed_mps, 6),  # type: ignore[attr-defined]
        "capacity_veh_h": round(dsg.capacity_veh_h, 3),  # type: ignore[attr-defined]
        "safety_gap_s": round(dsg.safety_gap_s, 6),  # type: ignore[attr-defined]
        "target_gap_s": dsg.target_gap_s,  # type: ignore[attr-defined]
        "max_segment_demand_veh_h": round(dsg.max_segment_demand_veh_h, 3),  # type: ignore[attr-defined]
        "over_capacity": dsg.over_capacity,  # type: ignore[attr-defined]
        "design_method": dsg.method,  # type: ignore[attr-defined]
        # per-segment lambda_p (design.optimise), None when every segment has wavelength_m
        "segment_wavelengths_m": None
        if dsg.uniform_wavelength  # type: ignore[attr-defined]
        else [round(float(x), 6) for x in dsg.wavelengths_m],  # type: ignore[attr-defined]
    }


def missing_extra(module: str, extra: str, what: str) -> str | None:
    """A one-line error when the optional ``module`` (of the ``extra``) is not installed, else
    None: the base install is an onboard unit's, the simulator's pieces come as extras."""
    from importlib.util import find_spec

    if find_spec(module) is not None:
        return None
    return (f"{what} need(s) {module!r}, which is not installed: "
            f"pip install 'kuramoto-v2x[{extra}]'")
