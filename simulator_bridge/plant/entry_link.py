"""A real entry: the upstream link on which vehicles queue before the coordinated network.

Without it the bundled plant keeps a vehicle refused at an entry (the Kuramoto entry admission:
:mod:`agent.safety.slot_reservation`, :mod:`agent.safety.entry_meter`; a baseline's insertion
clearance) in a
point queue outside the network and then creates it at the design speed ``v_d``: waiting costs
idle fuel only, with no braking, no creeping and no acceleration. Here every vehicle appears at
its demand time at the upstream end of an entry link of length ``length_m`` (``-length_m``, in
a frame whose 0 is the admission point = the start of the network's entry segment), at the entry
speed, and drives along it under Gipps (1981) car following
(:mod:`simulator_bridge.plant.gipps`, the
project's human-driver law, at the entry speed as desired speed). Its leader is the vehicle
ahead on the link, and for the head of the link the rearmost vehicle on the entry segment.

Admission. On an entry with a controller gate (the plant's ``entry_gate`` / ``entry_gate_vehicle``
set: Kuramoto's metering or route slot reservation) the head of the link treats the admission
point as a stop line until it is admitted. While its front is within ``gate_zone_m`` of the
line (one wavelength of the entry segment in :func:`simulator_bridge.runs.simulate.grid_plant`), the
gates are asked each step, with the time at which a wave crest at the vehicle's position reaches
the admission point (``t + distance / crest speed``), plus, for a vehicle slower than the
crests, the distance it loses accelerating to their speed at ``catch_up_accel_mps2`` (half the
tracker's maximum acceleration in
:func:`simulator_bridge.plant.entry_link_setup.scenario_entry_links`;
the controller sets the vehicle's phase back by that distance, :meth:`EntryLinks.take_phase_lag`):
a vehicle on (or just ahead of) a crest of its entry is admitted where it is, at its speed, so it
can start in its wave; refused, it keeps braking for the
line or waits at it, and the vehicles behind queue on the link. The plant's insertion
clearance (``entry_clearance_m`` of free road) is not asked at the admission point: the vehicle
is already on the road, and admission only hands it over to the controller, which keeps it
behind its leader. On an entry without a gate (the signal and actuated baselines) there is no
stop line: the head is admitted when its front crosses the admission point, and car following
keeps it behind the segment's rearmost vehicle. Admitted, the vehicle keeps its position, speed
and acceleration and the controller takes it over: nobody appears at ``v_d`` after waiting.

A vehicle that finds the upstream end of its link occupied (less than ``entry_clearance_m`` to
the last vehicle) waits in a spill-back point queue before the link (counted and reported; idle
fuel for its wait, as before). The link length (``demand.entry_link_length_m``, 1000 m by default:
about 150 standing vehicles at Gipps' 6.5 m jam spacing) is long enough that the queues of the
shipped scenarios stay on it (the report's ``queue_reach_max_m``).

Accounting (:class:`EntryLinkResult`): the time on the link and the fuel burnt there are
charged to the vehicle, less what a vehicle driving the same distance unimpeded at the entry
speed spends (``distance / v_in`` seconds, the cruise fuel over the distance): a vehicle that is
never held is charged nothing, exactly as before; one that was held is charged its queueing,
braking, idling, creeping and accelerating. ``entry_delay_s`` is the time lost before the first
box (demand time to crossing the entry segment's stop line, minus the link at the entry speed
and the entry segment at the delay metric's reference speed).

The safety invariant is checked on the link every step (collision: front-to-front gap under a
body length; headway violation: under the safety distance), the link's head against the
segment's rearmost vehicle included (the plant's monitor sees only admitted vehicles).
"""

from __future__ import annotations

import itertools
import math
from typing import Any

import numpy as np

from agent.arrays import FloatArray, IntArray
from simulator_bridge.plant import compiled as _compiled
from simulator_bridge.plant.entry_link_records import (
    EntryLinkReport,
    EntryLinkResult,
    LinkLayout,
)
from simulator_bridge.plant.fuel import FuelModel, VehicleBodyParams, step_fuel_and_losses
from simulator_bridge.plant.gipps import GippsParams

#: The bundled grid plant (:class:`simulator_bridge.plant.grid.GridPlant`, which holds the
#: links: not imported here, it imports this module's users).
GridPlant = Any


#: A vehicle on the link slower than this [m/s] counts as queued (the baseline drivers' own
#: standing-queue threshold, :data:`simulator_bridge.baselines.signalised.QUEUE_SPEED_MPS`).
QUEUE_SPEED_MPS = 2.0
#: The front bumper of a vehicle held at the admission point rests this far before it [m].
STOP_MARGIN_M = 0.5
#: Hardest braking [m/s^2] of the stop-line hold (as the baseline drivers' emergency stop).
EMERGENCY_BRAKING_MPS2 = -6.0


def link_step_params(gipps: GippsParams, body: VehicleBodyParams) -> tuple[FloatArray, FloatArray]:
    """The parameters of :func:`simulator_bridge.plant.kernels.link_step` as its arrays: the
    drivers' Gipps terms and the stop-line hold, and the body's road loads."""
    g = gipps
    gp = np.array([
        g.desired_speed_mps, g.max_accel_mps2, g.max_braking_mps2,
        g.leader_braking_estimate_mps2, g.reaction_time_s, g.min_gap_m, g.vehicle_length_m,
        STOP_MARGIN_M, EMERGENCY_BRAKING_MPS2,
    ])
    loads = np.array([
        0.5 * body.air_density_kgpm3 * body.drag_coefficient * body.frontal_area_m2,
        body.rolling_resistance_coefficient * body.mass_kg * body.gravity_mps2,
        body.rotational_mass_factor * body.mass_kg,
        body.transmission_efficiency,
    ])
    return gp, loads


class EntryLinks:
    """The entry links of every entry of a plant (one lane each, FIFO, Gipps car following)."""

    def __init__(
        self,
        n_vehicles: int,
        entries: list[int],
        *,
        length_m: float,
        entry_speed_mps: float,
        gipps: GippsParams,
        headway_m: float,
        clearance_m: float,
        entry_brake_mps2: float,
        reference_speed_mps: float,
        body: VehicleBodyParams,
        fuel_model: FuelModel,
        gate_zone_m: dict[int, float] | None = None,
        crest_speed_mps: dict[int, float] | None = None,
        wavelength_m: dict[int, float] | None = None,
        catch_up_accel_mps2: float | None = None,
    ) -> None:
        for name, val in (
            ("length_m", length_m), ("entry_speed_mps", entry_speed_mps),
            ("headway_m", headway_m), ("clearance_m", clearance_m),
            ("entry_brake_mps2", entry_brake_mps2), ("reference_speed_mps", reference_speed_mps),
        ):
            if not (math.isfinite(val) and val > 0):
                raise ValueError(f"{name} must be finite and > 0, got {val!r}")
        self.length_m = float(length_m)
        self.v_in = float(entry_speed_mps)
        self.gipps = gipps.with_desired_speed(self.v_in)
        self.headway_m = float(headway_m)
        self.clearance_m = float(clearance_m)
        self.entry_brake_mps2 = float(entry_brake_mps2)
        self.v_ref = float(reference_speed_mps)
        self.body = body
        self.fuel_model = fuel_model
        self.entries = [int(e) for e in entries]
        self.gate_zone_m = {e: 0.0 for e in self.entries} | dict(gate_zone_m or {})
        self.crest_speed_mps = {e: self.v_in for e in self.entries} | dict(crest_speed_mps or {})
        for e, z in self.gate_zone_m.items():
            if not (math.isfinite(z) and 0.0 <= z < self.length_m):
                raise ValueError(f"gate_zone_m[{e}] must be in [0, length_m), got {z!r}")
        self.wavelength_m = dict(wavelength_m or {})
        if catch_up_accel_mps2 is not None and not (
            math.isfinite(catch_up_accel_mps2) and catch_up_accel_mps2 > 0
        ):
            raise ValueError(
                f"catch_up_accel_mps2 must be finite and > 0, got {catch_up_accel_mps2!r}"
            )
        self.catch_up_accel_mps2 = catch_up_accel_mps2
        n = int(n_vehicles)
        #: Phase lag [rad] behind its position's phase of a vehicle admitted slower than the
        #: crests (taken once by the controller, :meth:`take_phase_lag`).
        self._phase_lag: dict[int, float] = {}
        self.y = np.full(n, math.nan)  # front position, link frame [m]
        self.v = np.zeros(n)
        self.a = np.zeros(n)
        self.t_link_in = np.full(n, math.nan)
        self.admit_pos_m = np.full(n, math.nan)
        self.fuel_g = np.zeros(n)
        self.brake_j = np.zeros(n)
        self.held = np.zeros(n, dtype=bool)
        self._on: dict[int, list[int]] = {e: [] for e in self.entries}  # front first
        self._spill: dict[int, list[int]] = {e: [] for e in self.entries}
        self._next_arrival = 0
        #: Queued vehicles of each entry (link + spill-back) after the last :meth:`update`.
        self._queue_now = {e: 0 for e in self.entries}
        self._step = -1
        self._lay: LinkLayout | None = None  # see _layout()
        self.report = EntryLinkReport(length_m=self.length_m)
        #: The link step's kernel (:func:`simulator_bridge.plant.kernels.link_step`), its
        #: entries, its Gipps and hold parameters and its body's road loads as arrays.
        self._k: Any = _compiled.kernels("plant.kernels")
        self._entry_ids = np.asarray(self.entries, dtype=np.int64)
        self._gp, self._body = link_step_params(self.gipps, body)

    # ------------------------------------------------------------------ plant hook
    def update(self, plant: GridPlant) -> None:
        """Called by the plant after each step (and once at t = 0): advance the link vehicles
        one step, admit heads, insert arrivals, check safety and sample the queues."""
        gated = plant.entry_gate is not None or plant.entry_gate_vehicle is not None
        rear = plant.rearmost()
        if self._step >= 0 and plant.step_index > self._step:
            self._advance(plant, rear, gated)
        self._step = plant.step_index
        t = plant.t_s
        x = plant.x
        for e in self.entries:
            if not self._on[e]:
                continue
            v = self._admit_head(plant, e, t, gated)
            if v >= 0:  # the admitted vehicle is the segment's rearmost unless one is behind
                last = int(rear[e])  # it (the first id on a tie, as GridPlant.rearmost)
                if last < 0 or x[v, 0] < x[last, 0] or (x[v, 0] == x[last, 0] and v < last):
                    rear[e] = v
                self._lay = None
        d = plant.demand
        while self._next_arrival < d.n and d.arrival_s[self._next_arrival] <= t + 1e-9:
            v = self._next_arrival
            self._spill[int(d.entry[v])].append(v)
            self._next_arrival += 1
        for e in self.entries:
            if self._spill[e] and self._insert(plant, rear, e, t):
                self._lay = None
        queues = self._check(plant, rear)
        rep = self.report
        total = 0
        for e, on_queue in zip(self.entries, queues, strict=True):
            spill = len(self._spill[e])
            q = spill + on_queue
            self._queue_now[e] = q
            total += q
            n_on = len(self._on[e])  # the maxima as comparisons (builtin max: ~0.2 us a call)
            if spill > rep.spillback_max_veh:
                rep.spillback_max_veh = spill
            if q > rep.queue_max_veh:
                rep.queue_max_veh = q
            if n_on > rep.link_vehicles_max:
                rep.link_vehicles_max = n_on
        plant.queue_samples.append((t, total))

    def queue_lengths(self) -> dict[int, int]:
        """Vehicles queued at each entry now: on the link slower than :data:`QUEUE_SPEED_MPS`,
        plus the spill-back point queue."""
        return dict(self._queue_now)  # the links change only in update(), which counts them

    def on_link(self, entry: int) -> list[int]:
        """Vehicle ids on the link of ``entry``, front first."""
        return list(self._on[int(entry)])

    def take_phase_lag(self, vehicle_id: int) -> float:
        """Phase [rad] by which a just admitted vehicle's crest lies behind its position (0:
        none), once: the controller sets its phase that far back, so its slot is that crest."""
        return self._phase_lag.pop(int(vehicle_id), 0.0)

    # ------------------------------------------------------------------ internals
    def _lag_m(self, v_mps: float, crest_speed_mps: float) -> float:
        """Distance [m] a vehicle at ``v_mps`` loses on a crest moving at ``crest_speed_mps``
        while accelerating to it at ``catch_up_accel_mps2`` (0 without, or when not slower)."""
        a = self.catch_up_accel_mps2
        if a is None or v_mps >= crest_speed_mps:
            return 0.0
        return (crest_speed_mps - v_mps) ** 2 / (2.0 * a)

    def _layout(self) -> LinkLayout:
        """Where each link's vehicles sit in the stacked arrays (kept until one joins or
        leaves a link: :meth:`update` drops it then)."""
        if self._lay is None:
            sizes = [len(self._on[e]) for e in self.entries]
            ids = np.fromiter(
                itertools.chain.from_iterable(self._on[e] for e in self.entries), np.int64,
                count=sum(sizes),
            )
            size = np.asarray(sizes, dtype=np.int64)
            ends = np.cumsum(size)
            on = size > 0
            self._lay = LinkLayout(
                ids, sizes, ends, (ends - size)[on], np.asarray(self.entries, dtype=np.int64)[on]
            )
        return self._lay

    def _network_leader(
        self, plant: GridPlant, rear: IntArray, e: int
    ) -> tuple[float, float] | None:
        """Front position (link frame) and speed of the rearmost vehicle on segment ``e``."""
        last = int(rear[e])
        if last < 0:
            return None
        return float(plant.x[last, 0]) + float(plant.net.length_m[e]), float(plant.x[last, 1])

    @staticmethod
    def _head_leaders(
        plant: GridPlant, rear: IntArray, lay: LinkLayout
    ) -> tuple[IntArray, FloatArray, FloatArray]:
        """The link heads' leaders: the rearmost vehicle on their entry segment (-1: none),
        its front position in the link frame (+inf: none) and its speed (0: none)."""
        last = rear[lay.head_seg]
        net_lead = last >= 0
        lead_y = np.where(net_lead, plant.x[last, 0] + plant.net.length_m[lay.head_seg], math.inf)
        return last, lead_y, np.where(net_lead, plant.x[last, 1], 0.0)

    def _advance(self, plant: GridPlant, rear: IntArray, gated: bool) -> None:
        """One Gipps step of every link vehicle, in one pass
        (:func:`simulator_bridge.plant.kernels.link_step`): leaders (the vehicle ahead on the
        same link, at the heads the segment's rearmost), the stop line of a gated head, the
        step's fuel and braking sampled at its start, the new positions and speeds."""
        lay = self._layout()
        ids = lay.ids
        if not ids.size:
            return
        dt = plant.dt_s
        p_engine = np.empty(ids.size)
        self._k.link_step(
            ids, lay.ends, self._entry_ids, rear, plant.x, plant.net.length_m, gated, dt,
            self._gp, self._body, self.y, self.v, self.a, self.brake_j, p_engine,
        )
        self.fuel_g[ids] += self.fuel_model.fuel_rate_gps(p_engine) * dt

    def _admit_head(self, plant: GridPlant, e: int, t: float, gated: bool) -> int:
        """Admit the head of the (non-empty) link of ``e`` if it may go: its id, else -1."""
        ids = self._on[e]
        v = ids[0]
        y = float(self.y[v])
        if not gated:
            if y < 0.0:
                return -1
        else:
            if y < -self.gate_zone_m[e] - STOP_MARGIN_M - 1e-9:
                return -1
            v_c = self.crest_speed_mps[e]
            lag = self._lag_m(float(self.v[v]), v_c)
            t_eff = t + (max(-y, 0.0) + lag) / v_c
            if plant.entry_gate is not None and not plant.entry_gate(e, t_eff):
                self.held[v] = True
                return -1
            if plant.entry_gate_vehicle is not None and not plant.entry_gate_vehicle(v, t_eff):
                self.held[v] = True
                return -1
            if lag > 0.0 and e in self.wavelength_m:
                self._phase_lag[v] = 2.0 * math.pi * lag / self.wavelength_m[e]
        ids.pop(0)
        self.admit_pos_m[v] = y
        plant.activate(v, e, y - float(plant.net.length_m[e]), float(self.v[v]),
                       float(self.a[v]))
        return v

    def _insert(self, plant: GridPlant, rear: IntArray, e: int, t: float) -> bool:
        """Insert the first vehicle of the spill-back queue of ``e`` if there is room."""
        q = self._spill[e]
        if not q:
            return False
        start = -self.length_m
        on = self._on[e]
        if on:
            lead = (float(self.y[on[-1]]), float(self.v[on[-1]]))
        else:
            lead_net = self._network_leader(plant, rear, e)
            lead = lead_net if lead_net is not None else (math.inf, 0.0)
        gap = lead[0] - start
        speed = self.v_in
        if math.isfinite(gap):
            if gap < self.clearance_m:
                return False
            # no faster than a speed from which it can match its leader's, braking at
            # entry_brake_mps2, before closing to the headway (the plant's own entry rule)
            room = max(gap - self.headway_m, 0.0)
            speed = min(speed, math.sqrt(lead[1] ** 2 + 2.0 * self.entry_brake_mps2 * room))
        v = q.pop(0)
        wait = t - float(plant.demand.arrival_s[v])
        if wait > plant.dt_s + 1e-9:
            self.report.insertion_wait_vehicles += 1
            self.report.insertion_wait_s_max = max(self.report.insertion_wait_s_max, wait)
        self.y[v], self.v[v], self.a[v] = start, speed, 0.0
        self.t_link_in[v] = t
        on.append(v)
        return True

    def _check(self, plant: GridPlant, rear: IntArray) -> list[int]:
        """The links' safety counters (:func:`simulator_bridge.plant.kernels.link_scan`; the
        pairs closer than the headway named in numpy), and per entry (in order) the vehicles on
        its link slower than :data:`QUEUE_SPEED_MPS`, the furthest upstream of them into the
        report."""
        rep = self.report
        lay = self._layout()
        ids, heads = lay.ids, lay.heads
        if not ids.size:
            return lay.sizes
        slow_n = np.empty(len(self.entries), dtype=np.int64)
        low, slow_y = self._k.link_scan(
            ids, lay.ends, self._entry_ids, rear, plant.x, plant.net.length_m, self.y, self.v,
            QUEUE_SPEED_MPS, slow_n,
        )
        if math.isfinite(slow_y):
            rep.queue_reach_max_m = max(rep.queue_reach_max_m, -slow_y)
        queues: list[int] = slow_n.tolist()
        if not math.isfinite(low):
            return queues
        rep.min_front_gap_m = min(rep.min_front_gap_m, low)
        if low >= self.headway_m - 1e-9:
            return queues
        y = self.y[ids]
        lead_y = np.empty(ids.size)
        lead_y[1:] = y[:-1]
        lead_y[heads] = self._head_leaders(plant, rear, lay)[1]
        gap = lead_y - y  # +inf: a head without a leader
        length = self.gipps.vehicle_length_m
        lead = np.empty(ids.size, dtype=np.int64)
        lead[1:] = ids[:-1]
        lead[heads] = rear[lay.head_seg]
        for j in np.flatnonzero(gap < self.headway_m - 1e-9).tolist():
            pair = (int(lead[j]), int(ids[j]))
            if gap[j] < length and pair not in rep._coll_pairs:
                rep._coll_pairs.add(pair)
                rep.collisions += 1
            if pair not in rep._head_pairs:
                rep._head_pairs.add(pair)
                rep.headway_violations += 1
        return queues

    # ------------------------------------------------------------------ results
    def result(self, arrival_s: FloatArray) -> EntryLinkResult:
        """Per-vehicle charges (vehicles not admitted yet: their link so far, no free time)."""
        y_adm = self.admit_pos_m
        admitted = np.isfinite(y_adm)
        on_link = ~admitted & np.isfinite(self.y)
        y_end = np.where(admitted, y_adm, np.where(on_link, self.y, -self.length_m))
        dist = self.length_m + y_end  # driven on the link [m] (0: never on it)
        free = np.where(admitted, dist / self.v_in - np.where(admitted, y_adm, 0.0) / self.v_ref,
                        0.0)
        cruise = step_fuel_and_losses(
            np.full(1, self.v_in), np.zeros(1), 1.0, self.body, self.fuel_model
        ).fuel_g[0] / self.v_in  # [g/m]
        on = np.isfinite(self.t_link_in)
        spill = np.where(on, self.t_link_in - arrival_s, 0.0)
        return EntryLinkResult(
            free_s=free,
            fuel_excess_g=self.fuel_g - cruise * dist,
            brake_j=self.brake_j.copy(),
            spill_wait_s=np.clip(spill, 0.0, None),
            admit_pos_m=y_adm.copy(),
        )

    def finish_report(self) -> dict[str, object]:
        """The summary's ``entry_link`` block."""
        self.report.held_vehicles = int(self.held.sum())
        return self.report.as_dict()


__all__ = [
    "EntryLinks",
    "QUEUE_SPEED_MPS",
]
