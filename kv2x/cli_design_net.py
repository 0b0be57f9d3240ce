"""``kv2x design --net FILE.net.xml``: design offsets and wavelengths for a SUMO network.

The network comes from :mod:`simulator_bridge.sumo.net_import` (sumolib), its model from
:func:`infrastructure.roads.graph.road_graph`, the design from
:func:`infrastructure.roads.design.design_road_graph`;
the scenario (``--scenario``, default :data:`NET_SCENARIO`, ``paper-safe``: g = 1 s; the paper's
lambda = 20 m leaves a phased pair about 0.14 s on a SUMO junction's zones, so a network is
designed safe unless asked otherwise) gives the nominal ``lambda`` and ``v_d`` (with
``design.target_gap_s = G``: ``lambda = 2 (2 W + L + (G + dt) v_d)``, the shortest wave with
gap ``G`` as the safety monitor reads it: a crossing car occupies ``2 W + L`` of a conflict
zone, and the monitor samples every step ``dt``), the vehicle's size, the safety distance,
the wavelength band, the tolerance and the demand (every entry edge gets ``demand.rate_veh_h``,
``demand.right_turn_share`` leaves each approach by its unphased movements).
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Mapping
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from agent.scenario.model import Scenario
    from infrastructure.roads.design import RoadDesign, RoadDesignParams


#: The scenario whose design values a SUMO network is designed and run with when no
#: ``--scenario`` is given (``kv2x design --net``, ``kv2x sumo run --net``).
NET_SCENARIO = "paper-safe"


def design_net(args: argparse.Namespace) -> int:
    """Run the design of ``args.net``; one-line error and exit 2 on bad input."""
    from agent.design.milp import DesignOptError
    from agent.scenario.model import ScenarioError, load_scenario
    from infrastructure.roads.graph import RoadGraphError
    from infrastructure.roads.report import road_design_report
    from kv2x.cli_streams import stdout_to_stderr
    from simulator_bridge.sumo.net_import import SumoImportError

    if args.target_gap_s is not None or args.capacity_margin is not None:
        print(
            "kv2x design: --target-gap-s/--capacity-margin are not supported with --net (the "
            "operating point search is the grid's); set design.wavelength_m and "
            "design.speed_mps in the scenario",
            file=sys.stderr,
        )
        return 2
    try:
        scenario = load_scenario(args.scenario or NET_SCENARIO)
        # with --json, stdout carries the document only: the solver's log goes to stderr
        if args.json:
            with stdout_to_stderr():
                dsg = net_design(scenario, args.net, args.lanes)
        else:
            dsg = net_design(scenario, args.net, args.lanes)
    except (ScenarioError, SumoImportError, RoadGraphError, DesignOptError) as err:
        print(f"kv2x design: {err}", file=sys.stderr)
        return 2
    report = road_design_report(dsg)
    if args.json:
        json.dump(report, sys.stdout, indent=2)
        sys.stdout.write("\n")
        return 0
    print_road_design(dsg, report)
    return 0


def print_road_design(dsg: RoadDesign, report: Mapping[str, Any]) -> None:
    """The text report of ``kv2x design --net``: the road graph, the constraints, the design
    values and what the design leaves out (``report``: :func:`infrastructure.roads.report.
    road_design_report` of ``dsg``)."""
    _print_graph(dsg)
    _print_constraints(dsg, report)
    _print_design_values(dsg)
    _print_left_out(dsg, report)


def _print_graph(dsg: RoadDesign) -> None:
    graph = dsg.graph
    phased = sum(1 for m in graph.movements if m.phased)
    print(
        f"network {graph.source}: {len(graph.junctions)} junctions, {len(graph.segments)} "
        f"segments, {len(graph.movements)} movements ({phased} phased), "
        f"{len(graph.conflicts)} conflicts (lanes: {graph.lane_policy})"
    )


def _print_constraints(dsg: RoadDesign, report: Mapping[str, Any]) -> None:
    """Held and violated constraint rows, a MILP node or time limit hit, the residuals."""
    graph, params = dsg.graph, dsg.params
    held = sum(1 for r in dsg.rows if r.held)
    print(f"constraints            {len(dsg.rows)}: {held} held, {dsg.violated_rows} violated")
    if dsg.time_limited_stages:
        stages = " and ".join(
            {1: "1 (fewest violated rows)", 2: "2 (worst residual)"}[k]
            for k in dsg.time_limited_stages
        )
        worst = max(dsg.max_residual_rad("servicing"), dsg.max_residual_rad("continuity"))
        print(
            f"MILP limit             {params.node_limit} nodes or {params.time_limit_s:g} s hit "
            f"in stage {stages}: the best "
            f"found, not proven optimal ({dsg.violated_rows} violated, worst residual "
            f"{worst:.6f} rad)"
        )
    for r in dsg.rows:
        if not r.held:
            row = r.row
            print(
                f"  violated {row.kind} at {row.junction} {graph.segments[row.seg_a].id}->"
                f"{graph.segments[row.seg_b].id}: {r.residual_rad:+.6f} rad "
                f"({r.residual_m:+.4f} m)"
            )
    print(f"max servicing residual {report['max_servicing_residual_rad']:.3e} rad")
    print(f"max continuity resid.  {report['max_continuity_residual_rad']:.3e} rad")
    print(f"max held residual      {report['max_held_residual_rad']:.3e} rad")


def _print_design_values(dsg: RoadDesign) -> None:
    """Wavelengths, capacity, safety gap and the junctions with more than two slots."""
    lams = dsg.wavelengths_m
    print(
        f"wavelengths            {lams.min():.4g}..{lams.max():.4g} m (nominal "
        f"{dsg.params.wavelength_m:g} m, band [{dsg.band.min_m:.4g}, {dsg.band.max_m:.4g}] m)"
    )
    print(f"capacity q             {dsg.capacity_veh_h:.0f} veh/h per segment")
    p = dsg.params
    print(f"safety gap g           {dsg.safety_gap_s:.3f} s as the monitor reads it (target "
          f"{p.gap_s:.3f} s: pairs served by phase {p.nominal_gap_s:.3f} s apart in continuous "
          f"time at a zone of 2 W + L = {p.zone_occupancy_m:g} m, sampled every "
          f"{p.sample_s:g} s)")
    if dsg.rows_below_gap:
        print(f"rows below the gap     {dsg.rows_below_gap} (not held: their yielders are "
              "fallback movements)")
    for j, s in sorted(dsg.slots.items()):
        if int(s["k"]) > 2:
            print(f"slots at {j:<13} k = {s['k']}: {float(s['slot_rad']):.4f} rad, "
                  f"gap {float(s['gap_s']):.3f} s")


def _print_left_out(dsg: RoadDesign, report: Mapping[str, Any]) -> None:
    """Fallback movements, links not modelled and segments whose demand exceeds capacity."""
    print(f"fallback movements     {len(dsg.fallbacks)}")
    for f in dsg.fallbacks:
        print(f"  {f.junction} {f.movement} ({f.direction}): {f.fallback}: {f.reason}")
    if dsg.graph.links_not_modelled:
        print(f"links not modelled     {len(dsg.graph.links_not_modelled)} (other lanes)")
    if report["demand_exceeds_capacity"]:
        print(f"demand exceeds capacity on {report['demand_exceeds_capacity']}")


def net_design(scenario: Scenario, net_file: str, lanes: str) -> RoadDesign:
    """Read, model and design ``net_file`` with ``scenario``'s design values (raises the
    readers' and the designer's one-line errors)."""
    from infrastructure.roads.design import design_road_graph
    from infrastructure.roads.graph import road_graph
    from simulator_bridge.sumo.net_import import read_sumo_net

    if lanes == "lanes":  # every car lane its own wave train (kv2x sumo run --sumocfg)
        from simulator_bridge.sumo.lane_graph import lane_road_graph

        graph = lane_road_graph(read_sumo_net(net_file))
    else:
        graph = road_graph(read_sumo_net(net_file), lanes)
    return design_road_graph(graph, net_design_params(scenario))


def net_design_params(scenario: Scenario) -> RoadDesignParams:
    """The design values :func:`net_design` designs a network with (``scenario``'s)."""
    from infrastructure.roads.design import RoadDesignParams
    from infrastructure.roads.yield_rule import zone_extent_m

    d, veh = scenario.design, scenario.vehicle
    lam = d.wavelength_m
    if d.target_gap_s is not None:
        # the shortest wave with gap G at v_d as the safety monitor reads it: a crossing
        # vehicle occupies 2 W + L of a conflict zone (not S) and the monitor samples every
        # dt, (lambda/2 - (2 W + L))/v_d = G + dt (the grid's operating point search is not
        # run on other networks)
        occupancy = sum(zone_extent_m(veh.width_m, veh.length_m))
        lam = 2.0 * (occupancy + (d.target_gap_s + scenario.sim.dt_s) * d.speed_mps)
    return RoadDesignParams(
        wavelength_m=lam,
        speed_mps=d.speed_mps,
        safety_distance_m=d.safety_distance_m,
        speed_limit_mps=scenario.speed_limit_mps,
        band_ratio=d.wavelength_band_ratio,
        tolerance_rad=d.tolerance_rad,
        rate_veh_h=scenario.demand.rate_veh_h,
        turn_share=scenario.demand.right_turn_share,
        vehicle_length_m=veh.length_m,
        vehicle_width_m=veh.width_m,
        sample_s=scenario.sim.dt_s,
        target_gap_s=d.target_gap_s,
        anchor_rad=d.horizontal_offset_rad or 0.0,
    )
