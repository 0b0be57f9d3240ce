"""Checks that a ``kv2x sumo run`` can run, made before SUMO starts: with ``--net``, a network
with entry edges; on either kind of network, a demand that produces vehicles (a run of no
vehicle is an error naming why, not a report of zeros)."""

from __future__ import annotations

from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from agent.scenario.model import Scenario
    from infrastructure.roads.design import RoadDesign


def demand_problem(d: RoadDesign, scenario: Scenario, net_name: str) -> str | None:
    """Why ``scenario``'s demand (its rate per entry, duration, turn share and seed) on the
    designed network ``d`` cannot run, in one line naming the cause; None when it can."""
    from simulator_bridge.sumo.net_plant import net_demand

    g = d.graph
    entries = [s for s in g.segments if s.kind == "entry"]
    if not entries:
        return (
            f"--net {net_name}: the network has no entry edge (an edge that no connection "
            f"leads into, where vehicles enter): all {len(g.segments)} modelled edges are fed "
            "by a junction, so no demand can be placed; use a network with fringe edges"
        )
    dm = scenario.demand
    dem = net_demand(d, dm.rate_veh_h, dm.duration_s, dm.right_turn_share, dm.seed)
    if dem.n == 0:
        return (
            f"the demand produces no vehicle: {dm.rate_veh_h:g} veh/h per entry edge on "
            f"{len(entries)} entry edge(s) for {dm.duration_s:g} s (seed {dm.seed}) draws no "
            "arrival; raise --rate-veh-h or --duration"
        )
    return None


def grid_demand_problem(scenario: Scenario) -> str | None:
    """Why ``scenario``'s demand on its own grid produces no vehicle, or none that its
    metrics window counts, in one line; None when it does (``kv2x sumo run`` on the grid,
    before the export and SUMO start)."""
    from agent.design.network import build_grid
    from simulator_bridge.plant.demand import generate_demand

    net = build_grid(scenario.grid)
    dm = scenario.demand
    n = generate_demand(net, dm).n
    if n == 0:
        return (
            f"the demand produces no vehicle: {dm.rate_veh_h:g} veh/h per entry on "
            f"{len(net.entries)} entries for {dm.duration_s:g} s (seed {dm.seed}) draws no "
            "arrival; raise the scenario's demand.rate_veh_h or --duration"
        )
    first = scenario.metrics.first_vehicle
    if n < first:
        return (
            f"no vehicle would be counted: the demand draws {n} vehicles in "
            f"{dm.duration_s:g} s (seed {dm.seed}), fewer than the scenario's first counted "
            f"vehicle (metrics.first_vehicle = {first}); give a longer --duration or a "
            "scenario whose metrics window starts earlier"
        )
    return None
