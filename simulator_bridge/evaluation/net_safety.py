"""Safety monitors on an imported road network (:class:`infrastructure.roads.graph.RoadGraph`).

The same report as :class:`simulator_bridge.evaluation.safety.SafetyMonitor` (whose collision and
headway
check of every vehicle and its leader is reused as is); conflicts are the network's: two
vehicles of foe movements (SUMO's ``foes``, every conflict of the graph, whatever carries it:
phase or fallback) inside one conflict zone at once. A zone is the conflict point +- h
(:func:`infrastructure.roads.yield_rule.zone_half_m`: ``W``, for paths crossing at 30 degrees or
more); a vehicle
occupies it from its front reaching ``d - h`` until its rear passes ``d + h`` (box progress
``d`` of its movement). The post-encroachment times are per conflict between its
two movements (:func:`simulator_bridge.evaluation.safety.post_encroachment_times`).

With a :class:`VehicleGeometry` (a SUMO run whose vehicles have their own vehicle types) every
vehicle is checked with its own length (following, and its stay in a conflict zone) and each
follower against its own standstill gap (bumper to bumper): a collision is a gap below 0, a
headway violation a gap below the follower's ``gap_m``. A leader in the box on another movement
that merges into the follower's path is on that path only from the merge point on: its rear
counts no nearer than that point (a 15 m lorry just through the merge is not behind a car
waiting at its stop line).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from infrastructure.roads.graph import RoadGraph
from infrastructure.roads.yield_rule import zone_half_m
from simulator_bridge.evaluation.safety import SafetyMonitor, SafetyReport, post_encroachment_times
from simulator_bridge.plant.grid import Observation


@dataclass(frozen=True)
class VehicleGeometry:
    """Per vehicle id: its own length [m], the least bumper-to-bumper gap it must keep to its
    leader [m], and by how much the observation's ``leader_s_m`` is nearer than its front
    when it is the leader [m] (the plant's shift for long vehicles; zeros: none)."""

    length_m: NDArray[np.float64]
    gap_m: NDArray[np.float64]
    leader_shift_m: NDArray[np.float64]


class NetSafetyMonitor(SafetyMonitor):
    """:class:`SafetyMonitor` on a road graph (module docstring)."""

    def __init__(
        self, graph: RoadGraph, length_m: float, width_m: float, headway_m: float,
        geometry: VehicleGeometry | None = None,
    ) -> None:
        self.graph = graph
        self._init_counters(length_m, width_m, headway_m)
        self.geometry = geometry
        # (movement, foe movement) -> the merge point's box progress along the movement [m]
        self._merge_at: dict[tuple[int, int], float] = {}
        for c in graph.conflicts:
            if c.kind == "merging":
                self._merge_at[(c.move_a, c.move_b)] = c.dist_a_m
                self._merge_at[(c.move_b, c.move_a)] = c.dist_b_m
        self._seg_len = np.array([s.length_m for s in graph.segments])
        self._box = np.array([m.length_m for m in graph.movements])
        self._move_of = {(m.from_segment, m.to_segment): m.index for m in graph.movements}
        # movement -> [(conflict, side 0/1, distance to the point)]
        self._zones: dict[int, list[tuple[int, int, float]]] = {}
        for k, c in enumerate(graph.conflicts):
            self._zones.setdefault(c.move_a, []).append((k, 0, c.dist_a_m))
            self._zones.setdefault(c.move_b, []).append((k, 1, c.dist_b_m))
        self._in: dict[tuple[int, int], tuple[int, float]] = {}  # (vehicle, conflict) -> side, t
        self._iv: list[tuple[int, int, float, float]] = []

    def check(self, obs: Observation) -> None:
        """Check one step's observation."""
        self._check_following(obs)
        t = obs.t_s
        half = zone_half_m(self.width_m)
        inside: dict[int, list[tuple[int, int]]] = {}  # conflict -> [(vehicle, side)]
        geo = self.geometry
        for k in range(obs.ids.size):
            vid, sg, s = int(obs.ids[k]), int(obs.seg[k]), float(obs.s_m[k])
            own = self.length_m if geo is None else float(geo.length_m[vid])
            cands = []
            m = int(obs.move[k])
            if m >= 0:  # progress along the movement that led into the segment
                cands.append((m, s + self._seg_len[sg] + self._box[m]))
            nx = int(obs.next_seg[k])
            if nx >= 0 and s > -half - own:  # near or past its stop line
                mn = self._move_of.get((sg, nx), -1)
                if mn >= 0:
                    cands.append((mn, s))
            for mm, x in cands:
                for c, side, dist in self._zones.get(mm, []):
                    if dist - half <= x <= dist + half + own:
                        inside.setdefault(c, []).append((vid, side))
        rep = self.report
        now = {(vid, c): side for c, rows in inside.items() for vid, side in rows}
        for key in list(self._in):
            if key not in now:
                side, t_in = self._in.pop(key)
                self._iv.append((key[1], side, t_in, t))
        for key, side in now.items():
            self._in.setdefault(key, (side, t))
        g = self.graph
        for c, rows in inside.items():
            a = [v for v, sd in rows if sd == 0]
            b = [v for v, sd in rows if sd == 1]
            for va in a:
                for vb in b:
                    if va == vb:
                        continue
                    key = (min(va, vb), max(va, vb))
                    if key not in self._conf_pairs:
                        self._conf_pairs.add(key)
                        rep.conflicts += 1
                        if len(rep.events) < 200:
                            cf = g.conflicts[c]
                            rep.events.append({
                                "kind": "conflict", "t_s": round(t, 3), "vehicles": list(key),
                                "junction": cf.junction, "movements": [cf.move_a, cf.move_b],
                            })

    def _check_following(self, obs: Observation) -> None:
        """Collisions and headway violations of every vehicle and its leader: with a
        :class:`VehicleGeometry`, bumper to bumper with the leader's own length against the
        follower's own gap (the events' ``value``: that gap [m]; ``min_front_gap_m``: the
        least gap plus the nominal length, the front gap for a nominal leader)."""
        geo = self.geometry
        if geo is None:
            super()._check_following(obs)
            return
        has = obs.leader >= 0
        if obs.leader_merging is not None:
            has &= ~obs.leader_merging
        if not has.any():
            return
        rows = np.flatnonzero(has)
        lr = obs.leader[rows]
        lid, fid = obs.ids[lr], obs.ids[rows]
        rear = obs.leader_s_m[rows] + geo.leader_shift_m[lid] - geo.length_m[lid]
        gap = np.maximum(rear, self._merge_floor_m(obs, rows, lr)) - obs.s_m[rows]
        rep = self.report
        rep.min_front_gap_m = min(rep.min_front_gap_m, float(gap.min()) + self.length_m)
        for mask, pairs, kind in (
            (gap < 0.0, self._coll_pairs, "collision"),
            (gap < geo.gap_m[fid] - 1e-9, self._head_pairs, "headway"),
        ):
            if mask.any():
                self._count_pairs(obs, rows[mask], gap[mask], pairs, kind)

    def _merge_floor_m(self, obs: Observation, rows: NDArray[np.int64],
                       lr: NDArray[np.int64]) -> NDArray[np.float64]:
        """Per follower row: the merge point in its frame where its leader, come by another
        movement merging into its path, joins that path (``-inf``: no such leader). Past the
        merge point the two frames agree, so a rear beyond it is unaffected by the floor.

        Three cases: the follower before its stop line and the leader on the next segment
        (the merge point along the follower's next movement); both inside the box on two
        movements into the same exit lane (counted on that exit segment: the merge point in
        the exit's frame, ``-(exit length + box) + distance``); and a follower whose lane has
        no connection to its next segment (it must change lanes first, as SUMO's drivers do):
        the leader is not on its path at all, so the pair is no following pair (``inf``; the
        lane change itself is SUMO's to check, its collisions are counted apart)."""
        out = np.full(rows.size, -math.inf)
        for i, (k, j) in enumerate(zip(rows.tolist(), lr.tolist(), strict=True)):
            ml, sl = int(obs.move[j]), int(obs.seg[j])
            if ml < 0:
                continue
            if obs.leader_same_segment[k]:
                mk = int(obs.move[k])
                if mk >= 0 and mk != ml and (mk, ml) in self._merge_at:
                    out[i] = (self._merge_at[(mk, ml)] - self._seg_len[int(obs.seg[k])]
                              - self._box[mk])
                continue
            mf = self._move_of.get((int(obs.seg[k]), sl), -1)
            if mf < 0:
                out[i] = math.inf
            elif mf != ml:
                out[i] = self._merge_at.get((mf, ml), -math.inf)
        return out

    def finish(self, t_end_s: float) -> SafetyReport:
        """Close open intervals and compute the post-encroachment times."""
        for (_vid, c), (side, t_in) in self._in.items():
            self._iv.append((c, side, t_in, t_end_s))
        self._in.clear()
        pet = post_encroachment_times(self._iv)
        self.report.pet_s = pet
        self.report.min_conflict_gap_s = min(pet, default=math.inf)
        kinds = {c.kind for c in self.graph.conflicts}
        self.report.pet_s_min_by_kind = {
            kind: min(post_encroachment_times(
                [iv for iv in self._iv if self.graph.conflicts[iv[0]].kind == kind]),
                default=math.inf)
            for kind in sorted(kinds)}
        return self.report


__all__ = ["NetSafetyMonitor", "VehicleGeometry"]
