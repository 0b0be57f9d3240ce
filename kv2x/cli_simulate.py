"""``kv2x simulate``: a scenario in-process, every controller, results on disk."""

from __future__ import annotations

import argparse
import json
import os
import sys
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any, cast

from kv2x.cli_common import (
    design_block,
    missing_extra,
    out_dir_or_none,
    reported,
    scenario_or_none,
)
from kv2x.cli_simulate_table import print_seed_reductions, print_table

if TYPE_CHECKING:
    from agent.scenario.model import Scenario
    from simulator_bridge.runs.simulate import RunResult


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Add the ``simulate`` subcommand."""
    p = sub.add_parser(
        "simulate",
        help="run a scenario in-process (default: the paper; kuramoto, baseline, actuated, aim)",
    )
    p.add_argument(
        "--scenario",
        default="paper",
        help="a preset ('paper', 'paper-safe') or a .toml/.json scenario file",
    )
    p.add_argument(
        "--controller",
        choices=["kuramoto", "kuramoto-slots", "baseline", "actuated", "aim", "both", "all"],
        default="all",
        help="all (default): kuramoto, kuramoto-slots, baseline, actuated, aim (FCFS "
        "reservations, Dresner & Stone); both: kuramoto, baseline",
    )
    p.add_argument(
        "--plan-cache",
        default=None,
        help="directory of cached baseline signal plans (default $KV2X_PLAN_CACHE_DIR, else "
             "~/.cache/kv2x/signal_plans)",
    )
    p.add_argument("--seed", type=int, default=None, help="demand seed (overrides the scenario)")
    p.add_argument(
        "--seeds",
        type=int,
        default=None,
        help="run this many seeds (seed, seed+1, ...): mean and 95 %% t-interval in the summary "
        "(default 1; with --seed-set: the whole set, or its first N)",
    )
    p.add_argument(
        "--seed-set",
        choices=["development", "calibration", "evaluation"],
        default=None,
        help="run the seeds of a named set (agent/scenario/seed_sets.py): development 0-99, "
        "calibration "
        "1000 and up, evaluation 101-120 (held out, the reported results)",
    )
    p.add_argument("--out", default="out", help="output directory")
    p.add_argument(
        "--jobs",
        type=int,
        default=None,
        help="controller/seed runs in parallel processes (default: the number of cores)",
    )
    p.add_argument("--no-plots", action="store_true", help="skip the PNG plots")
    p.add_argument(
        "--no-hbefa", action="store_true",
        help="skip the HBEFA4 fuel of the trajectories (SUMO's emissionsDrivingCycle)",
    )
    p.set_defaults(func=_cmd_simulate)
    t = sub.add_parser(
        "tune-baseline",
        help=(
            "compute (or show the cached) fixed-time baseline plan: discharge test, Webster at "
            "the measured flow, cycle/split/offset search"
        ),
    )
    t.add_argument("--scenario", default="paper", help="'paper' or a .toml/.json scenario file")
    t.add_argument("--plan-cache", default=None, help="plan cache directory")
    t.add_argument("--out", default=None, help="also write the plan to this JSON file")
    t.set_defaults(func=_cmd_tune)


def _cmd_tune(args: argparse.Namespace) -> int:
    from agent.design.network_design import DesignError
    from agent.scenario.model import ScenarioError, load_scenario
    from simulator_bridge.runs.simulate import scenario_baseline_plan
    from simulator_bridge.runs.tune_baseline import plan_key

    try:
        scenario = load_scenario(args.scenario)
        plan = scenario_baseline_plan(
            scenario, args.plan_cache, progress=lambda m: print(m, file=sys.stderr)
        )
    except (ScenarioError, DesignError, ValueError) as err:
        print(f"kv2x tune-baseline: {err}", file=sys.stderr)
        return 2
    text = json.dumps(plan.as_dict(), indent=2)
    if args.out:
        Path(args.out).write_text(plan.model_dump_json(indent=2) + "\n", encoding="utf-8")
    print(text)
    print(f"plan key {plan_key(scenario)}", file=sys.stderr)
    return 0


def _progress(label: str) -> object:
    if not sys.stderr.isatty():
        return None

    def cb(t: float, t_end: float) -> None:
        frac = min(1.0, t / t_end)
        bar = "#" * int(30 * frac)
        sys.stderr.write(f"\r{label:<9} [{bar:<30}] {t:6.0f}/{t_end:.0f} s")
        sys.stderr.flush()

    return cb


def _cmd_simulate(args: argparse.Namespace) -> int:
    from simulator_bridge.runs.collector import collector_paused, freeze_at_exit

    freeze_at_exit()  # the shutdown's collections skip what start-up made
    with collector_paused():  # the modules of a run, imported without collections
        from agent.controller.factory import kuramoto_refusal
        from agent.design.network_design import DesignError
        from simulator_bridge.runs.simulate import CONTROLLERS

    if args.seeds is not None and args.seeds < 1:
        print(f"kv2x simulate: --seeds must be >= 1, got {args.seeds}", file=sys.stderr)
        return 2
    if not args.no_plots and (why := missing_extra("matplotlib", "sim", "the plots")):
        print(f"kv2x simulate: {why}, or pass --no-plots", file=sys.stderr)
        return 2
    scenario = scenario_or_none("simulate", args.scenario)
    if scenario is None:
        return 2
    scenario = _seeded(args, scenario)
    if scenario is None:
        return 2
    jobs = args.jobs if args.jobs is not None else (os.cpu_count() or 1)
    if jobs < 1:
        print(f"kv2x simulate: --jobs must be >= 1, got {jobs}", file=sys.stderr)
        return 2
    controllers = {
        "both": ["kuramoto", "baseline"],
        "all": list(CONTROLLERS),
    }.get(args.controller, [args.controller])
    if "kuramoto" in controllers and (why := kuramoto_refusal(scenario)):
        print(f"kv2x simulate: {why}", file=sys.stderr)  # before any run starts
        return 2
    out = out_dir_or_none("simulate", args.out)
    if out is None:
        return 2
    done = reported(
        "simulate", (DesignError, ValueError), _run_controllers, scenario, controllers, args,
        jobs, out,
    )
    if done is None:
        return 2
    results, runs = done
    summary = _summary(scenario, controllers, results, runs, args, jobs)
    (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    plots = []
    if not args.no_plots:
        from simulator_bridge.report.plots import write_plots

        plots = write_plots(results, out)
    from simulator_bridge.report.markdown import write_report_md

    write_report_md(summary, out, plots)
    slots = summary.get("kuramoto_slots_reduction_vs")
    print_table(runs, summary.get("reduction_vs_best"),
                 cast("str | None", summary["best_baseline"]),
                 slots.get("best") if isinstance(slots, dict) else None)
    print_seed_reductions(summary.get("seeds"))
    print(f"results in {out}/ (summary.json, report.md, trajectories, plots)")
    return 0


def _seeded(args: argparse.Namespace, scenario: Scenario) -> Scenario | None:
    """The scenario with the seed of ``--seed`` or the first of ``--seed-set`` (``args.seed``
    and ``args.seeds`` set from the set, ``args.seeds`` 1 if not given); None after printing
    the error of a bad combination or value."""
    from agent.scenario.seed_sets import SEED_SETS

    if args.seed_set is not None:
        if args.seed is not None:
            print("kv2x simulate: give --seed or --seed-set, not both", file=sys.stderr)
            return None
        try:
            set_seeds = SEED_SETS[args.seed_set].take(args.seeds)
        except ValueError as err:
            print(f"kv2x simulate: --seed-set {args.seed_set}: {err}", file=sys.stderr)
            return None
        args.seed, args.seeds = set_seeds[0], len(set_seeds)
    if args.seeds is None:
        args.seeds = 1
    if args.seed is not None:
        if args.seed < 0:
            print(f"kv2x simulate: --seed must be >= 0, got {args.seed}", file=sys.stderr)
            return None
        scenario = scenario.model_copy(
            update={"demand": scenario.demand.model_copy(update={"seed": args.seed})}
        )
    return scenario


def _run_controllers(
    scenario: Scenario, controllers: list[str], args: argparse.Namespace, jobs: int, out: Path
) -> tuple[dict[str, RunResult], dict[str, object]]:
    """Run every controller on the base seed (in parallel with ``jobs`` > 1); their results
    and summaries (with HBEFA unless ``--no-hbefa``); each run's trajectories written to
    ``out``."""
    from simulator_bridge.report.markdown import write_trajectories_csv
    from simulator_bridge.runs.simulate import run, summarize

    results = {}
    runs: dict[str, object] = {}
    if jobs > 1 and len(controllers) > 1:
        from simulator_bridge.report.plots import warm_font_cache

        done = run_parallel(
            [(scenario, c, True, args.plan_cache) for c in controllers], jobs,
            then=None if args.no_plots else warm_font_cache,
        )
        for c, res in zip(controllers, done, strict=True):
            sys.stderr.write(f"  {c}: done in {res.wall_s:.1f} s\n")
    else:
        done = []
        for c in controllers:
            done.append(run(
                scenario,
                c,
                progress=_progress(c),  # type: ignore[arg-type]
                plan_cache_dir=args.plan_cache,
            ))
            if sys.stderr.isatty():
                sys.stderr.write("\n")
    for c, res in zip(controllers, done, strict=True):
        results[c] = res
        runs[c] = summarize(res)
        write_trajectories_csv(out / f"trajectories_{c}.csv.gz", res.trajectories)
    if not args.no_hbefa:
        _add_hbefa(results, runs)
    return results, runs


def _summary(
    scenario: Scenario, controllers: list[str], results: dict[str, RunResult],
    runs: dict[str, object], args: argparse.Namespace, jobs: int,
) -> dict[str, object]:
    """``summary.json``: the scenario, the design, the runs, the best baseline, the
    reductions, the spread over seeds (``--seeds`` > 1) and the notes."""
    from agent.scenario.seed_sets import seed_sets_block
    from simulator_bridge.evaluation.compare import (
        NOT_BASELINES,
        best_baseline,
        summary_reductions,
    )

    dsg = next(iter(results.values())).design
    best = best_baseline(runs)  # type: ignore[arg-type]
    summary: dict[str, object] = {
        "schema_version": 1,
        "scenario": json.loads(scenario.model_dump_json()),
        "design": design_block(dsg),
        "runs": runs,
        "best_baseline": best,
        "baselines": [c for c in controllers if c not in NOT_BASELINES],
        "seed_sets": seed_sets_block(
            list(range(scenario.demand.seed, scenario.demand.seed + args.seeds)),
            scenario.baseline.calibration_seed,
        ),
    }
    if isinstance(runs.get("baseline"), dict) and "baseline_plan" in runs["baseline"]:  # type: ignore[operator]
        summary["baseline_plan"] = runs["baseline"]["baseline_plan"]  # type: ignore[index]
    summary.update(summary_reductions(runs, best))  # type: ignore[arg-type]
    if args.seeds > 1:
        summary["seeds"] = _seed_spread(
            scenario, controllers, args.seeds, runs, jobs, hbefa=not args.no_hbefa
        )
    from kv2x.cli_simulate_notes import summary_notes

    summary["notes"] = summary_notes(scenario.speed_limit_mps)
    return summary


#: per-seed metrics of every run in ``summary['seeds']``
SEED_METRICS = (
    "fuel_g_mean",
    "fuel_g_mean_raw",
    "exit_speed_mps_mean",
    "vehicles_unfinished",
    "delay_s_per_km_mean",
    "entry_delay_s_mean",
    "vehicles_finished",
    "stops_mean",
    "collisions",
    "conflicts",
    "headway_violations",
    "min_conflict_gap_s",
    "pet_s_p01",
    "pet_share_lt_1s",
)


def _run_cell(cell: tuple[object, str, bool, str | None]) -> object:
    from simulator_bridge.runs.simulate import run

    sc, c, record, cache = cell
    return run(sc, c, record=record, plan_cache_dir=cache)  # type: ignore[arg-type]


#: The order in which the pool starts the runs, longest first: ``aim`` (about 1.2-1.4x the wall
#: time of ``kuramoto`` on the paper scenario with warm kernels: 11.1-13.4 s against 7.9-9.8 s,
#: main c09cc8b), then the Kuramoto runs, then the signal baselines. Longest
#: first keeps the last run from finishing alone; and the first two runs need different kernels
#: (``aim`` no tracker kernels, ``kuramoto`` the tracker's), so on a first run (nothing cached)
#: the two workers compile the same kernels at the same time only for the plant and monitors.
START_ORDER = ("aim", "kuramoto", "kuramoto-slots", "actuated", "baseline")


def run_parallel(
    cells: Sequence[tuple[object, str, bool, str | None]], jobs: int,
    *, then: Callable[[], None] | None = None, warm: bool = True,
) -> list[Any]:
    """Run ``(scenario, controller, record, plan_cache)`` cells in up to ``jobs`` processes,
    started in :data:`START_ORDER` (stable; other controllers last), results in input order
    (each run is independent and deterministic given its seed). ``then`` (picklable, no
    result) runs in the first worker left without a cell, before the pool closes. ``warm``:
    first compile here the kernels of the runs that start together
    (:mod:`simulator_bridge.runs.warm`), so the workers do not each compile them."""
    from concurrent.futures import ProcessPoolExecutor

    from simulator_bridge.runs.warm import runs_to_warm, warm_kernels

    rank = {c: k for k, c in enumerate(START_ORDER)}
    order = sorted(range(len(cells)), key=lambda i: rank.get(cells[i][1], len(rank)))
    for k in runs_to_warm([cells[i][1] for i in order], jobs) if warm else []:
        sc, c, record, _cache = cells[order[k]]
        warm_kernels(sc, c, record=record)  # type: ignore[arg-type]
    with ProcessPoolExecutor(max_workers=min(jobs, len(cells))) as pool:
        runs = pool.map(_run_cell, [cells[i] for i in order])
        after = pool.submit(then) if then is not None else None  # queued behind every cell
        started = list(runs)
        if after is not None:
            after.result()
    out: list[Any] = [None] * len(cells)
    for i, res in zip(order, started, strict=True):
        out[i] = res
    return out


def _add_hbefa(results: dict[str, RunResult], runs: dict[str, object]) -> None:
    """``runs.<c>.hbefa`` (:func:`simulator_bridge.sumo.hbefa.hbefa_block`) of every run, the
    runs' cycles driven side by side; without SUMO a ``skipped`` entry says why."""
    from concurrent.futures import ThreadPoolExecutor

    from simulator_bridge.sumo.hbefa import hbefa_block
    from simulator_bridge.sumo.tools import SumoError

    def one(res: RunResult) -> dict[str, object]:
        try:
            return hbefa_block(res)
        except SumoError as err:
            return {"skipped": str(err)}

    with ThreadPoolExecutor(max_workers=len(results) or 1) as pool:
        blocks = list(pool.map(one, results.values()))
    for c, blk in zip(results, blocks, strict=True):
        runs[c]["hbefa"] = blk  # type: ignore[index]
        if "skipped" in blk:
            sys.stderr.write(f"  {c}: HBEFA fuel skipped: {blk['skipped']}\n")


def _seed_spread(
    scenario: object, controllers: list[str], n: int, first: dict[str, object], jobs: int = 1,
    *, hbefa: bool = False,
) -> dict[str, object]:
    """Mean and 95 % t-interval over seeds ``seed .. seed + n - 1`` of every run's metrics and
    of the paired per-seed reductions against the best baseline (lowest mean delay over the
    seeds); ``first`` holds the base seed's runs. With ``hbefa`` the HBEFA fuel too (the runs
    then keep their trajectories)."""
    import numpy as np

    from simulator_bridge.evaluation.compare import best_baseline, ci_block, reduction
    from simulator_bridge.runs.simulate import run, summarize

    base_seed = scenario.demand.seed  # type: ignore[attr-defined]
    seeds = list(range(base_seed, base_seed + n))
    per_seed: list[dict[str, object]] = [first]
    cells = []
    for k in range(1, n):
        sc = scenario.model_copy(  # type: ignore[attr-defined]
            update={"demand": scenario.demand.model_copy(update={"seed": seeds[k]})}  # type: ignore[attr-defined]
        )
        cells += [(sc, c, hbefa, None) for c in controllers]
    if jobs > 1:  # this process has the base seed's kernels: its runs ran here or were warmed
        results = run_parallel(cells, jobs, warm=False)
    else:
        results = [run(sc, c, record=rec) for sc, c, rec, _cache in cells]
    it = iter(results)
    for _k in range(1, n):
        group = {c: next(it) for c in controllers}
        per_seed.append({c: summarize(res) for c, res in group.items()})
        if hbefa:
            _add_hbefa(group, per_seed[-1])
    metrics = (*SEED_METRICS, "hbefa.fuel_g_mean") if hbefa else SEED_METRICS

    def series(c: str, key: str) -> list[float]:
        vals = []
        for runs in per_seed:
            v: object = runs[c]
            for part in key.split("."):  # "hbefa.fuel_g_mean": a key of a nested block
                v = v.get(part) if isinstance(v, dict) else None
            vals.append(float(cast(float, v)) if isinstance(v, int | float) else float("nan"))
        return vals

    out: dict[str, object] = {"seeds": seeds}
    for c in controllers:
        out[c] = {key: ci_block(series(c, key)) for key in metrics}
    means = {
        c: {"delay_s_per_km_mean": float(np.nanmean(series(c, "delay_s_per_km_mean")))}
        for c in controllers
    }
    best = best_baseline(means)
    if "kuramoto" in controllers and best is not None:
        out["best_baseline"] = best
        red: dict[str, object] = {}
        pairs = [("fuel", "fuel_g_mean"), ("fuel_raw", "fuel_g_mean_raw"),
                 ("delay", "delay_s_per_km_mean")]
        for name, key in pairs + ([("hbefa_fuel", "hbefa.fuel_g_mean")] if hbefa else []):
            vals = [
                reduction(k, b)
                for k, b in zip(series("kuramoto", key), series(best, key), strict=True)
            ]
            red[name] = ci_block([v if v is not None else float("nan") for v in vals])
        out["reduction_vs_best"] = red
    return out
