"""Can the method drive a SUMO scenario as given? The check, in words, before any run.

The method's SUMO path on an imported network (``kv2x sumo run --net``:
:func:`infrastructure.roads.design.design_road_graph` and
:func:`simulator_bridge.sumo.net_run.run_net`) models one lane per edge (``--lanes single``
refuses a multi-lane edge, ``rightmost`` drops the others) and draws its own demand
(:func:`simulator_bridge.sumo.net_plant.net_demand`: Poisson arrivals at one rate per entry
edge, routes along the designed movements, one vehicle type). Running a scenario *as given*
needs both the scenario's lanes and its own departures, routes and vehicle types, so
:func:`kuramoto_blockers` lists what stands in the way; a Kuramoto run is reported as not run,
with these reasons, never replaced by a run on other demand.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET

from simulator_bridge.sumo.sumocfg import SumoScenario
from simulator_bridge.sumo.sumocfg_demand import open_xml

#: Lane-level approaches (parallel wave trains, turn pockets) are issue 23's second part.
MULTI_LANE = "multi-lane approaches"
#: The --net path has no input for a given demand.
OWN_DEMAND = "the scenario's departures and routes"


def signal_approach_lanes(sc: SumoScenario) -> dict[str, int]:
    """Per signalised junction, the most lanes open to passenger cars on one incoming edge."""
    return _lanes(sc)[0]


def multi_lane_edges(sc: SumoScenario) -> list[str]:
    """Normal edges with more than one lane open to passenger cars (``kv2x design --net
    --lanes single`` refuses a network with any)."""
    return _lanes(sc)[1]


def _lanes(sc: SumoScenario) -> tuple[dict[str, int], list[str]]:
    signals: set[str] = set()
    lanes_of: dict[str, tuple[str, int]] = {}
    with open_xml(sc.net_file) as fh:
        for _ev, el in ET.iterparse(fh, events=("end",)):
            if el.tag == "edge" and el.attrib.get("function", "normal") == "normal":
                n = sum(1 for ln in el.iter("lane") if _allows_car(ln))
                lanes_of[el.attrib["id"]] = (el.attrib.get("to", ""), n)
                el.clear()
            elif el.tag == "junction":
                if el.attrib.get("type", "").startswith("traffic_light"):
                    signals.add(el.attrib["id"])
                el.clear()
    out: dict[str, int] = {j: 0 for j in signals}
    for to, n in lanes_of.values():
        if to in out:
            out[to] = max(out[to], n)
    multi = sorted(e for e, (_to, n) in lanes_of.items() if n > 1)
    return dict(sorted(out.items())), multi


def _allows_car(lane: ET.Element) -> bool:
    allow = lane.attrib.get("allow")
    if allow is not None:
        return "passenger" in allow.split() or allow == "all"
    return "passenger" not in lane.attrib.get("disallow", "").split()


def kuramoto_blockers(sc: SumoScenario) -> dict[str, str]:
    """What keeps the method from driving ``sc`` as given: cause -> explanation (empty: none)."""
    lanes = signal_approach_lanes(sc)
    multi = {j: n for j, n in lanes.items() if n > 1}
    out: dict[str, str] = {}
    if multi:
        shown = ", ".join(f"{j} ({n} lanes)" for j, n in list(multi.items())[:8])
        more = f", and {len(multi) - 8} more" if len(multi) > 8 else ""
        out[MULTI_LANE] = (
            f"{len(multi)} of {len(lanes)} signalised junctions have multi-lane approaches "
            f"({shown}{more}); the --net path models one lane per edge (lane-level control "
            "is not built)"
        )
    edges = multi_lane_edges(sc)
    if edges and not multi:
        out[MULTI_LANE] = (
            f"{len(edges)} edges have several car lanes (e.g. {', '.join(edges[:4])}); the "
            "--net design models single-lane roads (--lanes rightmost would drop lanes the "
            "scenario's vehicles use)"
        )
    out[OWN_DEMAND] = (
        "the --net path (simulator_bridge/sumo/net_run.py) draws its own Poisson arrivals per "
        "entry edge with one vehicle type (net_plant.net_demand) and takes no route file, so "
        "it cannot drive the scenario's own vehicles (departures, routes, vehicle types)"
    )
    return out


__all__ = ["MULTI_LANE", "OWN_DEMAND", "kuramoto_blockers", "multi_lane_edges",
           "signal_approach_lanes"]
