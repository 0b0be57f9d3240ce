"""The lane-level road graph of a SUMO network: every car lane a segment, every lane connection
a movement, the conflicts between lane connections from SUMO's own foe matrix (issue 23).

:func:`simulator_bridge.sumo.net_import.read_sumo_net` reads every lane of every edge and
every connection between car lanes with its junction's ``request`` row (``foes``: the
connections it conflicts with, ``response``: those it yields to). The edge-level model of
:func:`infrastructure.roads.graph.road_graph` keeps one lane per edge; here every lane becomes
a one-lane edge of its own (:func:`lane_level`: its id is the SUMO lane id, e.g. ``WC_1``), so
the same pure conversion builds a graph whose segments are lanes and whose movements and
conflicts are SUMO's lane connections and foe pairs. Two connections from different lanes of
one edge that SUMO does not list as foes are parallel (no conflict); two that reach the same
exit lane merge. Each lane is then its own wave train under the design.

:func:`phase_lane_fans` marks as phased, besides the edge-level matching, every connection
without a single foe whose exit lane receives no other phased connection (a lane fan-out such
as one lane splitting into three turn lanes: continuity holds into each of them).
:func:`plan_lanes` fixes a vehicle's lanes along its edge route so that each lane leads by a
connection into the next (the lane choice is made before every box, none inside one).
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

from infrastructure.roads.graph import RawEdge, RawNet, RoadGraph, road_graph

#: The lane policy recorded on a lane-level graph.
LANE_LEVEL = "lanes"


def lane_edge(lane_id: str) -> tuple[str, int]:
    """The edge id and SUMO lane index of a lane id (``edge_index``)."""
    edge, _, idx = lane_id.rpartition("_")
    return edge, int(idx)


def lane_level(raw: RawNet) -> RawNet:
    """``raw`` with every car lane as a one-lane edge of its own (id: the lane id) and every
    link between those (same junction, request index, foes and response)."""
    edges: list[RawEdge] = []
    lane_of: dict[tuple[str, int], str] = {}
    for e in raw.edges:
        for pos, ln in enumerate(e.lanes):
            edges.append(RawEdge(ln.id, e.from_node, e.to_node, (ln,)))
            lane_of[(e.id, pos)] = ln.id
    links = [
        dataclasses.replace(lk, from_edge=lane_of[(lk.from_edge, lk.from_lane)], from_lane=0,
                            to_edge=lane_of[(lk.to_edge, lk.to_lane)], to_lane=0)
        for lk in raw.links
        if (lk.from_edge, lk.from_lane) in lane_of and (lk.to_edge, lk.to_lane) in lane_of
    ]
    return RawNet(raw.source, tuple(edges), tuple(links))


def phase_lane_fans(g: RoadGraph) -> RoadGraph:
    """``g`` with every movement that has no conflict and whose exit lane receives no phased
    movement marked phased (module docstring)."""
    in_conflict = {c.move_a for c in g.conflicts} | {c.move_b for c in g.conflicts}
    fed = {m.to_segment for m in g.movements if m.phased}
    moves = list(g.movements)
    for k, m in enumerate(moves):
        if (not m.phased and m.index not in in_conflict and m.to_segment not in fed
                and m.direction not in ("t", "T")):
            moves[k] = dataclasses.replace(m, phased=True)
            fed.add(m.to_segment)
    return dataclasses.replace(g, movements=tuple(moves), lane_policy=LANE_LEVEL)


def lane_road_graph(raw: RawNet) -> RoadGraph:
    """The lane-level graph of ``raw`` (module docstring); raises
    :class:`infrastructure.roads.graph.RoadGraphError` like :func:`road_graph`."""
    return phase_lane_fans(road_graph(lane_level(raw), "single"))


def read_lane_graph(net_file: str | Path) -> RoadGraph:
    """Read ``net_file`` with sumolib and build its lane-level graph."""
    from simulator_bridge.sumo.net_import import read_sumo_net

    return lane_road_graph(read_sumo_net(net_file))


def lane_conflicts(g: RoadGraph, junction: str) -> dict[tuple[str, str], tuple[str, str]]:
    """The conflicts at ``junction`` by lane connection: ``(from lane->to lane, the other)``
    (ordered pair, smaller first) -> (kind, the yielding connection or ``""``)."""
    out: dict[tuple[str, str], tuple[str, str]] = {}
    for c in g.conflicts:
        if c.junction != junction:
            continue
        a, b = (_name(g, c.move_a), _name(g, c.move_b))
        y = _name(g, c.yielder) if c.yielder >= 0 else ""
        out[(a, b) if a < b else (b, a)] = (c.kind, y)
    return out


def _name(g: RoadGraph, m: int) -> str:
    mv = g.movements[m]
    return f"{g.segments[mv.from_segment].lane_id}->{g.segments[mv.to_segment].lane_id}"


def plan_lanes(g: RoadGraph, edges: tuple[str, ...]) -> list[int] | None:
    """The lane segments of an edge route: on every edge a lane with a connection into the
    lane chosen on the next edge (the rightmost such lane; the exit edge's rightmost lane
    that the chain reaches). None when no chain of connections follows the route."""
    by_edge: dict[str, list[int]] = {}
    for s in g.segments:
        by_edge.setdefault(lane_edge(s.lane_id)[0], []).append(s.index)
    for segs in by_edge.values():
        segs.sort(key=lambda k: lane_edge(g.segments[k].lane_id)[1])
    into: dict[int, set[int]] = {}
    for m in g.movements:
        into.setdefault(m.from_segment, set()).add(m.to_segment)
    if not edges or any(e not in by_edge for e in edges):
        return None
    # backwards: the lanes of each edge from which the rest of the route can be driven
    ok: list[list[int]] = [[] for _ in edges]
    ok[-1] = list(by_edge[edges[-1]])
    for h in range(len(edges) - 2, -1, -1):
        nxt = set(ok[h + 1])
        ok[h] = [s for s in by_edge[edges[h]] if into.get(s, set()) & nxt]
        if not ok[h]:
            return None
    out = [ok[0][0]]
    for h in range(1, len(edges)):
        reach = into.get(out[-1], set())
        out.append(next(s for s in ok[h] if s in reach))
    return out


__all__ = ["LANE_LEVEL", "lane_conflicts", "lane_edge", "lane_level", "lane_road_graph",
           "phase_lane_fans", "plan_lanes", "read_lane_graph"]
