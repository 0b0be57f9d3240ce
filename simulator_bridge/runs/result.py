"""The result of one in-process run (:class:`RunResult`): what the plant, the episode and the
controller leave behind, and the per-vehicle outcomes on the energy-neutral boundary."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from agent.arrays import FloatArray
from agent.design.network_design import Design
from agent.scenario.model import Scenario
from simulator_bridge.evaluation.safety import SafetyReport
from simulator_bridge.evaluation.vehicle_outcomes import (
    VehicleOutcomes,
    vehicle_outcomes,
)
from simulator_bridge.plant.demand import Demand
from simulator_bridge.plant.fuel import (
    SMALL_CAR_1L2_GASOLINE_LINE,
    SMALL_HATCHBACK_1L2,
    FuelModel,
    VehicleBodyParams,
)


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
    stops: NDArray[np.int64] | None = None  # per vehicle (simulator_bridge.evaluation.metrics)
    stopped_s: FloatArray | None = None
    hop_time_s: FloatArray | None = None  # (V, hops): time on each route hop [s]
    slot_misses: int = 0  # Kuramoto vehicles held before the stop line for a later wave
    slot_miss_vehicles: int = 0
    extra: dict[str, object] = field(default_factory=dict)
    #: Per vehicle, the free travel time outside the measured section (the entry link at its
    #: entry speed, :class:`simulator_bridge.plant.entry_link.EntryLinkResult`) [s]; None: no link.
    entry_free_s: FloatArray | None = None
    #: Per vehicle, its speed at the entry link's upstream end (the energy-neutral boundary's
    #: entry) [m/s]; None: no link (the first speed observed in the network).
    boundary_entry_speed_mps: FloatArray | None = None
    #: first and last observed speed per vehicle [m/s] (NaN: never observed; None: unknown)
    entry_speed_mps: FloatArray | None = None
    exit_speed_mps: FloatArray | None = None
    #: route left [m] and speed [m/s] of each vehicle at the end (None: the plant gives none)
    end_remaining_m: FloatArray | None = None
    end_speed_mps: FloatArray | None = None
    body: VehicleBodyParams = SMALL_HATCHBACK_1L2
    fuel_model: FuelModel = SMALL_CAR_1L2_GASOLINE_LINE

    @property
    def counted(self) -> NDArray[np.bool_]:
        """Vehicles counted in the metrics (entry order window), finished or not."""
        m = self.scenario.metrics
        k = np.arange(self.arrival_s.size) + 1
        return (k >= m.first_vehicle) & (k <= m.last_vehicle)

    @property
    def t_end_s(self) -> float:
        """Simulated time at the end of the run [s]."""
        return self.steps * self.scenario.sim.dt_s

    def outcomes(self) -> VehicleOutcomes:
        """Per-vehicle delay and fuel on the energy-neutral boundary, unfinished vehicles
        completed at the free speed (:mod:`simulator_bridge.evaluation.vehicle_outcomes`)."""
        return vehicle_outcomes(
            counted=self.counted,
            arrival_s=self.arrival_s,
            exit_s=self.exit_s,
            t_end_s=self.t_end_s,
            route_length_m=self.route_length_m,
            free_speed_mps=self.delay_reference_speed_mps,
            fuel_g=self.fuel_g,
            entry_speed_mps=self.entry_speed_mps,
            exit_speed_mps=self.exit_speed_mps,
            remaining_m=self.end_remaining_m,
            speed_now_mps=self.end_speed_mps,
            body=self.body,
            model=self.fuel_model,
            entry_free_s=self.entry_free_s,
            boundary_entry_speed_mps=self.boundary_entry_speed_mps,
        )

    @property
    def finished(self) -> NDArray[np.bool_]:
        """Vehicles that left the network before the end of the run."""
        return np.isfinite(self.exit_s)

    @property
    def travel_time_s(self) -> FloatArray:
        """Exit time minus arrival time (entry queue included; less the entry link's free
        time when there is one, so time lost on the link counts and its driving does not) [s]."""
        if self.entry_free_s is not None:
            return self.exit_s - self.arrival_s - self.entry_free_s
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


def entry_summary(res: RunResult, counted: NDArray[np.bool_]) -> dict[str, object]:
    """``entry_delay_s_mean`` (time lost before the first box, entry queue included: demand
    time to the entry segment's stop line, less the link at the entry speed and the entry
    segment at the delay reference speed), ``entry_queue_max_veh`` and the link's counters,
    for any run (without a link the point queue is the whole entry)."""
    out: dict[str, object] = {}
    link = res.extra.get("entry_link")
    if res.hop_time_s is None or res.design is None:
        return out
    net = res.design.network
    entry_seg = res.demand.routes[:, 0]
    t_line = res.admit_s + res.hop_time_s[:, 0]
    free = net.length_m[entry_seg] / res.delay_reference_speed_mps
    link_free = res.entry_free_s if res.entry_free_s is not None else 0.0
    lost = t_line - res.arrival_s - free - link_free
    ok = counted & np.isfinite(lost)
    out["entry_delay_s_mean"] = round(float(lost[ok].mean()), 4) if ok.any() else None
    fuel = res.extra.get("entry_link_fuel_g")
    fin = counted & np.isfinite(res.exit_s)
    if isinstance(fuel, np.ndarray) and fin.any():
        # fuel burnt before the admission point beyond the link's cruise fuel (queueing,
        # braking, idling, creeping; the spill-back queue's idling) [g], in fuel_g_mean
        out["entry_fuel_g_mean"] = round(float(fuel[fin].mean()), 4)
    if isinstance(link, dict):
        out["entry_queue_max_veh"] = link["queue_max_veh"]
        out["entry_link"] = link
    else:
        out["entry_queue_max_veh"] = int(res.queue[:, 1].max()) if res.queue.size else 0
    return out
