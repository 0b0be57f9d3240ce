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
"""

from __future__ import annotations

import math

import numpy as np

from infrastructure.roads.graph import RoadGraph
from infrastructure.roads.yield_rule import zone_half_m
from simulator_bridge.evaluation.safety import SafetyMonitor, SafetyReport, post_encroachment_times
from simulator_bridge.plant.grid import Observation


class NetSafetyMonitor(SafetyMonitor):
    """:class:`SafetyMonitor` on a road graph (module docstring)."""

    def __init__(
        self, graph: RoadGraph, length_m: float, width_m: float, headway_m: float
    ) -> None:
        self.graph = graph
        self._init_counters(length_m, width_m, headway_m)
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
        for k in range(obs.ids.size):
            vid, sg, s = int(obs.ids[k]), int(obs.seg[k]), float(obs.s_m[k])
            cands = []
            m = int(obs.move[k])
            if m >= 0:  # progress along the movement that led into the segment
                cands.append((m, s + self._seg_len[sg] + self._box[m]))
            nx = int(obs.next_seg[k])
            if nx >= 0 and s > -half - self.length_m:  # near or past its stop line
                mn = self._move_of.get((sg, nx), -1)
                if mn >= 0:
                    cands.append((mn, s))
            for mm, x in cands:
                for c, side, dist in self._zones.get(mm, []):
                    if dist - half <= x <= dist + half + self.length_m:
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

    def finish(self, t_end_s: float) -> SafetyReport:
        """Close open intervals and compute the post-encroachment times."""
        for (_vid, c), (side, t_in) in self._in.items():
            self._iv.append((c, side, t_in, t_end_s))
        self._in.clear()
        pet = post_encroachment_times(self._iv)
        self.report.pet_s = pet
        self.report.min_conflict_gap_s = min(pet, default=math.inf)
        return self.report


__all__ = ["NetSafetyMonitor"]
