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
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from agent.arrays import FloatArray
from agent.controller.factory import grid_controller
from agent.controller.kuramoto import KuramotoController
from agent.design.network_design import Design, design
from agent.safety.supervisor import Supervisor
from agent.safety.wave_slot_reservation import WaveSlotReservation
from agent.scenario.model import Scenario
from simulator_bridge.evaluation.episode import (
    Command,
    Control,
    EnergyLosses,
    Episode,
    TrajectoryRecorder,
    grid_entry_wait_s,
)
from simulator_bridge.evaluation.metrics import (
    StopAndHopAccumulator,
)
from simulator_bridge.evaluation.safety import SafetyMonitor
from simulator_bridge.evaluation.vehicle_outcomes import (
    remaining_route_m,
)
from simulator_bridge.plant.build import grid_plant
from simulator_bridge.plant.demand import Demand, generate_demand
from simulator_bridge.plant.entry_link import EntryLinkResult
from simulator_bridge.plant.fuel import (
    SMALL_CAR_1L2_GASOLINE_LINE,
    SMALL_HATCHBACK_1L2,
    FuelModel,
    VehicleBodyParams,
)
from simulator_bridge.plant.grid import GridPlant, Observation, Plant
from simulator_bridge.runs.collector import collector_paused
from simulator_bridge.runs.kuramoto_episode import (
    SlotTally,
    attach_slot_reservation,
    counting_stops,
    kuramoto_control,
    scenario_entry_meter,
    wave_slot_design,
    wave_slot_reservation,
    widen_entry_zone,
)
from simulator_bridge.runs.result import RunResult
from simulator_bridge.runs.summary import coherence_after_transient, summarize

if TYPE_CHECKING:  # the baselines' modules are imported by their runs only
    from simulator_bridge.baselines.signal_plan import SignalPlan
    from simulator_bridge.baselines.signalised import BaselineController

CONTROLLERS = ("kuramoto", "kuramoto-slots", "baseline", "actuated", "aim")
__all__ = [
    "CONTROLLERS",
    "RunResult",
    "TrajectoryRecorder",
    "baseline_controller",
    "coherence_after_transient",
    "counting_stops",
    "entry_link_boundary",
    "entry_link_charges",
    "episode_result",
    "grid_plant",
    "kuramoto_control",
    "run",
    "safety_monitor",
    "summarize",
]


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
    wave_tap: Callable[[WaveSlotReservation, Control], Control] | None = None,
) -> RunResult:
    """Simulate ``scenario`` under ``controller`` ('kuramoto', 'baseline', 'actuated' or 'aim',
    the reservation competitor of :mod:`simulator_bridge.competitors.aim_control`).

    ``plan``: a :class:`simulator_bridge.baselines.signal_plan.SignalPlan` for ``baseline`` used
    as is (the tuning's candidates); else the scenario's plan (:func:`scenario_baseline_plan`:
    cached, shipped, or tuned on the calibration seeds into ``plan_cache_dir``).
    ``wave_tap(scheduler, control)`` (``kuramoto-slots`` only) wraps the episode callback with
    read access to the slot scheduler (the grant-derived SPaT of ``kv2x spat-export``)."""
    if controller not in CONTROLLERS:
        raise ValueError(f"controller must be one of {CONTROLLERS}, got {controller!r}")
    t0 = time.perf_counter()
    dsg = design(scenario)
    net = dsg.network
    dem = demand if demand is not None else generate_demand(net, scenario.demand)
    dt = scenario.sim.dt_s
    # kuramoto-slots runs on the half-wave clock; its plant's entry gates follow that clock
    # (the entry links and their drivers are those of every controller, at the clock's speed)
    dsg_run = wave_slot_design(scenario, dsg) if controller == "kuramoto-slots" else dsg
    with collector_paused():  # a first plant imports numba and loads its kernels
        plant = grid_plant(
            scenario, dsg_run, dem, entry_link=True, body=body, fuel_model=fuel_model
        )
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
    ctx = _Drive(scenario, dsg, dsg_run, dem, plant, ep, stops, slots, progress, t_end)
    if controller == "kuramoto":
        extra = _drive_kuramoto(ctx)
    elif controller == "kuramoto-slots":
        extra = _drive_kuramoto_slots(ctx, wave_tap)
    elif controller == "aim":
        extra = _drive_aim(ctx)
    else:
        extra = _drive_humans(ctx, controller, plan, plan_cache_dir)
    return _result(ctx, controller, extra, t0)


@dataclass
class _Drive:
    """What one run's controller branch drives and reports into (:func:`run`)."""

    scenario: Scenario
    dsg: Design
    dsg_run: Design
    dem: Demand
    plant: GridPlant
    ep: Episode
    stops: StopAndHopAccumulator
    slots: SlotTally
    progress: Callable[[float, float], None] | None
    t_end: float

    def counted(self, control: Control) -> Control:
        """``control`` with every observed vehicle's stops and hops counted first."""
        plant = self.plant
        return counting_stops(control, self.stops, lambda ids: plant.hop[ids])

    def lag(self) -> Callable[[int], float] | None:
        """The entry links' phase lag of a just admitted vehicle (None without links)."""
        link = self.plant.entry_link
        return link.take_phase_lag if link is not None else None

    def run_kuramoto(
        self, ctrl: Control, kur: KuramotoController, sup: Supervisor | None,
        also: Callable[[int], None] | None = None,
    ) -> dict[str, object]:
        """Run the episode under a Kuramoto callback; a left vehicle is forgotten by ``kur``,
        ``sup`` and ``also``; the supervisor's report if any."""

        def forget(vid: int) -> None:
            kur.forget(vid)
            if also is not None:
                also(vid)
            if sup is not None:
                sup.forget(vid)

        self.ep.run(ctrl, forget=forget, progress=self.progress, t_end_s=self.t_end)
        return {} if sup is None else {"supervisor": sup.report.as_dict()}


def _drive_kuramoto(ctx: _Drive) -> dict[str, object]:
    """The paper's method with the scenario's protections (meter, route slot reservation)."""
    scenario, dsg, plant = ctx.scenario, ctx.dsg, ctx.plant
    kur, sup = grid_controller(scenario, dsg, "kuramoto")
    meter = scenario_entry_meter(scenario, dsg)
    plant.entry_gate = None if meter is None else meter.open
    reservation = attach_slot_reservation(plant, scenario, dsg, ctx.dem)
    ctrl = ctx.counted(kuramoto_control(kur, ctx.slots, sup, meter, reservation, ctx.lag()))
    extra = ctx.run_kuramoto(ctrl, kur, sup)
    if reservation is not None:
        extra["slot_reservation"] = reservation.report()
    if meter is not None:
        extra["entry_meter"] = {"closed_entry_steps": meter.closed_entry_steps}
    return extra


def _drive_kuramoto_slots(
    ctx: _Drive, wave_tap: Callable[[WaveSlotReservation, Control], Control] | None
) -> dict[str, object]:
    """``kuramoto-slots``: the half-wave clock, its scheduler gating the entries."""
    dem = ctx.dem
    kur, sup = grid_controller(ctx.scenario, ctx.dsg_run, "kuramoto-slots")
    wave = wave_slot_reservation(ctx.scenario, ctx.dsg_run)
    ctx.plant.entry_gate_vehicle = lambda v, t: wave.admit(
        v, dem.routes[v], dem.route_moves[v], t
    )
    if wave.admit_rule != "crest":  # ask for a link head before it brakes for the gate
        widen_entry_zone(ctx.plant.entry_link, ctx.scenario.sim.dt_s)
    ctrl = ctx.counted(kuramoto_control(kur, ctx.slots, sup, None, wave, ctx.lag()))
    if wave_tap is not None:
        ctrl = wave_tap(wave, ctrl)
    extra = ctx.run_kuramoto(ctrl, kur, sup, also=wave.forget)
    extra["slot_reservation"] = wave.report()
    return extra


def _drive_aim(ctx: _Drive) -> dict[str, object]:
    """The reservation competitor (:mod:`simulator_bridge.competitors.aim_control`)."""
    from simulator_bridge.competitors.aim_control import aim_control, aim_controller

    aim = aim_controller(ctx.scenario, ctx.dsg)
    ctx.ep.run(ctx.counted(aim_control(aim)), forget=aim.forget, progress=ctx.progress,
               t_end_s=ctx.t_end)
    return {"aim": aim.report()}


def _drive_humans(
    ctx: _Drive, controller: str, plan: object | None, plan_cache_dir: str | None
) -> dict[str, object]:
    """The human drivers of ``baseline`` (its tuned signal plan) or ``actuated``."""
    from simulator_bridge.baselines.drivers import human_controller

    if controller == "baseline" and plan is None:
        plan = scenario_baseline_plan(ctx.scenario, plan_cache_dir, evaluation=True)
    base, human_extra = human_controller(
        ctx.scenario, controller, ctx.dsg, ctx.dem, plan=plan  # type: ignore[arg-type]
    )

    def drive(obs: Observation, step: int) -> Command:
        if not obs.ids.size:
            return Command(jerk_mps3=np.zeros(0))
        return Command(accel_mps2=base.step(obs))

    ctx.ep.run(ctx.counted(drive), forget=base.forget, progress=ctx.progress, t_end_s=ctx.t_end)
    return human_extra()


def _result(ctx: _Drive, controller: str, extra: dict[str, object], t0: float) -> RunResult:
    """The run's result at the common boundary: the entry links' queueing fuel, braking and
    spill-back waits added, the unfinished vehicles' remaining routes, the stop counts."""
    plant, ep, dem, dsg = ctx.plant, ctx.ep, ctx.dem, ctx.dsg
    net = dsg.network
    idle_wait_s, link = entry_link_charges(ep, plant, dem)
    res = episode_result(
        ep,
        controller=controller,
        scenario=ctx.scenario,
        design=dsg,
        demand=dem,
        exit_s=plant.t_exit.copy(),
        admit_s=plant.t_admit.copy(),
        idle_wait_s=idle_wait_s,
        path_counts=ep.path_counts() if controller.startswith("kuramoto") else {},
        t0_wall=t0,
    )
    res.end_remaining_m = remaining_route_m(
        dem.routes, dem.route_moves, plant.hop, plant.x[:, 0], net.length_m, net.move_length_m
    )
    res.end_speed_mps = plant.x[:, 1].copy()
    stops = ctx.stops
    res.stops = stops.stops
    res.stopped_s = stops.stopped_s
    res.hop_time_s = stops.hop_time_s
    res.slot_misses = ctx.slots.misses
    res.slot_miss_vehicles = len(ctx.slots.vehicles)
    res.extra = extra
    entry_link_boundary(res, ep, plant, link, idle_wait_s, float(dsg.speed_mps))
    return res


def entry_link_charges(
    ep: Episode, plant: GridPlant, dem: Demand
) -> tuple[FloatArray, EntryLinkResult | None]:
    """The idle waits [s] per vehicle of a finished episode on ``plant`` and its entry links'
    result (None without links): with links, their queueing fuel and braking are added to
    ``ep``'s losses and the waits are the spill-back waits (idle fuel), else the point queue's.
    The in-process run and the plant node of ``kv2x up`` charge through this one function."""
    idle_wait_s = grid_entry_wait_s(plant, dem.arrival_s)
    link = plant.entry_link.result(dem.arrival_s) if plant.entry_link is not None else None
    if link is not None:  # the link's queueing fuel and braking; its spill-back waits idling
        ep.losses.fuel_g += link.fuel_excess_g
        ep.losses.brake_j += link.brake_j
        idle_wait_s = link.spill_wait_s
    return idle_wait_s, link


def entry_link_boundary(
    res: RunResult, ep: Episode, plant: GridPlant, link: EntryLinkResult | None,
    idle_wait_s: FloatArray, design_speed_mps: float,
) -> None:
    """Measure ``res`` at the entry links' boundary (no-op without links): their free time
    out of the travel time, the design speed as the boundary speed (the links' own speed where
    that is faster: a clock faster than the design, :data:`~agent.safety.wave_clock.
    WAVE_SLOT_SPEED_HEADROOM`, puts its vehicles on the link at its speed, and the kinetic
    energy they start with is charged, not given), their report and per-vehicle admission
    points and fuel in ``res.extra``."""
    if link is None or plant.entry_link is None:
        return
    res.entry_free_s = link.free_s
    v_in = max(float(design_speed_mps), float(plant.entry_link.v_in))
    res.boundary_entry_speed_mps = np.full(res.arrival_s.size, v_in)
    res.extra["entry_link"] = plant.entry_link.finish_report()
    res.extra["entry_link_admit_pos_m"] = link.admit_pos_m  # per vehicle, link frame
    res.extra["entry_link_fuel_g"] = link.fuel_excess_g + ep.losses.idle_fuel_g(idle_wait_s)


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
    from simulator_bridge.runs.tune_baseline import baseline_signal_plan, check_evaluation_seed

    if evaluation and scenario.baseline.plan == "webster":
        check_evaluation_seed(scenario)
    return baseline_signal_plan(scenario, plan_cache_dir, progress, run_baseline=run_baseline_plan)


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


