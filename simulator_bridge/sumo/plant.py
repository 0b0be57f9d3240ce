"""SUMO behind the plant protocol: :class:`SumoPlant` and the TraCI/libsumo backend.

:meth:`SumoPlant.observe` maps SUMO's vehicles onto our segments and stop-line frame (a vehicle
on a box's internal lane belongs to its next segment at ``s = -(L_next + box path) + progress``,
the continuity convention of :mod:`agent.design.network`), finds leaders with the bundled plant's
own
rule (a :class:`GridPlant` holding SUMO's state is asked for its observation), and
:meth:`SumoPlant.apply` advances SUMO one step (driving the externally controlled vehicles with
``vehicle.setSpeed`` under ``speedMode 0``). TraCI/libsumo is imported only inside
:func:`load_backend` (no import-time side effects).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from types import ModuleType

import numpy as np
from numpy.typing import NDArray

from agent.arrays import FloatArray, IntArray
from agent.design.network import Network
from simulator_bridge.plant.demand import Demand
from simulator_bridge.plant.grid import GridPlant, Observation
from simulator_bridge.sumo.grid_net import internal_chain, read_net
from simulator_bridge.sumo.tools import SumoError

#: speedMode for externally driven vehicles: every SUMO check off (bits 0-5 cleared).
KURAMOTO_SPEED_MODE = 0


def load_backend(prefer: str = "libsumo") -> ModuleType:
    """``libsumo`` (in-process, preferred) or ``traci`` (socket); :class:`SumoError` if neither."""
    order = ["libsumo", "traci"] if prefer == "libsumo" else ["traci", "libsumo"]
    errors = []
    for name in order:
        try:
            return __import__(name)
        except ImportError as err:  # pragma: no cover - depends on the installation
            errors.append(f"{name}: {err}")
    raise SumoError(
        "neither libsumo nor traci is importable (pip install libsumo traci): " + "; ".join(errors)
    )


def _lane_edge(lane_id: str) -> str:
    """The edge of a SUMO lane id (``<edge>_<index>``: ``E3_0`` -> ``E3``, ``:I00_0_0`` ->
    ``:I00_0``)."""
    return lane_id.rsplit("_", 1)[0]


@dataclass(frozen=True)
class _InternalLane:
    movement: int
    offset_m: float  # distance from the movement's start to this lane's start [m]


class SumoStepper:
    """What every SUMO plant shares: one SUMO step per :meth:`apply` (externally driven
    vehicles set to the speed at the end of the step, the triple integrator of the commanded jerk
    or acceleration), departures (subscribed; speedMode 0 when externally driven), arrivals,
    SUMO's collisions and teleports. A subclass sets the attributes of :meth:`_init_stepper` and
    implements :meth:`observe` (rows in the order :meth:`apply` gets its commands)."""

    def _init_stepper(
        self, backend: ModuleType, n_vehicles: int, dt_s: float, *, road_id: bool = True
    ) -> None:
        """``road_id``: subscribe each vehicle's edge too (a plant that reads its edge from
        its lane's id needs it not)."""
        self.sumo = backend
        self.dt_s = dt_s
        self.t_s = 0.0
        self._vars = [
            *([backend.constants.VAR_ROAD_ID] if road_id else []),
            backend.constants.VAR_LANE_ID,
            backend.constants.VAR_LANEPOSITION,
            backend.constants.VAR_ROUTE_INDEX,
            backend.constants.VAR_SPEED,
            backend.constants.VAR_ACCELERATION,
        ]
        self._n = n_vehicles
        self._active: set[str] = set()
        self._active_sorted: IntArray | None = None  # _active as ints, ascending (lazy)
        self._sid = [str(i) for i in range(n_vehicles)]  # SUMO's id of each demand vehicle
        #: Per demand vehicle: externally driven now (set on departure, cleared on arrival) and
        #: its triple-integrator acceleration state [m/s^2] (SUMO reports the step's mean).
        self._driven = np.zeros(n_vehicles, dtype=bool)
        self._accel = np.zeros(n_vehicles)
        self.exit_s = np.full(n_vehicles, math.nan)
        self.depart_s = np.full(n_vehicles, math.nan)
        self.collision_pairs: set[tuple[str, str]] = set()
        self.collision_events: list[dict[str, object]] = []
        self.teleports = 0
        self._obs: Observation | None = None
        self._arrived = 0
        #: Drive vehicles from :meth:`apply` (speedMode 0) instead of SUMO's driver model.
        self.external_control = False
        #: Per demand vehicle: which ones are externally driven (``None``: all of them when
        #: :attr:`external_control`). The others stay SUMO (Krauss) drivers obeying the lights.
        self.controlled: NDArray[np.bool_] | None = None
        #: maxSpeed [m/s] set on an externally driven vehicle when it departs (None: its type's).
        self.controlled_max_speed_mps: float | None = None
        #: laneChangeMode set on an externally driven vehicle when it departs (None: SUMO's
        #: default; 0: no lane change of its own, the route's planned lanes are kept).
        self.controlled_lane_change_mode: int | None = None

    def observe(self) -> Observation:
        """The active vehicles (implemented by the plant)."""
        raise NotImplementedError

    def active_ids(self) -> IntArray:
        """The ids of the vehicles departed and not arrived, ascending."""
        if self._active_sorted is None:
            self._active_sorted = np.array(sorted(map(int, self._active)), dtype=np.int64)
        return self._active_sorted

    def is_controlled(self, vehicle_id: int) -> bool:
        """True if ``vehicle_id`` is driven by :meth:`apply`, not by SUMO's driver model."""
        if not self.external_control:
            return False
        return self.controlled is None or bool(self.controlled[vehicle_id])

    @property
    def finished(self) -> bool:
        """True when every vehicle of the demand has left the network."""
        return self._arrived >= self._n

    def apply(
        self, jerk_mps3: FloatArray | None = None, accel_mps2: FloatArray | None = None
    ) -> None:
        """Command the observed vehicles (jerk or acceleration, optional) and step SUMO once.

        Rows of vehicles SUMO drives (:meth:`is_controlled` false) are ignored."""
        dt = self.dt_s
        if jerk_mps3 is not None or accel_mps2 is not None:
            obs = self.observe()
            v0, a0 = obs.v_mps, obs.a_mps2
            if jerk_mps3 is not None:
                j = np.nan_to_num(np.asarray(jerk_mps3, dtype=np.float64))
                v1 = v0 + a0 * dt + 0.5 * j * dt * dt
                a1 = a0 + j * dt
            else:
                a1 = np.nan_to_num(np.asarray(accel_mps2, dtype=np.float64))
                v1 = v0 + a1 * dt
            stopped = v1 < 0.0
            v1 = np.where(stopped, 0.0, v1)
            a1 = np.where(stopped, np.maximum(a1, 0.0), a1)
            rows = np.flatnonzero(self._driven[obs.ids])  # externally driven (on departure)
            ids = obs.ids[rows]
            self._accel[ids] = a1[rows]
            set_speed, sid = self.sumo.vehicle.setSpeed, self._sid
            for i, vi in zip(ids.tolist(), v1[rows].tolist(), strict=True):
                set_speed(sid[i], vi)
        self.sumo.simulationStep()
        self.t_s = float(self.sumo.simulation.getTime())
        sim = self.sumo.simulation
        for vid in sim.getDepartedIDList():
            self._active.add(vid)
            self._active_sorted = None
            self.sumo.vehicle.subscribe(vid, self._vars)
            self.depart_s[int(vid)] = self.t_s
            if self.is_controlled(int(vid)):
                self.sumo.vehicle.setSpeedMode(vid, KURAMOTO_SPEED_MODE)
                if self.controlled_max_speed_mps is not None:
                    self.sumo.vehicle.setMaxSpeed(vid, self.controlled_max_speed_mps)
                if self.controlled_lane_change_mode is not None:
                    self.sumo.vehicle.setLaneChangeMode(vid, self.controlled_lane_change_mode)
                self._driven[int(vid)] = True
                self._accel[int(vid)] = 0.0
        for vid in sim.getArrivedIDList():
            self._active.discard(vid)
            self._active_sorted = None
            self.exit_s[int(vid)] = self.t_s
            self._arrived += 1
            self._driven[int(vid)] = False
        self.teleports += int(sim.getStartingTeleportNumber())
        for col in sim.getCollisions():
            key = (str(col.collider), str(col.victim))
            if key not in self.collision_pairs:
                self.collision_pairs.add(key)
                if len(self.collision_events) < 50:
                    self.collision_events.append(
                        {
                            "t_s": round(self.t_s, 3),
                            "collider": key[0],
                            "victim": key[1],
                            "type": str(col.type),
                            "lane": str(col.lane),
                        }
                    )
        self._obs = None


class SumoPlant(SumoStepper):
    """SUMO behind the :class:`~simulator_bridge.plant.grid.Plant` protocol."""

    def __init__(
        self,
        backend: ModuleType,
        net: Network,
        demand: Demand,
        net_file: Path,
        dt_s: float,
        extension_m: float,
        vehicle_width_m: float,
    ) -> None:
        self._init_stepper(backend, demand.n, dt_s, road_id=False)  # edges from lane ids
        self.net = net
        self.demand = demand
        self._ext = extension_m
        self._seg_index = net.seg_index
        self._edge_len = net.length_m.copy()
        for e in net.entries:
            self._edge_len[e] += extension_m
        info = read_net(net_file)
        lanes = info["lanes"]
        conns = info["connections"]
        assert isinstance(lanes, dict) and isinstance(conns, list)
        chain = internal_chain(net_file)
        by_pair = {(c["from"], c["to"]): c["via"] for c in conns}
        self._internal: dict[str, _InternalLane] = {}
        for m in net.movements:
            via = by_pair.get((net.segments[m.from_segment].id, net.segments[m.to_segment].id))
            off = 0.0
            while via and via in lanes and via not in self._internal:
                self._internal[via] = _InternalLane(m.index, off)
                off += float(lanes[via]["length_m"])
                via = chain.get(via)
        self._internal_move = {lane: il.movement for lane, il in self._internal.items()}
        self._internal_offset = {lane: il.offset_m for lane, il in self._internal.items()}
        self._internal_total = np.zeros(len(net.movements))
        for lane_id, il in self._internal.items():
            end = il.offset_m + float(lanes[lane_id]["length_m"])
            self._internal_total[il.movement] = max(self._internal_total[il.movement], end)
        # Per lane of the net file, its place in our frame (:meth:`_lane_row`), read once.
        self._lane_rows: dict[str, int] = {}
        self._lane_inside: list[bool] = []
        self._lane_seg: list[int] = []
        self._lane_move: list[int] = []
        self._lane_offset: list[float] = []
        self._lane_table: tuple[NDArray[np.bool_], IntArray, IntArray, FloatArray] | None = None
        for lane_id, lane in lanes.items():
            self._lane_row(lane_id, str(lane["edge"]))
        #: Per demand vehicle, its segment at the last observation (-2: not observed then).
        self._last_seg = np.full(demand.n, -2, dtype=np.int64)
        self._last_ids = np.zeros(0, dtype=np.int64)
        # A bundled plant used only for its observation rule (leaders along routes, merges).
        self._shadow = GridPlant(
            net,
            demand,
            dt_s=dt_s,
            speed_mps=1.0,
            entry_clearance_m=1.0,
            headway_m=1.0,
            vehicle_width_m=vehicle_width_m,
        )

    def observe(self) -> Observation:
        """SUMO's active vehicles in our segment frame, with leaders along their routes."""
        if self._obs is not None:
            return self._obs
        ids, seg, hop, move, s, v, a = self._frame()
        if self.external_control:
            # Our triple-integrator acceleration state (SUMO reports the mean of the last step);
            # SUMO's own for vehicles SUMO drives.
            a = np.where(self._driven[ids], self._accel[ids], a)
        entered = self._last_seg[ids] != seg
        self._last_seg[self._last_ids] = -2
        self._last_seg[ids] = seg
        self._last_ids = ids
        # Leaders (and merge flags) by the bundled plant's own rule, on SUMO's state.
        sh = self._shadow
        sh.load_state(self.t_s, ids, seg, hop, move, np.column_stack([s, v, a]), entered)
        self._obs = sh.observe()
        return self._obs

    def _lane_row(self, lane_id: str, road_id: str) -> int:
        """The row of ``lane_id`` (on SUMO edge ``road_id``) in the lane table: inside a box
        (an internal lane, ``:``), our segment of its edge (-1: none, or inside), the movement
        of an internal lane (-1: an edge's lane or an unknown internal lane) and the internal
        lane's start along its movement [m]."""
        row = self._lane_rows.get(lane_id)
        if row is None:
            row = len(self._lane_rows)
            self._lane_rows[lane_id] = row
            self._lane_inside.append(road_id.startswith(":"))
            self._lane_seg.append(self._seg_index.get(road_id, -1))
            self._lane_move.append(self._internal_move.get(lane_id, -1))
            self._lane_offset.append(self._internal_offset.get(lane_id, 0.0))
            self._lane_table = None
        return row

    def _frame(
        self,
    ) -> tuple[IntArray, IntArray, IntArray, IntArray, FloatArray, FloatArray, FloatArray]:
        """SUMO's active vehicles (by id) in our frame: ids, segments, hops, movements,
        positions ``s`` [m], speeds [m/s] and SUMO's accelerations [m/s^2]. A vehicle on a box's
        internal lane is on its next segment at ``-(L_next + box path) + progress`` (the
        internal lanes scaled to the movement's length); one teleporting or on an unknown lane
        is left out."""
        c = self.sumo.constants
        # Only vehicles of this run (libsumo may keep results of an earlier run in the process).
        allres = self.sumo.vehicle.getAllSubscriptionResults()
        ids = self.active_ids()
        sid = self._sid
        try:
            rs = [allres[sid[i]] for i in ids.tolist()]
        except KeyError:  # not subscribed yet (not expected): leave it out
            ids = np.array([i for i in ids.tolist() if sid[i] in allres], dtype=np.int64)
            rs = [allres[sid[i]] for i in ids.tolist()]
        n = len(rs)
        k_lane, k_pos = c.VAR_LANE_ID, c.VAR_LANEPOSITION
        k_ri, k_v, k_a = c.VAR_ROUTE_INDEX, c.VAR_SPEED, c.VAR_ACCELERATION
        num = np.array([(r[k_pos], r[k_ri], r[k_v], r[k_a]) for r in rs],
                       dtype=np.float64).reshape(n, 4)
        pos, v, a = num[:, 0], num[:, 2], num[:, 3]
        ri = num[:, 1].astype(np.int64)  # route indices: small integers, exact as floats
        rows = self._lane_rows
        try:
            lrow = np.array([rows[r[k_lane]] for r in rs], dtype=np.int64)
        except KeyError:  # a lane the net file did not list (not expected): add it
            lrow = np.array([self._lane_row(r[k_lane], _lane_edge(r[k_lane])) for r in rs],
                            dtype=np.int64)
        if self._lane_table is None:
            self._lane_table = (np.array(self._lane_inside, dtype=bool),
                                np.array(self._lane_seg, dtype=np.int64),
                                np.array(self._lane_move, dtype=np.int64),
                                np.array(self._lane_offset, dtype=np.float64))
        t_inside, t_seg, t_move, t_off = self._lane_table
        inside, seg, mv_in, off_in = t_inside[lrow], t_seg[lrow], t_move[lrow], t_off[lrow]
        routes = self.demand.routes
        hop = np.where(inside, ri + 1, ri)
        keep_in = inside & (mv_in >= 0) & (hop < routes.shape[1])
        keep_edge = ~inside & (seg >= 0)
        ii, jj = np.flatnonzero(keep_in), np.flatnonzero(keep_edge)
        seg[ii] = routes[ids[ii], hop[ii]]
        move = np.empty(n, dtype=np.int64)
        move[ii] = mv_in[ii]
        move[jj] = self.demand.route_moves[ids[jj], hop[jj]]
        s = np.empty(n)
        mv, sg = mv_in[ii], seg[ii]
        box = self.net.move_length_m[mv]
        scale = box / np.maximum(self._internal_total[mv], 1e-9)
        s[ii] = -(self.net.length_m[sg] + box) + scale * (off_in[ii] + pos[ii])
        s[jj] = pos[jj] - self._edge_len[seg[jj]]
        order = np.flatnonzero(keep_in | keep_edge)  # ids ascending already
        return ids[order], seg[order], hop[order], move[order], s[order], v[order], a[order]


__all__ = [
    "KURAMOTO_SPEED_MODE",
    "SumoPlant",
    "SumoStepper",
    "load_backend",
]
