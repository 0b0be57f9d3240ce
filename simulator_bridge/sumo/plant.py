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

from agent.arrays import FloatArray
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

    def _init_stepper(self, backend: ModuleType, n_vehicles: int, dt_s: float) -> None:
        self.sumo = backend
        self.dt_s = dt_s
        self.t_s = 0.0
        self._vars = [
            backend.constants.VAR_ROAD_ID,
            backend.constants.VAR_LANE_ID,
            backend.constants.VAR_LANEPOSITION,
            backend.constants.VAR_ROUTE_INDEX,
            backend.constants.VAR_SPEED,
            backend.constants.VAR_ACCELERATION,
        ]
        self._n = n_vehicles
        self._active: set[str] = set()
        self._accel_state: dict[int, float] = {}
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
            veh = self.sumo.vehicle
            for i, vi, ai in zip(obs.ids.tolist(), v1.tolist(), a1.tolist(), strict=True):
                if i in self._accel_state:  # externally driven (set on departure)
                    veh.setSpeed(str(i), vi)
                    self._accel_state[i] = ai
        self.sumo.simulationStep()
        self.t_s = float(self.sumo.simulation.getTime())
        sim = self.sumo.simulation
        for vid in sim.getDepartedIDList():
            self._active.add(vid)
            self.sumo.vehicle.subscribe(vid, self._vars)
            self.depart_s[int(vid)] = self.t_s
            if self.is_controlled(int(vid)):
                self.sumo.vehicle.setSpeedMode(vid, KURAMOTO_SPEED_MODE)
                if self.controlled_max_speed_mps is not None:
                    self.sumo.vehicle.setMaxSpeed(vid, self.controlled_max_speed_mps)
                if self.controlled_lane_change_mode is not None:
                    self.sumo.vehicle.setLaneChangeMode(vid, self.controlled_lane_change_mode)
                self._accel_state[int(vid)] = 0.0
        for vid in sim.getArrivedIDList():
            self._active.discard(vid)
            self.exit_s[int(vid)] = self.t_s
            self._arrived += 1
            self._accel_state.pop(int(vid), None)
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
        self._init_stepper(backend, demand.n, dt_s)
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
        self._internal_total = np.zeros(len(net.movements))
        for lane_id, il in self._internal.items():
            end = il.offset_m + float(lanes[lane_id]["length_m"])
            self._internal_total[il.movement] = max(self._internal_total[il.movement], end)
        self._last_seg: dict[int, int] = {}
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
        c = self.sumo.constants
        # Only vehicles of this run (libsumo may keep results of an earlier run in the process).
        allres = self.sumo.vehicle.getAllSubscriptionResults()
        res = {vid: allres[vid] for vid in self._active if vid in allres}
        n = len(res)
        ids = np.empty(n, dtype=np.int64)
        seg = np.empty(n, dtype=np.int64)
        hop = np.empty(n, dtype=np.int64)
        move = np.empty(n, dtype=np.int64)
        s = np.empty(n)
        v = np.empty(n)
        a = np.empty(n)
        keep = np.ones(n, dtype=bool)
        routes = self.demand.routes
        moves = self.demand.route_moves
        for k, (vid, r) in enumerate(res.items()):
            i = int(vid)
            ids[k] = i
            road = r[c.VAR_ROAD_ID]
            pos = float(r[c.VAR_LANEPOSITION])
            ri = int(r[c.VAR_ROUTE_INDEX])
            v[k] = float(r[c.VAR_SPEED])
            a[k] = float(r[c.VAR_ACCELERATION])
            if road.startswith(":"):
                il = self._internal.get(r[c.VAR_LANE_ID])
                if il is None or ri + 1 >= routes.shape[1]:
                    keep[k] = False  # teleporting or unknown internal lane
                    continue
                h = ri + 1
                sg = int(routes[i, h])
                mv = il.movement
                scale = self.net.move_length_m[mv] / max(self._internal_total[mv], 1e-9)
                s[k] = -(self.net.length_m[sg] + self.net.move_length_m[mv]) + scale * (
                    il.offset_m + pos
                )
            else:
                sg = self._seg_index.get(road, -1)
                if sg < 0:
                    keep[k] = False
                    continue
                h = ri
                mv = int(moves[i, h])
                s[k] = pos - self._edge_len[sg]
            seg[k], hop[k], move[k] = sg, h, mv
        order = np.flatnonzero(keep)
        order = order[np.argsort(ids[order], kind="stable")]
        ids, seg, hop, move = ids[order], seg[order], hop[order], move[order]
        s, v, a = s[order], v[order], a[order]
        if self.external_control:
            # Our triple-integrator acceleration state (SUMO reports the mean of the last step);
            # SUMO's own for vehicles SUMO drives.
            a = np.array(
                [self._accel_state.get(int(i), float(ak)) for i, ak in zip(ids, a, strict=True)],
                dtype=np.float64,
            )
        entered = np.array(
            [self._last_seg.get(int(i), -2) != int(sg) for i, sg in zip(ids, seg, strict=True)],
            dtype=bool,
        )
        self._last_seg = {int(i): int(sg) for i, sg in zip(ids, seg, strict=True)}
        # Leaders (and merge flags) by the bundled plant's own rule, on SUMO's state.
        sh = self._shadow
        sh.load_state(self.t_s, ids, seg, hop, move, np.column_stack([s, v, a]), entered)
        self._obs = sh.observe()
        return self._obs


__all__ = [
    "KURAMOTO_SPEED_MODE",
    "SumoPlant",
    "SumoStepper",
    "load_backend",
]
