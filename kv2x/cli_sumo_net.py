"""``kv2x sumo run --net FILE.net.xml``: SUMO as the plant on an imported network.

The design is ``kv2x design --net``'s (:func:`kv2x.cli_design_net.net_design`); the run is
:class:`simulator_bridge.sumo_net_run.NetSumoRun` (routes along the movements served by phase,
Poisson demand per entry, SUMO's drivers or the Kuramoto controller). Writes
``OUT/summary.json`` (the design's residuals and fallbacks, and per controller the vehicles,
travel time and delay against the speed limit, collisions, headway violations, conflicts and
teleports); no fuel, report or plots yet.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from core.scenario import Scenario

NET_CONTROLLERS = {"kuramoto": ["kuramoto"], "baseline": ["baseline"],
                   "both": ["baseline", "kuramoto"]}


def run_net(args: argparse.Namespace, scenario: Scenario, sumo_home: str | None) -> int:
    """Design ``args.net`` and run it under ``args.controller``; exit 2 on bad input."""
    from core.design_opt import DesignOptError
    from core.road_design import road_design_report
    from core.road_graph import RoadGraphError
    from kv2x.cli_design_net import net_design
    from simulator_bridge.sumo_import import SumoImportError
    from simulator_bridge.sumo_net_run import NetSumoRun
    from simulator_bridge.sumo_tools import SumoError

    def fail(msg: str) -> int:
        print(f"kv2x sumo run: {msg}", file=sys.stderr)
        return 2

    if args.controller not in NET_CONTROLLERS:
        return fail(f"--controller {args.controller} with --net: expected one of "
                    f"{sorted(NET_CONTROLLERS)}")
    rate = args.rate_veh_h if args.rate_veh_h is not None else scenario.demand.rate_veh_h
    if not 0 < rate <= 3600:
        return fail(f"--rate-veh-h must be in (0, 3600] veh/h per entry, got {rate}")
    try:
        d = net_design(scenario, args.net, args.lanes)
    except (SumoImportError, RoadGraphError, DesignOptError) as err:
        return fail(str(err))
    out = Path(args.out)
    runs: dict[str, object] = {}
    try:
        for c in NET_CONTROLLERS[args.controller]:
            run = NetSumoRun(
                d, scenario, Path(args.net), controller=c, rate_veh_h=rate,
                seed=scenario.demand.seed, duration_s=scenario.demand.duration_s,
                drain_s=scenario.sim.drain_s, out_dir=out, sumo_home=sumo_home,
            )
            runs[c] = run.run()
    except SumoError as err:
        return fail(str(err))
    rep = road_design_report(d)
    summary = {
        "net": str(args.net),
        "scenario": scenario.name,
        "rate_veh_h_per_entry": rate,
        "seed": scenario.demand.seed,
        "duration_s": scenario.demand.duration_s,
        "design": {k: rep[k] for k in (
            "max_servicing_residual_rad", "max_continuity_residual_rad", "max_held_residual_rad",
            "violated_constraints", "capacity_veh_h", "safety_gap_s", "fallback_movements",
        )},
        "runs": runs,
        "note": "routes use only the movements served by phase; the fallback movements carry "
                "no traffic in this run",
    }
    out.mkdir(parents=True, exist_ok=True)
    (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n", encoding="utf-8")
    keys = ("vehicles_counted", "delay_s_per_km_mean", "collisions", "headway_violations",
            "conflicts", "teleports")
    print(f"{'controller':<10} " + " ".join(f"{k:>19}" for k in keys))
    for c, r in runs.items():
        assert isinstance(r, dict)
        vals = [r[k] for k in keys]
        print(f"{c:<10} " + " ".join(
            f"{v:>19.2f}" if isinstance(v, float) else f"{v!s:>19}" for v in vals))
    print(f"summary: {out / 'summary.json'}")
    return 0
