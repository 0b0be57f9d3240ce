"""In-process simulation of a scenario under one controller: the project's main job.

:func:`run` drives the bundled :class:`~simulator_bridge.plant.grid.GridPlant` with either the
Kuramoto controller (:class:`agent.controller.kuramoto.KuramotoController`, all vehicles of a step
in one
batched call) or the human-driver baseline, runs the safety monitors on every step, and returns
per-vehicle metrics (delay, fuel, energy losses) plus the recorded trajectories.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from agent.controller.factory import grid_controller
from agent.controller.kuramoto import KuramotoController
from agent.coordination.phase import order_parameter
from agent.design.network_design import Design, design
from agent.safety.entry_meter import EntryMeter, entry_meter
from agent.safety.slot_reservation import SlotReservation
from agent.safety.supervisor import FleetStep, Supervisor
from agent.scenario.model import Scenario, scenario_tracker_params
from agent.tracker.batch import TrackerParams
from simulator_bridge.baselines.signal_plan import SignalPlan
from simulator_bridge.baselines.signalised import BaselineController
from simulator_bridge.evaluation.episode import (
    Command,
    Control,
    EnergyLosses,
    Episode,
    TrajectoryRecorder,
    grid_entry_wait_s,
)
from simulator_bridge.evaluation.metrics import (
    STOP_SPEED_MPS,
    StopAndHopAccumulator,
    delay_by_approach,
)
from simulator_bridge.evaluation.safety import SafetyMonitor
from simulator_bridge.evaluation.vehicle_outcomes import (
    remaining_route_m,
    wheel_work_fuel_g_per_j,
)
from simulator_bridge.plant.build import grid_plant
from simulator_bridge.plant.demand import Demand, generate_demand
from simulator_bridge.plant.fuel import (
    SMALL_CAR_1L2_GASOLINE_LINE,
    SMALL_HATCHBACK_1L2,
    FuelModel,
    VehicleBodyParams,
)
from simulator_bridge.plant.grid import GridPlant, Observation, Plant
from simulator_bridge.runs.result import RunResult, entry_summary
from simulator_bridge.runs.tune_baseline import baseline_signal_plan, check_evaluation_seed

FloatArray = NDArray[np.float64]
CONTROLLERS = ("kuramoto", "baseline", "actuated", "aim")
__all__ = [
    "CONTROLLERS",
    "RunResult",
    "TrajectoryRecorder",
    "baseline_controller",
    "coherence_after_transient",
    "counting_stops",
    "episode_result",
    "grid_plant",
    "kuramoto_control",
    "make_tracker_params",
    "run",
    "safety_monitor",
    "summarize",
]


def make_tracker_params(scenario: Scenario) -> TrackerParams:
    """The scenario's tracker settings (:func:`agent.scenario.model.scenario_tracker_params`)."""
    return scenario_tracker_params(scenario)


def run(
    scenario: Scenario,
    controller: str,
    *,
    demand: Demand | None = None,
    body: VehicleBodyParams = SMALL_HATCHBACK_1L2,
    fuel_model: FuelModel = SMALL_CAR_1L2_GASOLINE_LINE,
    record: bool = True,
    progress: Callable[[float, float], None] | None = None,
    plan: object | None = None,
    plan_cache_dir: str | None = None,
) -> RunResult:
    """Simulate ``scenario`` under ``controller`` ('kuramoto', 'baseline', 'actuated' or 'aim',
    the reservation competitor of :mod:`simulator_bridge.competitors.aim_control`).

    ``plan``: a :class:`simulator_bridge.baselines.signal_plan.SignalPlan` for ``baseline`` used
    as is (the tuning's candidates); else the scenario's plan (:func:`scenario_baseline_plan`:
    cached, shipped, or tuned on the calibration seeds into ``plan_cache_dir``)."""
    if controller not in CONTROLLERS:
        raise ValueError(f"controller must be one of {CONTROLLERS}, got {controller!r}")
    t0 = time.perf_counter()
    dsg = design(scenario)
    net = dsg.network
    dem = demand if demand is not None else generate_demand(net, scenario.demand)
    dt = scenario.sim.dt_s
    plant = grid_plant(scenario, dsg, dem, entry_link=True, body=body, fuel_model=fuel_model)
    # the drain starts when the last vehicle reaches the network: the link's free time later
    link_s = plant.entry_link.length_m / plant.entry_link.v_in if plant.entry_link else 0.0
    t_end = scenario.demand.duration_s + scenario.sim.drain_s + link_s
    ep = scenario_episode(
        plant,
        scenario,
        dsg,
        dem.n,
        body,
        fuel_model,
        record=record,
        queue_lengths=lambda: sum(plant.queue_lengths().values()),
        extra_s=link_s,
    )
    stops = StopAndHopAccumulator(dem.n, dem.routes.shape[1], dt)
    slots = SlotTally()
    extra: dict[str, object] = {}

    def counted(control: Control) -> Control:
        return counting_stops(control, stops, lambda ids: plant.hop[ids])

    if controller == "kuramoto":
        kur, sup = grid_controller(scenario, dsg)
        meter = scenario_entry_meter(scenario, dsg)
        plant.entry_gate = None if meter is None else meter.open
        reservation = attach_slot_reservation(plant, scenario, dsg, dem)
        lag = plant.entry_link.take_phase_lag if plant.entry_link is not None else None
        ctrl = counted(kuramoto_control(kur, slots, sup, meter, reservation, lag))

        def forget(vid: int) -> None:
            kur.forget(vid)
            if sup is not None:
                sup.forget(vid)

        ep.run(ctrl, forget=forget, progress=progress, t_end_s=t_end)
        if sup is not None:
            extra["supervisor"] = sup.report.as_dict()
        if reservation is not None:
            extra["slot_reservation"] = reservation.report()
        if meter is not None:
            extra["entry_meter"] = {"closed_entry_steps": meter.closed_entry_steps}
    elif controller == "aim":
        from simulator_bridge.competitors.aim_control import aim_control, aim_controller

        aim = aim_controller(scenario, dsg)
        ep.run(counted(aim_control(aim)), forget=aim.forget, progress=progress, t_end_s=t_end)
        extra["aim"] = aim.report()
    else:
        from simulator_bridge.baselines.drivers import human_controller

        if controller == "baseline" and plan is None:
            plan = scenario_baseline_plan(scenario, plan_cache_dir, evaluation=True)
        base, human_extra = human_controller(
            scenario, controller, dsg, dem, plan=plan  # type: ignore[arg-type]
        )

        def drive(obs: Observation, step: int) -> Command:
            if not obs.ids.size:
                return Command(jerk_mps3=np.zeros(0))
            return Command(accel_mps2=base.step(obs))

        ep.run(counted(drive), forget=base.forget, progress=progress, t_end_s=t_end)
        extra = human_extra()
    idle_wait_s = grid_entry_wait_s(plant, dem.arrival_s)
    link = plant.entry_link.result(dem.arrival_s) if plant.entry_link is not None else None
    if link is not None:  # the link's queueing fuel and braking; its spill-back waits idling
        ep.losses.fuel_g += link.fuel_excess_g
        ep.losses.brake_j += link.brake_j
        idle_wait_s = link.spill_wait_s
    res = episode_result(
        ep,
        controller=controller,
        scenario=scenario,
        design=dsg,
        demand=dem,
        exit_s=plant.t_exit.copy(),
        admit_s=plant.t_admit.copy(),
        idle_wait_s=idle_wait_s,
        path_counts=ep.path_counts() if controller == "kuramoto" else {},
        t0_wall=t0,
    )
    res.end_remaining_m = remaining_route_m(
        dem.routes, dem.route_moves, plant.hop, plant.x[:, 0], net.length_m, net.move_length_m
    )
    res.end_speed_mps = plant.x[:, 1].copy()
    res.stops = stops.stops
    res.stopped_s = stops.stopped_s
    res.hop_time_s = stops.hop_time_s
    res.slot_misses = slots.misses
    res.slot_miss_vehicles = len(slots.vehicles)
    res.extra = extra
    if link is not None and plant.entry_link is not None:
        res.entry_free_s = link.free_s
        res.boundary_entry_speed_mps = np.full(dem.n, float(dsg.speed_mps))
        res.extra["entry_link"] = plant.entry_link.finish_report()
        res.extra["entry_link_admit_pos_m"] = link.admit_pos_m  # per vehicle, link frame
        res.extra["entry_link_fuel_g"] = link.fuel_excess_g + ep.losses.idle_fuel_g(idle_wait_s)
    return res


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


def safety_monitor(scenario: Scenario, dsg: Design) -> SafetyMonitor:
    """The safety monitor of ``scenario``'s vehicles and safety distance on ``dsg``."""
    veh = scenario.vehicle
    return SafetyMonitor(dsg.network, veh.length_m, veh.width_m, scenario.design.safety_distance_m)


def scenario_episode(
    plant: Plant,
    scenario: Scenario,
    dsg: Design,
    n_vehicles: int,
    body: VehicleBodyParams,
    fuel_model: FuelModel,
    *,
    record: bool,
    queue_lengths: Callable[[], int] | None = None,
    extra_s: float = 0.0,
) -> Episode:
    """The :class:`Episode` of ``scenario`` on ``plant``: its safety monitor, energy losses and
    steps (demand plus drain, plus ``extra_s`` [s], e.g. the entry links' free travel time)."""
    dt = scenario.sim.dt_s
    t_end = scenario.demand.duration_s + scenario.sim.drain_s + extra_s
    return Episode(
        plant,
        safety_monitor(scenario, dsg),
        EnergyLosses(n_vehicles, dt, body, fuel_model),
        n_steps=int(math.ceil(t_end / dt)),
        record=record,
        queue_lengths=queue_lengths,
    )


def baseline_controller(scenario: Scenario, dsg: Design, dem: Demand) -> BaselineController:
    """The paper's own baseline of ``scenario``: its human drivers (speed limit times each
    driver's factor) under the paper's untuned 60 s fixed-time plan (``baseline.plan =
    "paper"``), for the direct controller tests; ``run`` builds the tuned baselines."""
    from simulator_bridge.baselines.drivers import human_controller

    paper = scenario.model_copy(
        update={"baseline": scenario.baseline.model_copy(update={"plan": "paper"})}
    )
    return human_controller(paper, "baseline", dsg, dem, plan=scenario_baseline_plan(paper))[0]


def run_baseline_plan(scenario: Scenario, plan: SignalPlan) -> RunResult:
    """``scenario``'s fixed-time baseline under ``plan``, without trajectories (a tuning
    candidate's run)."""
    return run(scenario, "baseline", plan=plan, record=False)


def scenario_baseline_plan(
    scenario: Scenario,
    plan_cache_dir: str | Path | None = None,
    progress: Callable[[str], None] | None = None,
    *,
    evaluation: bool = False,
) -> SignalPlan:
    """The fixed-time plan of ``scenario`` (:func:`simulator_bridge.runs.tune_baseline.
    baseline_signal_plan`: the paper's, cached, shipped or tuned here with
    :func:`run_baseline_plan`); ``evaluation``: the run is an evaluation, so its seed must not
    be a calibration seed."""
    if evaluation and scenario.baseline.plan == "webster":
        check_evaluation_seed(scenario)
    return baseline_signal_plan(scenario, plan_cache_dir, progress, run_baseline=run_baseline_plan)


class SlotTally:
    """Counts the Kuramoto controller's slot misses (vehicles held before the stop line for a
    later wave, :func:`agent.controller.kuramoto.slot_miss_mask`): vehicle-steps and distinct
    vehicles."""

    def __init__(self) -> None:
        self.misses = 0
        self.vehicles: set[int] = set()

    def add(self, ids: NDArray[np.int64], miss: NDArray[np.bool_] | None) -> None:
        """Count the vehicles ``ids[miss]`` of one step."""
        if miss is not None and miss.any():
            self.misses += int(miss.sum())
            self.vehicles.update(ids[miss].tolist())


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
        state = np.column_stack([obs.s_m, obs.v_mps, obs.a_mps2])
        out = kur.step(
            obs.ids,
            obs.seg,
            state,
            obs.entered,
            obs.leader,
            obs.leader_s_m,
            obs.leader_same_segment,
        )
        if reservation is not None and obs.entered.any():
            for j in np.flatnonzero(obs.entered).tolist():
                d = reservation.take_deferral(int(obs.ids[j]))
                if d:
                    vid = int(obs.ids[j])
                    kur.set_phase(vid, float(out.theta_rad[j]) - 2.0 * math.pi * d)
        if entry_phase_lag is not None and obs.entered.any():
            for j in np.flatnonzero(obs.entered).tolist():
                lag = entry_phase_lag(int(obs.ids[j]))
                if lag:
                    vid = int(obs.ids[j])
                    kur.set_phase(vid, kur.phases(np.array([vid]))[0] - lag)
        if slots is not None:
            slots.add(obs.ids, out.slot_miss)
        jerk = out.jerk_mps3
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
            for j in np.flatnonzero(held).tolist():
                kur.defer(int(obs.ids[j]), int(obs.seg[j]))
        r, psi = order_parameter(out.theta_rad)
        if meter is not None:  # the phases after the update are those of the next step
            meter.observe(obs.t_s + kur.params.dt_s, float(psi))
        if reservation is not None:
            reservation.observe(obs.t_s + kur.params.dt_s, float(psi))
        return Command(jerk_mps3=jerk, r=float(r), path=out.path)

    return control


def episode_result(
    ep: Episode,
    *,
    controller: str,
    scenario: Scenario,
    design: Design | None,
    demand: Demand,
    exit_s: FloatArray,
    admit_s: FloatArray,
    idle_wait_s: FloatArray,
    path_counts: dict[str, int],
    t0_wall: float,
) -> RunResult:
    """The :class:`RunResult` of a finished episode: the safety report, the accumulated fuel
    plus idle fuel for ``idle_wait_s`` [s] per vehicle, and the per-step records."""
    losses = ep.losses
    remaining = _remaining_at_last_observation(ep, demand)
    return RunResult(
        controller=controller,
        scenario=scenario,
        design=design,
        demand=demand,
        safety=ep.monitor.finish(ep.plant.t_s),
        arrival_s=demand.arrival_s,
        exit_s=exit_s,
        admit_s=admit_s,
        route_length_m=demand.route_length_m,
        fuel_g=losses.fuel_g + losses.idle_fuel_g(idle_wait_s),
        brake_j=losses.brake_j,
        drag_j=losses.drag_j,
        rolling_j=losses.rolling_j,
        coherence=ep.coherence[: ep.step],
        queue=ep.queue[: ep.step],
        path_counts=path_counts,
        trajectories=ep.trajectories(design) if design is not None else {},
        wall_s=time.perf_counter() - t0_wall,
        steps=ep.step,
        vehicle_steps=ep.vehicle_steps,
        entry_speed_mps=losses.entry_speed_mps.copy(),
        exit_speed_mps=losses.exit_speed_mps.copy(),
        end_remaining_m=remaining,
        end_speed_mps=None if remaining is None else losses.exit_speed_mps.copy(),
        body=losses.body,
        fuel_model=losses.fuel_model,
    )


def _remaining_at_last_observation(ep: Episode, demand: Demand) -> FloatArray | None:
    """Route left [m] of each vehicle from its last observed segment and position, less one step
    at its last speed (it moved on before the run ended); None if the plant does not expose its
    segment and box lengths (``net.length_m``/``net.move_length_m``, or ``length_m``/``box_m``).
    :func:`run` replaces it with the bundled plant's exact end state."""
    plant: object = ep.plant
    net = getattr(plant, "net", None)
    if net is not None and hasattr(net, "length_m") and hasattr(net, "move_length_m"):
        length, box = net.length_m, net.move_length_m
    elif hasattr(plant, "length_m") and hasattr(plant, "box_m"):
        length, box = plant.length_m, plant.box_m
    else:
        return None
    losses = ep.losses
    seg = losses.last_seg
    on = (demand.routes == seg[:, None]) & (seg[:, None] >= 0)
    hop = on.argmax(axis=1)
    left = remaining_route_m(demand.routes, demand.route_moves, hop,
                             np.nan_to_num(losses.last_s_m), np.asarray(length), np.asarray(box))
    step = np.nan_to_num(losses.exit_speed_mps) * ep.plant.dt_s
    return np.where(on.any(axis=1), np.maximum(left - step, 0.0), demand.route_length_m)


def coherence_after_transient(coherence: FloatArray) -> float | None:
    """Mean ``r`` of the rows ``(t_s, r)`` from ``min(60 s, half the run)`` on; rows without a
    value (NaN, e.g. a step whose phases did not all arrive) are left out. None if none is left.
    """
    ok = coherence[np.isfinite(coherence).all(axis=1)] if coherence.size else coherence
    if ok.size == 0:
        return None
    late = ok[ok[:, 0] >= min(60.0, float(ok[:, 0].max()) / 2)]
    return round(float(late[:, 1].mean()), 6)


def summarize(res: RunResult) -> dict[str, object]:
    """The ``runs.<controller>`` block of ``summary.json``.

    Every vehicle of the counting window enters the delay and fuel means (an unfinished one
    completed at the free speed, :mod:`simulator_bridge.evaluation.vehicle_outcomes`);
    ``fuel_g_mean`` is
    the energy-neutral fuel, ``fuel_g_mean_raw`` the fuel burnt. The other per-vehicle means
    (stops, losses, entry wait) are over the counted vehicles' time in the network."""
    out_v = res.outcomes()
    counted = out_v.counted
    n_counted_window = int(counted.sum())
    unfinished = counted & out_v.unfinished

    def mean(x: FloatArray) -> float | None:
        vals = x[counted]
        return None if vals.size == 0 else round(float(vals.mean()), 4)

    def std(x: FloatArray) -> float | None:
        return round(float(x[counted].std()), 4) if counted.any() else None

    coh_after = coherence_after_transient(res.coherence)
    total_paths = sum(res.path_counts.values())
    out: dict[str, object] = {
        "vehicles_total": int(res.arrival_s.size),
        "vehicles_finished": int(res.finished.sum()),
        "vehicles_counted": int(counted.sum()),
        "vehicles_in_window": n_counted_window,
        "vehicles_unfinished": int(unfinished.sum()),
        "counted_unfinished": int(unfinished.sum()),
        "unfinished_completion": out_v.completion,
        "fuel_g_mean": mean(out_v.fuel_g),
        "fuel_g_mean_raw": mean(out_v.fuel_g_raw),
        "fuel_g_std": std(out_v.fuel_g),
        "fuel_boundary": "energy-neutral: raw fuel + c_KE (E_entry - E_exit)",
        "fuel_ke_price_g_per_j": round(wheel_work_fuel_g_per_j(res.fuel_model, res.body), 10),
        "entry_speed_mps_mean": mean(out_v.entry_speed_mps),
        "exit_speed_mps_mean": mean(out_v.exit_speed_mps),
        "delay_s_per_km_mean": mean(out_v.delay_s_per_km),
        "delay_s_per_km_std": std(out_v.delay_s_per_km),
        "travel_time_s_mean": mean(out_v.travel_time_s),
        "entry_wait_s_mean": mean(
            np.clip(np.where(np.isfinite(res.admit_s), res.admit_s, res.t_end_s) - res.arrival_s
                    - (res.entry_free_s if res.entry_free_s is not None else 0.0), 0.0, None)
        ),
        "delay_reference_speed_mps": res.delay_reference_speed_mps,
        "stop_speed_mps": STOP_SPEED_MPS,
        "stops_mean": mean(res.stops.astype(np.float64)) if res.stops is not None else None,
        "stopped_time_s_mean": mean(res.stopped_s) if res.stopped_s is not None else None,
        "energy_loss_kj_mean": {
            "brake": mean(res.brake_j / 1000.0),
            "drag": mean(res.drag_j / 1000.0),
            "rolling": mean(res.rolling_j / 1000.0),
        },
        "coherence_mean_after_transient": coh_after,
        "tracker_path_share": (
            {k: round(v / total_paths, 6) for k, v in res.path_counts.items()}
            if total_paths
            else {}
        ),
        "max_entry_queue": int(res.queue[:, 1].max()) if res.queue.size else 0,
        "wall_s": round(res.wall_s, 3),
        "steps": res.steps,
        "vehicle_steps": res.vehicle_steps,
        "vehicle_steps_per_s": round(res.vehicle_steps / max(res.wall_s, 1e-9), 1),
    }
    if res.controller == "kuramoto":
        out["slot_misses"] = res.slot_misses
        out["slot_miss_vehicles"] = res.slot_miss_vehicles
    done = counted & ~out_v.unfinished  # hop times are whole for finished vehicles only
    if res.hop_time_s is not None and done.any() and res.design is not None:
        out["delay_by"] = delay_by_approach(
            res.design.network,
            res.demand.routes,
            res.demand.route_moves,
            res.hop_time_s,
            res.delay_reference_speed_mps,
            done,
        )
        out["delay_by_vehicles"] = "counted vehicles that finished"
    out.update(res.safety.as_dict())
    out.update(entry_summary(res, counted))
    link = res.extra.get("entry_link")
    if isinstance(link, dict):  # the invariant covers the entry links too
        for key in ("collisions", "headway_violations"):
            if isinstance(out.get(key), int):
                out[key] = int(out[key]) + int(link[key])  # type: ignore[call-overload]
    for key in (
        "signal_plan", "degree_of_saturation", "baseline_plan", "supervisor", "entry_meter",
        "slot_reservation", "aim",
    ):
        if key in res.extra:
            out[key] = res.extra[key]
    return out
