"""The in-process Kuramoto run's episode callback: the batched controller, its supervisor, the
entry meter and the route slot reservation at the entries, stops and slot misses counted."""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
from numpy.typing import NDArray

from agent.controller.kuramoto import KuramotoController
from agent.coordination.phase import order_parameter
from agent.design.network_design import Design
from agent.safety.entry_meter import EntryMeter, entry_meter
from agent.safety.slot_reservation import SlotReservation
from agent.safety.supervisor import FleetStep, Supervisor
from agent.safety.wave_clock import slot_clock
from agent.safety.wave_slot_box import hold_through_box
from agent.safety.wave_slot_reservation import WaveSlotReservation
from agent.scenario.model import Scenario
from infrastructure.slots.wave_assembly import (  # noqa: F401 (re-exported: one implementation)
    regrant_missed,
    wave_slot_reservation,
)
from simulator_bridge.evaluation.episode import (
    Command,
    Control,
)
from simulator_bridge.evaluation.metrics import (
    StopAndHopAccumulator,
)
from simulator_bridge.plant.demand import Demand
from simulator_bridge.plant.entry_link import EntryLinks
from simulator_bridge.plant.gipps import stop_line_speed
from simulator_bridge.plant.grid import GridPlant, Observation


def counting_stops(
    control: Control, stops: StopAndHopAccumulator,
    hop_of: Callable[[NDArray[np.int64]], NDArray[np.int64]],
) -> Control:
    """``control`` with the observed vehicles' stops and hop times added to ``stops`` first
    (``hop_of(ids)``: each vehicle's route hop)."""

    def wrapped(obs: Observation, step: int) -> Command:
        if obs.ids.size:
            stops.add(obs.ids, obs.v_mps, hop_of(obs.ids))
        return control(obs, step)

    return wrapped


def scenario_slot_reservation(scenario: Scenario, dsg: Design) -> SlotReservation | None:
    """The route slot reservation of ``scenario`` (None unless ``supervisor.slot_reservation``;
    in-process only; per-segment wavelengths of ``design.optimise`` too)."""
    if not scenario.supervisor.slot_reservation:
        return None
    net = dsg.network
    return SlotReservation(
        dsg.offsets_rad, dsg.wavelengths_m, net.length_m, net.move_length_m, dsg.omega_rad_s,
        scenario.sim.dt_s, scenario.supervisor.slot_reservation_defer_waves,
    )


def attach_slot_reservation(
    plant: GridPlant, scenario: Scenario, dsg: Design, dem: Demand
) -> SlotReservation | None:
    """The scenario's route slot reservation (:func:`scenario_slot_reservation`), set as the
    plant's ``entry_gate_vehicle`` (the head of an entry queue enters only into free slots);
    None (and no gate) if the scenario has none. The in-process run and the plant node of
    ``kv2x up`` gate their entries through this one function."""
    reservation = scenario_slot_reservation(scenario, dsg)
    if reservation is not None:
        resv = reservation
        plant.entry_gate_vehicle = lambda v, t: resv.admit(
            v, dem.routes[v], dem.route_moves[v], t
        )
    return reservation


def wave_slot_design(scenario: Scenario, dsg: Design) -> Design:
    """``dsg`` on the half-wave clock of ``kuramoto-slots``
    (:func:`agent.safety.wave_slot_reservation.slot_clock`)."""
    return slot_clock(scenario, dsg)


def braking_onset_m(link: EntryLinks) -> float:
    """Distance [m] before the admission point at which the link's driver at the link speed
    starts braking for it while it is held (Gipps' stop-line speed falls below the link
    speed), to 0.01 m by bisection."""
    v = np.array([link.v_in])
    lo, hi = 0.0, link.length_m
    if float(stop_line_speed(v, np.array([hi]), link.gipps)[0]) < link.v_in - 1e-9:
        return hi
    while hi - lo > 0.01:
        mid = 0.5 * (lo + hi)
        if float(stop_line_speed(v, np.array([mid]), link.gipps)[0]) < link.v_in - 1e-9:
            lo = mid
        else:
            hi = mid
    return hi


def widen_entry_zone(link: EntryLinks | None, dt_s: float) -> None:
    """Ask ``kuramoto-slots``' scheduler for the head of an entry link from where its driver
    would start braking for the admission point (:func:`braking_onset_m` plus a step at the
    link speed), not only within one half wave of it (the plant's zone): under the scheduler's
    ``"wave"`` admission (:data:`~agent.safety.wave_slot_reservation.ADMIT_RULE`) a head
    granted there is admitted at the link speed instead of after braking (calibration seeds of
    paper-safe: 9.1 m/s against 7.6 at the plant's zone; docs/results/wave_slots.md). The zone
    only moves the hand-over point; the link's accounting is that of every controller (the
    stretch after admission counts at the delay reference speed). No-op without links."""
    if link is None:
        return
    reach = min(braking_onset_m(link) + link.v_in * dt_s, 0.5 * link.length_m)
    link.gate_zone_m = {e: max(z, reach) for e, z in link.gate_zone_m.items()}


def scenario_entry_meter(scenario: Scenario, dsg: Design) -> EntryMeter | None:
    """The Kuramoto run's entry meter (:mod:`agent.safety.entry_meter`), None when the scenario
    turns it
    off (``supervisor.entry_metering``)."""
    if not scenario.supervisor.entry_metering:
        return None
    net = dsg.network
    return entry_meter(
        dsg.offsets_rad, dsg.wavelengths_m, net.length_m, list(net.entries), dsg.omega_rad_s,
        scenario.sim.dt_s,
    )


class SlotTally:
    """Counts the Kuramoto controller's slot misses (vehicles held before the stop line for a
    later wave, :func:`agent.controller.kuramoto.slot_miss_mask`): vehicle-steps and distinct
    vehicles."""

    def __init__(self) -> None:
        self.misses = 0
        self.vehicles: set[int] = set()

    def add(self, ids: NDArray[np.int64], miss: NDArray[np.bool_] | None) -> None:
        """Count the vehicles ``ids[miss]`` of one step."""
        n_miss = 0 if miss is None else np.count_nonzero(miss)
        if n_miss:
            self.misses += int(n_miss)
            self.vehicles.update(ids[miss].tolist())


def follow_grants(
    kur: KuramotoController, wave: WaveSlotReservation, obs: Observation,
    slot_miss: NDArray[np.bool_] | None,
) -> None:
    """Keep every vehicle on the crest granted to it (:mod:`agent.safety.wave_slot_reservation`):
    a vehicle entering a segment takes its granted crest there, not the nearest one; a vehicle
    that missed its crest (the controller's slot check) is re-granted with the vehicles after it
    on its lane, and each of them on that segment takes its new crest now."""
    t_next = obs.t_s + kur.params.dt_s
    moved: list[int] = []
    if obs.entered.any():
        for j in np.flatnonzero(obs.entered).tolist():
            wave.enter(int(obs.ids[j]), int(obs.seg[j]))
            moved.append(int(obs.ids[j]))
    if slot_miss is not None and slot_miss.any():
        for j in np.flatnonzero(slot_miss).tolist():
            moved.extend(regrant_missed(wave, kur.tracker_params, obs, j))
    if not moved:  # the usual step: nobody entered a segment or missed a crest
        return
    seg_of = dict(zip(obs.ids.tolist(), obs.seg.tolist(), strict=True))
    for vid in dict.fromkeys(moved):
        seg = seg_of.get(vid)
        if seg is None:
            continue
        theta = wave.phase(vid, seg, t_next)
        if theta is not None:
            kur.set_phase(vid, theta)
            kur.release_hold(vid)


def kuramoto_control(
    kur: KuramotoController,
    slots: SlotTally | None = None,
    supervisor: Supervisor | None = None,
    meter: EntryMeter | None = None,
    reservation: SlotReservation | None = None,
    entry_phase_lag: Callable[[int], float] | None = None,
) -> Control:
    """The episode callback of the batched Kuramoto controller driving every observed vehicle
    (jerk commands, the order parameter and the tracker paths of the step; slot misses into
    ``slots`` if given). With a ``supervisor`` (:mod:`agent.safety.supervisor`) the tracker's jerk
    passes
    its box admission and car-following rule; a held vehicle moves to the next wave. A
    ``meter`` (:mod:`agent.safety.entry_meter`) is told the step's mean phase.
    ``entry_phase_lag(id)``
    (an entry link's :meth:`~simulator_bridge.plant.entry_link.EntryLinks.take_phase_lag`): the
    phase
    [rad] by which a just admitted vehicle's crest lies behind its position."""

    def control(obs: Observation, step: int) -> Command:
        if not obs.ids.size:
            return Command(jerk_mps3=np.zeros(0))
        state = np.empty((obs.ids.size, 3))  # (s, v, a) per row, as np.column_stack
        state[:, 0], state[:, 1], state[:, 2] = obs.s_m, obs.v_mps, obs.a_mps2
        out = kur.step(
            obs.ids,
            obs.seg,
            state,
            obs.entered,
            obs.leader,
            obs.leader_s_m,
            obs.leader_same_segment,
        )
        entered = obs.entered.nonzero()[0].tolist()  # the rows that entered this step
        if reservation is not None:
            for j in entered:
                d = reservation.take_deferral(int(obs.ids[j]))
                if d:
                    vid = int(obs.ids[j])
                    kur.set_phase(vid, float(out.theta_rad[j]) - 2.0 * math.pi * d)
        if entry_phase_lag is not None:
            for j in entered:
                lag = entry_phase_lag(int(obs.ids[j]))
                if lag:
                    vid = int(obs.ids[j])
                    kur.set_phase(vid, kur.phases(np.array([vid]))[0] - lag)
        if isinstance(reservation, WaveSlotReservation):
            follow_grants(kur, reservation, obs, out.slot_miss)
        if slots is not None:
            slots.add(obs.ids, out.slot_miss)
        jerk = out.jerk_mps3
        if isinstance(reservation, WaveSlotReservation) and reservation.holds_box:
            jerk = hold_through_box(jerk, obs.a_mps2, reservation.box_hold_mask(
                obs.s_m, obs.seg, obs.move), kur.params.dt_s, kur.tracker_params.jerk_max_mps3)
        if supervisor is not None:
            # only box admission reads the plans (FleetStep.plans); none built without it
            plan_of = kur.plan_of
            plans = ([plan_of(i) for i in obs.ids.tolist()] if supervisor.params.admission
                     else [])
            fleet = FleetStep(
                obs.t_s, kur.params.dt_s, obs.ids, obs.seg, obs.move, obs.next_seg, state,
                obs.leader, obs.leader_s_m, plans,
            )
            jerk, held = supervisor.step(fleet, jerk)
            for j in held.nonzero()[0].tolist():
                kur.defer(int(obs.ids[j]), int(obs.seg[j]))
        r, psi = order_parameter(out.theta_rad)
        if meter is not None:  # the phases after the update are those of the next step
            meter.observe(obs.t_s + kur.params.dt_s, float(psi))
        if reservation is not None:
            reservation.observe(obs.t_s + kur.params.dt_s, float(psi))
        return Command(jerk_mps3=jerk, r=float(r), path=out.path)

    return control
