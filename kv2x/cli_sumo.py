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
            help="'paper', 'paper-safe' or a .toml/.json file (default: paper; with --net: "
            "paper-safe; mixed: the lambda = 100 m file)",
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
        "(with --net or --sumocfg: baseline, kuramoto, aim); aim: FCFS reservation of the boxes "
        "(Dresner & Stone; no mixed traffic); kuramoto-slots: the half-wave slot scheduler "
        "(grid only)",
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
    r.add_argument(
        "--fallback-slots", action=argparse.BooleanOptionalAction, default=None,
        help="with --net or --sumocfg, kuramoto: vehicles held at a stop line (fallback "
        "movements, phased ones off their slot) take half-wave slots of the clock; "
        "--no-fallback-slots: the worst-case yield rule alone (default: off)",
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
    if name is None:  # a SUMO network is designed safe unless asked otherwise
        from kv2x.cli_design_net import NET_SCENARIO

        name = NET_SCENARIO if getattr(args, "net", None) is not None else "paper"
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
    from kv2x.cli_sumocfg import given_demand, run_sumocfg, sumocfg_flag_problem

    if args.sumocfg is not None or given_demand(args):  # before the grid path's imports
        return run_sumocfg(args, _home(args))
    from agent.design.network_design import DesignError
    from kv2x.cli_sumo_flags import unapplied_flags
    from kv2x.cli_sumo_report import COMPARE_TOLERANCE, grid_run_summary, print_run_outcome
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
    summary = grid_run_summary(
        scenario, cfg, runs, results, controllers, compare=args.compare
    )
    out.mkdir(parents=True, exist_ok=True)
    (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    plots = [] if args.no_plots else write_plots(results, out)
    write_report_md(summary, out, plots)
    failed = print_run_outcome(summary, runs)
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


def _run_mixed(args: argparse.Namespace, scenario: object, cfg: object) -> int:
    """The penetration sweep: ``summary.json`` with ``runs.mixed_<P>`` and ``penetration.png``."""
    from agent.design.network_design import DesignError
    from kv2x.cli_sumo_report import print_table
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
    print_table(runs, [
        "vehicles_counted", "delay_s_per_km_mean", "fuel_g_mean", "collisions", "teleports",
        "conflicts", "agent_human_conflicts", "wall_s",
    ])
    for cls in ("agents", "humans"):
        for k in ("delay_s_per_km_mean", "fuel_g_mean"):
            vals = [r[cls].get(k) for r in runs.values()]  # type: ignore[attr-defined]
            print(f"{cls + ' ' + k[:10]:<22}" + "".join(f"{str(v):>14}" for v in vals))
    print(f"results in {out}/summary.json, plot {png}")
    return 0


