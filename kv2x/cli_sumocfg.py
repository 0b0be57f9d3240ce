"""``kv2x sumo run --sumocfg FILE [--begin S] [--end S] --controller C``
(``baseline|kuramoto|aim|both|all``): a SUMO scenario as given (its network, routes, trips or
flows, vehicle types and additional files; :mod:`simulator_bridge.sumo.sumocfg`).

``kv2x sumo run --net NET --routes R[,R...] [--additional A[,A...]] [--begin S] --end S`` (or
``--additional`` alone when its files carry the demand, flows for example) is the same run on
those files: the configuration is written as ``OUT/given.sumocfg`` and read back as a
``--sumocfg`` is, so the demand is the files' (their departures, routes and vehicle types), not
one generated from ``--rate-veh-h``.

``baseline`` runs the signal baselines (:mod:`simulator_bridge.sumo.scenario_baselines`: the
scenario's own programs unless they are for a human player, SUMO's actuated control, programs
retimed by SUMO's ``tlsCycleAdaptation.py`` and ``tlsCoordinator.py``) and names the best;
``kuramoto`` the method where it can drive the scenario as given
(:mod:`simulator_bridge.sumo.scenario_kuramoto`; where it cannot, the summary and report say
why); ``aim`` the reservation competitor on the same vehicles; ``both`` runs the baselines
and ``kuramoto``, ``all`` all three. Writes ``OUT/summary.json``, ``OUT/report.md`` and
each run's SUMO files under ``OUT/<controller>/``.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from simulator_bridge.sumo.sumocfg import SumoScenario

#: --controller -> the parts run.
SUMOCFG_CONTROLLERS: dict[str, tuple[str, ...]] = {
    "baseline": ("baseline",), "kuramoto": ("kuramoto",), "aim": ("aim",),
    "both": ("baseline", "kuramoto"), "all": ("baseline", "kuramoto", "aim"),
}
#: The parts that drive the scenario's vehicles themselves (not SUMO's drivers).
METHODS = ("kuramoto", "aim")
#: Flags (argparse dests) that apply with --sumocfg; any other flag set is refused.
SUMOCFG_FLAGS = frozenset({"sumocfg", "begin", "end", "out", "sumo_home", "controller",
                           "fallback_slots"})
#: Flags that apply with --net and given demand files (--routes/--additional).
GIVEN_FLAGS = SUMOCFG_FLAGS - {"sumocfg"} | {"net", "routes", "additional"}
#: The configuration written for a --net run on given demand files (under --out).
GIVEN_CONFIG = "given.sumocfg"


def add_sumocfg_args(p: argparse.ArgumentParser) -> None:
    """``--sumocfg``, ``--routes``, ``--additional``, ``--begin`` and ``--end`` on
    ``kv2x sumo run``."""
    p.add_argument("--sumocfg", default=None, metavar="FILE",
                   help="run a SUMO scenario as given (controller baseline, kuramoto, aim, both, "
                   "all)")
    p.add_argument("--routes", default=None, metavar="FILE[,FILE]",
                   help="with --net: route, trip or flow files to run as given (instead of "
                   "--rate-veh-h); the run is then the --sumocfg run of these files")
    p.add_argument("--additional", default=None, metavar="FILE[,FILE]",
                   help="with --net: additional files (vehicle types, flows, stops, signal "
                   "programs), loaded as in --sumocfg")
    p.add_argument("--begin", type=float, default=None,
                   help="with --sumocfg or --routes/--additional: start [s] (default: the "
                   "config's, else 0)")
    p.add_argument("--end", type=float, default=None,
                   help="with --sumocfg: end [s] (default: the config's); with "
                   "--routes/--additional: required")


def given_demand(args: argparse.Namespace) -> bool:
    """Whether ``args`` asks for a ``--net`` run on given demand files."""
    return getattr(args, "routes", None) is not None or \
        getattr(args, "additional", None) is not None


def sumocfg_flag_problem(args: argparse.Namespace, defaults: dict[str, object]) -> str | None:
    """The problem in words when a flag is set that ``--sumocfg`` (or ``--net`` with given
    demand files) does not apply, or ``--begin``/``--end``/``--routes``/``--additional``
    where they do not apply; else None."""
    given = given_demand(args)
    if args.sumocfg is None and not given:
        bad = [f for f, d in (("--begin", "begin"), ("--end", "end"))
               if getattr(args, d, None) is not None]
        return (f"{', '.join(bad)}: applies only with --sumocfg or with --net and "
                "--routes/--additional; remove it") if bad else None
    if args.sumocfg is not None and given:
        return ("--routes/--additional: not applied with --sumocfg (the config names its "
                "files); remove them, or list them in the config")
    if given and getattr(args, "net", None) is None:
        return "--routes/--additional: apply only with --net FILE.net.xml (the network)"
    if given and getattr(args, "end", None) is None:
        return ("--net with --routes/--additional: pass --end S (the end of the run; the "
                "demand files give none)")
    allowed, mode = (GIVEN_FLAGS, "with --routes/--additional") if given else (
        SUMOCFG_FLAGS, "with --sumocfg")
    bad = sorted(
        "--" + dest.replace("_", "-") for dest, default in defaults.items()
        if dest not in allowed and hasattr(args, dest) and getattr(args, dest) != default
    )
    if bad:
        return f"{', '.join(bad)}: not applied {mode} (the scenario is run as given); " \
               "remove " + ("it" if len(bad) == 1 else "them")
    if args.controller not in SUMOCFG_CONTROLLERS:
        return (f"--controller {args.controller} {mode}: expected one of "
                f"{', '.join(SUMOCFG_CONTROLLERS)} (actuated is one of the baselines)")
    return None


def run_sumocfg(args: argparse.Namespace, home: str | None) -> int:
    """Run ``args.sumocfg`` under ``args.controller``; 0 when every part asked for ran, 2 on
    bad input or a failed tool, 3 when ``kuramoto`` alone was asked for and cannot run."""
    from kv2x.cli_common import out_dir_or_none
    from simulator_bridge.report.sumocfg_markdown import write_sumocfg_report
    from simulator_bridge.sumo.scenario_baselines import best_of, run_baselines
    from simulator_bridge.sumo.scenario_tls import active_programs, scenario_programs
    from simulator_bridge.sumo.sumocfg import SumocfgError, read_sumocfg
    from simulator_bridge.sumo.tools import SumoError

    def fail(msg: str, code: int = 2) -> int:
        print(f"kv2x sumo run: {msg}", file=sys.stderr)
        return code

    problem = sumocfg_flag_problem(args, args.run_flag_defaults)
    if problem is not None:
        return fail(problem)
    # a --sumocfg is read before OUT is made (a refused one leaves nothing behind); given
    # files are checked, then their configuration is written into OUT and read back
    try:
        sc = read_sumocfg(args.sumocfg, args.begin, args.end) if args.sumocfg else None
    except SumocfgError as err:
        return fail(str(err))
    out = out_dir_or_none("sumo run", args.out)
    if out is None:
        return 2
    try:
        sc = sc if sc is not None else _given_scenario(args, out)
    except SumocfgError as err:
        return fail(str(err))
    parts = SUMOCFG_CONTROLLERS[args.controller]
    runs: dict[str, dict[str, object]] = {}
    not_run: dict[str, str] = {}
    programs: dict[str, object] = {}
    try:
        if "baseline" in parts:
            runs, not_run, programs = run_baselines(sc, out, home=home)
        else:
            programs = {"signals": len(active_programs(scenario_programs(sc)))}
    except SumoError as err:
        return fail(str(err))
    blockers: dict[str, str] = {}
    kuramoto_info: dict[str, object] = {}
    prepared = None  # the vehicles and the design: made once, handed to every method
    for method in (m for m in METHODS if m in parts):
        from kv2x.cli_sumocfg_kuramoto import prepare_methods, run_kuramoto

        try:
            if prepared is None:  # (a baseline run has expanded the demand into OUT/actuated)
                prepared = prepare_methods(sc, out, home, out / method,
                                           expanded="baseline" in parts)
            m_run, m_blockers, m_info = run_kuramoto(
                sc, out, home, controller=method, prepared=prepared,
                fallback_slots=getattr(args, "fallback_slots", None))
        except SumoError as err:
            return fail(str(err))
        if method == "kuramoto":  # the summary's blockers are the method's own
            blockers = m_blockers
        kuramoto_info = kuramoto_info or m_info  # (the same vehicles and design for both)
        if m_run is None:
            not_run[method] = "not run: " + "; ".join(m_blockers.values())
        else:
            runs[method] = m_run
    best = best_of(runs)
    summary = _summary(args.controller, sc, programs, runs, not_run, blockers, kuramoto_info,
                       best)
    if args.sumocfg is None:
        summary["command"] = "sumo run --net --routes/--additional"
        summary["given_files"] = {"net": args.net, "routes": args.routes,
                                  "additional": args.additional}
    (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n", encoding="utf-8")
    write_sumocfg_report(summary, out)
    _print_runs(runs, not_run, best, out)
    if len(parts) == 1 and parts[0] in not_run:
        return fail(f"--controller {parts[0]}: " + not_run[parts[0]], 3)
    return 0


def _given_scenario(args: argparse.Namespace, out: Path) -> SumoScenario:
    """The scenario of ``--net NET --routes R --additional A``: each file checked (the flag and
    the file named when one is missing), the configuration written as ``OUT/given.sumocfg`` and
    read back as a ``--sumocfg`` (its demand counted in the window, refused when empty)."""
    from simulator_bridge.sumo.sumocfg import SumocfgError, read_sumocfg, split_files, write_sumocfg

    files: dict[str, list[Path]] = {}
    for flag, value in (("--net", args.net), ("--routes", args.routes),
                        ("--additional", args.additional)):
        items = split_files(value) if value is not None else []
        if value is not None and not items:
            raise SumocfgError(f"{flag} {value!r}: names no file")
        for item in items:
            if not Path(item).expanduser().is_file():
                raise SumocfgError(f"{flag} {item}: no such file")
        files[flag] = [Path(i).expanduser() for i in items]
    if len(files["--net"]) != 1:
        raise SumocfgError(f"--net {args.net!r}: names {len(files['--net'])} files, expected one")
    label = "--net " + str(args.net) + "".join(
        f" {flag} {v}" for flag, v in (("--routes", args.routes), ("--additional", args.additional))
        if v is not None)
    cfg = write_sumocfg(out / GIVEN_CONFIG, files["--net"][0], files["--routes"],
                        files["--additional"], args.begin, args.end)
    return read_sumocfg(cfg, args.begin, args.end, label=label)


def _summary(
    controller: str, sc: SumoScenario, programs: dict[str, object],
    runs: dict[str, dict[str, object]], not_run: dict[str, str], blockers: dict[str, str],
    kuramoto_info: dict[str, object], best: str | None,
) -> dict[str, object]:
    """The ``summary.json`` of a ``--sumocfg`` run."""
    from simulator_bridge.sumo.scenario_baselines import BASELINES

    summary: dict[str, object] = {
        "command": "sumo run --sumocfg",
        "controller": controller,
        "scenario": json.loads(sc.model_dump_json()),
        "programs": programs,
        "runs": runs,
        "not_run": not_run,
        "kuramoto_blockers": blockers,
        "kuramoto_checks": kuramoto_info,
        "baselines": [b for b in BASELINES if b in runs],
        "best_baseline": best,
        "boundary": "every vehicle the demand inserts or tries to insert in [begin, end); "
                    "delay = SUMO's timeLoss + departDelay up to arrival or end",
        "reduction_vs_best": _reduction(runs, best),
        "notes": [
            "SUMO's own drivers (the scenario's vehicle types) in every baseline; the "
            "scenario's options are kept, its outputs are written under OUT instead.",
            "delay_s_mean: per vehicle; delay_s_per_km_mean: total delay over total distance "
            "driven (best_baseline: the least of it). fuel: SUMO's emissions device (HBEFA, "
            "the scenario's emission classes), mean over arrived vehicles and total.",
            "collisions: SUMO's (junctions checked); teleports from SUMO's statistics; "
            "sumo_ssm: SUMO's SSM device on every vehicle (TTC < 3 s or PET < 2 s logged).",
            "actuated: the active phase structure as SUMO actuated control (greens 5-50 s, "
            "SUMO's own detectors); retimed: tlsCycleAdaptation.py on the routes SUMO gave "
            "the vehicles in the actuated run, offsets by tlsCoordinator.py.",
            "kuramoto (where it runs): kv2x design --net on the lane-level graph (every car "
            "lane a wave train, the conflicts from SUMO's foe matrix; the paper-safe "
            "scenario's design values, g = 1 s) and net_run.run_net on the scenario's own "
            "vehicles (planned departures and routes from the actuated run, lanes fixed "
            "before every box, each vehicle of its own type), inserted at the design speed; "
            "delay on the same boundary against the speed limits (SUMO's timeLoss uses each "
            "driver's desired speed).",
            "aim (where it runs): FCFS reservation of the conflict zones of the same designed "
            "lane-level graph (Dresner & Stone style, buffers keeping the design's gap g), on "
            "the same vehicles and boundary as kuramoto; no mixed traffic (a scenario with "
            "vehicles SUMO would drive is not run, with the count).",
        ],
    }
    return summary


def _print_runs(runs: dict[str, dict[str, object]], not_run: dict[str, str], best: str | None,
                out: Path) -> None:
    """The runs' main keys as a table on stdout, the runs not made and where the files are."""
    from simulator_bridge.report.sumocfg_markdown import COLUMNS

    keys = [k for k, _ in COLUMNS]
    print(f"{'':<26}" + "".join(f"{c:>12}" for c in runs))
    for k in keys:
        vals = []
        for r in runs.values():
            cur: object = r
            for part in k.split("."):
                cur = cur.get(part) if isinstance(cur, dict) else None
            vals.append(cur)
        print(f"{k:<26}" + "".join(f"{v!s:>12}" for v in vals))
    for k, why in not_run.items():
        print(f"{k}: {why}")
    print(f"best_baseline: {best}")
    print(f"results in {out}/ (summary.json, report.md)")


def _reduction(runs: dict[str, dict[str, object]], best: str | None) -> dict[str, float]:
    """``1 - kuramoto / best`` of the mean delays (per vehicle and per km) and of the fuel."""
    k = runs.get("kuramoto")
    ref = runs.get(best) if best is not None else None
    out: dict[str, float] = {}
    if k is None or ref is None:
        return out
    from simulator_bridge.evaluation.compare import reduction

    for key in ("delay_s_mean", "delay_s_per_km_mean", "sumo_fuel_g_mean"):
        a, b = k.get(key), ref.get(key)
        if isinstance(a, (int, float)) and isinstance(b, (int, float)):
            red = reduction(a, b)
            if red is not None:
                out[key] = round(red, 4)
    return out


__all__ = ["SUMOCFG_CONTROLLERS", "add_sumocfg_args", "given_demand", "run_sumocfg",
           "sumocfg_flag_problem"]
