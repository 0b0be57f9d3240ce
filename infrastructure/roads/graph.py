"""A general road network for the offset designer: single-lane segments, movements through
junction boxes and the conflicts between them (issue 14, ``kv2x design --net``).

The grid model of :mod:`agent.design.network` has one-way two-road boxes; a network read from SUMO
has
two-way roads, T-junctions, left turns and more than two conflicting flows. This module holds
the plain description a reader fills in (:class:`RawNet`: lanes, links with their internal
lanes, and the foes of every link as SUMO's junction logic states them) and the pure
conversion :func:`road_graph` to the designer's model (:class:`RoadGraph`):

* a *segment* is the modelled lane of a road edge (one lane per edge: a multi-lane edge is
  refused unless the lane policy ``rightmost`` is stated, which models every edge by its lane 0
  and keeps only the links from and to lane 0);
* a *movement* is a link from one segment to the next through a junction box; its box path is
  the sum of its internal lanes' lengths;
* every junction's movements are matched so that each approach continues in phase into at most
  one exit and each exit receives at most one phased movement (greedy, straightest first: SUMO
  direction ``s``, then by the absolute turn angle; U-turns never): those are the *phased*
  movements (continuity, eq. continuity). Every other movement is *unphased* and gets a stated
  fallback (see :mod:`infrastructure.roads.design`);
* a *conflict* is a pair of foe links (SUMO's ``foes`` bits of the junction's ``request``
  rows), with the distance from each stop line to the conflict point along the internal lane
  shapes (the closest approach of the two paths: a crossing point, or where they merge), scaled
  to the internal lanes' stated lengths, and which of the two must yield (SUMO's ``response``).

No I/O: the SUMO reader is :mod:`simulator_bridge.sumo.net_import`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

Point = tuple[float, float]
LanePolicy = Literal["single", "rightmost"]
LANE_POLICIES: tuple[str, ...] = ("single", "rightmost")

#: Paths closer than this [m] meet (a crossing or a merge point).
MEET_M = 0.5


class RoadGraphError(ValueError):
    """The network cannot be modelled; the message names the edge, link or junction."""


@dataclass(frozen=True)
class RawLane:
    """A lane as the reader found it (normal or internal)."""

    id: str
    length_m: float
    speed_mps: float
    shape: tuple[Point, ...]


@dataclass(frozen=True)
class RawEdge:
    """A normal edge with its lanes for cars (index 0 = rightmost)."""

    id: str
    from_node: str
    to_node: str
    lanes: tuple[RawLane, ...]


@dataclass(frozen=True)
class RawLink:
    """A connection through junction ``junction`` (its request ``index``) from a lane of
    ``from_edge`` to a lane of ``to_edge`` along the internal lanes ``via``."""

    junction: str
    index: int
    from_edge: str
    from_lane: int
    to_edge: str
    to_lane: int
    direction: str  # SUMO's dir: s, l, r, L, R, t, T, invalid
    via: tuple[RawLane, ...]
    foes: frozenset[int]  # request indices of the links it conflicts with
    yields_to: frozenset[int]  # request indices that have priority over it (response)


@dataclass(frozen=True)
class RawNet:
    """What a SUMO network reader hands to :func:`road_graph`."""

    source: str
    edges: tuple[RawEdge, ...]
    links: tuple[RawLink, ...]


@dataclass(frozen=True)
class RoadSegment:
    """The modelled lane of one edge."""

    index: int
    id: str  # the edge id
    lane_id: str
    length_m: float
    speed_limit_mps: float
    kind: str  # "entry" (no movement leads into it), "exit" (none leaves it), "link"
    from_node: str
    to_node: str


@dataclass(frozen=True)
class RoadMovement:
    """A path through a box from one segment to the next."""

    index: int
    junction: str
    link_index: int
    from_segment: int
    to_segment: int
    direction: str
    turn_deg: float  # signed heading change, + = left
    length_m: float  # box path: the internal lanes' lengths
    phased: bool  # continuity holds across it (the matching above)


@dataclass(frozen=True)
class RoadConflict:
    """Foe movements ``a`` and ``b``; they meet ``dist_a_m`` / ``dist_b_m`` past their stop
    lines."""

    junction: str
    move_a: int
    move_b: int
    dist_a_m: float
    dist_b_m: float
    kind: str  # "merging" (same exit lane) or "crossing"
    yielder: int  # the movement that must yield by SUMO's response (-1: neither / both)


@dataclass(frozen=True)
class RoadGraph:
    """The designer's network: segments, movements, conflicts."""

    source: str
    lane_policy: str
    segments: tuple[RoadSegment, ...]
    movements: tuple[RoadMovement, ...]
    conflicts: tuple[RoadConflict, ...]
    junctions: tuple[str, ...]
    #: Links left out by the lane policy (from or to a lane other than 0), "from->to" ids.
    links_not_modelled: tuple[str, ...] = ()

    def segment(self, seg_id: str) -> RoadSegment:
        """Segment by edge id."""
        for s in self.segments:
            if s.id == seg_id:
                return s
        raise KeyError(f"unknown segment {seg_id!r}")


# ---------------------------------------------------------------------------- geometry
def polyline_length(shape: tuple[Point, ...]) -> float:
    """Length of a polyline [m]."""
    return sum(math.dist(a, b) for a, b in zip(shape[:-1], shape[1:], strict=True))


def _closest_on_segments(p1: Point, p2: Point, q1: Point, q2: Point) -> tuple[float, float, float]:
    """Closest points of segments p1p2 and q1q2: (distance, s, t) with s, t in [0, 1]."""
    dx, dy = p2[0] - p1[0], p2[1] - p1[1]
    ex, ey = q2[0] - q1[0], q2[1] - q1[1]
    rx, ry = p1[0] - q1[0], p1[1] - q1[1]
    a, e = dx * dx + dy * dy, ex * ex + ey * ey
    f = ex * rx + ey * ry
    if a <= 1e-18 and e <= 1e-18:
        return math.hypot(rx, ry), 0.0, 0.0
    if a <= 1e-18:
        s, t = 0.0, min(max(f / e, 0.0), 1.0)
    else:
        c = dx * rx + dy * ry
        if e <= 1e-18:
            s, t = min(max(-c / a, 0.0), 1.0), 0.0
        else:
            b = dx * ex + dy * ey
            den = a * e - b * b
            s = min(max((b * f - c * e) / den, 0.0), 1.0) if den > 1e-18 else 0.0
            t = (b * s + f) / e
            if t < 0.0:
                t, s = 0.0, min(max(-c / a, 0.0), 1.0)
            elif t > 1.0:
                t, s = 1.0, min(max((b - c) / a, 0.0), 1.0)
    px, py = p1[0] + dx * s, p1[1] + dy * s
    qx, qy = q1[0] + ex * t, q1[1] + ey * t
    return math.hypot(px - qx, py - qy), s, t


def meeting_point(a: tuple[Point, ...], b: tuple[Point, ...]) -> tuple[float, float, float]:
    """Where two paths come closest: (gap [m], distance along ``a`` [m], along ``b`` [m]). The
    first point (along ``a``) within :data:`MEET_M` wins, else the closest approach."""
    best = (math.inf, 0.0, 0.0)
    along_a = 0.0
    for i in range(len(a) - 1):
        la = math.dist(a[i], a[i + 1])
        along_b = 0.0
        for j in range(len(b) - 1):
            lb = math.dist(b[j], b[j + 1])
            gap, s, t = _closest_on_segments(a[i], a[i + 1], b[j], b[j + 1])
            cand = (gap, along_a + s * la, along_b + t * lb)
            if gap <= MEET_M:
                return cand
            if gap < best[0]:
                best = cand
            along_b += lb
        along_a += la
    return best


def _heading(p: Point, q: Point) -> float:
    return math.atan2(q[1] - p[1], q[0] - p[0])


def turn_angle_deg(from_shape: tuple[Point, ...], to_shape: tuple[Point, ...]) -> float:
    """Heading change from the end of ``from_shape`` to the start of ``to_shape`` [deg], + left."""
    if len(from_shape) < 2 or len(to_shape) < 2:
        return 0.0
    d = _heading(to_shape[0], to_shape[1]) - _heading(from_shape[-2], from_shape[-1])
    return math.degrees(math.atan2(math.sin(d), math.cos(d)))


def _chain_shape(via: tuple[RawLane, ...]) -> tuple[Point, ...]:
    pts: list[Point] = []
    for lane in via:
        for p in lane.shape:
            if not pts or math.dist(pts[-1], p) > 1e-9:
                pts.append(p)
    return tuple(pts)


# ---------------------------------------------------------------------------- conversion
def _modelled_lane(edge: RawEdge, policy: str) -> RawLane:
    if policy not in LANE_POLICIES:
        raise RoadGraphError(f"lane policy {policy!r} is not one of {list(LANE_POLICIES)}")
    if len(edge.lanes) > 1 and policy == "single":
        raise RoadGraphError(
            f"edge {edge.id!r} has {len(edge.lanes)} lanes; kv2x design models single-lane roads "
            "(--lanes rightmost models every edge by its rightmost lane)"
        )
    return edge.lanes[0]


def _phased_links(links: list[RawLink], turn: dict[int, float]) -> set[int]:
    """Greedy matching per junction: straightest first, one phased link per approach and per
    exit, no U-turns. ``links`` are the modelled links; returns their positions."""
    order = sorted(
        (k for k, lk in enumerate(links) if lk.direction not in ("t", "T")),
        key=lambda k: (links[k].direction != "s", abs(turn[k]), links[k].junction,
                       links[k].index),
    )
    used_from: set[str] = set()
    used_to: set[str] = set()
    out: set[int] = set()
    for k in order:
        lk = links[k]
        if lk.from_edge in used_from or lk.to_edge in used_to:
            continue
        used_from.add(lk.from_edge)
        used_to.add(lk.to_edge)
        out.add(k)
    return out


def road_graph(raw: RawNet, lane_policy: str = "single") -> RoadGraph:
    """The designer's model of ``raw`` (see the module docstring). Raises
    :class:`RoadGraphError` naming the edge of a refused multi-lane road, or when nothing can
    be designed (no junction with a movement)."""
    if not raw.edges:
        raise RoadGraphError(f"{raw.source}: the network has no road edge for cars")
    lanes = {e.id: _modelled_lane(e, lane_policy) for e in raw.edges}
    edges = {e.id: e for e in raw.edges}
    dropped: list[str] = []
    links: list[RawLink] = []
    for lk in raw.links:
        if lk.from_edge not in edges or lk.to_edge not in edges:
            continue  # a link from or to an edge without car lanes
        if lk.from_lane != 0 or lk.to_lane != 0:
            dropped.append(f"{lk.from_edge}_{lk.from_lane}->{lk.to_edge}_{lk.to_lane}")
            continue
        links.append(lk)
    if not links:
        raise RoadGraphError(f"{raw.source}: no junction has a movement between car lanes")
    has_in = {lk.to_edge for lk in links}
    has_out = {lk.from_edge for lk in links}
    seg_ids = sorted(edges)
    seg_index = {sid: k for k, sid in enumerate(seg_ids)}
    segments = []
    for sid in seg_ids:
        e, lane = edges[sid], lanes[sid]
        kind = "entry" if sid not in has_in else "exit" if sid not in has_out else "link"
        segments.append(
            RoadSegment(
                seg_index[sid], sid, lane.id, lane.length_m, lane.speed_mps, kind, e.from_node,
                e.to_node,
            )
        )
    links.sort(key=lambda lk: (lk.junction, lk.index))
    turn = {
        k: turn_angle_deg(lanes[lk.from_edge].shape, lanes[lk.to_edge].shape)
        for k, lk in enumerate(links)
    }
    phased = _phased_links(links, turn)
    movements = [
        RoadMovement(
            k, lk.junction, lk.index, seg_index[lk.from_edge], seg_index[lk.to_edge],
            lk.direction, round(turn[k], 6), sum(v.length_m for v in lk.via), k in phased,
        )
        for k, lk in enumerate(links)
    ]
    by_key = {(lk.junction, lk.index): k for k, lk in enumerate(links)}
    conflicts = []
    for k, lk in enumerate(links):
        for foe in sorted(lk.foes):
            j = by_key.get((lk.junction, foe))
            if j is None or j <= k:
                continue  # each pair once; a foe on a lane not modelled is not a conflict here
            other = links[j]
            if other.from_edge == lk.from_edge:
                continue  # same approach lane: the car-following order, not a box conflict
            conflicts.append(_conflict(k, lk, j, other, movements))
    junctions = tuple(sorted({m.junction for m in movements}))
    return RoadGraph(
        raw.source, lane_policy, tuple(segments), tuple(movements), tuple(conflicts), junctions,
        tuple(sorted(dropped)),
    )


def _conflict(k: int, a: RawLink, j: int, b: RawLink, moves: list[RoadMovement]) -> RoadConflict:
    len_a, len_b = moves[k].length_m, moves[j].length_m
    if a.to_edge == b.to_edge:
        da, db, kind = len_a, len_b, "merging"
    else:
        sa, sb = _chain_shape(a.via), _chain_shape(b.via)
        if len(sa) < 2 or len(sb) < 2:
            da, db = len_a / 2.0, len_b / 2.0  # no shapes: the box middle
        else:
            _, ga, gb = meeting_point(sa, sb)
            geo_a, geo_b = polyline_length(sa), polyline_length(sb)
            da = ga * len_a / geo_a if geo_a > 0 else 0.0
            db = gb * len_b / geo_b if geo_b > 0 else 0.0
        kind = "crossing"
    a_yields, b_yields = b.index in a.yields_to, a.index in b.yields_to
    yielder = k if a_yields and not b_yields else j if b_yields and not a_yields else -1
    return RoadConflict(a.junction, k, j, da, db, kind, yielder)


__all__ = [
    "LANE_POLICIES",
    "RawEdge",
    "RawLane",
    "RawLink",
    "RawNet",
    "RoadConflict",
    "RoadGraph",
    "RoadGraphError",
    "RoadMovement",
    "RoadSegment",
    "meeting_point",
    "road_graph",
    "turn_angle_deg",
]
