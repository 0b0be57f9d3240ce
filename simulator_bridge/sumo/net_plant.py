"""SUMO on an imported network behind the plant protocol: :class:`NetSumoPlant` and its demand.

The network is a :class:`infrastructure.roads.graph.RoadGraph` designed by
:func:`infrastructure.roads.design.
design_road_graph`. A vehicle on an edge is on its segment at ``s = position - edge length``; on
an internal lane of a box it belongs to its next segment at ``s = -(L_next + box path) +
progress`` (the continuity convention of :mod:`agent.design.network`, as
:class:`~simulator_bridge.sumo.plant.SumoPlant` maps the grid). Leaders: the next vehicle on the
segment, else the rearmost one on the next segment of the route (within
:data:`LEADER_RANGE_M`); two vehicles in one box on different movements are ``leader_merging``
until the follower reaches their merge point. Stepping, departures, arrivals, collisions and
teleports are :class:`~simulator_bridge.sumo.plant.SumoStepper`'s.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from types import ModuleType

import numpy as np
from numpy.typing import NDArray

from infrastructure.roads.design import RoadDesign
from simulator_bridge.plant.demand import Demand
from simulator_bridge.plant.grid import Observation
from simulator_bridge.sumo.lane_graph import LANE_LEVEL, lane_edge
from simulator_bridge.sumo.plant import SumoStepper

#: Longest route [segments].
MAX_HOPS = 40
#: Vehicles ahead further than this are not a leader [m].
LEADER_RANGE_M = 250.0


def served_movements(d: RoadDesign) -> set[int]:
    """Movements served by phase: phased, continuity held, and not the yielding side of a
    violated slot pair. Every other movement is a fallback movement
    (:mod:`infrastructure.roads.yield_rule`)."""
    g = d.graph
    held_cont = {r.row.movement for r in d.rows if r.row.kind == "continuity" and r.held}
    served = {m.index for m in g.movements if m.phased and m.index in held_cont}
    for r in d.rows:
        if r.row.kind == "servicing" and not r.held and r.row.conflict is not None:
            y = r.row.conflict.yielder
            served.discard(y if y >= 0 else r.row.movement_b)
    return served


def net_demand(
    d: RoadDesign, rate_veh_h: float, duration_s: float, turn_share: float, seed: int
) -> Demand:
    """Poisson arrivals of ``rate_veh_h`` on every entry segment for ``duration_s`` (seeded
    ``numpy`` generator). At each box the route takes the movement served by phase with
    probability ``1 - turn_share`` (always, if there is no other), else one of the other
    movements (fallback movements, U-turns never) uniformly; it never revisits a segment and
    ends at an exit, where no movement is left, or after :data:`MAX_HOPS` segments."""
    g = d.graph
    served = served_movements(d)
    rng = np.random.default_rng(seed)
    out_of: dict[int, list[int]] = {}
    for m in g.movements:
        if m.direction not in ("t", "T"):
            out_of.setdefault(m.from_segment, []).append(m.index)
    times: list[float] = []
    entries: list[int] = []
    for s in g.segments:
        if s.kind != "entry":
            continue
        t = 0.0
        while True:
            t += float(rng.exponential(3600.0 / rate_veh_h))
            if t >= duration_s:
                break
            times.append(round(t, 1))
            entries.append(s.index)
    order = np.argsort(np.asarray(times), kind="stable")
    arrival = np.asarray(times, dtype=np.float64)[order]
    entry = np.asarray(entries, dtype=np.int64)[order]
    routes = np.full((arrival.size, MAX_HOPS), -1, dtype=np.int64)
    moves = np.full((arrival.size, MAX_HOPS), -1, dtype=np.int64)
    length = np.zeros(arrival.size)
    for v in range(arrival.size):
        seg = int(entry[v])
        routes[v, 0], seen, total, h = seg, {seg}, g.segments[seg].length_m, 0
        while h + 1 < MAX_HOPS:
            opts = [k for k in out_of.get(seg, []) if g.movements[k].to_segment not in seen]
            if not opts:
                break
            main = [k for k in opts if k in served]
            other = [k for k in opts if k not in served]
            if main and (not other or rng.random() >= turn_share):
                k = main[0]
            else:
                k = other[int(rng.integers(len(other)))]
            m = g.movements[k]
            h += 1
            seg = m.to_segment
            routes[v, h], moves[v, h] = seg, k
            seen.add(seg)
            total += m.length_m + g.segments[seg].length_m
        length[v] = total
    keep = int((routes >= 0).sum(axis=1).max()) if arrival.size else 1
    return Demand(arrival, entry, routes[:, :keep], moves[:, :keep], length)


@dataclass(frozen=True)
class _Internal:
    movement: int
    offset_m: float  # from the movement's start to this lane's start [m]


class NetSumoPlant(SumoStepper):
    """SUMO on an imported network behind the :class:`~simulator_bridge.plant.grid.Plant` protocol
    (module docstring). SUMO must be started on the network; the demand's vehicles are added
    (``vehicle.add``, at the design speed) by the constructor at their arrival times or, with
    ``gated``, one by one by :meth:`insert` when an entry gate admits them."""

    def __init__(
        self, backend: ModuleType, d: RoadDesign, demand: Demand, dt_s: float,
        depart_speed_mps: float, type_id: str = "DEFAULT_VEHTYPE",
        type_ids: Sequence[str] | None = None, nominal_length_m: float | None = None,
        stops: Sequence[Sequence[Sequence[tuple[str, str]]]] | None = None,
        gated: bool = False,
    ) -> None:
        self._init_stepper(backend, demand.n, dt_s)
        self.d = d
        self.demand = demand
        g = d.graph
        self.length_m = np.array([s.length_m for s in g.segments])
        self.box_m = np.array([m.length_m for m in g.movements])
        self._length_list: list[float] = self.length_m.tolist()
        self._box_list: list[float] = self.box_m.tolist()
        #: lane-level graph (:mod:`~simulator_bridge.sumo.lane_graph`): segments are lanes,
        #: a vehicle departs on its route's first lane and keeps its planned lanes
        self.lane_level = g.lane_policy == LANE_LEVEL
        self._seg_of_edge = {(s.lane_id if self.lane_level else s.id): s.index
                             for s in g.segments}
        edge_of = [lane_edge(s.lane_id)[0] if self.lane_level else s.id for s in g.segments]
        self._from_seg = [m.from_segment for m in g.movements]
        self._internal: dict[str, _Internal] = {}
        lane = backend.lane
        for m in g.movements:
            for lk in lane.getLinks(g.segments[m.from_segment].lane_id):
                if lk[0] != g.segments[m.to_segment].lane_id or not lk[4]:
                    continue
                via, off, seen = lk[4], 0.0, set()
                while via and via not in seen:
                    seen.add(via)
                    self._internal[via] = _Internal(m.index, off)
                    off += float(lane.getLength(via))
                    nxt = [x[4] for x in lane.getLinks(via) if x[4]]
                    via = nxt[0] if nxt else ""
        self._merge: dict[tuple[int, int], float] = {}
        for c in g.conflicts:
            if c.kind == "merging":
                self._merge[(c.move_a, c.move_b)] = c.dist_a_m
                self._merge[(c.move_b, c.move_a)] = c.dist_b_m
        self._last_seg: dict[int, int] = {}
        types = list(type_ids) if type_ids is not None else [type_id] * demand.n
        #: an entry gate adds every vehicle (:meth:`insert`, when it admits it; until then it
        #: waits in the gate's point queue outside the network): the constructor adds the
        #: routes only
        self.gated = gated
        #: per vehicle: added to SUMO (by the constructor at its arrival, or by :meth:`insert`)
        self.added = np.zeros(demand.n, dtype=bool)
        self._depart_speed = f"{depart_speed_mps:.3f}"
        self._add_args: list[tuple[str, str, tuple[dict[str, str], ...]]] = []
        for v in range(demand.n):
            route = [edge_of[int(s)] for s in demand.routes[v] if s >= 0]
            first = g.segments[int(demand.routes[v, 0])].lane_id
            backend.route.add(f"r{v}", route)
            self._add_args.append((
                types[v], str(lane_edge(first)[1]) if self.lane_level else "0",
                tuple(dict(st) for st in (stops[v] if stops is not None else ()))))
            if not gated:
                self._add(v, f"{demand.arrival_s[v]:.1f}")
        vt = backend.vehicletype
        tl = {t: float(vt.getLength(t)) for t in set(types)}
        #: per vehicle, its vehicle type's length [m]
        self.vehicle_length_m = np.array([tl[t] for t in types], dtype=np.float64)
        #: per vehicle, its vehicle type's deceleration [m/s^2] (the most SUMO's driver
        #: brakes outside an emergency)
        td = {t: float(vt.getDecel(t)) for t in set(types)}
        self.decel_mps2 = np.array([td[t] for t in types], dtype=np.float64)
        #: per vehicle, its vehicle type's standstill gap to its leader [m] (SUMO's minGap)
        tg = {t: float(vt.getMinGap(t)) for t in set(types)}
        self.min_gap_m = np.array([tg[t] for t in types], dtype=np.float64)
        #: per vehicle, its length beyond the nominal one [m] (a leader's rear is that much
        #: nearer than a nominal car's: the leaders' positions are shifted by it)
        self.extra_length_m = np.zeros(demand.n)
        if nominal_length_m is not None:
            self.extra_length_m = np.maximum(self.vehicle_length_m - nominal_length_m, 0.0)
        self.hop = np.zeros(demand.n, dtype=np.int64)
        self._ignored: dict[str, str] = {}  # SUMO driver -> the ids it ignores

    def insert(self, vehicle_id: int, at_arrival: bool = False) -> None:
        """Add a vehicle of a gated plant (:attr:`gated`) now (``at_arrival``: departing at
        its arrival time, one the gate does not hold): SUMO inserts it at the next step (at
        that time; its back at its first lane's start, at the depart speed) if its own
        insertion check finds room, else later (its insertion backlog)."""
        if not self.gated or self.added[vehicle_id]:
            raise ValueError(f"vehicle {vehicle_id}: insert() adds a vehicle of a gated plant "
                             f"once (gated = {self.gated}, added = "
                             f"{bool(self.added[vehicle_id])})")
        arrival = float(self.demand.arrival_s[vehicle_id])
        self._add(vehicle_id, f"{arrival:.1f}" if at_arrival else "now")

    def _add(self, v: int, depart: str) -> None:
        typ, lane, stops = self._add_args[v]
        self.sumo.vehicle.add(str(v), f"r{v}", typeID=typ, depart=depart, departLane=lane,
                              departPos="base", departSpeed=self._depart_speed)
        for st in stops:
            _add_stop(self.sumo, str(v), st)
        self.added[v] = True

    def ignored_by_others(self, vehicle_ids: Sequence[int]) -> None:
        """SUMO's drivers (the vehicles not externally driven) do not wait at a junction for
        ``vehicle_ids`` (SUMO's ``junctionModel.ignoreIDs``): ours held at their stop lines,
        which wait for them."""
        ids = " ".join(str(v) for v in sorted(vehicle_ids))
        for vid in self._active:
            if not self.is_controlled(int(vid)) and self._ignored.get(vid) != ids:
                self.sumo.vehicle.setParameter(vid, "junctionModel.ignoreIDs", ids)
                self._ignored[vid] = ids

    def observe(self) -> Observation:
        """SUMO's active vehicles in the segment frame, with leaders along their routes."""
        if self._obs is not None:
            return self._obs
        c = self.sumo.constants
        allres = self.sumo.vehicle.getAllSubscriptionResults()
        rows = []
        routes, rmoves = self.demand.routes, self.demand.route_moves
        n_cols = routes.shape[1]
        # the subscription's keys and the per-segment lengths as locals and plain floats (the
        # loop runs per vehicle and step)
        k_road, k_lane, k_pos = c.VAR_ROAD_ID, c.VAR_LANE_ID, c.VAR_LANEPOSITION
        k_ri, k_v, k_a = c.VAR_ROUTE_INDEX, c.VAR_SPEED, c.VAR_ACCELERATION
        seg_len, box, internal = self._length_list, self._box_list, self._internal
        seg_of, lane_level, sid = self._seg_of_edge, self.lane_level, self._sid
        driven, accel, hop = self._driven, self._accel, self.hop
        for i in self.active_ids().tolist():
            r = allres.get(sid[i])
            if r is None:
                continue
            road, pos = r[k_road], float(r[k_pos])
            ri = int(r[k_ri])
            if road.startswith(":"):
                il = internal.get(r[k_lane])
                h = ri + 1
                if il is None or h >= n_cols or routes[i, h] < 0:
                    continue  # teleporting or an unknown internal lane
                sg, mv = int(routes[i, h]), il.movement
                s = -(seg_len[sg] + box[mv]) + il.offset_m + pos
            else:
                sg = seg_of.get(r[k_lane] if lane_level else road, -1)
                if sg < 0 or ri < 0:
                    continue
                h, mv = ri, int(rmoves[i, ri])
                s = pos - seg_len[sg]
            hop[i] = h
            rows.append((i, sg, mv, s, float(r[k_v]),
                         float(accel[i]) if driven[i] else float(r[k_a])))
        n = len(rows)
        ids = np.array([x[0] for x in rows], dtype=np.int64)
        seg = np.array([x[1] for x in rows], dtype=np.int64)
        move = np.array([x[2] for x in rows], dtype=np.int64)
        s_m = np.array([x[3] for x in rows], dtype=np.float64)
        v = np.array([x[4] for x in rows], dtype=np.float64)
        a = np.array([x[5] for x in rows], dtype=np.float64)
        hop = self.hop[ids] if n else np.zeros(0, dtype=np.int64)
        nxt_h = hop + 1
        ok = nxt_h < routes.shape[1]
        next_seg = np.full(n, -1, dtype=np.int64)
        next_seg[ok] = routes[ids[ok], nxt_h[ok]]
        entered = np.array([self._last_seg.get(int(i), -2) != int(sg)
                            for i, sg in zip(ids, seg, strict=True)], dtype=bool)
        self._last_seg = {int(i): int(sg) for i, sg in zip(ids, seg, strict=True)}
        leader, lead_s, same, merging = self._leaders(ids, seg, move, s_m, next_seg)
        has = leader >= 0
        lead_s[has] -= self.extra_length_m[ids[leader[has]]]
        self._obs = Observation(
            t_s=self.t_s, ids=ids, seg=seg, move=move, s_m=s_m, v_mps=v, a_mps2=a,
            entered=entered, leader=leader, leader_s_m=lead_s, leader_same_segment=same,
            next_seg=next_seg, leader_merging=merging,
        )
        return self._obs

    def _leaders(
        self, ids: NDArray[np.int64], seg: NDArray[np.int64], move: NDArray[np.int64],
        s_m: NDArray[np.float64], next_seg: NDArray[np.int64],
    ) -> tuple[NDArray[np.int64], NDArray[np.float64], NDArray[np.bool_], NDArray[np.bool_]]:
        n = ids.size
        leader = np.full(n, -1, dtype=np.int64)
        lead_s = np.full(n, math.inf)
        same = np.zeros(n, dtype=bool)
        merging = np.zeros(n, dtype=bool)
        by_seg: dict[int, list[int]] = {}
        for k in np.lexsort((s_m, seg)).tolist():
            by_seg.setdefault(int(seg[k]), []).append(k)
        rmoves = self.demand.route_moves
        in_box_all = (move >= 0) & (s_m < -self.length_m[seg])
        prog_all = s_m + self.length_m[seg] + self.box_m[np.maximum(move, 0)]
        box_from: dict[int, list[int]] = {}
        for j in np.flatnonzero(in_box_all).tolist():
            box_from.setdefault(self._from_seg[int(move[j])], []).append(j)
        for rows in by_seg.values():
            for pos, k in enumerate(rows):
                if pos + 1 < len(rows):
                    j = rows[pos + 1]
                    leader[k], lead_s[k], same[k] = j, s_m[j], True
                    sg, mk, mj = int(seg[k]), int(move[k]), int(move[j])
                    in_box = mk >= 0 and s_m[k] < -self.length_m[sg]
                    if in_box and mj != mk and s_m[j] < -self.length_m[sg]:
                        prog = s_m[k] + self.length_m[sg] + self.box_m[mk]
                        merging[k] = prog < self._merge.get((mk, mj), self.box_m[mk])
                    continue
                nx = int(next_seg[k])
                if nx < 0:
                    continue
                m = int(rmoves[int(ids[k]), self.hop[int(ids[k])] + 1])
                # a vehicle from the same approach still in the box on another movement (the
                # paths share the lane where they diverge): followed by its box progress
                div = [(float(prog_all[j]), j) for j in box_from.get(int(seg[k]), [])
                       if int(move[j]) != m]
                if div:
                    pj, j = min(div)
                    leader[k], lead_s[k] = j, pj
                    continue
                for j in by_seg.get(nx, []):
                    # a vehicle in the box on another movement joins the path at the merge
                    mj = int(move[j])
                    prog = s_m[j] + self.length_m[nx] + self.box_m[mj]
                    if mj != m and s_m[j] < -self.length_m[nx] and prog < self._merge.get(
                            (mj, m), self.box_m[mj]):
                        continue
                    ls = s_m[j] + self.length_m[nx] + self.box_m[m]
                    if ls - s_m[k] <= LEADER_RANGE_M:
                        leader[k], lead_s[k] = j, ls
                    break
        return leader, lead_s, same, merging


def _add_stop(backend: ModuleType, vid: str, st: dict[str, str]) -> None:
    """One stop of a scenario vehicle's route (as SUMO's vehroute output wrote it) on the
    vehicle added by TraCI: at a bus stop, or at a lane position."""
    duration = float(st.get("duration", "-1"))
    until = float(st.get("until", "-1"))
    if "busStop" in st:
        backend.vehicle.setBusStop(vid, st["busStop"], duration=duration, until=until)
    elif "lane" in st:
        edge, idx = lane_edge(st["lane"])
        backend.vehicle.setStop(vid, edge, pos=float(st.get("endPos", "1")), laneIndex=idx,
                                duration=duration, until=until)
    else:
        raise ValueError(f"vehicle {vid}: stop {st} is neither at a busStop nor on a lane "
                         "(other stopping places are not set on this path)")


__all__ = ["LEADER_RANGE_M", "MAX_HOPS", "NetSumoPlant", "net_demand", "served_movements"]
