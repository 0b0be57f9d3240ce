"""A SUMO scenario's own vehicles as the demand of the ``--net`` path
(:class:`simulator_bridge.plant.demand.Demand` on a designed road graph).

SUMO expands the scenario's flows, trips and vehicles in a run (the actuated baseline's):
each vehicle's planned departure is its trip information's ``depart - departDelay`` and its
route the edges of its ``--vehroute-output`` entry. :func:`scenario_demand` maps every route
onto the design's segments and movements (on a lane-level graph, its lanes by
:func:`~simulator_bridge.sumo.lane_graph.plan_lanes`); a vehicle whose route leaves the
modelled graph (an edge not modelled, a turn with no movement, no chain of lane connections)
cannot be driven by the method and is reported.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from infrastructure.roads.design import RoadDesign
from simulator_bridge.plant.demand import Demand
from simulator_bridge.sumo.lane_graph import LANE_LEVEL, plan_lanes


@dataclass(frozen=True)
class ScenarioVehicle:
    """One vehicle of the scenario: id, planned departure [s], route edges, vehicle type and
    its stops (the attributes of each ``<stop>`` of its route: ``busStop``, ``duration``,
    ``until``, ...)."""

    id: str
    depart_s: float
    edges: tuple[str, ...]
    type_id: str
    stops: tuple[tuple[tuple[str, str], ...], ...] = ()


def scenario_vehicles(tripinfo: Path, vehroutes: Path) -> tuple[list[ScenarioVehicle], int]:
    """The vehicles of a run (planned departure, route, type) and the count of those that
    were never inserted (their route is not known)."""
    planned: dict[str, tuple[float, str]] = {}
    never = 0
    for _ev, el in ET.iterparse(tripinfo, events=("end",)):
        if el.tag == "tripinfo":
            dep = float(el.attrib.get("depart", "-1"))
            if dep < 0:
                never += 1
            else:
                wait = max(float(el.attrib.get("departDelay", "0")), 0.0)
                planned[el.attrib["id"]] = (dep - wait, el.attrib.get("vType", ""))
            el.clear()
    out: list[ScenarioVehicle] = []
    for _ev, el in ET.iterparse(vehroutes, events=("end",)):
        if el.tag == "vehicle":
            vid = el.attrib["id"]
            route = el.find("route")
            if route is None:
                dist = el.find("routeDistribution")
                route = dist.find("route") if dist is not None else None
            if vid in planned and route is not None:
                dep, typ = planned[vid]
                stops = tuple(tuple(sorted(st.attrib.items())) for st in el.iter("stop"))
                out.append(ScenarioVehicle(vid, dep, tuple(route.attrib["edges"].split()),
                                           el.attrib.get("type", typ), stops))
            el.clear()
    out.sort(key=lambda v: (v.depart_s, v.id))
    return out, never


def undeparted_waits(tripinfo: Path) -> tuple[float, ...]:
    """The waits [s] (SUMO's ``departDelay`` up to the end) of the vehicles a run never
    inserted (``depart="-1"``)."""
    out: list[float] = []
    for _ev, el in ET.iterparse(tripinfo, events=("end",)):
        if el.tag == "tripinfo":
            if float(el.attrib.get("depart", "-1")) < 0:
                out.append(max(float(el.attrib.get("departDelay", "0")), 0.0))
            el.clear()
    return tuple(out)


def scenario_demand(
    d: RoadDesign, vehicles: list[ScenarioVehicle], begin_s: float,
) -> tuple[Demand, list[str], list[str]]:
    """The demand of ``vehicles`` on ``d`` (arrivals from ``begin_s``), the ids of the
    vehicles it holds (in demand order) and one line per vehicle it cannot hold."""
    g = d.graph
    lanes = g.lane_policy == LANE_LEVEL
    seg_of = {s.id: s.index for s in g.segments}
    move_of = {(m.from_segment, m.to_segment): m for m in g.movements}
    rows: list[tuple[float, list[int], list[int], float, str]] = []
    bad: list[str] = []
    for v in vehicles:
        if lanes:
            # the lane on every edge fixed before its box (a chain of lane connections)
            plan = plan_lanes(g, v.edges)
            if plan is None:
                bad.append(f"{v.id}: no chain of lane connections along {' '.join(v.edges)}")
                continue
            segs = plan
        else:
            segs = [seg_of.get(e, -1) for e in v.edges]
        if -1 in segs:
            bad.append(f"{v.id}: edge {v.edges[segs.index(-1)]} is not modelled")
            continue
        moves, length = [-1], g.segments[segs[0]].length_m
        for a, b in zip(segs, segs[1:], strict=False):
            m = move_of.get((a, b))
            if m is None:
                bad.append(f"{v.id}: no movement {g.segments[a].id} -> {g.segments[b].id}")
                break
            moves.append(m.index)
            length += m.length_m + g.segments[b].length_m
        else:
            rows.append((v.depart_s - begin_s, segs, moves, length, v.id))
    h = max((len(r[1]) for r in rows), default=1)
    n = len(rows)
    routes = np.full((n, h), -1, dtype=np.int64)
    rmoves = np.full((n, h), -1, dtype=np.int64)
    for i, (_t, segs, moves, _len, _id) in enumerate(rows):
        routes[i, : len(segs)] = segs
        rmoves[i, : len(moves)] = moves
    dem = Demand(
        arrival_s=np.array([r[0] for r in rows], dtype=np.float64),
        entry=routes[:, 0].copy() if n else np.zeros(0, dtype=np.int64),
        routes=routes, route_moves=rmoves,
        route_length_m=np.array([r[3] for r in rows], dtype=np.float64),
    )
    return dem, [r[4] for r in rows], bad


__all__ = ["ScenarioVehicle", "scenario_demand", "scenario_vehicles", "undeparted_waits"]
