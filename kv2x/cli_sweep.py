"""``kv2x sweep``: demand levels x seeds x controllers, in parallel, resumable, with 95 % CIs,
and each controller's capacity (:mod:`simulator_bridge.runs.capacity`)."""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence
from pathlib import Path

from kv2x.cli_common import missing_extra, out_dir_or_none, scenario_or_none


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Add the ``sweep`` subcommand."""
    p = sub.add_parser(
        "sweep",
        help="demand sweep: demand levels x seeds x controllers (parallel, resumable, 95 %% CI)",
    )
    p.add_argument(
        "--scenario", default="paper", help="a preset ('paper', 'paper-safe') or a scenario file"
    )
    p.add_argument(
        "--demands",
        type=float,
        nargs="+",
        default=[250.0, 500.0, 750.0, 1000.0],
        metavar="VEH_H",
        help="demand levels per entry [veh/h] (default: 250 500 750 1000)",
    )
    p.add_argument(
        "--seeds",
        type=int,
        default=None,
        help="without --seed-set: seeds 1..K (default 5), development seeds "
        "(agent/scenario/seed_sets.py); with --seed-set: the first K of the set (default all)",
    )
    p.add_argument(
        "--seed-set",
        choices=["development", "evaluation"],
        default=None,
        help="run the seeds of a named set (agent/scenario/seed_sets.py): development 0-99, "
        "evaluation 101-120 (held out: the lead's final run, never while developing)",
    )
    p.add_argument(
        "--controllers",
        nargs="+",
        default=None,
        help="controllers to run (default: all of simulator_bridge.runs.simulate.CONTROLLERS)",
    )
    p.add_argument(
        "--jobs", type=int, default=None,
        help="worker processes of a pool or cluster started here (default: all cores)",
    )
    p.add_argument(
        "--executor", choices=["local", "dask", "ray"], default="local",
        help="where the runs execute: local process pool (default), Dask distributed (extra "
        "kuramoto-v2x[dask]) or Ray (extra kuramoto-v2x[ray])",
    )
    p.add_argument(
        "--address", default=None, metavar="ADDRESS",
        help="with --executor dask: a running scheduler tcp://HOST:PORT (default: a local "
        "cluster on 127.0.0.1, closed at the end); with ray: a Ray cluster address",
    )
    p.add_argument(
        "--plan-cache",
        default=None,
        help="directory of cached baseline signal plans, one per demand level (default "
        "$KV2X_PLAN_CACHE_DIR, else ~/.cache/kv2x/signal_plans)",
    )
    p.add_argument("--out", default="out/sweep", help="output directory (resumes if it exists)")
    p.set_defaults(func=_cmd_sweep)


def _cmd_sweep(args: argparse.Namespace) -> int:
    if why := missing_extra("tqdm", "sim", "the sweep's progress bar"):
        print(f"kv2x sweep: {why}", file=sys.stderr)
        return 2
    from tqdm import tqdm

    from simulator_bridge.runs.executors import ExecutorError
    from simulator_bridge.runs.simulate import CONTROLLERS
    from simulator_bridge.runs.sweep import pending, run_sweep, tasks

    problem = _flag_problem(args, CONTROLLERS)
    seeds: list[int] = []
    if problem is None:
        seeds, problem = _seeds(args)
    if problem:
        print(f"kv2x sweep: {problem}", file=sys.stderr)
        return 2
    controllers = args.controllers or list(CONTROLLERS)
    scenario = scenario_or_none("sweep", args.scenario)
    if scenario is None:
        return 2
    out = out_dir_or_none("sweep", args.out)
    if out is None:
        return 2
    all_tasks = tasks(args.scenario, args.demands, seeds, controllers)
    todo = pending(all_tasks, out)
    where = args.executor + (f" at {args.address}" if args.address else "")
    print(
        f"sweep {scenario.name}: {len(all_tasks)} runs, {len(all_tasks) - len(todo)} done, "
        f"{len(todo)} to run (executor {where}), seeds {seeds[0]}-{seeds[-1]}"
    )
    try:
        with tqdm(total=len(todo), unit="run", disable=not todo) as bar:
            rows = run_sweep(
                all_tasks, out, jobs=args.jobs, executor=args.executor, address=args.address,
                progress=bar.update, plan_progress=bar.write, plan_cache_dir=args.plan_cache,
            )
    except ExecutorError as err:
        print(f"kv2x sweep: {err}", file=sys.stderr)
        return 2
    _write_reductions(rows, out, scenario.name)
    _write_capacity(rows, out, scenario.name, seeds)
    return 0


def _seeds(args: argparse.Namespace) -> tuple[list[int], str | None]:
    """The sweep's seeds from ``--seeds``/``--seed-set``, or the problem (one line)."""
    from agent.scenario.seed_sets import SEED_SETS

    if args.seed_set is None:
        return list(range(1, (args.seeds or 5) + 1)), None
    try:
        return SEED_SETS[args.seed_set].take(args.seeds), None
    except ValueError as err:
        return [], f"--seed-set {args.seed_set}: {err}"


def _write_reductions(rows: list[dict[str, object]], out: Path, name: str) -> None:
    """The tidy CSV, the reductions against the best baseline per level, and their figure."""
    from simulator_bridge.runs.sweep import plot_reductions, reduction_table, write_csv

    csv_path = write_csv(rows, out / "sweep_runs.csv")
    table = reduction_table(rows)
    (out / "sweep_reductions.json").write_text(json.dumps(table, indent=2) + "\n")
    fig = plot_reductions(table, out / "sweep_reduction.png", f"{name}: Kuramoto")
    for e in table:
        if "fuel" in e:
            f, d = e["fuel"], e["delay"]
            print(
                f"{e['rate_veh_h']:>7g} veh/h vs {e['best_baseline']:<9} fuel "
                f"{100 * f['mean']:+6.1f} % +/- {100 * (f['ci95'] or 0):4.1f}   delay "
                f"{100 * d['mean']:+6.1f} % +/- {100 * (d['ci95'] or 0):4.1f}   "
                f"(n = {f['n']}, Kuramoto min gap {e['kuramoto_min_conflict_gap_s']} s)"
            )
        else:
            print(f"{e['rate_veh_h']:>7g} veh/h: {e.get('note')}")
    print(f"table {csv_path}, reductions {out / 'sweep_reductions.json'}, figure {fig}")


def _write_capacity(rows: list[dict[str, object]], out: Path, name: str, seeds: list[int]) -> None:
    """``sweep_capacity.json``/``.md``/``.png``: each controller's levels and capacity, and
    Kuramoto against the best human baseline where that baseline is undersaturated."""
    from agent.scenario.seed_sets import seed_set_of
    from simulator_bridge.report.capacity_markdown import capacity_markdown
    from simulator_bridge.report.plots import plot_capacity
    from simulator_bridge.runs.capacity import capacity_report

    if not rows:
        print("no runs: no capacity table")
        return
    report = {"scenario": name, "seeds": seeds, "seed_set": seed_set_of(seeds),
              **capacity_report(rows)}
    (out / "sweep_capacity.json").write_text(json.dumps(report, indent=2) + "\n")
    title = f"{name} ({report['seed_set']} seeds {seeds[0]}-{seeds[-1]})"
    (out / "sweep_capacity.md").write_text(capacity_markdown(report, title))
    fig = plot_capacity(report, out / "sweep_capacity.png", title)
    for c, blk in report["controllers"].items():
        cap = blk["capacity_veh_h"]
        cap_s = "below the reference" if cap is None else (
            f">= {cap:g}" if blk["capacity_lower_bound"] else f"{cap:g}")
        print(f"capacity {c:<9} {cap_s} veh/h per entry")
    below = {c: v["below_at_every_checked_level"]
             for c, v in report["versus_best_human"]["controllers"].items()}
    print(f"below the best human baseline where it is undersaturated: {below}; "
          f"safety totals {report['safety_totals']}")
    print(f"capacity {out / 'sweep_capacity.json'}, {out / 'sweep_capacity.md'}, figure {fig}")


def _flag_problem(args: argparse.Namespace, known: Sequence[str]) -> str | None:
    """What is wrong with the sweep's flags (one line), or None."""
    if args.seeds is not None and args.seeds < 2:
        return f"--seeds must be >= 2 for a CI, got {args.seeds}"
    if args.jobs is not None and args.jobs < 1:
        return f"--jobs must be >= 1, got {args.jobs}"
    if args.address is not None and args.executor == "local":
        return (f"--address {args.address!r} is not applied with --executor local "
                "(give --executor dask or ray)")
    if args.address is not None and args.jobs is not None:
        return (f"--jobs {args.jobs} is not applied with --address (the cluster at "
                f"{args.address!r} has its own workers)")
    bad = [d for d in args.demands if not 0 < d <= 10000]
    if bad:
        return f"--demands must be in (0, 10000] veh/h, got {bad}"
    unknown = [c for c in (args.controllers or []) if c not in known]
    if unknown:
        return f"unknown controller(s) {unknown}; known: {', '.join(known)}"
    return None
