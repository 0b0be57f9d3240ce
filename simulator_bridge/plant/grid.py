"""The bundled grid plant: every vehicle is a triple integrator on its route (vectorised).

:class:`GridPlant` satisfies the :class:`Plant` protocol that controllers drive (the Zenoh plant
node and the SUMO bridge satisfy it too). Per step the plant admits queued vehicles at free
entries, integrates the commanded jerk (or acceleration) exactly over ``dt``, moves vehicles to
the next segment of their route with the remaining distance carried over, and retires vehicles
that reach the end of their exit segment.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from agent.arrays import FloatArray, IntArray
from agent.design.network import Network
from agent.safety.box_gate import merge_progress_m
from agent.tracker.dynamics import triple_integrator_step
from simulator_bridge.plant import compiled as _compiled
from simulator_bridge.plant.demand import Demand
from simulator_bridge.plant.protocol import Observation, Plant

if TYPE_CHECKING:
    from simulator_bridge.plant.entry_link import EntryLinks

__all__ = ["ACTIVE", "DONE", "PENDING", "GridPlant", "Observation", "Plant"]

PENDING, ACTIVE, DONE = 0, 1, 2


class GridPlant:
    """Vectorised plant over a designed grid network and a replayed demand."""

    def __init__(
        self,
        net: Network,
        demand: Demand,
        *,
        dt_s: float,
        speed_mps: float,
        entry_clearance_m: float,
        headway_m: float,
        entry_brake_mps2: float = 2.0,
        vehicle_width_m: float = 1.8,
        entry_link: EntryLinks | None = None,
    ) -> None:
        if not dt_s > 0:
            raise ValueError(f"dt_s must be > 0, got {dt_s!r}")
        self.net = net
        self.demand = demand
        self.dt_s = dt_s
        self.speed_mps = speed_mps
        self.entry_clearance_m = entry_clearance_m
        self.headway_m = headway_m
        self.entry_brake_mps2 = entry_brake_mps2
        n = demand.n
        self.t_s = 0.0
        self.step_index = 0
        self.status = np.full(n, PENDING, dtype=np.int8)
        self.seg = np.full(n, -1, dtype=np.int64)
        self.hop = np.zeros(n, dtype=np.int64)
        self.move = np.full(n, -1, dtype=np.int64)
        self.x = np.zeros((n, 3))
        self.entered = np.zeros(n, dtype=bool)
        self.t_admit = np.full(n, math.nan)
        self.t_exit = np.full(n, math.nan)
        # Per-entry FIFO of vehicle ids, in arrival order.
        self._queues: dict[int, list[int]] = {e: [] for e in net.entries}
        self._next_arrival = 0
        self._active_idx = np.zeros(0, dtype=np.int64)
        self._obs: Observation | None = None
        self._merge_m = merge_progress_m(net, vehicle_width_m)
        self.queue_samples: list[tuple[float, int]] = []
        #: ``entry_gate(entry_segment, t_s)``: the controller's consent to admit the head of an
        #: entry queue now (e.g. :class:`agent.safety.entry_meter.EntryMeter.open`); None = always.
        self.entry_gate: Callable[[int, float], bool] | None = None
        #: ``entry_gate_vehicle(vehicle_id, t_s)``: asked after the entry's clearance check for
        #: the head of an entry queue (e.g.
        #: :meth:`agent.safety.slot_reservation.SlotReservation.admit`,
        #: which takes the vehicle's slots when it says yes); None = always.
        self.entry_gate_vehicle: Callable[[int, float], bool] | None = None
        #: Step with the compiled kernels (:mod:`simulator_bridge.plant.kernels`); False: the
        #: numpy reference (same results, bit for bit).
        self.compiled = _compiled.AVAILABLE
        self._k: Any = _compiled.kernels("plant.kernels") if self.compiled else None
        self._seg_scratch = np.empty((2, len(net.segments)), dtype=np.int64)  # observe_state's
        #: The upstream entry links (:mod:`simulator_bridge.plant.entry_link`); None: the point
        #: queue.
        self.entry_link = entry_link
        self._admit()

    # ------------------------------------------------------------------ protocol
    @property
    def finished(self) -> bool:
        """True when every vehicle has left the network."""
        if self._active_idx.size:  # an active vehicle has not left
            return False
        return bool(np.all(self.status == DONE))

    def observe(self) -> Observation:
        """Active vehicles with their leaders (same segment, else the last one on the next)."""
        if self._obs is not None:
            return self._obs
        if not self.compiled:
            return self.observe_reference()
        idx = self._active_idx
        net, d = self.net, self.demand
        m = idx.size
        order = np.empty(m, dtype=np.int64)  # the kernel sorts: by segment, then back to front
        ints = np.empty((6, m), dtype=np.int64)
        floats = np.empty((5, m))
        flags = np.empty((5, m), dtype=np.bool_)
        self._k.observe_state(
            order, idx, self.seg, self.x, self.move, self.hop, self.entered, d.routes,
            d.route_moves, net.length_m, net.move_length_m, self._merge_m, ints, floats, flags,
            self._seg_scratch,
        )
        self._obs = Observation(
            t_s=self.t_s,
            ids=ints[0],
            seg=ints[1],
            move=ints[2],
            s_m=floats[0],
            v_mps=floats[1],
            a_mps2=floats[2],
            entered=flags[0],
            leader=ints[3],
            leader_s_m=floats[3],
            leader_same_segment=flags[1],
            leader_merging=flags[2],
            next_seg=ints[4],
        )
        return self._obs

    def observe_reference(self) -> Observation:
        """:meth:`observe` in numpy (the reference the compiled kernel is tested against)."""
        from simulator_bridge.plant.reference import observe_numpy

        self._obs = observe_numpy(self)
        return self._obs

    def load_state(
        self,
        t_s: float,
        ids: IntArray,
        seg: IntArray,
        hop: IntArray,
        move: IntArray,
        x: FloatArray,
        entered: NDArray[np.bool_],
    ) -> None:
        """Replace the active set by an external plant's state (e.g. SUMO's), so that
        :meth:`observe` computes leaders and merge flags for it with the same rules."""
        self.status[:] = DONE
        self.status[ids] = ACTIVE
        self.seg[ids], self.hop[ids], self.move[ids] = seg, hop, move
        self.x[ids] = x
        self.entered[:] = False
        self.entered[ids] = entered
        self.t_s = t_s
        self._active_idx = np.asarray(ids, dtype=np.int64)
        self._obs = None

    def remove(self, vehicle_id: int) -> None:
        """Take an active vehicle out of the network without an exit time (e.g. towed)."""
        if self.status[vehicle_id] == ACTIVE:
            self.status[vehicle_id] = DONE
            self._active_idx = np.flatnonzero(self.status == ACTIVE)
            self._obs = None

    def apply(
        self, jerk_mps3: FloatArray | None = None, accel_mps2: FloatArray | None = None
    ) -> None:
        """Advance one step under per-vehicle jerk (triple integrator) or acceleration commands.

        With ``accel_mps2`` the acceleration is set for the step (a double integrator, used by the
        human-driver baseline whose car-following model outputs speeds).
        """
        idx = self._active_idx
        dt = self.dt_s
        if idx.size and self.compiled and (jerk_mps3 is not None or accel_mps2 is not None):
            jerk = jerk_mps3 is not None
            name = "jerk_mps3" if jerk else "accel_mps2"
            cmd = np.asarray(jerk_mps3 if jerk else accel_mps2, dtype=np.float64)
            if cmd.shape != (idx.size,):
                raise ValueError(f"{name} has shape {cmd.shape}, expected ({idx.size},)")
            t_new = (self.step_index + 1) * dt
            net, d = self.net, self.demand
            left = self._k.advance_and_move(
                self.x, idx, cmd, dt, self.status, self.seg, self.move, self.hop, self.entered,
                self.t_exit, d.routes, d.route_moves, net.length_m, net.move_length_m, t_new,
                DONE, jerk, dt**2 / 2.0, dt**3 / 6.0,
            )
            self.t_s = t_new
            self.step_index += 1
            if left:
                self._active_idx = np.flatnonzero(self.status == ACTIVE)
            self._obs = None
            self._admit()
            return
        if idx.size:
            x = self.x[idx]
            if jerk_mps3 is not None:
                u = np.asarray(jerk_mps3, dtype=np.float64)
                if u.shape != (idx.size,):
                    raise ValueError(f"jerk_mps3 has shape {u.shape}, expected ({idx.size},)")
                if not np.isfinite(u).all():
                    u = np.nan_to_num(u)
                x = triple_integrator_step(x, u, dt)
            elif accel_mps2 is not None:
                acc = np.asarray(accel_mps2, dtype=np.float64)
                if not np.isfinite(acc).all():
                    acc = np.nan_to_num(acc)
                if acc.shape != (idx.size,):
                    raise ValueError(f"accel_mps2 has shape {acc.shape}, expected ({idx.size},)")
                x = x.copy()
                x[:, 0] += x[:, 1] * dt + 0.5 * acc * dt * dt
                x[:, 1] += acc * dt
                x[:, 2] = acc
            else:
                raise ValueError("apply() needs jerk_mps3 or accel_mps2")
            # A vehicle does not roll backwards: speed saturates at 0 (brakes hold it).
            neg = x[:, 1] < 0.0
            if neg.any():
                x[neg, 1] = 0.0
                x[neg, 2] = np.maximum(x[neg, 2], 0.0)
            self.x[idx] = x
        self._finish_step()

    def _finish_step(self) -> None:
        self.entered[:] = False
        self.t_s = (self.step_index + 1) * self.dt_s
        self.step_index += 1
        self._transitions()
        self._admit()

    # ------------------------------------------------------------------ internals
    def _transitions(self) -> None:
        # The compiled step does this inside its kernel (advance_and_move): this numpy form
        # runs for the numpy step, and for the compiled plant only when no vehicle is active.
        for _ in range(4):  # at most a few stop lines per step (segments are >> v dt)
            idx = self._active_idx
            if idx.size == 0:
                return
            over = self.x[idx, 0] >= 0.0
            if not over.any():
                return
            j = idx[over]
            nh = self.hop[j] + 1
            in_range = nh < self.demand.routes.shape[1]
            nxt = np.full(j.size, -1, dtype=np.int64)
            nxt[in_range] = self.demand.routes[j[in_range], nh[in_range]]
            leaving = nxt < 0
            if leaving.any():
                out = j[leaving]
                v = np.maximum(self.x[out, 1], 1e-9)
                self.t_exit[out] = self.t_s - self.x[out, 0] / v
                self.status[out] = DONE
            go = j[~leaving]
            if go.size:
                nseg = nxt[~leaving]
                mv = self.demand.route_moves[go, nh[~leaving]]
                self.x[go, 0] -= self.net.length_m[nseg] + self.net.move_length_m[mv]
                self.seg[go] = nseg
                self.move[go] = mv
                self.hop[go] += 1
                self.entered[go] = True
            self._active_idx = np.flatnonzero(self.status == ACTIVE)
        self._obs = None

    def rearmost(self) -> IntArray:
        """Per segment, the id of its rearmost active vehicle (-1: none)."""
        act = self._active_idx
        n_seg = len(self.net.segments)
        if self.compiled:
            return np.asarray(self._k.rearmost(act, self.seg, self.x, n_seg))
        rear = np.full(n_seg, -1, dtype=np.int64)
        for sg in np.unique(self.seg[act]).tolist():
            on = act[self.seg[act] == sg]
            rear[sg] = on[np.argmin(self.x[on, 0])]
        return rear

    def activate(self, vehicle_id: int, entry_seg: int, s_m: float, v_mps: float,
                 a_mps2: float) -> None:
        """Admit a vehicle into ``entry_seg`` at position ``s_m`` [m] with its own speed and
        acceleration (an entry link hands its vehicles over this way)."""
        v = int(vehicle_id)
        self.status[v] = ACTIVE
        self.seg[v] = entry_seg
        self.hop[v] = 0
        self.move[v] = -1
        self.x[v] = (s_m, v_mps, a_mps2)
        self.entered[v] = True
        self.t_admit[v] = self.t_s
        self._active_idx = np.flatnonzero(self.status == ACTIVE)
        self._obs = None

    def _admit(self) -> None:
        if self.entry_link is not None:
            self.entry_link.update(self)
            self._obs = None
            return
        d = self.demand
        while self._next_arrival < d.n and d.arrival_s[self._next_arrival] <= self.t_s + 1e-9:
            v = self._next_arrival
            self._queues[int(d.entry[v])].append(v)
            self._next_arrival += 1
        act = self._active_idx  # == flatnonzero(status == ACTIVE): every change updates it
        admitted = False
        queued = 0
        rear: IntArray | None = None  # rearmost active vehicle per segment (compiled path)
        for e, q in self._queues.items():
            if not q:
                continue
            if self.entry_gate is not None and not self.entry_gate(e, self.t_s):
                queued += len(q)
                continue
            start = -float(self.net.length_m[e])
            speed = self.speed_mps
            if self.compiled:
                if rear is None:
                    rear = self._k.rearmost(act, self.seg, self.x, len(self.net.segments))
                last = int(rear[e])
            else:
                on = act[self.seg[act] == e]
                last = int(on[np.argmin(self.x[on, 0])]) if on.size else -1
            if last >= 0:
                gap = float(self.x[last, 0]) - start
                if gap < self.entry_clearance_m:
                    queued += len(q)
                    continue
                # Enter no faster than a speed from which the vehicle can match its leader's
                # speed, braking at entry_brake_mps2, before closing to the headway.
                v_l = float(self.x[last, 1])
                room = max(gap - self.headway_m, 0.0)
                speed = min(speed, math.sqrt(v_l * v_l + 2.0 * self.entry_brake_mps2 * room))
            if self.entry_gate_vehicle is not None and not self.entry_gate_vehicle(q[0], self.t_s):
                queued += len(q)
                continue
            v = q.pop(0)
            queued += len(q)
            self.status[v] = ACTIVE
            self.seg[v] = e
            self.hop[v] = 0
            self.move[v] = -1
            self.x[v] = (start, speed, 0.0)
            self.entered[v] = True
            self.t_admit[v] = self.t_s
            admitted = True
        self.queue_samples.append((self.t_s, queued))
        if admitted:
            self._active_idx = np.flatnonzero(self.status == ACTIVE)
        self._obs = None

    def queue_lengths(self) -> dict[int, int]:
        """Vehicles waiting at each entry segment right now."""
        if self.entry_link is not None:
            return self.entry_link.queue_lengths()
        return {e: len(q) for e, q in self._queues.items()}

    def xy(self, obs: Observation) -> FloatArray:
        """Cartesian positions of the observed vehicles [m]."""
        return self.net.xy(obs.seg, obs.s_m, obs.move)
