"""``kv2x sumo run --controller kuramoto-slots``: the half-wave slot scheduler on the SUMO grid.

The same code as the in-process run (:func:`simulator_bridge.runs.simulate.run` with
``kuramoto-slots``), driven through the SUMO plant adapter instead of the bundled plant:

* the clock: :func:`simulator_bridge.runs.kuramoto_episode.wave_slot_design` (the design on its
  half wave, :func:`agent.safety.wave_clock.slot_clock`);
* the scheduler: :func:`~simulator_bridge.runs.kuramoto_episode.wave_slot_reservation`
  (:class:`agent.safety.wave_slot_reservation.WaveSlotReservation`, earliest feasible entry
  crest, first come first served);
* the controller stack: :func:`agent.controller.factory.grid_controller` on the half-wave clock
  and the episode callback :func:`~simulator_bridge.runs.kuramoto_episode.kuramoto_control`,
  which keeps every vehicle on its granted crest and re-grants a vehicle that missed one
  (:func:`~simulator_bridge.runs.kuramoto_episode.follow_grants`).

What differs is the entry gate. In-process the scheduler is the bundled plant's
``entry_gate_vehicle``: the head of an entry queue enters only when it is granted slots. SUMO
inserts the vehicles of its route file by itself, so here (:class:`SlotInsertion`) the route
file's vehicles are taken out of SUMO as it loads them (``vehicle.remove`` before their
departure) and each one is added back (``vehicle.add``, same id and route) when the scheduler
admits it at the head of its entry's queue: a vehicle waits outside the network, counted in its
insertion wait (idle fuel, as SUMO's insertion backlog of the other controllers), until a crest
passes its entry start with a feasible slot sequence. The entry check before the scheduler is
the bundled plant's (:meth:`simulator_bridge.plant.grid.GridPlant._admit`): room
``demand.entry_clearance_m`` behind the rearmost vehicle of the entry segment, and an entry
speed (the clock's design speed) from which the vehicle can match that vehicle's speed braking
at the plant's entry braking before closing to the headway. SUMO inserts an added vehicle with
its back at the extended entry edge's start (``departPos="base"``), i.e. its front at our entry
start, in the next step: the scheduler is asked for that instant. A vehicle SUMO inserts late
(its own insertion check) is counted (``sumo_entry.insertion_late``); it then rides its granted
crest from where it is, as any vehicle behind its crest (the controller's slot check re-grants
it if it cannot make it).

Lights are switched off and every vehicle is externally driven (``speedMode 0``), as under
``kuramoto``: SUMO only detects collisions; the episode's monitors check collisions, headway
violations and conflicting box occupancy on the observed states. TraCI/libsumo is reached only
through the session's backend module.

``kuramoto`` on the SUMO grid gates its insertion the same way when the scenario turns on the
entry meter or the route slot reservation (:func:`kuramoto_entry_gates`; both presets turn on
the reservation). Before, SUMO inserted its vehicles itself, the run warned that it went
without the reservation, and the vehicles entered at SUMO's ``departSpeed="max"`` (about 14 m/s
after the raised limits) instead of the design speed: on ``paper-safe``, 300 s, development
seeds 3 / 5, the least PET was -0.03 / -0.10 s at 750 veh/h per entry (a conflict on each, a
SUMO collision on seed 5) and 0.86 / 0.84 s at 600 veh/h, below g = 1 s. Entering at the design
speed alone (no reservation) left no conflict on seed 3 at 750 veh/h but a PET of 0.44 s; with
the reservation it is 1.01 s on all four, at the reservation's price in waiting outside (mean
delay 79 / 114 s/km at 750 veh/h, 33 / 51 s/km at 600 veh/h).

Measured with ``kuramoto-slots`` (``kv2x sumo run --scenario paper-safe --controller all
--duration 300``, development seeds 3 / 5): at 750 veh/h per entry 32.5 / 35.8 s/km, 9.7 /
10.5 g (energy-neutral), least PET 1.05 s, no collision, conflict, headway violation, teleport
or unfinished vehicle; most of the delay is the clock's design speed (10.35 m/s against the
13.89 m/s limit of the delay metric: 24.6 s/km at free flow).
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass
from typing import cast

import numpy as np

from agent.controller.factory import grid_controller
from agent.controller.factory import tracker_params as factory_tracker_params
from agent.controller.kuramoto import KuramotoController
from agent.design.network_design import Design, design
from agent.safety.entry_meter import EntryMeter
from agent.safety.slot_reservation import SlotReservation
from agent.safety.supervisor import Supervisor
from agent.scenario.model import Scenario
from simulator_bridge.evaluation.episode import Command, Control
from simulator_bridge.plant.grid import Observation
from simulator_bridge.runs.kuramoto_episode import (
    SlotTally,
    kuramoto_control,
    scenario_entry_meter,
    scenario_slot_reservation,
    wave_slot_design,
    wave_slot_reservation,
)
from simulator_bridge.runs.result import RunResult
from simulator_bridge.sumo.export import VTYPE_ID
from simulator_bridge.sumo.session import SumoSession, raise_speed_limits
from simulator_bridge.sumo.tools import SumoError

#: Braking [m/s^2] of the entry speed rule: the bundled plant's default
#: (:class:`simulator_bridge.plant.grid.GridPlant` ``entry_brake_mps2``).
ENTRY_BRAKE_MPS2 = 2.0

__all__ = [
    "ENTRY_BRAKE_MPS2", "KuramotoEntryGates", "SlotInsertion", "insertion_gated",
    "kuramoto_entry_gates",
    "run_kuramoto_slots", "slots_result_extra",
]


class SlotInsertion:
    """SUMO's insertion gated as the bundled plant's entries (module docstring): by a slot
    scheduler ``reservation`` (``admit(vehicle, route, route_moves, t_s)``: the half-wave
    scheduler of ``kuramoto-slots`` or the route slot reservation of ``kuramoto``, None: none)
    and a per-entry gate ``entry_open(entry, t_s)`` (the entry meter, None: none).

    :meth:`withdraw_loaded` (before the first step and after every step) takes the route file's
    vehicles out of SUMO as it loads them; :meth:`gate` (after the controller's step at
    ``obs.t_s``, whose mean phase the scheduler has just been told) adds the head of every entry
    queue that the entry check, the entry gate and the scheduler let in at the next step."""

    def __init__(
        self, ss: SumoSession, reservation: SlotReservation | None, speed_mps: float,
        brake_mps2: float = ENTRY_BRAKE_MPS2,
        entry_open: Callable[[int, float], bool] | None = None,
    ) -> None:
        if not (math.isfinite(speed_mps) and speed_mps > 0):
            raise ValueError(f"speed_mps must be finite and > 0, got {speed_mps!r}")
        ext_m = ss.export.report.get("entry_extension_m")
        ext, body = float(cast(float, ext_m)), float(ss.scenario.vehicle.length_m)
        if abs(ext - body) > 1e-6:  # the scheduler's entry instant is the front at our start
            raise SumoError(f"the entry gate needs entry edges extended by one vehicle length "
                            f"({body} m, its front then at our entry start), got {ext} m")
        self._mod = ss.backend
        self._plant = ss.plant
        self._dem = ss.demand
        self._wave = reservation
        self._open = entry_open
        net = ss.design.network
        self._len = net.length_m
        self._edges = [s.id for s in net.segments]
        sc = ss.scenario
        self.clearance_m = float(sc.demand.entry_clearance_m)
        self.headway_m = float(sc.design.safety_distance_m)
        self.speed_mps = float(speed_mps)
        self.brake_mps2 = float(brake_mps2)
        self._dt = float(sc.sim.dt_s)
        self._next = 0  # next demand vehicle not yet queued
        self._queues: dict[int, deque[int]] = {int(e): deque() for e in net.entries}
        self._mine: set[str] = set()  # ids added back by the gate
        self._pending: dict[int, int] = {}  # entry -> added vehicle SUMO has not inserted yet
        self._added_t: dict[int, float] = {}
        self._routes: set[str] = set()
        #: Counters of the summary's ``sumo_entry`` block
        self.withdrawn = 0
        self.added = 0
        self.refused_clearance = 0
        self.refused_closed = 0
        self.refused_scheduler = 0
        self.insertion_late = 0
        self.max_queue = 0

    def withdraw_loaded(self) -> None:
        """Remove the vehicles SUMO loaded from the route file in the last step (none has
        departed: SUMO loads ahead of the departure); :class:`SumoError` if SUMO inserted one
        the scheduler did not admit."""
        mod = self._mod
        for vid in mod.simulation.getLoadedIDList():
            if vid in self._mine:
                continue
            mod.vehicle.remove(vid)
            self.withdrawn += 1
        for vid in mod.simulation.getDepartedIDList():
            if vid not in self._mine:
                raise SumoError(f"SUMO inserted vehicle {vid} before the entry gate admitted it "
                                "(its route-file entry was not withdrawn)")
            v = int(vid)
            e = int(self._dem.entry[v])
            if self._pending.get(e) == v:
                del self._pending[e]
                if self._plant.t_s - self._added_t.pop(v) > self._dt * 1.5:
                    self.insertion_late += 1

    def queued(self) -> int:
        """Vehicles waiting outside the network now (admitted ones SUMO has not inserted yet
        included)."""
        return sum(len(q) for q in self._queues.values()) + len(self._pending)

    def gate(self, obs: Observation) -> None:
        """Queue the vehicles that have arrived by ``obs.t_s`` and add the head of every entry
        queue that may enter at the next step (module docstring)."""
        dem, t_in = self._dem, obs.t_s + self._dt
        while self._next < dem.n and dem.arrival_s[self._next] <= obs.t_s + 1e-9:
            self._queues[int(dem.entry[self._next])].append(self._next)
            self._next += 1
        self.max_queue = max(self.max_queue, self.queued())
        for e, q in self._queues.items():
            if not q or e in self._pending:
                continue
            # the bundled plant's order: entry gate, clearance, scheduler
            if self._open is not None and not self._open(e, t_in):
                self.refused_closed += 1
                continue
            speed = self._entry_speed(obs, e)
            if speed is None:
                self.refused_clearance += 1
                continue
            v = q[0]
            if self._wave is not None and not self._wave.admit(
                    v, dem.routes[v], dem.route_moves[v], t_in):
                self.refused_scheduler += 1
                continue
            q.popleft()
            self._add(v, speed, obs.t_s)
            self._pending[e] = v

    def _entry_speed(self, obs: Observation, e: int) -> float | None:
        """The entry speed [m/s] at the next step on entry segment ``e`` (None: no room), from
        the rearmost vehicle on it, moved on by one step at its speed."""
        on = np.flatnonzero(obs.seg == e)
        if not on.size:
            return self.speed_mps
        last = int(on[np.argmin(obs.s_m[on])])
        v_l = float(obs.v_mps[last])
        gap = float(obs.s_m[last]) + v_l * self._dt + float(self._len[e])
        if gap < self.clearance_m:
            return None
        room = max(gap - self.headway_m, 0.0)
        return min(self.speed_mps, math.sqrt(v_l * v_l + 2.0 * self.brake_mps2 * room))

    def _add(self, v: int, speed_mps: float, t_s: float) -> None:
        """Add demand vehicle ``v`` to SUMO: inserted at the next step with its front at our
        entry start at ``speed_mps``."""
        mod, vid = self._mod, str(v)
        route = [self._edges[int(s)] for s in self._dem.routes[v] if s >= 0]
        rid = "kv2x_slots:" + " ".join(route)
        if rid not in self._routes:
            mod.route.add(rid, route)
            self._routes.add(rid)
        mod.vehicle.add(vid, rid, typeID=VTYPE_ID, depart="now", departLane="0",
                        departPos="base", departSpeed=f"{speed_mps:.6f}")
        self._mine.add(vid)
        self._added_t[v] = t_s
        self.added += 1

    def wrap(self, control: Control) -> Control:
        """``control`` (which tells the scheduler the mean phase of the next step) followed by
        :meth:`gate`; the route file's vehicles already loaded are withdrawn first."""
        self.withdraw_loaded()

        def gated(obs: Observation, step: int) -> Command:
            cmd = control(obs, step)
            self.gate(obs)
            return cmd

        return gated

    def after_step(self, step: int) -> None:
        """The episode's hook after each SUMO step: :meth:`withdraw_loaded`."""
        self.withdraw_loaded()

    def report(self) -> dict[str, int]:
        """The counters of the summary's ``sumo_entry`` block."""
        return {
            "withdrawn_from_route_file": self.withdrawn, "added": self.added,
            "refused_clearance_steps": self.refused_clearance,
            "refused_entry_closed_steps": self.refused_closed,
            "refused_scheduler_steps": self.refused_scheduler,
            "insertion_late": self.insertion_late, "max_queue": self.max_queue,
        }


def run_kuramoto_slots(
    ss: SumoSession, scenario: Scenario, progress: Callable[[float, float], None] | None,
) -> None:
    """``kuramoto-slots`` on the SUMO grid (module docstring): the in-process run's clock,
    scheduler and controller stack, SUMO's insertion gated by the scheduler; the scheduler's
    counters go to ``ss.extra["slot_reservation"]``, the gate's to ``ss.extra["sumo_entry"]``,
    the slot misses to ``ss.extra["slot_misses"]``."""
    mod, plant = ss.backend, ss.plant
    dsg_half: Design = wave_slot_design(scenario, ss.design)
    plant.external_control = True
    for tls in mod.trafficlight.getIDList():
        mod.trafficlight.setProgram(tls, "off")  # unsignalised: the scheduler runs the boxes
    raise_speed_limits(mod, factory_tracker_params(scenario).v_max_mps, vehicle_type=True)
    kur, sup = grid_controller(scenario, dsg_half, "kuramoto-slots")
    wave = wave_slot_reservation(scenario, dsg_half)
    gate = SlotInsertion(ss, wave, float(dsg_half.speed_mps))
    ss.added_at_admission = True
    slots = SlotTally()
    control = gate.wrap(kuramoto_control(kur, slots, sup, None, wave, None))

    def forget(vid: int) -> None:
        kur.forget(vid)
        wave.forget(vid)
        if sup is not None:
            sup.forget(vid)

    ss.episode.run(control, forget=forget, after_step=gate.after_step, progress=progress,
                   t_end_s=ss.t_end_s)
    ss.extra["slot_reservation"] = wave.report()
    ss.extra["sumo_entry"] = {**gate.report(), "queued_at_end": gate.queued()}
    ss.extra["slot_misses"] = (slots.misses, len(slots.vehicles))
    if sup is not None:
        ss.extra["supervisor"] = sup.report.as_dict()


@dataclass
class KuramotoEntryGates:
    """``kuramoto`` on the SUMO grid with the entry gates of the scenario, as the in-process run
    (:func:`simulator_bridge.runs.simulate.run`) has them: the entry meter
    (``supervisor.entry_metering``) and the route slot reservation
    (``supervisor.slot_reservation``, on in ``paper`` and ``paper-safe``) gate SUMO's insertion
    through :class:`SlotInsertion` (:func:`kuramoto_entry_gates`). ``control`` is the episode
    callback, ``after_step`` the episode's hook (None without a gate: SUMO inserts the
    vehicles itself, as before)."""

    control: Control
    after_step: Callable[[int], None] | None
    gate: SlotInsertion | None
    reservation: SlotReservation | None
    meter: EntryMeter | None

    def report(self) -> dict[str, object]:
        """The gates' blocks of the run's summary (``slot_reservation``, ``entry_meter``,
        ``sumo_entry``)."""
        out: dict[str, object] = {}
        if self.reservation is not None:
            out["slot_reservation"] = self.reservation.report()
        if self.meter is not None:
            out["entry_meter"] = {"closed_entry_steps": self.meter.closed_entry_steps}
        if self.gate is not None:
            out["sumo_entry"] = {**self.gate.report(), "queued_at_end": self.gate.queued()}
        return out


def insertion_gated(scenario: Scenario, controller: str) -> bool:
    """Whether ``controller``'s SUMO grid run adds every vehicle through a
    :class:`SlotInsertion` (``kuramoto-slots`` always; ``kuramoto`` when its scenario has an
    entry meter or a route slot reservation): its session then starts gated
    (:func:`simulator_bridge.sumo.session.start_session`)."""
    if controller == "kuramoto-slots":
        return True
    if controller != "kuramoto":
        return False
    dsg = design(scenario)
    return (scenario_entry_meter(scenario, dsg) is not None
            or scenario_slot_reservation(scenario, dsg) is not None)


def kuramoto_entry_gates(
    ss: SumoSession, scenario: Scenario, kur: KuramotoController, sup: Supervisor | None,
) -> KuramotoEntryGates:
    """The episode callback of ``kuramoto`` (:func:`~simulator_bridge.runs.kuramoto_episode.
    kuramoto_control` with the scenario's meter and route slot reservation, on the design
    itself) and the gate of SUMO's insertion they need (:class:`KuramotoEntryGates`); a vehicle
    enters at the design speed, as on the bundled plant. Without them PET >= g is not kept on
    SUMO (module docstring)."""
    dsg = ss.design
    meter = scenario_entry_meter(scenario, dsg)
    reservation = scenario_slot_reservation(scenario, dsg)
    control = kuramoto_control(kur, supervisor=sup, meter=meter, reservation=reservation)
    if meter is None and reservation is None:
        if ss.gated:
            raise SumoError("the session was started gated (no route-file vehicle) but "
                            "kuramoto's scenario has no entry gate: see insertion_gated")
        return KuramotoEntryGates(control, None, None, None, None)
    gate = SlotInsertion(ss, reservation, float(dsg.speed_mps),
                         entry_open=None if meter is None else meter.open)
    ss.added_at_admission = True
    return KuramotoEntryGates(gate.wrap(control), gate.after_step, gate, reservation, meter)


def slots_result_extra(res: RunResult, extra: dict[str, object]) -> None:
    """Put what :func:`run_kuramoto_slots` left in the session's ``extra`` into the run's
    result: the scheduler's, the supervisor's and the gate's counters (``res.extra``) and the
    slot misses."""
    for key in ("slot_reservation", "supervisor", "sumo_entry", "entry_meter"):
        if key in extra:
            res.extra[key] = extra[key]
    misses = extra.get("slot_misses")
    if isinstance(misses, tuple):
        res.slot_misses, res.slot_miss_vehicles = int(misses[0]), int(misses[1])
