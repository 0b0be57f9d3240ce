"""Road-network model and the grid builder (paper Section IV, Fig. networkDiagram).

Geometry conventions
--------------------
* Roads are one-way and single-lane; each road is cut into segments: an entry segment, links
  between intersections, and an exit segment. Headings are unit vectors in one Cartesian frame
  (x east, y north); intersection ``I{row}{col}`` is centred at ``(col * P, -row * P)`` with
  ``P = link + box``.
* A vehicle's position on a segment is the signed distance ``s`` to the segment's stop line
  (negative before it). A segment's mapping also covers the intersection box that leads into it:
  a vehicle that crosses a stop line belongs at once to its next segment, at
  ``s = -(L_next + box path length)`` (this is the paper's continuity convention,
  ``g_2^{-1}(L_2 + A_1A_1')``). Exit segments end at a virtual stop line at the network edge.
* Each intersection has a horizontal and a vertical approach; crossing straight movements meet at
  the collision point ``C`` in the box centre, ``A1C = B3C = box / 2``. A right turn is a quarter
  circle of radius ``box / 2`` from the approach's box edge to the crossing road's exit edge.
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from dataclasses import dataclass, field
from enum import IntEnum
from typing import TYPE_CHECKING

import numpy as np

from agent.arrays import FloatArray, IntArray

if TYPE_CHECKING:
    from agent.scenario.specs import GridSpec


HEADINGS: dict[str, tuple[float, float]] = {
    "E": (1.0, 0.0),
    "W": (-1.0, 0.0),
    "N": (0.0, 1.0),
    "S": (0.0, -1.0),
}
RIGHT_OF: dict[str, str] = {"E": "S", "S": "W", "W": "N", "N": "E"}


class SegmentKind(IntEnum):
    """Where a segment sits on its road."""

    ENTRY = 0
    LINK = 1
    EXIT = 2


class MovementKind(IntEnum):
    """Movement through an intersection box."""

    STRAIGHT = 0
    RIGHT = 1


class Axis(IntEnum):
    """Orientation of a road."""

    HORIZONTAL = 0
    VERTICAL = 1


@dataclass(frozen=True)
class Segment:
    """One-way single-lane road segment ending at a stop line (or at the network edge)."""

    index: int
    id: str
    road: str
    axis: Axis
    kind: SegmentKind
    heading: str
    length_m: float
    start_xy: tuple[float, float]
    stop_xy: tuple[float, float]
    upstream: int  # intersection index, -1 for an entry segment
    downstream: int  # intersection index, -1 for an exit segment


@dataclass(frozen=True)
class Movement:
    """A path through an intersection box from one segment to the next."""

    index: int
    intersection: int
    kind: MovementKind
    from_segment: int
    to_segment: int
    length_m: float
    #: Distance from the stop line to the collision point C [m] (straight movements only).
    to_conflict_m: float


@dataclass(frozen=True)
class Intersection:
    """An unsignalised intersection of one horizontal and one vertical one-way road."""

    index: int
    id: str
    row: int
    col: int
    center_xy: tuple[float, float]
    box_m: float
    approach_h: int  # segment index of the horizontal approach
    approach_v: int  # segment index of the vertical approach
    exit_h: int
    exit_v: int
    movements: tuple[int, ...]


@dataclass
class Network:
    """Intersections, segments and movements, with arrays for vectorised stepping."""

    segments: list[Segment]
    intersections: list[Intersection]
    movements: list[Movement]
    seg_index: dict[str, int] = field(default_factory=dict)
    # Arrays (built in __post_init__), indexed by segment:
    length_m: FloatArray = field(init=False)
    next_straight: IntArray = field(init=False)  # segment index or -1
    next_right: IntArray = field(init=False)  # segment index or -1
    move_straight: IntArray = field(init=False)  # movement index or -1
    move_right: IntArray = field(init=False)
    axis: IntArray = field(init=False)
    upstream: IntArray = field(init=False)  # intersection at the segment's start, -1 none
    downstream: IntArray = field(init=False)  # intersection at the segment's end, -1 none
    move_length_m: FloatArray = field(init=False)  # indexed by movement

    def __post_init__(self) -> None:
        self.seg_index = {s.id: s.index for s in self.segments}
        n = len(self.segments)
        self.length_m = np.array([s.length_m for s in self.segments])
        self.axis = np.array([int(s.axis) for s in self.segments], dtype=np.int64)
        self.upstream = np.array([s.upstream for s in self.segments], dtype=np.int64)
        self.downstream = np.array([s.downstream for s in self.segments], dtype=np.int64)
        self.next_straight = np.full(n, -1, dtype=np.int64)
        self.next_right = np.full(n, -1, dtype=np.int64)
        self.move_straight = np.full(n, -1, dtype=np.int64)
        self.move_right = np.full(n, -1, dtype=np.int64)
        for m in self.movements:
            if m.kind == MovementKind.STRAIGHT:
                self.next_straight[m.from_segment] = m.to_segment
                self.move_straight[m.from_segment] = m.index
            else:
                self.next_right[m.from_segment] = m.to_segment
                self.move_right[m.from_segment] = m.index
        self.move_length_m = np.array([m.length_m for m in self.movements])

    @property
    def entries(self) -> list[int]:
        """Indices of the entry segments."""
        return [s.index for s in self.segments if s.kind == SegmentKind.ENTRY]

    def straight_movements(self, inter: Intersection) -> Iterator[tuple[Movement, Segment]]:
        """The straight movements through ``inter``, in its order, each with its downstream
        segment."""
        for m_idx in inter.movements:
            m = self.movements[m_idx]
            if m.kind == MovementKind.STRAIGHT:
                yield m, self.segments[m.to_segment]

    def segment(self, seg_id: str) -> Segment:
        """Segment by id; a clear error for an unknown id."""
        try:
            return self.segments[self.seg_index[seg_id]]
        except KeyError:
            raise KeyError(
                f"unknown segment id {seg_id!r}; known: {sorted(self.seg_index)}"
            ) from None

    # ------------------------------------------------------------------ geometry
    def xy(self, seg: IntArray, s_m: FloatArray, move: IntArray) -> FloatArray:
        """Cartesian position (N, 2) [m] of vehicles at ``s_m`` on ``seg`` entered by ``move``.

        ``move`` is the movement that led into the segment (-1 for an entry segment); it gives
        the box geometry while ``s < -L``.
        """
        seg = np.asarray(seg, dtype=np.int64)
        s = np.asarray(s_m, dtype=np.float64)
        out = np.empty((seg.size, 2))
        for j in (0, 1):  # per coordinate, stop + heading * s (no (N, 2) temporaries)
            np.add(self._stop_xy[:, j][seg], self._heading[:, j][seg] * s, out=out[:, j])
        in_box = (s < -self.length_m[seg]) & (move >= 0)
        if in_box.any():
            idx = np.flatnonzero(in_box)
            mv = move[idx]
            prog = s[idx] + self.length_m[seg[idx]] + self.move_length_m[mv]
            prog = np.clip(prog, 0.0, self.move_length_m[mv])
            entry = self._move_entry[mv]
            h_in = self._move_h_in[mv]
            h_out = self._move_h_out[mv]
            rad = self._move_radius[mv]
            straight = rad <= 0
            pos = np.empty((idx.size, 2))
            pos[straight] = entry[straight] + h_in[straight] * prog[straight, None]
            turn = ~straight
            if turn.any():
                r = rad[turn]
                alpha = prog[turn] / r
                centre = entry[turn] + h_out[turn] * r[:, None]
                pos[turn] = (
                    centre
                    - h_out[turn] * (r * np.cos(alpha))[:, None]
                    + h_in[turn] * (r * np.sin(alpha))[:, None]
                )
            out[idx] = pos
        return out

    def heading_xy(self, seg: IntArray, s_m: FloatArray, move: IntArray) -> FloatArray:
        """Unit heading (N, 2) of vehicles (tangent of the path, including box arcs)."""
        seg = np.asarray(seg, dtype=np.int64)
        s = np.asarray(s_m, dtype=np.float64)
        out = self._heading[seg].copy()
        in_box = (s < -self.length_m[seg]) & (move >= 0)
        if in_box.any():
            idx = np.flatnonzero(in_box)
            mv = move[idx]
            rad = self._move_radius[mv]
            turn = rad > 0
            if turn.any():
                j = idx[turn]
                m2 = mv[turn]
                prog = s[j] + self.length_m[seg[j]] + self.move_length_m[m2]
                alpha = np.clip(prog, 0.0, self.move_length_m[m2]) / rad[turn]
                out[j] = (
                    self._move_h_out[m2] * np.sin(alpha)[:, None]
                    + self._move_h_in[m2] * np.cos(alpha)[:, None]
                )
            st = ~turn
            out[idx[st]] = self._move_h_in[mv[st]]
        return out

    def _build_geometry(self) -> None:
        self._stop_xy = np.array([s.stop_xy for s in self.segments])
        self._heading = np.array([HEADINGS[s.heading] for s in self.segments])
        entry = []
        h_in = []
        h_out = []
        radius = []
        for m in self.movements:
            a = self.segments[m.from_segment]
            b = self.segments[m.to_segment]
            entry.append(a.stop_xy)
            h_in.append(HEADINGS[a.heading])
            h_out.append(HEADINGS[b.heading])
            box = self.intersections[m.intersection].box_m
            radius.append(box / 2.0 if m.kind == MovementKind.RIGHT else 0.0)
        self._move_entry = np.array(entry).reshape(-1, 2)
        self._move_h_in = np.array(h_in).reshape(-1, 2)
        self._move_h_out = np.array(h_out).reshape(-1, 2)
        self._move_radius = np.array(radius)

    # ------------------------------------------------------------------ description
    def describe(self) -> dict[str, object]:
        """JSON-ready description of the network."""
        return {
            "intersections": [
                {
                    "id": i.id,
                    "row": i.row,
                    "col": i.col,
                    "center_xy_m": list(i.center_xy),
                    "box_m": i.box_m,
                    "approaches": [self.segments[i.approach_h].id, self.segments[i.approach_v].id],
                    "movements": [
                        {
                            "kind": self.movements[m].kind.name.lower(),
                            "from": self.segments[self.movements[m].from_segment].id,
                            "to": self.segments[self.movements[m].to_segment].id,
                            "length_m": round(self.movements[m].length_m, 6),
                        }
                        for m in i.movements
                    ],
                }
                for i in self.intersections
            ],
            "segments": [
                {
                    "id": s.id,
                    "road": s.road,
                    "axis": s.axis.name.lower(),
                    "kind": s.kind.name.lower(),
                    "heading": s.heading,
                    "length_m": s.length_m,
                    "start_xy_m": list(s.start_xy),
                    "stop_xy_m": list(s.stop_xy),
                    "upstream": self.intersections[s.upstream].id if s.upstream >= 0 else None,
                    "downstream": self.intersections[s.downstream].id
                    if s.downstream >= 0
                    else None,
                }
                for s in self.segments
            ],
        }


def build_grid(spec: GridSpec) -> Network:
    """Build a grid of one-way roads from ``spec``.

    Row ``r`` runs east when ``r`` is even (west when odd, for ``alternating``); column ``c`` runs
    south when ``c`` is even (north when odd). With one-way roads each intersection has exactly one
    right turn (from the road whose right-hand side is the other road's direction); alternating
    directions give every road both turning-in and turning-out flows, like a Manhattan grid.
    """
    grid = _GridBuilder(spec)
    grid.add_roads()
    grid.add_intersections()
    return grid.network()


class _GridBuilder:
    """The segments, intersections and movements of :func:`build_grid`, added road by road and
    node by node."""

    def __init__(self, spec: GridSpec) -> None:
        self.spec = spec
        # Intersection ids "I<row><col>", the digits padded to the widest index so that ids stay
        # unique on grids over 10 x 10 ("I0111" and "I1101", not "I111" twice); "I00".."I99".
        self.width = len(str(max(spec.rows, spec.cols) - 1))
        self.pitch = spec.link_length_m + spec.box_length_m
        self.half = spec.box_length_m / 2.0
        self.segments: list[Segment] = []
        # intersection (r, c) -> approach / exit segment per axis
        self.approach: dict[tuple[int, int, Axis], int] = {}
        self.leaving: dict[tuple[int, int, Axis], int] = {}
        self.intersections: list[Intersection] = []
        self.movements: list[Movement] = []
        self.node_index: dict[tuple[int, int], int] = {}

    def center(self, r: int, c: int) -> tuple[float, float]:
        return (c * self.pitch, -r * self.pitch)

    def add_roads(self) -> None:
        """One road per row (east on even rows, or all for ``uniform``) and per column (south
        on even columns, or all)."""
        spec = self.spec
        for r in range(spec.rows):
            east = spec.directions == "uniform" or r % 2 == 0
            cols = list(range(spec.cols)) if east else list(range(spec.cols - 1, -1, -1))
            self.add_road(f"H{r}", Axis.HORIZONTAL, "E" if east else "W", [(r, c) for c in cols])
        for c in range(spec.cols):
            south = spec.directions == "uniform" or c % 2 == 0
            rows = list(range(spec.rows)) if south else list(range(spec.rows - 1, -1, -1))
            self.add_road(f"V{c}", Axis.VERTICAL, "S" if south else "N", [(r, c) for r in rows])

    def _segment_kind(self, seg_id: str, k: int, n_nodes: int) -> tuple[SegmentKind, float]:
        """Segment ``k`` of a road through ``n_nodes`` nodes: its kind and length [m]."""
        spec = self.spec
        if k == 0:
            kind, default_len = SegmentKind.ENTRY, spec.entry_length_m
        elif k == n_nodes:
            kind, default_len = SegmentKind.EXIT, spec.exit_length_m
        else:
            kind, default_len = SegmentKind.LINK, spec.link_length_m
        return kind, float(spec.link_length_overrides_m.get(seg_id, default_len))

    def add_road(self, road: str, axis: Axis, heading: str, nodes: list[tuple[int, int]]) -> None:
        """The segments of one road through ``nodes`` (in driving order), entry to exit."""
        hx, hy = HEADINGS[heading]
        half = self.half
        n_nodes = len(nodes)
        for k in range(n_nodes + 1):
            seg_id = f"{road}-{k}"
            kind, length = self._segment_kind(seg_id, k, n_nodes)
            if k < n_nodes:
                cx, cy = self.center(*nodes[k])
                stop = (cx - hx * half, cy - hy * half)
            else:
                px, py = self.center(*nodes[-1])
                stop = (px + hx * (half + length), py + hy * (half + length))
            start = (stop[0] - hx * length, stop[1] - hy * length)
            idx = len(self.segments)
            self.segments.append(
                Segment(
                    index=idx,
                    id=seg_id,
                    road=road,
                    axis=axis,
                    kind=kind,
                    heading=heading,
                    length_m=length,
                    start_xy=start,
                    stop_xy=stop,
                    upstream=-1,  # filled in network()
                    downstream=-1,
                )
            )
            if k < n_nodes:
                self.approach[(*nodes[k], axis)] = idx
            if k > 0:
                self.leaving[(*nodes[k - 1], axis)] = idx

    def add_intersections(self) -> None:
        """Every node's intersection with its two straight movements and its right turns."""
        for r in range(self.spec.rows):
            for c in range(self.spec.cols):
                self.add_intersection(r, c)

    def _add_movement(self, i_idx: int, kind: MovementKind, a_seg: int, e_seg: int,
                      length_m: float, to_conflict_m: float) -> int:
        self.movements.append(
            Movement(len(self.movements), i_idx, kind, a_seg, e_seg, length_m, to_conflict_m)
        )
        return self.movements[-1].index

    def add_intersection(self, r: int, c: int) -> None:
        spec, half, segments = self.spec, self.half, self.segments
        i_idx = len(self.intersections)
        self.node_index[(r, c)] = i_idx
        ah, av = self.approach[(r, c, Axis.HORIZONTAL)], self.approach[(r, c, Axis.VERTICAL)]
        eh, ev = self.leaving[(r, c, Axis.HORIZONTAL)], self.leaving[(r, c, Axis.VERTICAL)]
        mv: list[int] = []
        for a_seg, e_seg in ((ah, eh), (av, ev)):
            mv.append(self._add_movement(i_idx, MovementKind.STRAIGHT, a_seg, e_seg,
                                         spec.box_length_m, half))
        for a_seg, e_seg in ((ah, ev), (av, eh)):
            if RIGHT_OF[segments[a_seg].heading] == segments[e_seg].heading:
                mv.append(self._add_movement(i_idx, MovementKind.RIGHT, a_seg, e_seg,
                                             math.pi / 2 * half, math.nan))
        self.intersections.append(
            Intersection(
                i_idx,
                f"I{r:0{self.width}d}{c:0{self.width}d}",
                r,
                c,
                self.center(r, c),
                spec.box_length_m,
                ah,
                av,
                eh,
                ev,
                tuple(mv),
            )
        )

    def network(self) -> Network:
        """The network, each segment given its upstream/downstream intersection; ValueError
        if a length override names no segment."""
        ups = {seg: self.node_index[(r, c)] for (r, c, _), seg in self.leaving.items()}
        downs = {seg: self.node_index[(r, c)] for (r, c, _), seg in self.approach.items()}
        segments = [
            Segment(**{**s.__dict__, "upstream": ups.get(s.index, -1),
                       "downstream": downs.get(s.index, -1)})
            for s in self.segments
        ]
        unknown = sorted(set(self.spec.link_length_overrides_m) - {s.id for s in segments})
        if unknown:
            raise ValueError(
                f"grid.link_length_overrides_m names unknown segment(s) {unknown}; "
                f"known: {[s.id for s in segments]}"
            )
        net = Network(segments, self.intersections, self.movements)
        net._build_geometry()
        return net
