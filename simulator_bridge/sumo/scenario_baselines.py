"""The signal baselines of a SUMO scenario, SUMO's own drivers in all
(:func:`simulator_bridge.sumo.scenario_run.run_scenario`):

* ``own``: the scenario's programs as its author wrote them; not run (and said so) when a
  program is for a human player (:func:`simulator_bridge.sumo.scenario_tls.manual_programs`).
* ``actuated``: SUMO's actuated control on the scenario's phase structure
  (:func:`~simulator_bridge.sumo.scenario_tls.write_actuated`). This run records the routes
  SUMO gave every vehicle (``--vehroute-output``), the demand the retiming is computed from.
* ``retimed``: SUMO's ``tlsCycleAdaptation.py`` at those routes' flows and ``tlsCoordinator.py``
  offsets (:func:`~simulator_bridge.sumo.scenario_tls.retime`); a signal the tool leaves out
  (no flow through it) runs the fixed fallback
  (:func:`~simulator_bridge.sumo.scenario_tls.write_fixed`).

The best baseline is the run with the least mean delay per kilometre
(:func:`simulator_bridge.evaluation.compare.best_baseline`, as ``kv2x simulate`` names it).
"""

from __future__ import annotations

from pathlib import Path

from simulator_bridge.evaluation.compare import best_baseline
from simulator_bridge.sumo.scenario_run import run_scenario
from simulator_bridge.sumo.scenario_tls import (
    Program,
    active_programs,
    manual_programs,
    retime,
    scenario_programs,
    write_actuated,
    write_fixed,
)
from simulator_bridge.sumo.sumocfg import SumoScenario

#: The baselines, in the order they run.
BASELINES = ("own", "actuated", "retimed")


def run_baselines(
    sc: SumoScenario, out_dir: Path, *, home: str | None = None,
) -> tuple[dict[str, dict[str, object]], dict[str, str], dict[str, object]]:
    """Run every baseline of ``sc`` into ``out_dir/<name>/``: the metrics per run, the reason
    per baseline not run, and what the programs were (signals, manual ones, the retiming)."""
    progs = scenario_programs(sc)
    active = active_programs(progs)
    manual = manual_programs(progs)
    runs: dict[str, dict[str, object]] = {}
    not_run: dict[str, str] = {}
    info: dict[str, object] = {
        "signals": len(active),
        "own_programs": {k: f"{p.program_id} ({p.type}, {p.source.name})"
                         for k, p in sorted(active.items())},
        "manual_programs": manual,
    }
    if manual:
        not_run["own"] = (
            f"own programs: not a baseline (manual): {len(manual)} of {len(active)} signals "
            f"run a program with a phase of 1000 s or more ({', '.join(manual[:6])}"
            f"{', ...' if len(manual) > 6 else ''})"
        )
    else:
        runs["own"] = run_scenario(sc, [], out_dir / "own", home=home)
    act_dir = out_dir / "actuated"
    runs["actuated"] = expand_demand(sc, act_dir, home, progs)
    ret_dir = out_dir / "retimed"
    (ret_dir / "inputs").mkdir(parents=True, exist_ok=True)
    fixed = write_fixed(progs, ret_dir / "inputs" / "fixed.add.xml")
    files, ret_info = retime(sc, act_dir / "vehroutes.xml", ret_dir / "inputs", home)
    retimed_ids = ret_info["tls_retimed"]
    assert isinstance(retimed_ids, list)
    left = sorted(set(active) - set(retimed_ids))
    ret_info["tls_fixed_fallback"] = left
    info["retimed"] = ret_info
    runs["retimed"] = run_scenario(sc, [fixed, *files], ret_dir, home=home)
    return runs, not_run, info


def expand_demand(
    sc: SumoScenario, act_dir: Path, home: str | None, progs: list[Program] | None = None,
) -> dict[str, object]:
    """The actuated baseline's run into ``act_dir`` (its metrics); it records every vehicle's
    route (``vehroutes.xml``) beside its trip information."""
    progs = scenario_programs(sc) if progs is None else progs
    act_file = write_actuated(progs, act_dir / "inputs" / "actuated.add.xml")
    return run_scenario(sc, [act_file], act_dir, home=home, vehroutes=True)


def best_of(runs: dict[str, dict[str, object]]) -> str | None:
    """The baseline with the least mean delay per kilometre (None if none ran)."""
    return best_baseline({k: v for k, v in runs.items() if k in BASELINES})


__all__ = ["BASELINES", "best_of", "expand_demand", "run_baselines"]
