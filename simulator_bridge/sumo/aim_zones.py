"""The conflict zones of a road network as the resources of the AIM reservation manager (pure,
no I/O): :class:`ZoneMap` satisfies :class:`simulator_bridge.competitors.aim_manager.ResourceMap`,
so the bundled plant's FCFS manager (:class:`~simulator_bridge.competitors.aim_manager.
ReservationManager`) runs unchanged on a SUMO network (``kv2x sumo run --net --controller aim``).

Where the bundled plant cuts each box into square tiles, a SUMO network states its conflicts
directly: every pair of foe lane connections of a junction (SUMO's ``foes`` bits, read into
:class:`infrastructure.roads.graph.RoadGraph` with the distance from each stop line to the
conflict point). Each conflict is one resource of its junction's table. A movement touches it
while its front's box progress ``q`` lies in the zone of the safety monitor
(:class:`simulator_bridge.evaluation.net_safety.NetSafetyMonitor`: the conflict point
``d +- h``, ``h`` = :func:`infrastructure.roads.yield_rule.zone_half_m`, until the rear has
passed, ``d + h + L``), widened by the static buffer on both sides. At a merge point the zone
is the same (the two vehicles then continue in one lane: the driver checks its plan against
every granted plan into the same exit with the car-following rule, :mod:`simulator_bridge.
sumo.net_aim`, instead of the yield rule's long merge zone). Two reservations of one conflict
from different approaches conflict when their
padded intervals are less than ``g`` apart: the manager's rule, so a vehicle that drives the
trajectory it reserved keeps a post-encroachment time of at least ``g`` at every conflict
point it crosses, measured on the monitor's zones.

A movement with no foe has no resource: its request is always granted (the driver still waits
for room on its exit, :mod:`simulator_bridge.sumo.net_aim`).
"""

from __future__ import annotations

import numpy as np

from infrastructure.roads.graph import RoadGraph
from infrastructure.roads.yield_rule import zone_half_m
from simulator_bridge.competitors.aim_manager import AimParams, MovementTiles

__all__ = ["ZoneMap"]


class ZoneMap:
    """The conflicts of ``graph`` as resources of its junctions (module docstring)."""

    def __init__(self, graph: RoadGraph, params: AimParams) -> None:
        self.graph = graph
        self._params = params
        box_of = {j: k for k, j in enumerate(graph.junctions)}
        #: per junction index: (movement pair, smaller first) -> resource index of its table
        self._res: list[dict[tuple[int, int], int]] = [{} for _ in graph.junctions]
        for c in graph.conflicts:
            table = self._res[box_of[c.junction]]
            table.setdefault((min(c.move_a, c.move_b), max(c.move_a, c.move_b)), len(table))
        half = zone_half_m(params.width_m)
        sb = params.static_buffer_m
        #: per movement: (resource, front progress in, out) of every zone it touches
        zones: dict[int, list[tuple[int, float, float]]] = {}
        for c in graph.conflicts:
            r = self._res[box_of[c.junction]][(min(c.move_a, c.move_b), max(c.move_a, c.move_b))]
            for mv, dist in ((c.move_a, c.dist_a_m), (c.move_b, c.dist_b_m)):
                zones.setdefault(mv, []).append(
                    (r, dist - half - sb, dist + half + params.length_m + sb))
        self.movements: list[MovementTiles] = []
        for m in graph.movements:
            box = box_of[m.junction]
            zs = zones.get(m.index, [])
            res = np.array([z[0] for z in zs], dtype=np.int64)
            q_in = np.array([z[1] for z in zs], dtype=np.float64)
            q_out = np.array([z[2] for z in zs], dtype=np.float64)
            # past the box with its whole body (at least), past every zone with the buffer
            clear = max(float(q_out.max()) if zs else 0.0, m.length_m + params.length_m)
            self.movements.append(MovementTiles(
                movement=m.index, intersection=box, approach=m.from_segment, tiles=res,
                q_in_m=q_in, q_out_m=q_out, clear_m=clear,
            ))

    @property
    def params(self) -> AimParams:
        """The manager's settings (``gap_s``, ``time_buffer_s``, ``static_buffer_m``)."""
        return self._params

    @property
    def n_boxes(self) -> int:
        """Number of junctions of the graph."""
        return len(self.graph.junctions)

    def n_resources(self, box: int) -> int:
        """Number of conflicts at junction ``box``."""
        return len(self._res[box])

    def first_zone_m(self, move: int) -> float:
        """Box progress [m] where movement ``move`` first touches a zone (0: none)."""
        q = self.movements[move].q_in_m
        return float(q.min()) if q.size else 0.0
