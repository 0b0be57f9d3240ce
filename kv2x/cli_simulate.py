"""``kv2x simulate``: a scenario in-process (Kuramoto and both baselines), results on disk."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Add the ``simulate`` subcommand."""
    p = sub.add_parser(
        "simulate",
        help="run a scenario in-process (default: the paper; kuramoto, baseline, actuated)",
    )
    p.add_argument("--scenario", default="paper", help="'paper' or a .toml/.json scenario file")
    p.add_argument(
        "--controller",
        choices=["kuramoto", "baseline", "actuated", "both", "all"],
        default="all",
        help="all (default): kuramoto, baseline, actuated; both: kuramoto, baseline",
    )
    p.add_argument(
        "--plan-cache",
        default=None,
        help="directory of cached baseline signal plans (default ~/.cache/kv2x/signal_plans)",
    )
    p.add_argument("--seed", type=int, default=None, help="demand seed (overrides the scenario)")
    p.add_argument("--seeds", type=int, default=1, help="run this many seeds (seed, seed+1, ...)")
    p.add_argument("--out", default="out", help="output directory")
    p.add_argument("--no-plots", action="store_true", help="skip the PNG plots")
    p.set_defaults(func=_cmd_simulate)
    t = sub.add_parser(
        "tune-baseline",
        help="compute (or show the cached) fixed-time baseline plan: Webster + tuned offsets",
    )
    t.add_argument("--scenario", default="paper", help="'paper' or a .toml/.json scenario file")
    t.add_argument("--plan-cache", default=None, help="plan cache directory")
    t.add_argument("--out", default=None, help="also write the plan to this JSON file")
    t.set_defaults(func=_cmd_tune)


def _cmd_tune(args: argparse.Namespace) -> int:
    from infrastructure.design import DesignError
    from infrastructure.scenario import ScenarioError, load_scenario
    from simulator_bridge.tune_baseline import baseline_signal_plan, plan_key

    try:
        scenario = load_scenario(args.scenario)
        plan = baseline_signal_plan(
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
    from core.design import DesignError
    from core.scenario import ScenarioError, load_scenario
    from simulator_bridge.report import reductions, write_trajectories_csv
    from simulator_bridge.simulate import run, summarize

    if args.seeds < 1:
        print(f"kv2x simulate: --seeds must be >= 1, got {args.seeds}", file=sys.stderr)
        return 2
    try:
        scenario = load_scenario(args.scenario)
    except ScenarioError as err:
        print(f"kv2x simulate: {err}", file=sys.stderr)
        return 2
    if args.seed is not None:
        if args.seed < 0:
            print(f"kv2x simulate: --seed must be >= 0, got {args.seed}", file=sys.stderr)
            return 2
        scenario = scenario.model_copy(
            update={"demand": scenario.demand.model_copy(update={"seed": args.seed})}
        )
    controllers = {
        "both": ["kuramoto", "baseline"],
        "all": ["kuramoto", "baseline", "actuated"],
    }.get(args.controller, [args.controller])
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    results = {}
    runs: dict[str, object] = {}
    try:
        for c in controllers:
            res = run(
                scenario,  # type: ignore[arg-type]
                c,
                progress=_progress(c),  # type: ignore[arg-type]
                plan_cache_dir=args.plan_cache,
            )
            if sys.stderr.isatty():
                sys.stderr.write("\n")
            results[c] = res
            runs[c] = summarize(res)
            write_trajectories_csv(out / f"trajectories_{c}.csv.gz", res.trajectories)
    except (DesignError, ValueError) as err:
        print(f"kv2x simulate: {err}", file=sys.stderr)
        return 2
    summary: dict[str, object] = {
        "schema_version": 1,
        "scenario": json.loads(scenario.model_dump_json()),
        "runs": runs,
    }
    if "kuramoto" in controllers and "baseline" in controllers:
        summary["reduction"] = reductions(runs)  # type: ignore[arg-type]
    if args.seeds > 1:
        summary["seeds"] = _seed_spread(scenario, controllers, args.seeds, runs)
    summary["notes"] = [
        "Fuel from a Willans-type optimal-line model of a 1.2 l gasoline engine "
        "(simulator_bridge/fuel.py); the paper's own fuel map is not public.",
        "Baselines: original Gipps (1981) drivers (the paper used Aimsun's modified Gipps) "
        "at the speed limit times a per-driver factor N(1, 0.1) clipped to [0.8, 1.2]. "
        "baseline = fixed time, Webster cycle and splits, offsets searched on a calibration "
        "seed (runs.baseline.signal_plan); actuated = gap-out/max-out lights "
        "(runs.actuated.signal_plan). Both are checked against SUMO on the same plan and "
        "demand (`kv2x sumo run --controller all --compare`).",
        "The paper does not give v_d, S, K or the vehicle; ours are in the scenario. At "
        "v_d = 10 m/s and 750 veh/h per entry the Kuramoto vehicles rarely wait, so the delay "
        "reduction is larger than the paper's, and the fuel reduction depends on the fuel map.",
    ]
    (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    plots = []
    if not args.no_plots:
        from simulator_bridge.report import write_plots

        plots = write_plots(results, out)
    from simulator_bridge.report import write_report_md

    write_report_md(summary, out, plots)
    _print_table(runs, summary.get("reduction"))
    print(f"results in {out}/ (summary.json, report.md, trajectories, plots)")
    return 0


def _seed_spread(
    scenario: object, controllers: list[str], n: int, first: dict[str, object]
) -> dict[str, object]:
    """Mean and spread over seeds ``seed .. seed + n - 1``; ``first`` holds the base seed's runs."""
    import numpy as np

    from simulator_bridge.simulate import run, summarize

    base_seed = scenario.demand.seed  # type: ignore[attr-defined]
    out: dict[str, object] = {"seeds": list(range(base_seed, base_seed + n))}
    for c in controllers:
        vals: dict[str, list[float]] = {
            "fuel_g_mean": [],
            "delay_s_per_km_mean": [],
            "collisions": [],
        }
        for k in range(n):
            if k == 0:
                s = first[c]
                assert isinstance(s, dict)
            else:
                sc = scenario.model_copy(  # type: ignore[attr-defined]
                    update={"demand": scenario.demand.model_copy(update={"seed": base_seed + k})}  # type: ignore[attr-defined]
                )
                s = summarize(run(sc, c, record=False))
            for key in vals:
                v = s.get(key)
                vals[key].append(float(v) if v is not None else float("nan"))  # type: ignore[arg-type]
        out[c] = {
            key: {"mean": float(np.nanmean(v)), "std": float(np.nanstd(v)), "values": v}
            for key, v in vals.items()
        }
    return out


def _print_table(runs: dict[str, object], reduction: object) -> None:
    keys = [
        ("vehicles_counted", "vehicles counted"),
        ("fuel_g_mean", "fuel [g] mean"),
        ("delay_s_per_km_mean", "delay [s/km] mean"),
        ("travel_time_s_mean", "travel time [s]"),
        ("collisions", "collisions"),
        ("headway_violations", "headway violations"),
        ("conflicts", "conflicts"),
        ("min_conflict_gap_s", "min conflict gap [s]"),
        ("wall_s", "wall [s]"),
    ]
    names = list(runs)
    print(f"{'':<22}" + "".join(f"{n:>14}" for n in names))
    for key, label in keys:
        row = []
        for n in names:
            r = runs[n]
            assert isinstance(r, dict)
            row.append(f"{str(r.get(key)):>14}")
        print(f"{label:<22}" + "".join(row))
    if isinstance(reduction, dict) and reduction:
        print(
            "reduction (1 - kuramoto/baseline): "
            + ", ".join(f"{k} {100 * v:.1f}%" for k, v in reduction.items())
            + "   (paper: fuel 48%, delay 57%)"
        )
