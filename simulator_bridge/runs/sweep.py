"""Demand sweep: demand levels x seeds x controllers, in parallel, resumable, one tidy table.

Each task is one simulation (:func:`simulator_bridge.runs.simulate.run` without trajectories), run
on the executor the caller chooses (:mod:`simulator_bridge.runs.executors`: the local process pool,
Dask or Ray; the rows do not depend on it). This process writes its result to
``<out>/runs/<scenario>_<rate>_<seed>_<controller>.json`` as soon as it finishes, and a rerun
skips every task whose file exists, so an interrupted sweep resumes.
:func:`tidy_rows` flattens the files into one row per run (CSV), :func:`reduction_table`
pairs each Kuramoto run with the best baseline of its demand level (lowest mean delay over the
seeds) on the same seed and gives the mean and 95 % t-interval of the reductions per level.
A demand level the designed operating point cannot serve (``DesignError``) is recorded as
``status = "infeasible"`` with the reason, not dropped.

The fixed-time baseline is re-timed for each demand level: its plan is keyed by
:func:`simulator_bridge.runs.tune_baseline.plan_key`, which hashes the demand (rate, duration,
turn share; not the seed), so every level has its own plan, tuned on the calibration seeds at
that level's demand (or read from the cache or the shipped plans). :func:`level_plans` tunes or
reads them once per level in the calling process before the runs are dispatched (workers would
otherwise tune the same plan side by side), and each baseline task carries its plan; the row
names it (``signal_plan_key``, ``signal_plan_cycle_s``, ``signal_plan_oversaturated``).
:mod:`simulator_bridge.runs.capacity` turns the rows into each controller's capacity.
"""

from __future__ import annotations

import csv
import json
import math
import os
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from agent.scenario.model import Scenario
    from simulator_bridge.baselines.signal_plan import SignalPlan

from simulator_bridge.evaluation.compare import METRICS, best_baseline, ci_block, reduction

#: Scalar run metrics copied into the tidy table.
ROW_METRICS = (
    "vehicles_counted",
    "vehicles_in_window",
    "counted_unfinished",
    "fuel_g_mean",
    "fuel_g_mean_raw",
    "exit_speed_mps_mean",
    "delay_s_per_km_mean",
    "delay_reference_speed_mps",
    "travel_time_s_mean",
    "entry_wait_s_mean",
    "stops_mean",
    "stopped_time_s_mean",
    "collisions",
    "headway_violations",
    "conflicts",
    "min_conflict_gap_s",
    "pet_s_min",
    "pet_s_p01",
    "pet_share_lt_1s",
    "slot_misses",
    "vehicles_total",
    "vehicles_finished",
    "entry_delay_s_mean",
    "entry_queue_max_veh",
    "wall_s",
)


@dataclass(frozen=True)
class Task:
    """One simulation of the sweep."""

    scenario: str  # preset name or file path (load_scenario)
    rate_veh_h: float
    seed: int
    controller: str

    @property
    def key(self) -> str:
        """File stem of the task's result."""
        name = (
            Path(self.scenario).stem
            if self.scenario.endswith((".toml", ".json"))
            else (self.scenario)
        )
        return f"{name}_{self.rate_veh_h:g}_{self.seed}_{self.controller}"


def tasks(
    scenario: str, rates: Iterable[float], seeds: Iterable[int], controllers: Iterable[str]
) -> list[Task]:
    """Every combination, in (rate, seed, controller) order."""
    return [Task(scenario, float(r), int(s), c) for r in rates for s in seeds for c in controllers]


def task_scenario(task: Task) -> Scenario:
    """The scenario a task runs: its scenario with the task's demand rate and seed."""
    from agent.scenario.model import load_scenario

    base = load_scenario(task.scenario)
    return base.model_copy(
        update={
            "demand": base.demand.model_copy(
                update={"rate_veh_h": task.rate_veh_h, "seed": task.seed}
            )
        }
    )


def run_task(task: Task, out_dir: str) -> dict[str, Any]:
    """Simulate one task and write its JSON row (in this process)."""
    row = compute_row(task, task_scenario(task))
    write_row(task, row, Path(out_dir))
    return row


def compute_row(task: Task, sc: Scenario, plan: SignalPlan | None = None) -> dict[str, Any]:
    """The result row of one task on its scenario ``sc`` (:func:`task_scenario`); no I/O, so
    any executor's worker can run it (the entry point of every executor's tasks). ``plan``:
    the fixed-time baseline's plan of the task's level (:func:`level_plans`); None: the run
    finds it itself (:func:`simulator_bridge.runs.simulate.scenario_baseline_plan`)."""
    from agent.design.network_design import DesignError, design
    from agent.scenario.model import scenario_sha256
    from simulator_bridge.baselines.signal_plan import WebsterError
    from simulator_bridge.runs.simulate import run, summarize
    from simulator_bridge.runs.tune_baseline import check_evaluation_seed

    row: dict[str, Any] = {
        "scenario": sc.name,
        "scenario_sha256": scenario_sha256(sc),
        "rate_veh_h": task.rate_veh_h,
        "seed": task.seed,
        "controller": task.controller,
    }
    try:
        dsg = design(sc)
        row.update(
            status="ok",
            wavelength_m=dsg.wavelength_m,
            design_speed_mps=dsg.speed_mps,
            safety_gap_s=dsg.safety_gap_s,
            design_over_capacity=dsg.over_capacity,
        )
        if plan is not None and task.controller == "baseline" and sc.baseline.plan == "webster":
            check_evaluation_seed(sc)  # as run() does when it finds the plan itself
        summ = summarize(run(sc, task.controller, record=False,
                             plan=plan if task.controller == "baseline" else None))
        row.update({k: summ.get(k) for k in ROW_METRICS})
        bp = summ.get("baseline_plan")
        if task.controller == "baseline" and isinstance(bp, dict):
            sp = summ.get("signal_plan")
            row.update(
                signal_plan_key=sp.get("plan_key") if isinstance(sp, dict) else None,
                signal_plan_cycle_s=bp.get("cycle_s"),
                signal_plan_oversaturated=bp.get("oversaturated"),
            )
    except DesignError as err:
        row.update(status="infeasible", reason=str(err).splitlines()[0][:300])
    except WebsterError as err:
        # Oversaturated for fixed-time lights (flow ratios sum to Y >= 1): no Webster plan
        # exists, so this controller has no run at this demand (recorded, not a crash).
        row.update(status="infeasible", reason=f"{task.controller}: {err}"[:300])
    return row


def write_row(task: Task, row: dict[str, Any], out_dir: Path) -> Path:
    """Write ``row`` as ``<out_dir>/runs/<task.key>.json`` through a temporary file."""
    path = Path(out_dir) / "runs" / f"{task.key}.json"
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(row) + "\n")
    tmp.replace(path)  # atomic: a killed sweep never leaves a half-written result
    return path


def pending(all_tasks: Sequence[Task], out_dir: Path) -> list[Task]:
    """Tasks without a result yet, or whose result was computed for another scenario content
    (``scenario_sha256`` of the row differs: the scenario file or preset changed since; such a
    stale row is recomputed, never reused). A change of the code itself is not detected: after
    one, sweep into a fresh ``--out``."""
    from agent.scenario.model import scenario_sha256

    hashes: dict[tuple[str, float, int], str] = {}
    todo = []
    for t in all_tasks:
        path = out_dir / "runs" / f"{t.key}.json"
        if not path.is_file():
            todo.append(t)
            continue
        k = (t.scenario, t.rate_veh_h, t.seed)
        if k not in hashes:
            hashes[k] = scenario_sha256(task_scenario(t))
        try:
            row = json.loads(path.read_text())
        except (OSError, ValueError):
            todo.append(t)
            continue
        if not isinstance(row, dict) or row.get("scenario_sha256") != hashes[k]:
            todo.append(t)
    return todo


def run_sweep(
    all_tasks: Sequence[Task],
    out_dir: Path,
    *,
    jobs: int | None = None,
    executor: str = "local",
    address: str | None = None,
    progress: Callable[[int], Any] | None = None,
    plan_progress: Callable[[str], Any] | None = None,
    plan_cache_dir: str | Path | None = None,
) -> list[dict[str, Any]]:
    """Run the pending tasks on ``executor`` (:func:`simulator_bridge.runs.executors.open_executor`:
    ``local`` with ``jobs`` processes, default all cores; ``dask`` or ``ray``, at ``address``
    or started here) and return every row, in task order whatever the executor.

    The workers compute rows (:func:`compute_row`, scenarios and the baseline's plan of each
    level, :func:`level_plans`, sent with the task); this process writes each row as soon as its
    task finishes, so an interrupted sweep resumes from them. ``plan_progress`` hears the
    plan tuning's steps; ``plan_cache_dir``: where plans are cached (default
    :func:`~simulator_bridge.runs.tune_baseline.default_plan_cache_dir`)."""
    from simulator_bridge.runs.executors import open_executor

    todo = pending(all_tasks, out_dir)
    if todo:
        scenarios: dict[tuple[str, float, int], Scenario] = {}
        for t in todo:
            k = (t.scenario, t.rate_veh_h, t.seed)
            if k not in scenarios:
                scenarios[k] = task_scenario(t)
        plans = level_plans(todo, plan_progress, plan_cache_dir)
        calls = [
            (t, scenarios[(t.scenario, t.rate_veh_h, t.seed)],
             plans.get((t.scenario, t.rate_veh_h)) if t.controller == "baseline" else None)
            for t in todo
        ]
        if executor == "local" and address is None:
            _warm_first(calls, jobs or os.cpu_count() or 1)
        with open_executor(executor, jobs=jobs, address=address) as run_all:
            for (t, *_), row in run_all(compute_row, calls):
                write_row(t, row, out_dir)
                if progress is not None:
                    progress(1)
    return load_rows(all_tasks, out_dir)


def _warm_first(calls: Sequence[tuple[Task, Scenario, SignalPlan | None]], jobs: int) -> None:
    """Compile here the kernels of the runs the local pool starts together
    (:mod:`simulator_bridge.runs.warm`: its forked workers inherit them); a run whose design or
    plan fails is not warmed (its task records why)."""
    from agent.design.network_design import DesignError
    from simulator_bridge.baselines.signal_plan import WebsterError
    from simulator_bridge.runs.warm import runs_to_warm, warm_kernels

    for k in runs_to_warm([t.controller for t, _sc, _plan in calls], jobs):
        task, sc, _plan = calls[k]
        try:
            warm_kernels(sc, task.controller, record=False)
        except (DesignError, WebsterError):
            continue


def level_plans(
    todo: Sequence[Task],
    progress: Callable[[str], Any] | None = None,
    plan_cache_dir: str | Path | None = None,
) -> dict[tuple[str, float], SignalPlan]:
    """The fixed-time baseline's plan of each (scenario, level) of the baseline tasks in
    ``todo``, read or tuned here once (module note); a level without a plan (the design refuses
    its demand, or Webster has none) is left out, and its tasks record why."""
    from agent.design.network_design import DesignError
    from simulator_bridge.baselines.signal_plan import WebsterError
    from simulator_bridge.runs.simulate import scenario_baseline_plan

    plans: dict[tuple[str, float], SignalPlan] = {}
    seen: set[tuple[str, float]] = set()
    for t in todo:
        k = (t.scenario, t.rate_veh_h)
        if t.controller != "baseline" or k in seen:
            continue
        seen.add(k)
        try:
            plans[k] = scenario_baseline_plan(
                task_scenario(t), plan_cache_dir, progress=_tagged(progress, t)
            )
        except (DesignError, WebsterError):
            continue
    return plans


def _tagged(
    progress: Callable[[str], Any] | None, task: Task
) -> Callable[[str], None] | None:
    """``progress`` with each message prefixed by the task's level."""
    if progress is None:
        return None
    say = progress

    def tagged(msg: str) -> None:
        say(f"{task.rate_veh_h:g} veh/h plan: {msg}")

    return tagged


def load_rows(all_tasks: Sequence[Task], out_dir: Path) -> list[dict[str, Any]]:
    """The result rows of the tasks that have one."""
    rows = []
    for t in all_tasks:
        p = out_dir / "runs" / f"{t.key}.json"
        if p.is_file():
            rows.append(json.loads(p.read_text()))
    return rows


def write_csv(rows: Sequence[dict[str, Any]], path: Path) -> Path:
    """One tidy CSV: a row per run, the union of the rows' columns."""
    cols: list[str] = []
    for r in rows:
        cols += [k for k in r if k not in cols]
    with path.open("w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=cols)
        w.writeheader()
        for r in rows:
            w.writerow({k: r.get(k) for k in cols})
    return path


def reduction_table(rows: Sequence[dict[str, Any]]) -> list[dict[str, Any]]:
    """Per demand level: the best baseline and the paired per-seed fuel/delay reductions of
    Kuramoto against it, mean and 95 % CI (t over seeds)."""
    ok = [r for r in rows if r.get("status") == "ok"]
    out = []
    for rate in sorted({r["rate_veh_h"] for r in rows}):
        at = [r for r in ok if r["rate_veh_h"] == rate]
        by_c: dict[str, dict[int, dict[str, Any]]] = {}
        for r in at:
            by_c.setdefault(r["controller"], {})[r["seed"]] = r
        means = {}
        for c, per in by_c.items():
            d = [
                float(r["delay_s_per_km_mean"])
                for r in per.values()
                if r.get("delay_s_per_km_mean") is not None
            ]
            if d:
                means[c] = {"delay_s_per_km_mean": sum(d) / len(d)}
        best = best_baseline(means)
        entry: dict[str, Any] = {"rate_veh_h": rate, "best_baseline": best}
        if best is None or "kuramoto" not in by_c:
            infeasible = [r for r in rows if r["rate_veh_h"] == rate and r.get("status") != "ok"]
            entry["note"] = infeasible[0].get("reason") if infeasible else "no runs"
            out.append(entry)
            continue
        seeds = sorted(set(by_c["kuramoto"]) & set(by_c[best]))
        entry["seeds"] = seeds
        for name, key in METRICS.items():
            vals = []
            for s in seeds:
                red = reduction(by_c["kuramoto"][s].get(key), by_c[best][s].get(key))
                vals.append(math.nan if red is None else red)
            entry[name] = ci_block(vals)
        gaps = [by_c["kuramoto"][s].get("min_conflict_gap_s") for s in seeds]
        entry["kuramoto_min_conflict_gap_s"] = min((g for g in gaps if g is not None), default=None)
        out.append(entry)
    return out


def plot_reductions(table: Sequence[dict[str, Any]], path: Path, title: str) -> Path | None:
    """Fuel and delay reduction [%] against demand with 95 % CI error bars."""
    pts = [e for e in table if "fuel" in e]
    if not pts:
        return None
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.4, 4.0))
    for name, colour in (("fuel", "tab:green"), ("delay", "tab:blue")):
        x = [e["rate_veh_h"] for e in pts]
        y = [100 * (e[name]["mean"] if e[name]["mean"] is not None else math.nan) for e in pts]
        err = [100 * (e[name]["ci95"] or 0.0) for e in pts]
        ax.errorbar(x, y, yerr=err, marker="o", capsize=4, color=colour, label=f"{name} reduction")
    for e in pts:
        ax.annotate(
            str(e["best_baseline"]),
            (e["rate_veh_h"], 0),
            textcoords="offset points",
            xytext=(0, -12),
            ha="center",
            fontsize=7,
            color="grey",
        )
    ax.axhline(0.0, color="black", lw=0.8)
    ax.set_xlabel("demand per entry [veh/h]")
    ax.set_ylabel("1 - kuramoto / best baseline [%]")
    ax.set_title(title + " (mean, 95 % CI over seeds)", fontsize=9)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path
