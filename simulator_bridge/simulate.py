"""In-process simulation of a scenario under one controller: the project's main job.

:func:`run` drives the bundled :class:`~simulator_bridge.plant.GridPlant` with either the
Kuramoto controller (:class:`core.controller.KuramotoController`, all vehicles of a step in one
batched call) or the human-driver baseline, runs the safety monitors on every step, and returns
per-vehicle metrics (delay, fuel, energy losses) plus the recorded trajectories.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from core.controller import CoordinationParams, KuramotoController
from core.design import Design, design
from core.entry_meter import EntryMeter, entry_meter
from core.phase import order_parameter
from core.scenario import Scenario, scenario_tracker_params
from core.slot_reservation import SlotReservation
from core.supervisor import FleetStep, Supervisor, scenario_supervisor
from core.tracker import TrackerParams
from simulator_bridge.baseline import BaselineController
from simulator_bridge.demand import Demand, generate_demand
from simulator_bridge.episode import (
    Command,
    Control,
    EnergyLosses,
    Episode,
    TrajectoryRecorder,
    grid_entry_wait_s,
)
from simulator_bridge.fuel import (
    SMALL_CAR_1L2_GASOLINE_LINE,
    SMALL_HATCHBACK_1L2,
    FuelModel,
    VehicleBodyParams,
)
from simulator_bridge.metrics import STOP_SPEED_MPS, StopAndHopAccumulator, delay_by_approach
from simulator_bridge.plant import GridPlant, Observation, Plant
from simulator_bridge.safety import SafetyMonitor, SafetyReport

FloatArray = NDArray[np.float64]
CONTROLLERS = ("kuramoto", "baseline", "actuated")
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


@dataclass
class RunResult:
    """Everything one run produced."""

    controller: str
    scenario: Scenario
    design: Design | None  # None: a run on an imported road network (no grid design)
    demand: Demand
    safety: SafetyReport
    arrival_s: FloatArray
    exit_s: FloatArray
    admit_s: FloatArray
    route_length_m: FloatArray
    fuel_g: FloatArray
    brake_j: FloatArray
    drag_j: FloatArray
    rolling_j: FloatArray
    coherence: FloatArray  # (steps, 2): t_s, r
    queue: FloatArray  # (steps, 2): t_s, vehicles waiting at entries
    path_counts: dict[str, int]
    trajectories: dict[str, np.ndarray]
    wall_s: float
    steps: int
    vehicle_steps: int
    stops: NDArray[np.int64] | None = None  # per vehicle (simulator_bridge.metrics)
    stopped_s: FloatArray | None = None
    hop_time_s: FloatArray | None = None  # (V, hops): time on each route hop [s]
    slot_misses: int = 0  # Kuramoto vehicles held before the stop line for a later wave
    slot_miss_vehicles: int = 0
    extra: dict[str, object] = field(default_factory=dict)

    @property
    def counted(self) -> NDArray[np.bool_]:
        """Vehicles counted in the metrics (entry order window), finished or not."""
        m = self.scenario.metrics
        k = np.arange(self.arrival_s.size) + 1
        return (k >= m.first_vehicle) & (k <= m.last_vehicle)

    @property
    def finished(self) -> NDArray[np.bool_]:
        """Vehicles that left the network before the end of the run."""
        return np.isfinite(self.exit_s)

    @property
    def travel_time_s(self) -> FloatArray:
        """Exit time minus arrival time (entry queue included) [s]."""
        return self.exit_s - self.arrival_s

    @property
    def delay_reference_speed_mps(self) -> float:
        """Free-flow speed of the delay metric: the road's speed limit [m/s], for every
        controller (not the Kuramoto design speed v_d, which is a design choice)."""
        return self.scenario.speed_limit_mps

    @property
    def delay_s_per_km(self) -> FloatArray:
        """(travel time - free-flow time at the speed limit) / distance [s/km]."""
        free = self.route_length_m / self.delay_reference_speed_mps
        return (self.travel_time_s - free) / (self.route_length_m / 1000.0)


def make_tracker_params(scenario: Scenario) -> TrackerParams:
    """The scenario's tracker settings (:func:`core.scenario.scenario_tracker_params`)."""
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
    """Simulate ``scenario`` under ``controller`` ('kuramoto', 'baseline' or 'actuated').

    ``plan``: a :class:`simulator_bridge.signal_plan.SignalPlan` for ``baseline`` used as is
    (the offset tuning's candidates); else the scenario's plan from the cache in
    ``plan_cache_dir`` (:func:`simulator_bridge.tune_baseline.baseline_signal_plan`)."""
    if controller not in CONTROLLERS:
        raise ValueError(f"controller must be one of {CONTROLLERS}, got {controller!r}")
    t0 = time.perf_counter()
    dsg = design(scenario)
    net = dsg.network
    dem = demand if demand is not None else generate_demand(net, scenario.demand)
    dt = scenario.sim.dt_s
    plant = grid_plant(scenario, dsg, dem)
    t_end = scenario.demand.duration_s + scenario.sim.drain_s
    ep = scenario_episode(
        plant,
        scenario,
        dsg,
        dem.n,
        body,
        fuel_model,
        record=record,
        queue_lengths=lambda: sum(plant.queue_lengths().values()),
    )
    stops = StopAndHopAccumulator(dem.n, dem.routes.shape[1], dt)
    slots = SlotTally()
    extra: dict[str, object] = {}

    def counted(control: Control) -> Control:
        return counting_stops(control, stops, lambda ids: plant.hop[ids])

    if controller == "kuramoto":
        kur = KuramotoController(
            CoordinationParams.from_design(dsg, dt),
            make_tracker_params(scenario),
            dsg.offsets_rad,
        )
        sup = scenario_supervisor(scenario, dsg)
        meter = scenario_entry_meter(scenario, dsg)
        plant.entry_gate = None if meter is None else meter.open
        reservation = attach_slot_reservation(plant, scenario, dsg, dem)
        ctrl = counted(kuramoto_control(kur, slots, sup, meter, reservation))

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
    else:
        from simulator_bridge.human_drivers import human_controller

        base, human_extra = human_controller(
            scenario, controller, dsg, dem, plan=plan, plan_cache_dir=plan_cache_dir  # type: ignore[arg-type]
        )

        def drive(obs: Observation, step: int) -> Command:
            if not obs.ids.size:
                return Command(jerk_mps3=np.zeros(0))
            return Command(accel_mps2=base.step(obs))

        ep.run(counted(drive), forget=base.forget, progress=progress, t_end_s=t_end)
        extra = human_extra()
    res = episode_result(
        ep,
        controller=controller,
        scenario=scenario,
        design=dsg,
        demand=dem,
        exit_s=plant.t_exit.copy(),
        admit_s=plant.t_admit.copy(),
        idle_wait_s=grid_entry_wait_s(plant, dem.arrival_s),
        path_counts=ep.path_counts() if controller == "kuramoto" else {},
        t0_wall=t0,
    )
    res.stops = stops.stops
    res.stopped_s = stops.stopped_s
    res.hop_time_s = stops.hop_time_s
    res.slot_misses = slots.misses
    res.slot_miss_vehicles = len(slots.vehicles)
    res.extra = extra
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


def grid_plant(scenario: Scenario, dsg: Design, dem: Demand) -> GridPlant:
    """The bundled plant of ``scenario`` (designed as ``dsg``) on the demand ``dem``."""
    return GridPlant(
        dsg.network,
        dem,
        dt_s=scenario.sim.dt_s,
        speed_mps=dsg.speed_mps,
        entry_clearance_m=scenario.demand.entry_clearance_m,
        headway_m=scenario.design.safety_distance_m,
        vehicle_width_m=scenario.vehicle.width_m,
    )


def scenario_entry_meter(scenario: Scenario, dsg: Design) -> EntryMeter | None:
    """The Kuramoto run's entry meter (:mod:`core.entry_meter`), None when the scenario turns it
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
) -> Episode:
    """The :class:`Episode` of ``scenario`` on ``plant``: its safety monitor, energy losses and
    steps (demand plus drain)."""
    dt = scenario.sim.dt_s
    t_end = scenario.demand.duration_s + scenario.sim.drain_s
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
    from simulator_bridge.human_drivers import human_controller

    paper = scenario.model_copy(
        update={"baseline": scenario.baseline.model_copy(update={"plan": "paper"})}
    )
    return human_controller(paper, "baseline", dsg, dem)[0]


class SlotTally:
    """Counts the Kuramoto controller's slot misses (vehicles held before the stop line for a
    later wave, :func:`core.controller.slot_miss_mask`): vehicle-steps and distinct vehicles."""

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
) -> Control:
    """The episode callback of the batched Kuramoto controller driving every observed vehicle
    (jerk commands, the order parameter and the tracker paths of the step; slot misses into
    ``slots`` if given). With a ``supervisor`` (:mod:`core.supervisor`) the tracker's jerk passes
    its box admission and car-following rule; a held vehicle moves to the next wave. A
    ``meter`` (:mod:`core.entry_meter`) is told the step's mean phase."""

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
    )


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
    """The ``runs.<controller>`` block of ``summary.json``."""
    counted = res.counted & res.finished
    n_counted_window = int(res.counted.sum())

    def mean(x: FloatArray) -> float | None:
        vals = x[counted]
        return None if vals.size == 0 else round(float(vals.mean()), 4)

    coh_after = coherence_after_transient(res.coherence)
    total_paths = sum(res.path_counts.values())
    out: dict[str, object] = {
        "vehicles_total": int(res.arrival_s.size),
        "vehicles_finished": int(res.finished.sum()),
        "vehicles_counted": int(counted.sum()),
        "vehicles_in_window": n_counted_window,
        "counted_unfinished": int((res.counted & ~res.finished).sum()),
        "fuel_g_mean": mean(res.fuel_g),
        "fuel_g_std": round(float(res.fuel_g[counted].std()), 4) if counted.any() else None,
        "delay_s_per_km_mean": mean(res.delay_s_per_km),
        "delay_s_per_km_std": (
            round(float(res.delay_s_per_km[counted].std()), 4) if counted.any() else None
        ),
        "travel_time_s_mean": mean(res.travel_time_s),
        "entry_wait_s_mean": mean(res.admit_s - res.arrival_s),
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
    if res.hop_time_s is not None and counted.any() and res.design is not None:
        out["delay_by"] = delay_by_approach(
            res.design.network,
            res.demand.routes,
            res.demand.route_moves,
            res.hop_time_s,
            res.delay_reference_speed_mps,
            counted,
        )
    out.update(res.safety.as_dict())
    for key in (
        "signal_plan", "degree_of_saturation", "baseline_plan", "supervisor", "entry_meter",
        "slot_reservation",
    ):
        if key in res.extra:
            out[key] = res.extra[key]
    return out
