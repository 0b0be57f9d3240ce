"""``kv2x sumo run --net FILE.net.xml``: SUMO as the plant on an imported network.

The design is ``kv2x design --net``'s (:func:`kv2x.cli_design_net.net_design`); the run is
:func:`simulator_bridge.sumo.net_run.run_net` (the shared episode loop on SUMO; routes along
the movements served by phase and the fallback movements, Poisson demand per entry, SUMO's
drivers, the Kuramoto controller with the yield rule of the fallback movements, or the AIM
reservation competitor, :mod:`simulator_bridge.sumo.net_aim`). Writes what
``kv2x simulate`` writes: ``OUT/summary.json`` (the design's residuals and fallbacks, and per
controller :func:`simulator_bridge.runs.simulate.summarize`'s keys with SUMO's collisions, fuel and
teleports and the ``fallback`` block), ``report.md`` and the plots that need no grid (fuel
against delay, energy losses, coherence, fuel spread, PET histogram).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import TYPE_CHECKING

from agent.scenario.model import Scenario

if TYPE_CHECKING:
    from infrastructure.roads.design import RoadDesign

NET_CONTROLLERS = {"kuramoto": ["kuramoto"], "baseline": ["baseline"], "aim": ["aim"],
                   "both": ["baseline", "kuramoto"], "all": ["baseline", "kuramoto", "aim"]}


def run_net(args: argparse.Namespace, scenario: Scenario, sumo_home: str | None) -> int:
    """Design ``args.net`` and run it under ``args.controller``; exit 2 on bad input."""
    from agent.design.milp import DesignOptError
    from infrastructure.roads.graph import RoadGraphError
    from kv2x.cli_design_net import net_design
    from simulator_bridge.report.markdown import write_report_md
    from simulator_bridge.report.plots import write_plots
    from simulator_bridge.runs.simulate import RunResult
    from simulator_bridge.sumo.net_import import SumoImportError
    from simulator_bridge.sumo.net_run import FALLBACK_SLOTS_DEFAULT
    from simulator_bridge.sumo.net_run import run_net as run_on_net
    from simulator_bridge.sumo.tools import SumoError

    def fail(msg: str) -> int:
        print(f"kv2x sumo run: {msg}", file=sys.stderr)
        return 2

    if args.controller not in NET_CONTROLLERS:
        return fail(f"--controller {args.controller} with --net: expected one of "
                    f"{sorted(NET_CONTROLLERS)}")
    rate = args.rate_veh_h if args.rate_veh_h is not None else scenario.demand.rate_veh_h
    if not 0 < rate <= 3600:
        return fail(f"--rate-veh-h must be in (0, 3600] veh/h per entry, got {rate}")
    # the demand actually run is the scenario's, in the design, the summary and the report
    scenario = scenario.model_copy(update={"demand": scenario.demand.model_copy(
        update={"rate_veh_h": float(rate)})})
    try:
        d = net_design(scenario, args.net, args.lanes)
    except (SumoImportError, RoadGraphError, DesignOptError) as err:
        return fail(str(err))
    from simulator_bridge.sumo.net_checks import demand_problem

    problem = demand_problem(d, scenario, str(args.net))
    if problem is not None:
        return fail(problem)
    out = Path(args.out)
    given = getattr(args, "fallback_slots", None)
    slots = FALLBACK_SLOTS_DEFAULT if given is None else bool(given)
    runs: dict[str, object] = {}
    results: dict[str, RunResult] = {}
    try:
        for c in NET_CONTROLLERS[args.controller]:
            results[c], runs[c] = run_on_net(
                d, scenario, Path(args.net), controller=c, rate_veh_h=rate, out_dir=out,
                sumo_home=sumo_home, fallback_slots=slots,
            )
    except SumoError as err:
        return fail(str(err))
    summary = _net_summary(d, scenario, str(args.net), rate, runs)
    out.mkdir(parents=True, exist_ok=True)
    (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n", encoding="utf-8")
    plots = [] if args.no_plots else write_plots(results, out)
    write_report_md(summary, out, plots)
    _print_net_runs(runs)
    print(f"results in {out}/ (summary.json, report.md, {len(plots)} plots)")
    return 0


#: The keys of the road design in the summary of a ``--net`` run.
DESIGN_KEYS = (
    "wavelength_m", "speed_mps", "segment_wavelengths_m", "max_servicing_residual_rad",
    "max_continuity_residual_rad", "max_held_residual_rad", "violated_constraints",
    "capacity_veh_h", "safety_gap_s", "target_gap_s", "zone_occupancy_m",
    "servicing_rows_below_gap", "max_segment_demand_veh_h", "fallback_movements",
)


def _net_summary(d: RoadDesign, scenario: Scenario, net: str, rate: float,
                 runs: dict[str, object]) -> dict[str, object]:
    """``summary.json`` of a ``--net`` run: the head, the demand, the design's figures, the
    runs, the reduction (both controllers) and the notes."""
    from infrastructure.roads.report import road_design_report
    from kv2x.cli_common import sumo_summary_head
    from simulator_bridge.evaluation.compare import reductions, reductions_vs
    from simulator_bridge.sumo.config import SumoExportConfig

    rep = road_design_report(d)
    summary: dict[str, object] = {
        **sumo_summary_head(scenario, SumoExportConfig(), net=net),
        "rate_veh_h_per_entry": rate,
        "entry_edges": [seg.id for seg in d.graph.segments if seg.kind == "entry"],
        "seed": scenario.demand.seed,
        "duration_s": scenario.demand.duration_s,
        "design": {k: rep[k] for k in DESIGN_KEYS if k in rep},
        "runs": runs,
        "baselines": [c for c in runs if c not in ("kuramoto", "aim")],
    }
    if "kuramoto" in runs and "baseline" in runs:
        summary["reduction"] = reductions(runs)  # type: ignore[arg-type]
    if "kuramoto" in runs and "aim" in runs:
        summary["reduction_vs_aim"] = reductions_vs(runs, "aim")  # type: ignore[arg-type]
    summary["notes"] = [
        "Routes take the movement served by phase, or with demand.right_turn_share a fallback "
        "movement; under Kuramoto a vehicle on a fallback movement yields at its stop line to "
        "every vehicle of a conflicting movement (infrastructure/roads/yield_rule.py; "
        "runs.kuramoto.fallback).",
        "fuel_g_mean: our fuel model on SUMO's per-step speed/acceleration (+ idle fuel during "
        "insertion delay); sumo_fuel_g_mean: SUMO's HBEFA fuel (emissions device).",
        "collisions: SUMO's own detection (physical overlap, junctions checked); "
        "monitor_collisions/headway_violations/conflicts: our safety monitors on SUMO states. "
        f"Delay is measured against the speed limit ({scenario.speed_limit_mps} m/s).",
    ]
    if "aim" in runs:
        summary["notes"].append(  # type: ignore[attr-defined]
            "aim: AIM drivers (cruise at the tracker's v_max) reserve every junction's conflict "
            "zones first come, first served (simulator_bridge/sumo/net_aim.py); runs.aim.aim "
            "counts the requests, refusals, deviations and revocations (revoke_failed: an "
            "amended reservation conflicted with one whose holder could no longer stop).")
    return summary


def _print_net_runs(runs: dict[str, object]) -> None:
    """One line per controller: the safety and efficiency figures and the fallback block."""
    keys = ("vehicles_counted", "fuel_g_mean", "delay_s_per_km_mean", "collisions",
            "headway_violations", "conflicts", "teleports")
    print(f"{'controller':<10} " + " ".join(f"{k:>19}" for k in keys) + "  fallback")
    for c, r in runs.items():
        assert isinstance(r, dict)
        vals = [r[k] for k in keys]
        fb = r["fallback"]
        print(f"{c:<10} " + " ".join(
            f"{v:>19.2f}" if isinstance(v, float) else f"{v!s:>19}" for v in vals)
            + f"  {fb.get('fallback_released', fb['vehicles_routed'])} vehicles, wait mean "
            f"{fb.get('fallback_wait_s_mean')} s")
        aim = r.get("aim")
        if isinstance(aim, dict):
            print("aim: " + ", ".join(f"{k} {aim[k]}" for k in (
                "requests", "granted", "refused", "deviations_kept", "revoked", "revoke_failed",
                "unreserved_entries", "no_foe_grants")))
