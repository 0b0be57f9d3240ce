"""`kv2x sweep`: tasks, resumability, tidy rows and the paired CI table."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest

from kv2x.cli import main
from simulator_bridge.runs import sweep
from simulator_bridge.runs.sweep import Task, pending, reduction_table, tasks


def _row(rate: float, seed: int, c: str, fuel: float, delay: float) -> dict[str, object]:
    return {
        "scenario": "s",
        "rate_veh_h": rate,
        "seed": seed,
        "controller": c,
        "status": "ok",
        "fuel_g_mean": fuel,
        "delay_s_per_km_mean": delay,
        "min_conflict_gap_s": 0.4,
    }


def test_tasks_cover_the_grid() -> None:
    ts = tasks("paper", [250, 500], range(1, 4), ["kuramoto", "baseline"])
    assert len(ts) == 12
    assert ts[0] == Task("paper", 250.0, 1, "kuramoto")
    assert len({t.key for t in ts}) == 12


def test_reduction_table_pairs_seeds_against_best_baseline() -> None:
    rows = []
    for seed, k in ((1, 9.0), (2, 10.0), (3, 11.0)):
        rows.append(_row(500, seed, "kuramoto", k, 10.0))
        rows.append(_row(500, seed, "baseline", 20.0, 80.0))
        rows.append(_row(500, seed, "actuated", 20.0, 40.0))
    rows.append({"rate_veh_h": 1000, "seed": 1, "controller": "kuramoto",
                 "status": "infeasible", "reason": "no operating point"})
    table = reduction_table(rows)
    assert table[0]["best_baseline"] == "actuated"
    fuel = table[0]["fuel"]
    # reductions 0.55, 0.50, 0.45: mean 0.5, s = 0.05, half = t_{0.975,2} 0.05 / sqrt 3.
    assert fuel["mean"] == pytest.approx(0.5)
    assert fuel["ci95"] == pytest.approx(4.302653 * 0.05 / math.sqrt(3), abs=1e-4)
    assert table[0]["delay"]["mean"] == pytest.approx(0.75)
    assert table[1]["note"] == "no operating point"


def test_sweep_runs_resumes_and_writes(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    scen = tmp_path / "tiny.json"
    scen.write_text(
        json.dumps(
            {
                "name": "tiny",
                "demand": {"duration_s": 20},
                "sim": {"drain_s": 120},  # every vehicle finishes under the Webster plan too
                "metrics": {"first_vehicle": 1, "last_vehicle": 20},
            }
        )
    )
    out = tmp_path / "out"
    argv = ["sweep", "--scenario", str(scen), "--demands", "300", "--seeds", "2", "--jobs", "1",
            "--controllers", "kuramoto", "baseline", "--out", str(out)]
    assert main(argv) == 0
    assert len(list((out / "runs").glob("*.json"))) == 4
    assert pending(tasks(str(scen), [300], [1, 2], ["kuramoto", "baseline"]), out) == []
    csv_lines = (out / "sweep_runs.csv").read_text().splitlines()
    assert len(csv_lines) == 5 and "delay_s_per_km_mean" in csv_lines[0]
    assert (out / "sweep_reduction.png").stat().st_size > 1000
    red = json.loads((out / "sweep_reductions.json").read_text())
    assert red[0]["fuel"]["n"] == 2

    def boom(*a: object, **k: object) -> None:
        raise AssertionError("a finished run was recomputed")

    monkeypatch.setattr(sweep, "compute_row", boom)
    assert main(argv) == 0


def test_sweep_bad_arguments(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["sweep", "--seeds", "1"]) == 2
    assert "--seeds" in capsys.readouterr().err
    assert main(["sweep", "--controllers", "nope"]) == 2
    assert "nope" in capsys.readouterr().err
    assert main(["sweep", "--demands", "-5"]) == 2


@pytest.mark.slow
def test_oversaturated_fixed_time_baseline_gets_a_flagged_plan_and_runs(tmp_path: Path) -> None:
    """At a demand where the flow ratios at the drivers' measured saturation flow sum to Y >= 1
    the fixed-time baseline still gets a plan (the longest cycle of the search range, flagged
    oversaturated) and the sweep records its run (issue 21; formerly "no Webster plan")."""
    from agent.scenario.model import scenario_from_mapping
    from simulator_bridge.runs.simulate import scenario_baseline_plan

    data = {
        "name": "short-oversaturated",
        "demand": {"rate_veh_h": 1200, "duration_s": 120, "seed": 1},
        "sim": {"drain_s": 120},
        "metrics": {"first_vehicle": 1, "last_vehicle": 80},
        "baseline": {"offset_sweeps": 1, "calibration_seed_count": 1},
    }
    scen = tmp_path / "over.json"
    scen.write_text(json.dumps(data))
    plan = scenario_baseline_plan(scenario_from_mapping(data), tmp_path / "plans")
    assert plan.details["oversaturated"] is True and "OVERSATURATED" in plan.method
    assert plan.cycle_s == 150.0
    row = sweep.run_task(Task(str(scen), 1200.0, 1, "baseline"), str(tmp_path))
    assert row["status"] == "ok" and row["delay_s_per_km_mean"] is not None


def test_a_changed_scenario_makes_its_finished_runs_stale(tmp_path: Path) -> None:
    """A finished row is reused only for the same scenario content (its ``scenario_sha256``):
    after an edit of the scenario file, every task of it is pending again."""
    scen = tmp_path / "s.json"
    scen.write_text(json.dumps({"name": "s", "demand": {"duration_s": 20}}))
    ts = tasks(str(scen), [300], [1], ["kuramoto", "baseline"])
    out = tmp_path / "out"
    runs = out / "runs"
    runs.mkdir(parents=True)
    from agent.scenario.model import scenario_sha256

    for t in ts:
        row = {**_row(300, 1, t.controller, 1.0, 1.0),
               "scenario_sha256": scenario_sha256(sweep.task_scenario(t))}
        (runs / f"{t.key}.json").write_text(json.dumps(row))
    assert pending(ts, out) == []
    (runs / f"{ts[1].key}.json").write_text(json.dumps(_row(300, 1, "baseline", 1.0, 1.0)))
    assert pending(ts, out) == [ts[1]]  # a row without the hash (an older sweep) is stale
    scen.write_text(json.dumps({"name": "s", "demand": {"duration_s": 30}}))
    assert pending(ts, out) == ts
