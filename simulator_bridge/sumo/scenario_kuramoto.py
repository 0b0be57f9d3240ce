"""Can the method drive a SUMO scenario as given, and its measure on the baselines' boundary.

The method's SUMO path on a scenario's network: the lane-level graph
(:mod:`simulator_bridge.sumo.lane_graph`: every car lane a wave train, every lane connection a
movement, the conflicts from SUMO's foe matrix), designed by
:func:`infrastructure.roads.design.design_road_graph` and driven by
:func:`simulator_bridge.sumo.net_run.run_net`. A scenario runs under it *as given* when its
own vehicles (SUMO's expansion of its demand: :mod:`simulator_bridge.sumo.scenario_demand`)
are cars (vClass ``passenger``; each keeps its vehicle type: length, emission class, from
:func:`scenario_vtypes`) and follow routes along which a chain of lane connections exists.
:func:`kuramoto_blockers` lists what in the network stands in the way; a Kuramoto run that
cannot happen is reported as not run, with the reasons, never replaced by a run on other
demand. :func:`boundary_delays` measures a run that did happen on the baselines' boundary
(:mod:`simulator_bridge.sumo.scenario_run`).
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from agent.design.milp import wavelength_band
from infrastructure.roads.design import RoadDesign, RoadDesignParams
from infrastructure.roads.graph import RoadGraph
from simulator_bridge.plant.demand import Demand
from simulator_bridge.runs.simulate import RunResult
from simulator_bridge.sumo.lane_graph import lane_edge, plan_lanes
from simulator_bridge.sumo.sumocfg import SumoScenario
from simulator_bridge.sumo.sumocfg_demand import open_xml

#: The additional elements that a vehicle's ``<stop>`` may name.
STOPPING_PLACES = frozenset({"busStop", "trainStop", "containerStop", "parkingArea",
                             "chargingStation"})
#: A route of the scenario that the designed graph does not hold.
ROUTES = "routes"
#: The --net design refused the network.
DESIGN = "design"
#: Lanes whose speed limit is below the slowest wave the design can run.
SPEED = "speed"


def kuramoto_blockers(sc: SumoScenario) -> dict[str, str]:
    """What in ``sc``'s network keeps the method from driving it as given: cause ->
    explanation (empty: none). Multi-lane roads are driven lane by lane
    (:mod:`simulator_bridge.sumo.lane_graph`); the demand's checks follow once SUMO has
    expanded it (:mod:`kv2x.cli_sumocfg_kuramoto`)."""
    del sc  # nothing in a network that sumolib reads stands in the way today
    return {}


def slowest_wave_mps(p: RoadDesignParams) -> float:
    """The lowest speed limit [m/s] on which :func:`infrastructure.roads.design.design_road_graph`
    can run a wave with the design values ``p``: its wavelength band's lower end
    ``lambda_min`` at the network's common frequency, ``v_d lambda_min / lambda_0`` (the
    design refuses a segment whose limit needs ``lambda_p < lambda_min``). The band is the
    designer's own (:func:`agent.design.milp.wavelength_band`, the same arguments)."""
    lam0, v0 = p.wavelength_m, p.speed_mps
    gap = p.target_gap_s if p.target_gap_s is not None else (lam0 / 2.0 - p.safety_distance_m) / v0
    band = wavelength_band(
        nominal_m=lam0, omega_rad_s=2.0 * math.pi * v0 / lam0,
        safety_distance_m=p.safety_distance_m, speed_limit_mps=p.speed_limit_mps,
        gap_s=gap * (1.0 - 1e-12), band_ratio=p.band_ratio,
    )
    return v0 * band.min_m / lam0


def speed_blocker(
    g: RoadGraph, min_speed_mps: float, routes: Sequence[Sequence[str]] = (),
) -> str | None:
    """Why the design cannot run on ``g`` for its speed limits, every lane counted (None if
    every lane's limit is at least ``min_speed_mps``, :func:`slowest_wave_mps`): the lanes and
    edges below it by speed limit, an example, the junctions they touch and how many of the
    edge ``routes`` use one."""

    slow = [s for s in g.segments if s.speed_limit_mps < min_speed_mps * (1.0 - 1e-9)]
    if not slow:
        return None
    edges = {lane_edge(s.lane_id)[0] for s in slow}
    by_speed: dict[float, int] = {}
    for s in slow:
        by_speed[round(s.speed_limit_mps, 2)] = by_speed.get(round(s.speed_limit_mps, 2), 0) + 1
    nodes = {n for s in slow for n in (s.from_node, s.to_node)}
    junctions = {m.junction for m in g.movements}
    touched = len(junctions & nodes)
    used = sum(1 for r in routes if edges.intersection(r))
    speeds = ", ".join(f"{n} at {v:g} m/s" for v, n in sorted(by_speed.items()))
    text = (f"{len(slow)} of {len(g.segments)} car lanes ({len(edges)} edges; {speeds}) have "
            f"a speed limit below {min_speed_mps:.4g} m/s, the slowest the design's wave can "
            f"run at (e.g. {min(slow, key=lambda s: s.speed_limit_mps).lane_id}); they touch "
            f"{touched} of the {len(junctions)} junctions with lane connections")
    if routes:
        text += f"; {used} of the {len(routes)} vehicles' routes use one"
    return text


def lane_chain_blocker(g: RoadGraph, routes: Sequence[Sequence[str]]) -> str | None:
    """Why some of the edge ``routes`` cannot be driven lane by lane on the lane-level graph
    ``g`` (None if every one can): the count of routes along which no chain of lane
    connections exists (:func:`~simulator_bridge.sumo.lane_graph.plan_lanes`: a vehicle would
    have to change lanes on an edge, which the method does not plan), with an example."""
    bad = [k for k, r in enumerate(routes) if plan_lanes(g, tuple(r)) is None]
    if not bad:
        return None
    r = routes[bad[0]]
    return (f"{len(bad)} of the {len(routes)} vehicles' routes have no chain of lane "
            f"connections (the vehicle would change lanes on an edge, which the method does "
            f"not plan; e.g. the route {' '.join(r[:4])}{' ...' if len(r) > 4 else ''})")


def scenario_vtypes(sc: SumoScenario, out_file: Path) -> dict[str, str]:
    """Copy every ``<vType>`` of ``sc``'s route and additional files (also those inside a
    ``vTypeDistribution``, without their ``probability``) and every stopping place (bus stop,
    parking area, ...: the vehicles' stops refer to them) into ``out_file``, an additional
    file for SUMO; returns type id -> vClass (SUMO's default ``passenger`` where unset)."""
    root = ET.Element("additional")
    classes: dict[str, str] = {}
    for path in (*sc.route_files, *sc.additional_files):
        with open_xml(path) as fh:
            for _ev, el in ET.iterparse(fh, events=("end",)):
                if el.tag in STOPPING_PLACES:
                    root.append(el)
                    continue
                if el.tag != "vType" or el.attrib.get("id") in classes:
                    continue
                el.attrib.pop("probability", None)
                classes[el.attrib["id"]] = el.attrib.get("vClass", "passenger")
                root.append(el)
    out_file.parent.mkdir(parents=True, exist_ok=True)
    ET.ElementTree(root).write(out_file, encoding="unicode")
    return classes


def free_time_s(d: RoadDesign, dem: Demand) -> np.ndarray:
    """Per vehicle, its route's travel time at the speed limits [s] (a movement at its
    approach's limit)."""
    g = d.graph
    out = np.zeros(dem.n)
    for v in range(dem.n):
        prev = -1
        for h in range(dem.routes.shape[1]):
            s = int(dem.routes[v, h])
            if s < 0:
                break
            seg = g.segments[s]
            out[v] += seg.length_m / seg.speed_limit_mps
            m = int(dem.route_moves[v, h])
            if m >= 0 and prev >= 0:
                out[v] += g.movements[m].length_m / g.segments[prev].speed_limit_mps
            prev = s
    return out


def boundary_delays(res: RunResult, d: RoadDesign, end_s: float,
                    unrouted_wait_s: tuple[float, ...] = ()) -> dict[str, object]:
    """The baselines' boundary on a ``--net`` run (:mod:`simulator_bridge.sumo.scenario_run`):
    every vehicle of the demand, its delay from its planned departure to its exit or to
    ``end_s`` less its free travel time over the distance it drove (a vehicle never inserted:
    the whole wait). ``unrouted_wait_s``: vehicles of the scenario that SUMO never inserted in
    the actuated run, so their routes are unknown; each counted never inserted with the wait
    it had there (from its planned departure to the end), the most it can have."""
    dem = res.demand
    free = free_time_s(d, dem)
    length = np.asarray(res.route_length_m, dtype=np.float64)
    exit_s = np.asarray(res.exit_s, dtype=np.float64)
    done = np.isfinite(exit_s)
    if res.end_remaining_m is not None:
        left = np.nan_to_num(np.asarray(res.end_remaining_m, dtype=np.float64), nan=0.0)
    else:
        left = np.zeros(dem.n)
    admitted = np.isfinite(np.asarray(res.admit_s, dtype=np.float64)) & (res.admit_s <= end_s)
    driven = np.where(done, length, np.where(admitted, np.clip(length - left, 0.0, None), 0.0))
    share = np.divide(driven, length, out=np.zeros(dem.n), where=length > 0)
    until = np.where(done, exit_s, end_s)
    delay = np.maximum(until - res.arrival_s - free * share, 0.0)
    unrouted = np.asarray(unrouted_wait_s, dtype=np.float64)
    delay = np.concatenate([delay, unrouted])
    n = int(dem.n) + unrouted.size
    km = float(driven.sum()) / 1000.0
    return {
        "vehicles_counted": n,
        "vehicles_arrived": int(done.sum()),
        "vehicles_unfinished": int((~done & admitted).sum()),
        "vehicles_undeparted": int((~done & ~admitted).sum()) + unrouted.size,
        "vehicles_unrouted": unrouted.size,
        "delay_s_mean": round(float(delay.mean()), 3) if n else None,
        "delay_s_total": round(float(delay.sum()), 1),
        "delay_s_per_km_mean": round(float(delay.sum()) / km, 3) if km > 0 else None,
        "distance_km_total": round(km, 3),
    }


__all__ = ["DESIGN", "ROUTES", "SPEED", "boundary_delays", "free_time_s", "kuramoto_blockers",
           "lane_chain_blocker", "scenario_vtypes", "slowest_wave_mps", "speed_blocker"]
