"""``kv2x sumo export|run``: the scenario in Eclipse SUMO (netconvert network, Krauss drivers).

``kv2x sumo run --controller baseline|kuramoto|both`` writes what ``kv2x simulate`` writes, from
SUMO's trajectories (:mod:`simulator_bridge.report.markdown`, :mod:`simulator_bridge.report.plots`):
``summary.json`` (the same keys, ``runs`` with extra SUMO keys, ``reduction`` for ``both``),
``trajectories_<controller>.csv.gz``, the PNG plots (unless ``--no-plots``) and ``report.md``.

``kv2x sumo run --controller mixed --penetration 0,0.25,0.5,0.75,1`` sweeps the share of Kuramoto
agents among SUMO drivers under SPaT-driven lights (:mod:`simulator_bridge.sumo.mixed`); its
scenario defaults to :data:`simulator_bridge.sumo.mixed_config.MIXED_SCENARIO_FILE`
(lambda = 100 m).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING

from kv2x.cli_common import out_dir_or_none, reported, scenario_or_none, sumo_summary_head

if TYPE_CHECKING:
    from simulator_bridge.runs.simulate import RunResult


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Add the ``sumo`` subcommand with ``export`` and ``run``."""
    p = sub.add_parser("sumo", help="export the scenario to SUMO and run it there")
    ssub = p.add_subparsers(dest="sumo_command", required=True, metavar="SUMO_COMMAND")

    def common(q: argparse.ArgumentParser) -> None:
        q.add_argument(
            "--scenario",
            default=None,
            help="'paper' or a .toml/.json file (default: paper; mixed: the lambda = 100 m file)",
        )
        q.add_argument("--seed", type=int, default=None, help="demand seed (overrides scenario)")
        q.add_argument("--out", default="out/sumo", help="output directory")
        q.add_argument("--sumo-home", default=None, help="SUMO_HOME (default: eclipse-sumo's)")
        q.add_argument("--sigma", type=float, default=None, help="Krauss sigma (default 0.5)")
        q.add_argument("--tau", type=float, default=None, help="Krauss tau [s] (default 2/3)")
        q.add_argument("--sumo-seed", type=int, default=None, help="SUMO random seed")
        q.add_argument(
            "--duration", type=float, default=None, help="demand duration [s] (overrides)"
        )

    e = ssub.add_parser("export", help="write nodes/edges/connections, net, routes, tls, config")
    common(e)
    e.set_defaults(func=_cmd_export)
    r = ssub.add_parser("run", help="run SUMO under a controller; write summary.json")
    common(r)
    r.add_argument(
        "--controller",
        choices=["baseline", "actuated", "kuramoto", "kuramoto-slots", "aim", "both", "all",
                 "mixed"],
        default="baseline",
        help="both: baseline + kuramoto; all: baseline, actuated, kuramoto, kuramoto-slots, aim "
        "(with --net: baseline, kuramoto, aim); aim: FCFS reservation of the boxes (Dresner & "
        "Stone); kuramoto-slots: the half-wave slot scheduler (grid only)",
    )
    r.add_argument(
        "--penetration",
        default=None,
        help="mixed: share(s) of Kuramoto agents, comma-separated (default 0,0.25,0.5,0.75,1)",
    )
    r.add_argument("--agent-seed", type=int, default=0, help="mixed: seed of the agent draw")
    r.add_argument(
        "--pacemaker-weight",
        type=float,
        default=None,
        help="mixed: weight of the roadside pacemaker in the mean field (0: agents only)",
    )
    r.add_argument("--amber", type=float, default=None, help="mixed: amber duration [s]")
    r.add_argument("--backend", choices=["libsumo", "traci"], default="libsumo")
    r.add_argument("--no-plots", action="store_true", help="skip the PNG plots")
    r.add_argument(
        "--compare", action="store_true", help="also run the bundled simulation and compare"
    )
    r.add_argument(
        "--net", default=None, metavar="FILE.net.xml",
        help="run on a SUMO network designed as kv2x design --net does (controller kuramoto, "
        "baseline, aim, both or all)",
    )
    r.add_argument(
        "--rate-veh-h", type=float, default=None,
        help="with --net: arrivals per entry edge [veh/h] (default: the scenario's)",
    )
    r.add_argument(
        "--lanes", choices=["single", "rightmost"], default="single",
        help="with --net: as kv2x design --lanes",
    )
    from kv2x.cli_sumo_flags import parser_defaults
    from kv2x.cli_sumocfg import add_sumocfg_args

    add_sumocfg_args(r)
    r.set_defaults(func=_cmd_run, run_flag_defaults=parser_defaults(r))


def _load(args: argparse.Namespace, cmd: str) -> tuple[object, object] | None:
    from simulator_bridge.sumo.config import SumoExportConfig

    name = args.scenario
    if name is None and getattr(args, "controller", None) == "mixed":
        from simulator_bridge.sumo.mixed_config import MIXED_SCENARIO_FILE

        name = str(MIXED_SCENARIO_FILE)
    name = "paper" if name is None else name
    scenario = scenario_or_none(f"sumo {cmd}", name)
    if scenario is None:
        return None
    dem_update: dict[str, object] = {}
    if args.seed is not None:
        if args.seed < 0:
            print(f"kv2x sumo {cmd}: --seed must be >= 0, got {args.seed}", file=sys.stderr)
            return None
        dem_update["seed"] = args.seed
    if args.duration is not None:
        if args.duration <= 0:
            print(f"kv2x sumo {cmd}: --duration must be > 0 s, got {args.duration}",
                  file=sys.stderr)
            return None
        dem_update["duration_s"] = args.duration
    if dem_update:
        scenario = scenario.model_copy(
            update={"demand": scenario.demand.model_copy(update=dem_update)}
        )
    upd: dict[str, object] = {}
    for name, key in (("sigma", "sigma"), ("tau", "tau_s"), ("sumo_seed", "seed")):
        val = getattr(args, name)
        if val is not None:
            upd[key] = val
    try:
        cfg = SumoExportConfig.model_validate(upd)
    except ValueError as err:
        print(f"kv2x sumo {cmd}: {err}", file=sys.stderr)
        return None
    return scenario, cfg


def _home(args: argparse.Namespace) -> str | None:
    """--sumo-home, else a SUMO_HOME with binaries (libsumo sets one without), else None."""
    if args.sumo_home:
        return str(args.sumo_home)
    env = os.environ.get("SUMO_HOME")
    if env and (Path(env) / "bin").is_dir():
        return env
    return None


def _cmd_export(args: argparse.Namespace) -> int:
    from agent.design.network_design import DesignError
    from simulator_bridge.sumo.export import export_scenario
    from simulator_bridge.sumo.tools import SumoError

    loaded = _load(args, "export")
    if loaded is None:
        return 2
    scenario, cfg = loaded
    exp = reported(
        "sumo export", (SumoError, DesignError), export_scenario, scenario,  # type: ignore[arg-type]
        args.out, cfg=cfg, sumo_home_dir=_home(args),  # type: ignore[arg-type]
    )
    if exp is None:
        return 2
    rep = exp.report
    geo = rep["geometry_vs_model"]
    fin = rep["final"]
    assert isinstance(geo, dict) and isinstance(fin, dict)
    print(f"net      {exp.net_file}")
    print(f"routes   {exp.routes_file} ({rep['vehicles']} vehicles)")
    print(f"programs {exp.tls_file}")
    print(f"config   {exp.config_file}")
    print(
        f"lengths  geometry vs model: segments max {geo['max_segment_diff_m']} m, "
        f"box paths max {geo['max_movement_diff_m']} m; after forcing: "
        f"{fin['max_segment_diff_m']} m / {fin['max_movement_diff_m']} m (see {exp.report_file})"
    )
    return 0


def _cmd_run(args: argparse.Namespace) -> int:
    from kv2x.cli_sumocfg import run_sumocfg, sumocfg_flag_problem

    if args.sumocfg is not None:  # before the grid path's imports (scipy: about 1 s)
        return run_sumocfg(args, _home(args))
    from agent.design.network_design import DesignError
    from kv2x.cli_sumo_flags import unapplied_flags
    from simulator_bridge.report.markdown import write_report_md
    from simulator_bridge.report.plots import write_plots
    from simulator_bridge.sumo.tools import SumoError

    problem = sumocfg_flag_problem(args, args.run_flag_defaults) or unapplied_flags(
        args, args.run_flag_defaults)
    if problem is not None:
        print(f"kv2x sumo run: {problem}", file=sys.stderr)
        return 2
    loaded = _load(args, "run")
    if loaded is None:
        return 2
    scenario, cfg = loaded
    if args.net is not None:
        from kv2x.cli_sumo_net import run_net

        return run_net(args, scenario, _home(args))  # type: ignore[arg-type]
    from simulator_bridge.sumo.net_checks import grid_demand_problem

    empty = grid_demand_problem(scenario)  # type: ignore[arg-type]
    if empty is not None:
        print(f"kv2x sumo run: {empty}", file=sys.stderr)
        return 2
    if args.controller == "mixed":
        return _run_mixed(args, scenario, cfg)
    controllers = RUN_SETS.get(args.controller, [args.controller])
    out = out_dir_or_none("sumo run", args.out)
    if out is None:
        return 2
    done = reported(
        "sumo run", (SumoError, DesignError), _run_on_sumo, args, scenario, cfg, controllers, out
    )
    if done is None:
        return 2
    runs, results = done
    from agent.scenario.seed_sets import seed_sets_block

    summary: dict[str, object] = {
        **sumo_summary_head(scenario, cfg),
        "seed_sets": seed_sets_block(
            [scenario.demand.seed],  # type: ignore[attr-defined]
            scenario.baseline.calibration_seed,  # type: ignore[attr-defined]
        ),
        "runs": runs,
    }
    _add_comparison(summary, runs, results, controllers)
    if args.compare:
        summary["bundled"] = _bundled_runs(scenario, controllers)
        summary["compare"] = compare_delays(runs, summary["bundled"])  # type: ignore[arg-type]
    summary["notes"] = list(SUMO_RUN_NOTES)
    out.mkdir(parents=True, exist_ok=True)
    (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    plots = [] if args.no_plots else write_plots(results, out)
    write_report_md(summary, out, plots)
    failed = _print_run_outcome(summary, runs)
    print(f"results in {out}/ (summary.json, report.md, trajectories, {len(plots)} plots)")
    if failed:
        print(
            f"kv2x sumo run: bundled and SUMO mean delay differ by more than "
            f"{COMPARE_TOLERANCE:.0%} for {', '.join(failed)}",
            file=sys.stderr,
        )
        return 3
    return 0


#: ``--controller both|all`` on the grid: the controllers run.
RUN_SETS = {
    "both": ["baseline", "kuramoto"],
    "all": ["baseline", "actuated", "kuramoto", "kuramoto-slots", "aim"],
}

SUMO_RUN_NOTES = (
    "SUMO Krauss drivers (sigma, tau in sumo_config; per-vehicle speedFactor = the bundled "
    "drivers' factor) under the exported programs: baseline = the bundled baseline's plan "
    "(cycle, greens, offsets), actuated = SUMO's actuated tlLogic with the bundled "
    "parameters; lengths forced to the model's.",
    "fuel_g_mean: our fuel model on SUMO's per-step speed/acceleration (+ idle fuel during "
    "insertion delay); sumo_fuel_g_mean: SUMO's HBEFA fuel (emissions device).",
    "collisions: SUMO's own detection (physical overlap, junctions checked); "
    "monitor_collisions/headway_violations/conflicts: our safety monitors on SUMO states.",
    "sumo_ssm: SUMO's SSM device on every vehicle (TTC < 3 s or PET < 2 s logged): the "
    "independent check of our pet_s_min / pet_s_p01 (simulator_bridge/sumo/ssm.py).",
)
"""``summary['notes']`` of ``kv2x sumo run`` on the grid."""

#: The keys of a bundled run that ``--compare`` keeps beside SUMO's.
BUNDLED_KEYS = ("fuel_g_mean", "delay_s_per_km_mean", "travel_time_s_mean", "collisions",
                "conflicts", "vehicles_counted", "wall_s")


def _run_on_sumo(
    args: argparse.Namespace, scenario: object, cfg: object, controllers: list[str], out: Path
) -> tuple[dict[str, object], dict[str, RunResult]]:
    """Run every controller in SUMO; their summaries and results (trajectories written to
    ``out``)."""
    from simulator_bridge.report.markdown import write_trajectories_csv
    from simulator_bridge.sumo.run import run_sumo, summarize_sumo

    runs: dict[str, object] = {}
    results: dict[str, RunResult] = {}
    for c in controllers:
        res = run_sumo(
            scenario,  # type: ignore[arg-type]
            c,
            out,
            cfg=cfg,  # type: ignore[arg-type]
            sumo_home_dir=_home(args),
            backend=args.backend,
            record=True,
        )
        runs[c] = summarize_sumo(res)
        results[c] = res.result
        write_trajectories_csv(out / f"trajectories_{c}.csv.gz", res.result.trajectories)
    return runs, results


def _bundled_runs(scenario: object, controllers: list[str]) -> dict[str, dict[str, object]]:
    """``--compare``: every controller on the bundled plant, its :data:`BUNDLED_KEYS`."""
    from simulator_bridge.runs.simulate import run, summarize

    bundled = {}
    for c in controllers:
        b = summarize(run(scenario, c, record=False))  # type: ignore[arg-type]
        bundled[c] = {k: b.get(k) for k in BUNDLED_KEYS}
    return bundled


def _print_run_outcome(summary: Mapping[str, object], runs: dict[str, object]) -> list[str]:
    """Print the runs' table, the bundled runs, the reduction and the comparisons; the
    controllers whose comparison failed."""
    _print_table(runs, [  # type: ignore[arg-type]
        "vehicles_counted", "fuel_g_mean", "sumo_fuel_g_mean", "delay_s_per_km_mean",
        "travel_time_s_mean", "collisions", "teleports", "pet_s_min", "sumo_ssm.pet_s_min",
        "sumo_ssm.ttc_s_min", "wall_s",
    ])
    if "bundled" in summary:
        for c, b in summary["bundled"].items():  # type: ignore[attr-defined]
            print(f"bundled {c}: " + ", ".join(f"{k}={v}" for k, v in b.items()))
    if "reduction" in summary:
        print(
            "reduction (1 - kuramoto/baseline): "
            + ", ".join(f"{k} {100 * v:.1f}%" for k, v in summary["reduction"].items())  # type: ignore[attr-defined]
        )
    failed = []
    for c, chk in summary.get("compare", {}).items():  # type: ignore[attr-defined]
        verdict = "ok" if chk["within_tolerance"] else "FAILED"
        print(
            f"compare {c}: SUMO delay {chk['sumo_delay_s_per_km']} vs bundled "
            f"{chk['bundled_delay_s_per_km']} s/km, relative difference "
            f"{chk['relative_difference']} (limit {chk['tolerance']}): {verdict}"
        )
        if not chk["within_tolerance"]:
            failed.append(c)
    return failed


#: ``--compare``: a bundled human-driver baseline agrees with SUMO's when their mean delays
#: differ by at most this share of SUMO's.
COMPARE_TOLERANCE = 0.25
#: Controllers whose bundled run is checked against SUMO's (same plan, same demand).
COMPARED_CONTROLLERS = ("baseline", "actuated")


def compare_delays(
    runs: dict[str, dict[str, object]], bundled: dict[str, dict[str, object]]
) -> dict[str, dict[str, object]]:
    """Per checked controller: both mean delays, ``|bundled - sumo| / sumo`` and the verdict."""
    out: dict[str, dict[str, object]] = {}
    for c in COMPARED_CONTROLLERS:
        if c not in runs or c not in bundled:
            continue
        s = runs[c].get("delay_s_per_km_mean")
        b = bundled[c].get("delay_s_per_km_mean")
        if not isinstance(s, (int, float)) or not isinstance(b, (int, float)) or s == 0:
            rel = None
        else:
            rel = round(abs(float(b) - float(s)) / abs(float(s)), 4)
        out[c] = {
            "sumo_delay_s_per_km": s,
            "bundled_delay_s_per_km": b,
            "relative_difference": rel,
            "tolerance": COMPARE_TOLERANCE,
            "within_tolerance": rel is not None and rel <= COMPARE_TOLERANCE,
        }
    return out


def _run_mixed(args: argparse.Namespace, scenario: object, cfg: object) -> int:
    """The penetration sweep: ``summary.json`` with ``runs.mixed_<P>`` and ``penetration.png``."""
    from agent.design.network_design import DesignError
    from simulator_bridge.sumo.mixed_config import (
        DEFAULT_PENETRATIONS,
        MixedConfig,
        parse_penetrations,
    )
    from simulator_bridge.sumo.mixed_sweep import penetration_sweep, plot_penetration
    from simulator_bridge.sumo.tools import SumoError

    try:
        pens = (
            list(DEFAULT_PENETRATIONS)
            if args.penetration is None
            else parse_penetrations(args.penetration)
        )
        upd: dict[str, object] = {"penetration": 0.0, "seed": args.agent_seed}
        if args.pacemaker_weight is not None:
            upd["pacemaker_weight"] = args.pacemaker_weight
        if args.amber is not None:
            upd["amber_s"] = args.amber
        base = MixedConfig.model_validate(upd)
    except ValueError as err:
        print(f"kv2x sumo run: {err}", file=sys.stderr)
        return 2
    out = out_dir_or_none("sumo run", args.out)
    if out is None:
        return 2
    runs = reported(
        "sumo run", (SumoError, DesignError), penetration_sweep,
        scenario,  # type: ignore[arg-type]
        pens,
        out,
        cfg=cfg,  # type: ignore[arg-type]
        base=base,
        sumo_home_dir=_home(args),
        backend=args.backend,
    )
    if runs is None:
        return 2
    summary: dict[str, object] = {
        **sumo_summary_head(scenario, cfg, controller="mixed"),
        "mixed_config": json.loads(base.model_dump_json(exclude={"penetration"})),
        "penetrations": pens,
        "runs": runs,
        "notes": [
            "A share P of the demand (seeded, nested across P) are Kuramoto agents driven by the "
            "batched controller (speedMode 0); the rest are SUMO Krauss drivers obeying lights "
            "set every step from the SPaT windows of the mean phase.",
            "Mean field: the agents' phases plus the roadside pacemaker omega_n t with weight "
            "mixed_config.pacemaker_weight (humans have no phase).",
            "agents/humans: per-class metrics of the counted vehicles; conflicts_by_class and "
            "*_collisions_by_class split the safety pairs by class.",
        ],
    }
    (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    png = plot_penetration(runs, out / "penetration.png")
    _print_table(runs, [
        "vehicles_counted", "delay_s_per_km_mean", "fuel_g_mean", "collisions", "teleports",
        "conflicts", "agent_human_conflicts", "wall_s",
    ])
    for cls in ("agents", "humans"):
        for k in ("delay_s_per_km_mean", "fuel_g_mean"):
            vals = [r[cls].get(k) for r in runs.values()]  # type: ignore[attr-defined]
            print(f"{cls + ' ' + k[:10]:<22}" + "".join(f"{str(v):>14}" for v in vals))
    print(f"results in {out}/summary.json, plot {png}")
    return 0


def _print_table(runs: Mapping[str, Mapping[str, object]], keys: Sequence[str]) -> None:
    """One column per run (its name on top), one row per summary key."""
    print(f"{'':<22}" + "".join(f"{c:>14}" for c in runs))
    def get(r: Mapping[str, object], key: str) -> object:
        cur: object = r
        for part in key.split("."):  # "sumo_ssm.pet_s_min": a key of a nested block
            cur = cur.get(part) if isinstance(cur, Mapping) else None
        return cur

    for k in keys:
        print(f"{k:<22}" + "".join(f"{str(get(r, k)):>14}" for r in runs.values()))


def _add_comparison(
    summary: dict[str, object],
    runs: dict[str, object],
    results: Mapping[str, object],
    controllers: list[str],
) -> None:
    """The comparison keys of ``kv2x simulate``'s summary for SUMO runs: ``design``,
    ``best_baseline``, ``baselines``, ``reduction`` (vs ``baseline``) and
    ``reduction_vs_best``."""
    from kv2x.cli_simulate import _design_block
    from simulator_bridge.evaluation.compare import NOT_BASELINES, best_baseline, reductions_vs
    from simulator_bridge.report.markdown import reductions

    if results:
        summary["design"] = _design_block(next(iter(results.values())).design)  # type: ignore[attr-defined]
    best = best_baseline(runs)  # type: ignore[arg-type]
    summary["best_baseline"] = best
    summary["baselines"] = [c for c in controllers if c not in NOT_BASELINES]
    base = runs.get("baseline")
    if isinstance(base, dict) and isinstance(base.get("signal_plan"), dict):
        from simulator_bridge.baselines.plan_search import plan_summary

        summary["baseline_plan"] = base.get("baseline_plan") or plan_summary(
            base["signal_plan"]
        )
    if "kuramoto" in runs and "baseline" in runs:
        summary["reduction"] = reductions(runs)  # type: ignore[arg-type]
    if "kuramoto" in runs and best is not None:
        summary["reduction_vs_best"] = reductions_vs(runs, best)  # type: ignore[arg-type]
    if "kuramoto" in runs and "aim" in runs:
        summary["reduction_vs_aim"] = reductions_vs(runs, "aim")  # type: ignore[arg-type]
    if "kuramoto-slots" in runs:  # the scheduler against the same references (as simulate)
        slot_refs = {"best": best, "aim": "aim", "kuramoto": "kuramoto"}
        summary["kuramoto_slots_reduction_vs"] = {
            name: reductions_vs(runs, ref, "kuramoto-slots")  # type: ignore[arg-type]
            for name, ref in slot_refs.items() if ref is not None and ref in runs
        }
