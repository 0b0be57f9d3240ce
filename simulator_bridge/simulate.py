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
from core.phase import order_parameter
from core.scenario import Scenario
from core.tracker import TrackerParams, TrackerPath
from simulator_bridge.baseline import BaselineController
from simulator_bridge.demand import Demand, generate_demand
from simulator_bridge.fuel import (
    SMALL_CAR_1L2_GASOLINE_LINE,
    SMALL_HATCHBACK_1L2,
    FuelModel,
    VehicleBodyParams,
    step_fuel_and_losses,
)
from simulator_bridge.plant import GridPlant, Observation
from simulator_bridge.safety import SafetyMonitor, SafetyReport

FloatArray = NDArray[np.float64]
CONTROLLERS = ("kuramoto", "baseline", "actuated")


class TrajectoryRecorder:
    """Collects the observed vehicles of every step into a run's ``trajectories`` arrays.

    Used by every plant's run loop (the bundled grid here, SUMO in
    :mod:`simulator_bridge.sumo_run`), so the plots and files read the same columns: ``t_s``,
    ``vehicle``, ``segment``, ``s_m`` (signed position from the segment's stop line [m]),
    ``x_m``/``y_m`` (network plane [m], :meth:`~core.network.Network.xy`),
    ``speed_mps`` and ``accel_mps2``."""

    def __init__(self) -> None:
        self._rec: dict[str, list[np.ndarray]] = {
            k: [] for k in ("t_s", "vehicle", "seg", "move", "s_m", "v", "a")
        }

    def add(self, obs: Observation) -> None:
        """Record one step's observation (nothing if no vehicle is active)."""
        n = obs.ids.size
        if not n:
            return
        rec = self._rec
        rec["t_s"].append(np.full(n, obs.t_s))
        rec["vehicle"].append(obs.ids)
        rec["seg"].append(obs.seg)
        rec["move"].append(obs.move)
        rec["s_m"].append(obs.s_m)
        rec["v"].append(obs.v_mps)
        rec["a"].append(obs.a_mps2)

    def arrays(self, dsg: Design) -> dict[str, np.ndarray]:
        """The recorded columns (empty dict if nothing was recorded)."""
        if not self._rec["t_s"]:
            return {}
        cat = {k: np.concatenate(v) for k, v in self._rec.items()}
        xy = dsg.network.xy(cat["seg"], cat["s_m"], cat["move"])
        return {
            "t_s": cat["t_s"],
            "vehicle": cat["vehicle"],
            "segment": cat["seg"],
            "s_m": cat["s_m"],
            "x_m": xy[:, 0],
            "y_m": xy[:, 1],
            "speed_mps": cat["v"],
            "accel_mps2": cat["a"],
        }


@dataclass
class RunResult:
    """Everything one run produced."""

    controller: str
    scenario: Scenario
    design: Design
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
    def delay_s_per_km(self) -> FloatArray:
        """(travel time - free-flow time at v_d) / distance [s/km]."""
        free = self.route_length_m / self.design.speed_mps
        return (self.travel_time_s - free) / (self.route_length_m / 1000.0)


def make_tracker_params(scenario: Scenario) -> TrackerParams:
    """The scenario's tracker settings with the design's safety distance and control step."""
    data = scenario.tracker.model_dump()
    data["headway_m"] = scenario.design.safety_distance_m
    data["dt_s"] = scenario.sim.dt_s
    return TrackerParams.model_validate(data)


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
    plant = GridPlant(
        net,
        dem,
        dt_s=dt,
        speed_mps=dsg.speed_mps,
        entry_clearance_m=scenario.demand.entry_clearance_m,
        headway_m=scenario.design.safety_distance_m,
        vehicle_width_m=scenario.vehicle.width_m,
    )
    veh = scenario.vehicle
    monitor = SafetyMonitor(net, veh.length_m, veh.width_m, scenario.design.safety_distance_m)
    n_v = dem.n
    fuel = np.zeros(n_v)
    brake = np.zeros(n_v)
    drag = np.zeros(n_v)
    roll = np.zeros(n_v)
    kur: KuramotoController | None = None
    base: BaselineController | None = None
    if controller == "kuramoto":
        kur = KuramotoController(
            CoordinationParams.from_design(dsg, dt),
            make_tracker_params(scenario),
            dsg.offsets_rad,
        )
    else:
        from simulator_bridge.human_drivers import human_controller

        base, human_extra = human_controller(
            scenario, controller, dsg, dem, plan=plan, plan_cache_dir=plan_cache_dir  # type: ignore[arg-type]
        )
    t_end = scenario.demand.duration_s + scenario.sim.drain_s
    n_steps_max = int(math.ceil(t_end / dt))
    coherence = np.full((n_steps_max + 1, 2), np.nan)
    queue = np.zeros((n_steps_max + 1, 2))
    paths = np.zeros(len(TrackerPath), dtype=np.int64)
    rec = TrajectoryRecorder() if record else None
    active_prev: set[int] = set()
    step = 0
    vehicle_steps = 0
    while step < n_steps_max and not (plant.finished and step > 0):
        obs = plant.observe()
        n = obs.ids.size
        vehicle_steps += n
        if n:
            state = np.column_stack([obs.s_m, obs.v_mps, obs.a_mps2])
            if kur is not None:
                out = kur.step(
                    obs.ids,
                    obs.seg,
                    state,
                    obs.entered,
                    obs.leader,
                    obs.leader_s_m,
                    obs.leader_same_segment,
                )
                jerk = out.jerk_mps3
                paths += np.bincount(out.path, minlength=paths.size)
                coherence[step] = (obs.t_s, order_parameter(out.theta_rad)[0])
            else:
                assert base is not None
                acc = base.step(obs)
            sf = step_fuel_and_losses(obs.v_mps, obs.a_mps2, dt, body, fuel_model)
            fuel[obs.ids] += sf.fuel_g
            brake[obs.ids] += sf.brake_j
            drag[obs.ids] += sf.drag_j
            roll[obs.ids] += sf.rolling_j
            if rec is not None:
                rec.add(obs)
        monitor.check(obs)
        queue[step] = (obs.t_s, sum(plant.queue_lengths().values()))
        if n:
            if kur is not None:
                plant.apply(jerk_mps3=jerk)
            else:
                plant.apply(accel_mps2=acc)
        else:
            plant.apply(jerk_mps3=np.zeros(0))
        now_active = set(plant.observe().ids.tolist())
        for vid in active_prev - now_active:
            if kur is not None:
                kur.forget(vid)
            if base is not None:
                base.forget(vid)
        active_prev = now_active
        step += 1
        if progress is not None and step % 50 == 0:
            progress(plant.t_s, t_end)
    safety = monitor.finish(plant.t_s)
    # Idle fuel while waiting in an entry queue (engine on, vehicle stopped).
    idle_gps = float(np.asarray(fuel_model.fuel_rate_gps(np.zeros(1)))[0])
    admitted = np.isfinite(plant.t_admit)
    wait = np.where(admitted, plant.t_admit - dem.arrival_s, plant.t_s - dem.arrival_s)
    wait = np.clip(np.where(dem.arrival_s <= plant.t_s, wait, 0.0), 0.0, None)
    fuel += idle_gps * wait
    trajectories = rec.arrays(dsg) if rec is not None else {}
    names = [p.name.lower() for p in TrackerPath]
    path_counts = {name: int(c) for name, c in zip(names, paths, strict=True)} if kur else {}
    return RunResult(
        controller=controller,
        scenario=scenario,
        design=dsg,
        demand=dem,
        safety=safety,
        arrival_s=dem.arrival_s,
        exit_s=plant.t_exit.copy(),
        admit_s=plant.t_admit.copy(),
        route_length_m=dem.route_length_m,
        fuel_g=fuel,
        brake_j=brake,
        drag_j=drag,
        rolling_j=roll,
        coherence=coherence[:step],
        queue=queue[:step],
        path_counts=path_counts,
        trajectories=trajectories,
        wall_s=time.perf_counter() - t0,
        steps=step,
        vehicle_steps=vehicle_steps,
        extra=human_extra() if base is not None else {},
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
        "delay_s_per_km_mean": mean(res.delay_s_per_km),
        "delay_s_per_km_std": (
            round(float(res.delay_s_per_km[counted].std()), 4) if counted.any() else None
        ),
        "travel_time_s_mean": mean(res.travel_time_s),
        "entry_wait_s_mean": mean(res.admit_s - res.arrival_s),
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
    out.update(res.safety.as_dict())
    for key in ("signal_plan", "degree_of_saturation"):
        if key in res.extra:
            out[key] = res.extra[key]
    return out
