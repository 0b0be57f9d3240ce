"""One episode loop for every plant: step, safety, energy accumulators, trajectories.

The bundled grid (:func:`simulator_bridge.runs.simulate.run`), the Zenoh plant node
(:mod:`simulator_bridge.plant_process.node`), SUMO (:func:`simulator_bridge.sumo.run.run_sumo`) and
mixed traffic (:func:`simulator_bridge.sumo.mixed.run_mixed`) all drive a
:class:`~simulator_bridge.plant.grid.Plant` through :meth:`Episode.run`. Per step ``k``:

1. ``before_step(k)`` (optional; pacing, a paused network; ``False`` ends the run),
2. ``obs = plant.observe()``; ``control(obs, k)`` returns the step's :class:`Command`
   (jerk or acceleration per observed vehicle, the order parameter ``r`` of the step's phases
   and the tracker path per vehicle, both optional),
3. the fuel model and the energy losses (:class:`EnergyLosses`), the trajectory recorder and
   the :class:`~simulator_bridge.evaluation.safety.SafetyMonitor` see ``obs``; the entry queue is
   sampled,
4. ``plant.apply(...)`` advances one step; vehicles gone since the last step are ``forget``-ed
   (optional), then ``after_step(k)`` (optional; e.g. towing a vehicle).

The loop ends after ``n_steps`` steps, when every vehicle has left (after one step at least),
or when ``stop`` is set.
"""

from __future__ import annotations

import threading
from collections.abc import Callable
from typing import Any

import msgspec
import numpy as np

from agent.arrays import FloatArray, IntArray
from agent.design.network_design import Design
from agent.tracker.batch import TrackerPath
from simulator_bridge.evaluation.safety import SafetyMonitor, same_ids
from simulator_bridge.plant import compiled as _compiled
from simulator_bridge.plant.fuel import (
    FuelModel,
    OptimalLineFuelModel,
    VehicleBodyParams,
    step_fuel_and_losses,
)
from simulator_bridge.plant.grid import GridPlant, Observation, Plant


class TrajectoryRecorder:
    """Collects the observed vehicles of every step into a run's ``trajectories`` arrays.

    Used by every plant's episode, so the plots and files read the same columns: ``t_s``,
    ``vehicle``, ``segment``, ``s_m`` (signed position from the segment's stop line [m]),
    ``x_m``/``y_m`` (network plane [m], :meth:`~agent.design.network.Network.xy`),
    ``speed_mps`` and ``accel_mps2``."""

    def __init__(self) -> None:
        self._rec: dict[str, list[np.ndarray]] = {
            k: [] for k in ("vehicle", "seg", "move", "s_m", "v", "a")
        }
        #: Each recorded step's time [s] and number of vehicles (its ``t_s`` column, expanded
        #: once in :meth:`arrays`).
        self._t_s: list[float] = []
        self._n: list[int] = []

    def add(self, obs: Observation) -> None:
        """Record one step's observation (nothing if no vehicle is active)."""
        n = obs.ids.size
        if not n:
            return
        rec = self._rec
        self._t_s.append(obs.t_s)
        self._n.append(n)
        rec["vehicle"].append(obs.ids)
        rec["seg"].append(obs.seg)
        rec["move"].append(obs.move)
        rec["s_m"].append(obs.s_m)
        rec["v"].append(obs.v_mps)
        rec["a"].append(obs.a_mps2)

    def arrays(self, dsg: Design) -> dict[str, np.ndarray]:
        """The recorded columns (empty dict if nothing was recorded)."""
        if not self._n:
            return {}
        cat = {k: np.concatenate(v) for k, v in self._rec.items()}
        cat["t_s"] = np.repeat(np.asarray(self._t_s), self._n)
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


class EnergyLosses:
    """Per-vehicle fuel [g] and brake, drag and rolling losses [J] summed over the steps.

    :meth:`add` integrates one step's observation with the fuel model
    (:func:`simulator_bridge.plant.fuel.step_fuel_and_losses`); :meth:`idle_fuel_g` is the fuel
    of an
    engine idling for ``wait_s`` (a vehicle waiting in an entry queue).
    """

    def __init__(
        self, n_vehicles: int, dt_s: float, body: VehicleBodyParams, fuel_model: FuelModel
    ) -> None:
        self.dt_s = dt_s
        self.body = body
        self.fuel_model = fuel_model
        self.fuel_g = np.zeros(n_vehicles)
        self.brake_j = np.zeros(n_vehicles)
        self.drag_j = np.zeros(n_vehicles)
        self.rolling_j = np.zeros(n_vehicles)
        #: First and last observed speed of each vehicle [m/s] (NaN: never observed), the
        #: speeds at which it crossed the boundary
        #: (:mod:`simulator_bridge.evaluation.vehicle_outcomes`).
        self.entry_speed_mps = np.full(n_vehicles, np.nan)
        self.exit_speed_mps = np.full(n_vehicles, np.nan)
        #: Segment and signed position [m] of each vehicle at its last observation (-1, NaN:
        #: never observed): where an unfinished vehicle was when the run ended.
        self.last_seg = np.full(n_vehicles, -1, dtype=np.int64)
        self.last_s_m = np.full(n_vehicles, np.nan)
        #: Add with the compiled kernel
        #: (:func:`simulator_bridge.evaluation.kernels.fuel_accumulate`,
        #: the optimal-line fuel model only); False: :meth:`add_reference` (same sums).
        self.compiled = _compiled.AVAILABLE and type(fuel_model) is OptimalLineFuelModel
        self._k: Any = _compiled.kernels("evaluation.kernels") if self.compiled else None
        b = body
        self._body = np.array([
            0.5 * b.air_density_kgpm3 * b.drag_coefficient * b.frontal_area_m2,
            b.rolling_resistance_coefficient * b.mass_kg * b.gravity_mps2,
            b.rotational_mass_factor * b.mass_kg,
            b.transmission_efficiency,
        ])

    def add(self, obs: Observation) -> None:
        """Add one step of the observed vehicles."""
        if not obs.ids.size:
            return
        new = np.isnan(self.entry_speed_mps[obs.ids])
        if np.count_nonzero(new):
            self.entry_speed_mps[obs.ids[new]] = obs.v_mps[new]
        self.exit_speed_mps[obs.ids] = obs.v_mps
        self.last_seg[obs.ids] = obs.seg
        self.last_s_m[obs.ids] = obs.s_m
        if self.compiled:
            fm = self.fuel_model
            assert isinstance(fm, OptimalLineFuelModel)
            self._k.fuel_accumulate(
                obs.ids, obs.v_mps, obs.a_mps2, float(self.dt_s), self._body,
                fm.idle_fuel_rate_gps, fm.marginal_fuel_gpj, self.fuel_g, self.brake_j,
                self.drag_j, self.rolling_j,
            )
            return
        self.add_reference(obs)

    def add_reference(self, obs: Observation) -> None:
        """:meth:`add`'s sums in numpy
        (:func:`simulator_bridge.plant.fuel.step_fuel_and_losses`)."""
        if not obs.ids.size:
            return
        sf = step_fuel_and_losses(obs.v_mps, obs.a_mps2, self.dt_s, self.body, self.fuel_model)
        self.fuel_g[obs.ids] += sf.fuel_g
        self.brake_j[obs.ids] += sf.brake_j
        self.drag_j[obs.ids] += sf.drag_j
        self.rolling_j[obs.ids] += sf.rolling_j

    def idle_fuel_g(self, wait_s: FloatArray) -> FloatArray:
        """Fuel [g] burnt idling (engine on, vehicle stopped) for ``wait_s`` [s] per vehicle."""
        idle_gps = float(np.asarray(self.fuel_model.fuel_rate_gps(np.zeros(1)))[0])
        return idle_gps * wait_s


def grid_entry_wait_s(plant: GridPlant, arrival_s: FloatArray) -> FloatArray:
    """Per vehicle, the time [s] spent in the bundled plant's entry queue up to now.

    Admitted: admission minus arrival; still queued: now minus arrival; not arrived yet: 0.
    """
    admitted = np.isfinite(plant.t_admit)
    wait = np.where(admitted, plant.t_admit - arrival_s, plant.t_s - arrival_s)
    return np.clip(np.where(arrival_s <= plant.t_s, wait, 0.0), 0.0, None)


class Command(msgspec.Struct, frozen=True):
    """A controller's answer to one observation (rows in observation order).

    ``jerk_mps3`` or ``accel_mps2`` (neither: the plant's own drivers), ``r`` the order
    parameter of the step's phases (None: not known this step) and ``path`` the
    :class:`~agent.tracker.batch.TrackerPath` of each commanded vehicle (None: not counted).
    A frozen msgspec ``Struct`` (one per step; cheaper to build than a frozen dataclass, as
    :class:`~simulator_bridge.plant.protocol.Observation`)."""

    jerk_mps3: FloatArray | None = None
    accel_mps2: FloatArray | None = None
    r: float | None = None
    path: IntArray | None = None


Control = Callable[[Observation, int], Command]


class Episode:
    """A plant, its safety monitor, its accumulators and the per-step records of one run."""

    def __init__(
        self,
        plant: Plant,
        monitor: SafetyMonitor,
        losses: EnergyLosses,
        *,
        n_steps: int,
        record: bool = False,
        queue_lengths: Callable[[], int] | None = None,
    ) -> None:
        self.plant = plant
        self.monitor = monitor
        self.losses = losses
        self.n_steps = n_steps
        self.recorder = TrajectoryRecorder() if record else None
        self.queue_lengths = queue_lengths
        self.coherence = np.full((n_steps + 1, 2), np.nan)
        self.queue = np.zeros((n_steps + 1 if queue_lengths is not None else 0, 2))
        self.paths = np.zeros(len(TrackerPath), dtype=np.int64)
        self.step = 0
        self.vehicle_steps = 0

    def run(
        self,
        control: Control,
        *,
        forget: Callable[[int], None] | None = None,
        before_step: Callable[[int], bool] | None = None,
        after_step: Callable[[int], None] | None = None,
        stop: threading.Event | None = None,
        progress: Callable[[float, float], None] | None = None,
        t_end_s: float = 0.0,
    ) -> None:
        """Step the plant until the end (see the module docstring); ``progress(t_s, t_end_s)``
        every 50 steps."""
        plant = self.plant
        active_prev: set[int] = set()
        ids_prev = np.zeros(0, dtype=np.int64)
        while self.step < self.n_steps and not (plant.finished and self.step > 0):
            if stop is not None and stop.is_set():
                break
            if before_step is not None and not before_step(self.step):
                break
            k = self.step
            obs = plant.observe()
            self.vehicle_steps += obs.ids.size
            cmd = control(obs, k)
            if cmd.r is not None:
                self.coherence[k] = (obs.t_s, cmd.r)
            if cmd.path is not None:
                self.paths += np.bincount(cmd.path, minlength=self.paths.size)
            self.losses.add(obs)
            if self.recorder is not None:
                self.recorder.add(obs)
            self.monitor.check(obs)
            if self.queue_lengths is not None:
                self.queue[k] = (obs.t_s, self.queue_lengths())
            plant.apply(jerk_mps3=cmd.jerk_mps3, accel_mps2=cmd.accel_mps2)
            if forget is not None:
                ids_now = plant.observe().ids
                if not same_ids(ids_now, ids_prev):  # else no vehicle left
                    ids_prev = ids_now
                    now = set(ids_now.tolist())
                    for vid in active_prev - now:
                        forget(vid)
                    active_prev = now
            if after_step is not None:
                after_step(k)
            self.step += 1
            if progress is not None and self.step % 50 == 0:
                progress(plant.t_s, t_end_s)

    def path_counts(self) -> dict[str, int]:
        """Commands per tracker path, keyed by the lower-case path name."""
        names = [p.name.lower() for p in TrackerPath]
        return {name: int(c) for name, c in zip(names, self.paths, strict=True)}

    def trajectories(self, dsg: Design) -> dict[str, np.ndarray]:
        """The recorded trajectories (empty without ``record``)."""
        return self.recorder.arrays(dsg) if self.recorder is not None else {}


__all__ = [
    "Command",
    "Control",
    "EnergyLosses",
    "Episode",
    "TrajectoryRecorder",
    "grid_entry_wait_s",
]
