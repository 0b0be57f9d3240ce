"""What the yield rule of ``kv2x sumo run --net`` sees of the other vehicles
(:class:`Passages`, for :meth:`simulator_bridge.sumo.net_kuramoto.NetKuramotoControl._others`):
every vehicle's passages of the boxes ahead within the horizon as
:class:`infrastructure.roads.yield_rule.Approach`, and the vehicles the demand inserts within
it. Kept apart from the control for its cost: it runs every step a vehicle is held, over every
vehicle and every box ahead of it, so it reads plain lists (the routes, segment and box
lengths, made once) instead of numpy scalars (issue 23: the run's wall time)."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence

import numpy as np

from agent.safety.safe_following import SupervisorParams
from infrastructure.roads.design import RoadDesign
from infrastructure.roads.yield_rule import Approach
from simulator_bridge.plant.grid import Observation
from simulator_bridge.sumo.lane_graph import lane_edge
from simulator_bridge.sumo.net_fallback_slots import latest_accel_mps2
from simulator_bridge.sumo.net_plant import NetSumoPlant


class Passages:
    """The other vehicles' passages for the yield rule on ``plant``'s demand: ``sup`` the
    car-following rule's limits (ours brake at its emergency limits), ``siblings`` per movement
    the lane connections between the same two edges (a vehicle SUMO drives may take any),
    ``recent_m`` per movement the box progress up to which a vehicle past it counts (it may
    have left a zone less than the gap ago), ``horizon_m`` how far ahead along its route a
    vehicle counts, ``horizon_s`` how soon a vehicle still to be inserted counts,
    ``v_max_mps`` the fastest any vehicle drives and ``insert_speed_mps`` the speed one
    inserted is given."""

    def __init__(
        self, plant: NetSumoPlant, sup: SupervisorParams, siblings: Mapping[int, Sequence[int]],
        recent_m: np.ndarray, horizon_m: float, horizon_s: float, v_max_mps: float,
        insert_speed_mps: float,
    ) -> None:
        self.plant = plant
        self.sup = sup
        self.siblings = siblings
        self.horizon_m = horizon_m
        self.horizon_s = horizon_s
        self.v_max_mps = v_max_mps
        self.insert_speed_mps = insert_speed_mps
        self._seg_len: list[float] = plant.length_m.tolist()
        self._box: list[float] = plant.box_m.tolist()
        self._recent: list[float] = np.asarray(recent_m, dtype=np.float64).tolist()
        #: per demand vehicle, its route's segments and the movements into them, up to the
        #: route's first -1 (its padding)
        dem = plant.demand
        self._routes: list[list[int]] = []
        self._rmoves: list[list[int]] = []
        for v in range(dem.n):
            r = dem.routes[v]
            neg = np.flatnonzero(r < 0)
            n_hops = int(neg[0]) if neg.size else r.size
            self._routes.append(r[:n_hops].tolist())
            self._rmoves.append(dem.route_moves[v, :n_hops].tolist())

    def approaches(self, obs: Observation, hold: np.ndarray, queue: Sequence[int],
                   moves: set[int] | None = None) -> list[Approach]:
        """Every vehicle's passages of the boxes ahead within the horizon, and the vehicles
        the demand inserts within it (not those in the entry admission's point ``queue``);
        only those of the movements ``moves`` (None: all), in the same order. A vehicle
        behind a held one (``hold`` finite) on its lane (not in the box) cannot reach that
        box before it and counts as held there too."""
        plant = self.plant
        dem = plant.demand
        res: list[Approach] = []
        seg_len, box, recent = self._seg_len, self._box, self._recent
        sup, horizon = self.sup, self.horizon_m
        ours_brk = (sup.emergency_decel_mps2, sup.emergency_jerk_mps3)
        is_held = np.isfinite(hold)
        held_front: dict[int, float] = {}  # segment -> the foremost held vehicle's position
        for k in np.flatnonzero(is_held).tolist():
            sg = int(obs.seg[k])
            held_front[sg] = max(held_front.get(sg, -math.inf), float(obs.s_m[k]))
        hop_now = plant.hop[obs.ids].tolist()
        held_now = is_held.tolist()
        for k, (vid, sg, s, v, a, m) in enumerate(zip(
                obs.ids.tolist(), obs.seg.tolist(), obs.s_m.tolist(), obs.v_mps.tolist(),
                obs.a_mps2.tolist(), obs.move.tolist(), strict=True)):
            ours = plant.is_controlled(vid)
            # the hardest braking it can do: ours the car-following rule's emergency limits,
            # SUMO's drivers unbounded (no jerk limit; they occupy a zone until clear of it)
            brk = ours_brk if ours else (math.inf, math.inf)
            if not ours:
                a = latest_accel_mps2(a, float(plant.decel_mps2[vid]))
            # in the box, or past it as long as it left one of its zones too recently for
            # the gap (:func:`infrastructure.roads.foe_exit.left_at_least_s`)
            if m >= 0 and (s < -seg_len[sg] or s + seg_len[sg] + box[m] <= recent[m]) and (
                    moves is None or m in moves):
                res.append(Approach(vid, m, s + seg_len[sg] + box[m], v, a, False, *brk))
            h, prog = hop_now[k], s
            route, rmove = self._routes[vid], self._rmoves[vid]
            queued = s < held_front.get(sg, -math.inf) and s >= -seg_len[sg]
            held = held_now[k] or queued  # at its next box only
            while h + 1 < len(route) and prog > -horizon:
                mn = rmove[h + 1]
                # SUMO's driver may take any lane connection between its edges
                for mm in (mn,) if ours else self.siblings[mn]:
                    if moves is None or mm in moves:
                        res.append(Approach(vid, mm, prog, v, a, held, *brk))
                held = False
                h += 1
                prog -= box[mn] + seg_len[route[h]]
        t = obs.t_s
        routes, rmoves = dem.routes, dem.route_moves
        soon = ~np.isfinite(plant.depart_s) & (dem.arrival_s < t + self.horizon_s)
        soon[list(queue)] = False  # held in the entry admission's point queue
        for vid in np.flatnonzero(soon).tolist():
            if routes.shape[1] < 2 or routes[vid, 1] < 0:
                continue
            if moves is not None and int(rmoves[vid, 1]) not in moves:
                continue
            e = int(routes[vid, 0])
            lag = max(0.0, float(dem.arrival_s[vid]) - t)
            res.append(Approach(vid, int(rmoves[vid, 1]), -seg_len[e] - self.v_max_mps * lag,
                                self.insert_speed_mps, 0.0))
        return res



def siblings(d: RoadDesign, lane_level: bool) -> dict[int, tuple[int, ...]]:
    """Movement -> every lane connection between the same two edges (of the lanes' edges on a
    lane-level graph)."""
    g = d.graph
    edge = [lane_edge(sg.lane_id)[0] if lane_level else sg.id for sg in g.segments]
    by_edges: dict[tuple[str, str], list[int]] = {}
    for m in g.movements:
        by_edges.setdefault((edge[m.from_segment], edge[m.to_segment]), []).append(m.index)
    return {m.index: tuple(by_edges[(edge[m.from_segment], edge[m.to_segment])])
            for m in g.movements}


__all__ = ["Passages", "siblings"]
