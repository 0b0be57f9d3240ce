"""`kv2x simulate` on grids the MILP designs (issue 14), on a short horizon."""

from __future__ import annotations

import json
import tomllib
from pathlib import Path

import numpy as np

from agent.controller.kuramoto import CoordinationParams
from agent.design.network_design import design
from agent.scenario.model import Scenario, scenario_from_mapping
from kv2x.cli import main
from simulator_bridge.runs.simulate import run, summarize

SCENARIOS = Path(__file__).resolve().parents[3] / "simulator_bridge" / "scenarios"
SHORT = {
    "demand": {"rate_veh_h": 500, "duration_s": 45},
    "sim": {"drain_s": 60},
    "metrics": {"first_vehicle": 1, "last_vehicle": 25},
}


def short(name: str) -> dict[str, object]:
    data = tomllib.loads((SCENARIOS / name).read_text(encoding="utf-8"))
    return {**data, **SHORT}


def test_cli_simulate_grid_120m_is_safe(tmp_path: Path) -> None:
    scen = tmp_path / "f.json"
    scen.write_text(json.dumps(short("grid-120m.toml")))
    out = tmp_path / "out"
    argv = ["simulate", "--scenario", str(scen), "--controller", "kuramoto", "--out", str(out)]
    assert main([*argv, "--no-plots"]) == 0
    summary = json.loads((out / "summary.json").read_text())
    r = summary["runs"]["kuramoto"]
    assert (r["collisions"], r["conflicts"], r["headway_violations"]) == (0, 0, 0)
    assert r["vehicles_counted"] == 25 and r["counted_unfinished"] == 0
    assert summary["design"]["design_method"] == "milp"
    assert summary["design"]["segment_wavelengths_m"] is None  # one wavelength suffices


def test_irregular_grid_runs_per_segment_wavelengths_safely() -> None:
    sc: Scenario = scenario_from_mapping(short("grid-irregular.toml"))
    dsg = design(sc)
    assert CoordinationParams.from_design(dsg, sc.sim.dt_s).segment_wavelengths_m is not None
    res = run(sc, "kuramoto", record=False)
    # vehicles finished routes through the segments with their own wavelength
    own = np.flatnonzero(dsg.wavelengths_m != dsg.wavelength_m)
    done = res.demand.routes[np.isfinite(res.exit_s)]
    assert own.size >= 2 and int(np.isin(done, own).any(axis=1).sum()) >= 5
    s = summarize(res)
    assert (s["collisions"], s["conflicts"], s["headway_violations"]) == (0, 0, 0)
    assert s["counted_unfinished"] == 0
    assert s["coherence_mean_after_transient"] > 0.9
    assert s["min_conflict_gap_s"] is not None and s["min_conflict_gap_s"] > 0
    # the shipped scenario admits through the route slot reservation, per-segment wavelengths
    # and all (every vehicle entered through it)
    sr = s["slot_reservation"]
    assert isinstance(sr, dict) and sr["admitted"] == res.demand.n
