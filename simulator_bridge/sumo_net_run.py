"""``kv2x sumo run --net FILE.net.xml``: SUMO as the plant on an imported network (issue 14).

The network is designed by :func:`core.road_design.design_road_graph` (see ``kv2x design
--net``). What runs, and what does not yet:

* **Routes.** Only movements served by phase carry traffic: phased movements whose continuity
  holds, less the movement that yields in every violated slot pair. From every entry edge the
  route follows them (at most one per segment) until an exit, a segment without one, or
  :data:`MAX_HOPS`. The fallback movements (turns, yielding movements) carry no vehicle in this
  run: driving them by SUMO's right of way beside speedMode-0 vehicles is not done yet.
* **Demand.** Poisson arrivals of ``rate_veh_h`` per entry with a route of two segments or more
  (``numpy`` generator seeded with ``seed``), inserted by TraCI at the design speed; both
  controllers get the same vehicles and routes.
* **Controllers.** ``baseline``: SUMO's drivers (Krauss) under the network's own right of way
  (priority rules or lights). ``kuramoto``: every vehicle driven by
  :class:`core.controller.KuramotoController` (offsets and per-segment wavelengths of the
  design) through the supervisor's car-following rule (:func:`core.safe_following.filter_jerk`,
  the stopping invariant towards the leader), applied with ``setSpeed`` under speedMode 0.
* **Safety.** SUMO's collisions (junctions checked too) and teleports; headway violations
  (front-to-front distance below ``S`` to the vehicle ahead on the path); conflicts: two
  vehicles of foe movements (SUMO's ``foes``) inside one conflict zone at once (the zone: the
  conflict point +- W/2, occupied from the front reaching it until the rear passes, as in
  :mod:`simulator_bridge.safety`).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from core.controller import CoordinationParams, KuramotoController
from core.road_design import RoadDesign, movement_name
from core.safe_following import SupervisorParams, filter_jerk, step_state, stop_distance_m
from core.scenario import Scenario, scenario_tracker_params
from simulator_bridge.sumo_plant import KURAMOTO_SPEED_MODE, load_backend
from simulator_bridge.sumo_tools import sumo_binary

#: Longest route [segments].
MAX_HOPS = 40
#: Vehicles ahead further than this are not a leader [m].
LEADER_RANGE_M = 250.0


@dataclass(frozen=True)
class NetRoute:
    """A route of segments and the movements between them."""

    entry: int
    segments: tuple[int, ...]
    movements: tuple[int, ...]  # len(segments) - 1


def served_movements(d: RoadDesign) -> set[int]:
    """Movements that carry traffic in a run (see the module docstring)."""
    g = d.graph
    held_cont = {r.row.movement for r in d.rows if r.row.kind == "continuity" and r.held}
    served = {m.index for m in g.movements if m.phased and m.index in held_cont}
    for r in d.rows:
        if r.row.kind == "servicing" and not r.held and r.row.conflict is not None:
            y = r.row.conflict.yielder
            served.discard(y if y >= 0 else r.row.movement_b)
    return served


def net_routes(d: RoadDesign) -> list[NetRoute]:
    """One route per entry segment along the served movements (two segments or more)."""
    g = d.graph
    nxt: dict[int, int] = {}
    for k in sorted(served_movements(d)):
        nxt.setdefault(g.movements[k].from_segment, k)
    out = []
    for s in g.segments:
        if s.kind != "entry":
            continue
        segs, seen = [s.index], {s.index}
        moves: list[int] = []
        while segs[-1] in nxt and len(segs) < MAX_HOPS:
            m = g.movements[nxt[segs[-1]]]
            if m.to_segment in seen:
                break
            moves.append(m.index)
            segs.append(m.to_segment)
            seen.add(m.to_segment)
        if len(segs) >= 2:
            out.append(NetRoute(s.index, tuple(segs), tuple(moves)))
    return out


def net_demand(
    routes: list[NetRoute], rate_veh_h: float, duration_s: float, seed: int
) -> list[tuple[float, int]]:
    """(depart time [s], route index) of every vehicle, by depart time."""
    rng = np.random.default_rng(seed)
    out: list[tuple[float, int]] = []
    for k in range(len(routes)):
        t = 0.0
        while True:
            t += float(rng.exponential(3600.0 / rate_veh_h))
            if t >= duration_s:
                break
            out.append((round(t, 1), k))
    out.sort()
    return out


@dataclass
class _Safety:
    collisions: set[tuple[str, str]] = field(default_factory=set)
    headway: set[tuple[int, int]] = field(default_factory=set)
    conflicts: set[tuple[int, int]] = field(default_factory=set)
    min_front_gap_m: float = math.inf
    events: list[dict[str, object]] = field(default_factory=list)


class NetSumoRun:
    """One SUMO run on an imported network (see the module docstring)."""

    def __init__(
        self,
        d: RoadDesign,
        scenario: Scenario,
        net_file: Path,
        *,
        controller: str,
        rate_veh_h: float,
        seed: int,
        duration_s: float,
        drain_s: float,
        out_dir: Path,
        sumo_home: str | None = None,
    ) -> None:
        if controller not in ("kuramoto", "baseline"):
            raise ValueError(f"controller {controller!r}: expected kuramoto or baseline")
        self.d, self.scenario, self.controller = d, scenario, controller
        self.net_file, self.out_dir, self.home = net_file, out_dir, sumo_home
        self.dt = scenario.sim.dt_s
        self.t_end = duration_s + drain_s
        self.routes = net_routes(d)
        self.vehicles = net_demand(self.routes, rate_veh_h, duration_s, seed)
        g = d.graph
        self.seg_of_edge = {s.id: s.index for s in g.segments}
        self.length = np.array([s.length_m for s in g.segments])
        self.box = np.array([m.length_m for m in g.movements])
        # internal lane -> (movement, offset from the movement's start)
        self.internal: dict[str, tuple[int, float]] = {}
        self.veh_len = scenario.vehicle.length_m
        self.veh_w = scenario.vehicle.width_m
        self.S = scenario.design.safety_distance_m
        # conflict zones of served movements: movement -> [(conflict index, distance)]
        served = served_movements(d)
        self.zones: dict[int, list[tuple[int, float]]] = {}
        self.foe_of: dict[int, tuple[int, int]] = {}
        for k, c in enumerate(g.conflicts):
            if c.move_a in served and c.move_b in served:
                self.zones.setdefault(c.move_a, []).append((k, c.dist_a_m))
                self.zones.setdefault(c.move_b, []).append((k, c.dist_b_m))
                self.foe_of[k] = (c.move_a, c.move_b)
        self.safety = _Safety()
        self.depart: dict[int, float] = {}
        self.arrive: dict[int, float] = {}
        self.teleports = 0
        self.route_dist_m = {
            k: float(sum(self.length[s] for s in r.segments[1:])
                      + sum(self.box[m] for m in r.movements))
            for k, r in enumerate(self.routes)
        }

    # ------------------------------------------------------------------ setup
    def _start(self) -> Any:
        mod = load_backend("libsumo")
        self.out_dir.mkdir(parents=True, exist_ok=True)
        cmd = [
            str(sumo_binary("sumo", self.home)), "-n", str(self.net_file),
            "--step-length", f"{self.dt:g}", "--end", f"{self.t_end:g}",
            "--collision.action", "warn", "--collision.check-junctions", "true",
            "--collision.mingap-factor", "0", "--time-to-teleport", "300",
            "--no-step-log", "true", "--no-warnings", "true", "--seed", "42",
            "--log", str(self.out_dir / f"sumo_net_{self.controller}.log"),
        ]
        mod.start(cmd)
        g = self.d.graph
        for m in g.movements:
            links = mod.lane.getLinks(g.segments[m.from_segment].lane_id)
            for lk in links:
                if lk[0] == g.segments[m.to_segment].lane_id and lk[4]:
                    off, via = 0.0, lk[4]
                    seen: set[str] = set()
                    while via and via not in seen:
                        seen.add(via)
                        self.internal[via] = (m.index, off)
                        off += float(mod.lane.getLength(via))
                        nxt = [x[4] for x in mod.lane.getLinks(via) if x[4]]
                        via = nxt[0] if nxt else ""
        for k, r in enumerate(self.routes):
            mod.route.add(f"r{k}", [g.segments[s].id for s in r.segments])
        v0 = self.d.params.speed_mps
        for i, (t, k) in enumerate(self.vehicles):
            mod.vehicle.add(
                str(i), f"r{k}", depart=f"{t:.1f}", departLane="0", departPos="base",
                departSpeed=f"{v0:.3f}",
            )
        return mod

    # ------------------------------------------------------------------ one step
    def _observe(self, mod: Any, active: list[str]) -> dict[str, np.ndarray]:
        ids, seg, mv, s, v, a, rt = [], [], [], [], [], [], []
        for vid in active:
            road = mod.vehicle.getRoadID(vid)
            pos = mod.vehicle.getLanePosition(vid)
            i = int(vid)
            r = self.routes[self.vehicles[i][1]]
            ri = mod.vehicle.getRouteIndex(vid)
            if road.startswith(":"):
                il = self.internal.get(mod.vehicle.getLaneID(vid))
                if il is None or ri + 1 >= len(r.segments):
                    continue
                m, off = il
                sg = r.segments[ri + 1]
                x = -(self.length[sg] + self.box[m]) + off + pos
            else:
                sg = self.seg_of_edge.get(road, -1)
                if sg < 0 or ri < 0:
                    continue
                m = r.movements[ri - 1] if ri >= 1 else -1
                x = pos - self.length[sg]
            ids.append(i)
            seg.append(sg)
            mv.append(m)
            s.append(x)
            v.append(mod.vehicle.getSpeed(vid))
            a.append(self.accel.get(i, mod.vehicle.getAcceleration(vid)))
            rt.append(ri + 1 if road.startswith(":") else ri)
        return {
            "ids": np.array(ids, dtype=np.int64), "seg": np.array(seg, dtype=np.int64),
            "move": np.array(mv, dtype=np.int64), "s": np.array(s, dtype=np.float64),
            "v": np.array(v, dtype=np.float64), "a": np.array(a, dtype=np.float64),
            "hop": np.array(rt, dtype=np.int64),
        }

    def _leaders(self, ob: dict[str, np.ndarray]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Leader row, its position in the follower's frame, same segment: the next vehicle on
        the follower's segment, else the rearmost on its next route segment."""
        n = ob["ids"].size
        leader = np.full(n, -1, dtype=np.int64)
        lead_s = np.full(n, math.inf)
        same = np.zeros(n, dtype=bool)
        by_seg: dict[int, list[int]] = {}
        for k in np.argsort(ob["s"]).tolist():
            by_seg.setdefault(int(ob["seg"][k]), []).append(k)
        for k in range(n):
            sg = int(ob["seg"][k])
            rows = by_seg[sg]
            pos = rows.index(k)
            if pos + 1 < len(rows):
                j = rows[pos + 1]
                leader[k], lead_s[k], same[k] = j, ob["s"][j], True
                continue
            r = self.routes[self.vehicles[int(ob["ids"][k])][1]]
            h = int(ob["hop"][k])
            if h + 1 < len(r.segments):
                nx, m = r.segments[h + 1], r.movements[h]
                ahead = by_seg.get(nx, [])
                if ahead:
                    j = ahead[0]
                    lead_s[k] = ob["s"][j] + self.length[nx] + self.box[m]
                    if lead_s[k] - ob["s"][k] <= LEADER_RANGE_M:
                        leader[k] = j
                    else:
                        lead_s[k] = math.inf
        return leader, lead_s, same

    def _check(self, ob: dict[str, np.ndarray], leader: np.ndarray, lead_s: np.ndarray,
               t: float) -> None:
        sf = self.safety
        for k in np.flatnonzero(leader >= 0).tolist():
            gap = float(lead_s[k] - ob["s"][k])
            sf.min_front_gap_m = min(sf.min_front_gap_m, gap)
            if gap < self.S - 1e-6:
                key = (int(ob["ids"][k]), int(ob["ids"][leader[k]]))
                if key not in sf.headway:
                    sf.headway.add(key)
                    if len(sf.events) < 50:
                        sf.events.append({"t_s": round(t, 2), "kind": "headway",
                                          "pair": list(key), "gap_m": round(gap, 3)})
        # conflict zones: front reached d - W/2, rear not past d + W/2
        inside: dict[int, list[int]] = {}
        half = self.veh_w / 2.0
        at: dict[tuple[int, int], int] = {}  # (conflict, row) -> the movement it is on
        for k in range(ob["ids"].size):
            sg, s = int(ob["seg"][k]), float(ob["s"][k])
            cands = []
            m = int(ob["move"][k])
            if m >= 0:  # in the box or past it: progress from the movement's stop line
                cands.append((m, s + self.length[sg] + self.box[m]))
            r = self.routes[self.vehicles[int(ob["ids"][k])][1]]
            h = int(ob["hop"][k])
            if h < len(r.movements) and s > -half:  # front at its stop line already
                cands.append((r.movements[h], s))
            for mm, x in cands:
                for c, dist in self.zones.get(mm, []):
                    if dist - half <= x <= dist + half + self.veh_len:
                        inside.setdefault(c, []).append(k)
                        at[(c, k)] = mm
        for c, rows in inside.items():
            ma, mb = self.foe_of[c]
            in_a = [k for k in rows if at[(c, k)] == ma]
            in_b = [k for k in rows if at[(c, k)] == mb]
            for ka in in_a:
                for kb in in_b:
                    key = (min(int(ob["ids"][ka]), int(ob["ids"][kb])),
                           max(int(ob["ids"][ka]), int(ob["ids"][kb])))
                    if key not in sf.conflicts:
                        sf.conflicts.add(key)
                        if len(sf.events) < 50:
                            g = self.d.graph
                            sf.events.append({
                                "t_s": round(t, 2), "kind": "conflict", "pair": list(key),
                                "movements": [movement_name(g, g.movements[ma]),
                                              movement_name(g, g.movements[mb])],
                            })

    def run(self) -> dict[str, object]:
        """Run to the end; the summary (see :func:`summarize`)."""
        t0 = time.perf_counter()
        mod = self._start()
        self.accel: dict[int, float] = {}
        kur: KuramotoController | None = None
        sup = SupervisorParams(headway_m=self.S)
        if self.controller == "kuramoto":
            d = self.d
            lams = d.wavelengths_m
            uniform = bool(np.all(lams == d.params.wavelength_m))
            cp = CoordinationParams(
                d.params.wavelength_m, d.params.speed_mps,
                self.scenario.design.coupling_rad_s or d.omega_rad_s, self.dt,
                self.scenario.design.reset_epsilon_rad, slot_tolerance_s=self.dt,
                segment_wavelengths_m=None if uniform else tuple(float(x) for x in lams),
            )
            kur = KuramotoController(cp, scenario_tracker_params(self.scenario), d.offsets_rad)
        last_seg: dict[int, int] = {}
        active: list[str] = []
        steps = 0
        try:
            while mod.simulation.getTime() < self.t_end - 1e-9:
                t = float(mod.simulation.getTime())
                if active:
                    ob = self._observe(mod, active)
                    leader, lead_s, same = self._leaders(ob)
                    self._check(ob, leader, lead_s, t)
                    if kur is not None and ob["ids"].size:
                        ids = ob["ids"]
                        entered = np.array(
                            [last_seg.get(int(i), -2) != int(sg)
                             for i, sg in zip(ids, ob["seg"], strict=True)], dtype=bool)
                        state = np.column_stack([ob["s"], ob["v"], ob["a"]])
                        out = kur.step(ids, ob["seg"], state, entered, leader, lead_s, same)
                        jerk = self._car_following(state, out.jerk_mps3, leader, lead_s, sup)
                        v1 = ob["v"] + ob["a"] * self.dt + 0.5 * jerk * self.dt**2
                        a1 = ob["a"] + jerk * self.dt
                        stopped = v1 < 0.0
                        v1 = np.where(stopped, 0.0, v1)
                        a1 = np.where(stopped, np.maximum(a1, 0.0), a1)
                        for i, vi, ai in zip(ids.tolist(), v1.tolist(), a1.tolist(), strict=True):
                            mod.vehicle.setSpeed(str(i), vi)
                            self.accel[i] = ai
                        last_seg = {int(i): int(sg) for i, sg in zip(ids, ob["seg"], strict=True)}
                mod.simulationStep()
                steps += 1
                now = float(mod.simulation.getTime())
                for vid in mod.simulation.getDepartedIDList():
                    active.append(vid)
                    self.depart[int(vid)] = now
                    if kur is not None:
                        mod.vehicle.setSpeedMode(vid, KURAMOTO_SPEED_MODE)
                        mod.vehicle.setMaxSpeed(vid, self.scenario.speed_limit_mps)
                        self.accel[int(vid)] = 0.0
                gone = set(mod.simulation.getArrivedIDList())
                for vid in gone:
                    self.arrive[int(vid)] = now
                    self.accel.pop(int(vid), None)
                    if kur is not None:
                        kur.forget(int(vid))
                if gone:
                    active = [v for v in active if v not in gone]
                self.teleports += int(mod.simulation.getStartingTeleportNumber())
                for col in mod.simulation.getCollisions():
                    key = (str(col.collider), str(col.victim))
                    if key not in self.safety.collisions:
                        self.safety.collisions.add(key)
                        if len(self.safety.events) < 50:
                            self.safety.events.append({"t_s": round(now, 2), "kind": "collision",
                                                       "pair": list(key), "lane": str(col.lane)})
                if not active and len(self.depart) == len(self.vehicles) and steps > 1:
                    break
        finally:
            mod.close()
        return self._summary(time.perf_counter() - t0)

    def _car_following(
        self, state: np.ndarray, jerk: np.ndarray, leader: np.ndarray, lead_s: np.ndarray,
        p: SupervisorParams,
    ) -> np.ndarray:
        n = state.shape[0]
        obstacle = np.full(n, math.inf)
        limit = np.full(n, math.inf)
        has = leader >= 0
        if has.any():
            lr = leader[has]
            s_hw = p.headway_m + p.headway_margin_m
            d_l = stop_distance_m(state[lr, 1], state[lr, 2], p.emergency_decel_mps2,
                                  p.emergency_jerk_mps3)
            obstacle[has] = lead_s[has] + d_l - s_hw
            s1, _, _ = step_state(lead_s[has], state[lr, 1], state[lr, 2],
                                  np.full(lr.size, -p.emergency_jerk_mps3), self.dt)
            limit[has] = np.maximum(s1, lead_s[has]) - s_hw
        out, _ = filter_jerk(state, jerk, obstacle, self.dt, p, position_limit_m=limit)
        return np.asarray(out, dtype=np.float64)

    def _summary(self, wall_s: float) -> dict[str, object]:
        done = [i for i in self.arrive if i in self.depart]
        tt = np.array([self.arrive[i] - self.depart[i] for i in done])
        dist = np.array([self.route_dist_m[self.vehicles[i][1]] for i in done])
        v_lim = self.scenario.speed_limit_mps
        delay = (tt - dist / v_lim) / np.maximum(dist, 1e-9) * 1000.0 if done else np.zeros(0)
        sf = self.safety
        return {
            "controller": self.controller,
            "vehicles": len(self.vehicles),
            "vehicles_departed": len(self.depart),
            "vehicles_counted": len(done),
            "routes": len(self.routes),
            "travel_time_s_mean": float(tt.mean()) if done else None,
            "delay_s_per_km_mean": float(delay.mean()) if done else None,
            "collisions": len(sf.collisions),
            "headway_violations": len(sf.headway),
            "conflicts": len(sf.conflicts),
            "min_front_gap_m": None if not math.isfinite(sf.min_front_gap_m)
            else round(sf.min_front_gap_m, 4),
            "teleports": self.teleports,
            "events": sf.events,
            "wall_s": round(wall_s, 2),
        }


__all__ = ["NetRoute", "NetSumoRun", "net_demand", "net_routes", "served_movements"]
