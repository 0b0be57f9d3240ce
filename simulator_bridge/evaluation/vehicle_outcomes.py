"""Per-vehicle outcomes of a run on an energy-neutral boundary, with no vehicle dropped.

Two corrections to the raw per-vehicle figures of a run (issue 21), used by the evaluation
(:func:`simulator_bridge.runs.simulate.summarize`) and the baseline tuning
(:func:`simulator_bridge.runs.tune_baseline.delay_vs_speed_limit_s_per_km`) alike:

* **Energy-neutral boundary.** A vehicle that leaves the measured section faster than it entered
  carries kinetic energy out that its fuel paid for; one that leaves slower used up energy it was
  given at the entry. The neutral fuel charges (or credits) each vehicle the fuel for the
  difference,

      fuel_neutral = fuel_raw + c_KE (E_entry - E_exit),   E = 0.5 k_m m v^2   [J],

  with ``c_KE`` [g/J] the fuel model's own price of one joule of wheel work
  (:func:`wheel_work_fuel_g_per_j`): for the optimal-line model
  (:class:`~simulator_bridge.plant.fuel.
  OptimalLineFuelModel`) ``c_KE = 1e3 / (eta_m LHV) / eta_t`` (its marginal fuel per engine joule
  divided by the transmission efficiency), i.e. 1e3 / (0.36 x 43.4e6 J/kg) / 0.90
  = 7.11e-5 g/J for the bundled car. The same price holds for a charge and a credit: on the
  optimal line every extra joule costs the marginal rate, so a joule less in the tank is
  a joule fewer at that rate.
* **No dropped vehicles.** A counted vehicle still in the network at the end of the run (or still
  waiting at its entry) is counted with its delay and fuel so far plus the rest of its route
  driven at the free speed (the delay reference speed, the road's speed limit): reaching it at
  once (its kinetic energy at ``c_KE`` if slower) and cruising the remaining distance
  (:func:`free_speed_completion`). No vehicle really does better, so it is a lower bound; such
  vehicles are flagged (``unfinished``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from agent.arrays import FloatArray, IntArray
from simulator_bridge.plant.fuel import (
    FuelModel,
    OptimalLineFuelModel,
    VehicleBodyParams,
    engine_power_w,
)

#: Engine powers [W] between which the marginal fuel price of a model other than the optimal line
#: is read (a secant of its fuel-rate line; part load of a small car).
SECANT_POWERS_W = (10_000.0, 20_000.0)

__all__ = [
    "SECANT_POWERS_W",
    "VehicleOutcomes",
    "free_speed_completion",
    "kinetic_energy_j",
    "neutral_fuel_g",
    "remaining_route_m",
    "vehicle_outcomes",
    "wheel_work_fuel_g_per_j",
]


def wheel_work_fuel_g_per_j(model: FuelModel, body: VehicleBodyParams) -> float:
    """Fuel [g] the model burns for one more joule at the wheels (module docstring).

    :class:`~simulator_bridge.plant.fuel.OptimalLineFuelModel`: its ``marginal_fuel_gpj``
    (exact, the
    line is affine); any other model: the secant of its fuel rate between
    :data:`SECANT_POWERS_W` of engine power. Divided by ``body.transmission_efficiency``."""
    if isinstance(model, OptimalLineFuelModel):
        per_engine_j = model.marginal_fuel_gpj
    else:
        p0, p1 = SECANT_POWERS_W
        f = np.asarray(model.fuel_rate_gps(np.array([p0, p1])), dtype=np.float64)
        per_engine_j = float(f[1] - f[0]) / (p1 - p0)
    return per_engine_j / body.transmission_efficiency


def kinetic_energy_j(speed_mps: FloatArray, body: VehicleBodyParams) -> FloatArray:
    """Kinetic energy ``0.5 k_m m v^2`` [J] (``k_m`` the rotational mass factor, as in the
    tractive force of :mod:`simulator_bridge.plant.fuel`)."""
    v = np.asarray(speed_mps, dtype=np.float64)
    return 0.5 * body.rotational_mass_factor * body.mass_kg * v * v


def neutral_fuel_g(
    fuel_raw_g: FloatArray,
    entry_speed_mps: FloatArray,
    exit_speed_mps: FloatArray,
    body: VehicleBodyParams,
    model: FuelModel,
) -> FloatArray:
    """``fuel_raw + c_KE (E(v_entry) - E(v_exit))`` [g] per vehicle (module docstring)."""
    c = wheel_work_fuel_g_per_j(model, body)
    return np.asarray(fuel_raw_g, dtype=np.float64) + c * (
        kinetic_energy_j(entry_speed_mps, body) - kinetic_energy_j(exit_speed_mps, body)
    )


def remaining_route_m(
    routes: IntArray,
    route_moves: IntArray,
    hop: IntArray,
    s_m: FloatArray,
    length_m: FloatArray,
    move_length_m: FloatArray,
) -> FloatArray:
    """Distance [m] left on each vehicle's route: ``-s_m`` to its segment's end (``s_m`` the
    signed position from that stop line, <= 0) plus every later hop (its box and segment)."""
    routes = np.asarray(routes)
    moves = np.asarray(route_moves)
    seg_len = np.where(routes >= 0, length_m[np.maximum(routes, 0)], 0.0)
    mv_len = np.where(moves >= 0, move_length_m[np.maximum(moves, 0)], 0.0)
    hop_len = seg_len + mv_len
    later = np.arange(routes.shape[1])[None, :] > np.asarray(hop)[:, None]
    return np.maximum(-np.asarray(s_m, dtype=np.float64), 0.0) + (hop_len * later).sum(axis=1)


def free_speed_completion(
    remaining_m: FloatArray,
    speed_mps: FloatArray,
    free_speed_mps: float,
    body: VehicleBodyParams,
    model: FuelModel,
) -> tuple[FloatArray, FloatArray]:
    """Time [s] and fuel [g] of driving ``remaining_m`` at ``free_speed_mps`` from ``speed_mps``:
    the kinetic energy up to the free speed at once (if slower; no credit if faster) and the
    cruise at it (drag and rolling at the model's rate). A lower bound on any real completion."""
    rem = np.maximum(np.asarray(remaining_m, dtype=np.float64), 0.0)
    v = np.asarray(speed_mps, dtype=np.float64)
    t = rem / free_speed_mps
    p_cruise = engine_power_w(np.array([free_speed_mps]), np.zeros(1), body)
    rate = float(np.asarray(model.fuel_rate_gps(p_cruise))[0])
    e_up = np.maximum(kinetic_energy_j(np.full_like(v, free_speed_mps), body)
                      - kinetic_energy_j(v, body), 0.0)
    fuel = rate * t + wheel_work_fuel_g_per_j(model, body) * e_up * (rem > 0)
    return t, fuel


@dataclass(frozen=True)
class VehicleOutcomes:
    """Per-vehicle figures of one run, every vehicle of the demand (arrays of length V)."""

    counted: NDArray[np.bool_]  # in the counting window (all of them enter the means)
    unfinished: NDArray[np.bool_]  # had not left at the end: completed at free speed
    travel_time_s: FloatArray  # exit (or completed exit) minus arrival [s]
    delay_s_per_km: FloatArray  # against the free speed [s/km]
    fuel_g_raw: FloatArray  # burnt (plus the completion of an unfinished vehicle) [g]
    fuel_g: FloatArray  # energy-neutral fuel [g]
    entry_speed_mps: FloatArray
    exit_speed_mps: FloatArray  # last observed speed; the free speed for an unfinished one
    completion: str  # how unfinished vehicles were completed


def vehicle_outcomes(
    *,
    counted: NDArray[np.bool_],
    arrival_s: FloatArray,
    exit_s: FloatArray,
    t_end_s: float,
    route_length_m: FloatArray,
    free_speed_mps: float,
    fuel_g: FloatArray,
    entry_speed_mps: FloatArray | None,
    exit_speed_mps: FloatArray | None,
    remaining_m: FloatArray | None,
    speed_now_mps: FloatArray | None,
    body: VehicleBodyParams,
    model: FuelModel,
    entry_free_s: FloatArray | None = None,
    boundary_entry_speed_mps: FloatArray | None = None,
) -> VehicleOutcomes:
    """The outcomes of a run (module docstring). ``entry_speed_mps``/``exit_speed_mps``: first
    and last observed speed per vehicle (NaN: never observed; None: not tracked, no correction);
    ``remaining_m``/``speed_now_mps``: route left and speed at ``t_end_s`` (None: the plant
    does not tell, an unfinished vehicle is then counted with its time so far only; a vehicle
    never admitted has its whole route left from standstill). With an entry link:
    ``entry_free_s``, the free travel time on the link (outside the measured section), is taken
    off the travel time, and ``boundary_entry_speed_mps``, the speed at which each vehicle
    appeared at the link's upstream end, is its entry speed on the energy-neutral boundary
    (the link's fuel beyond cruising is already in ``fuel_g``)."""
    exit_s = np.asarray(exit_s, dtype=np.float64)
    unfinished = ~np.isfinite(exit_s)
    n = exit_s.size
    fuel_raw = np.asarray(fuel_g, dtype=np.float64).copy()
    arrival = np.asarray(arrival_s, dtype=np.float64)
    t_exit = np.where(unfinished, np.maximum(t_end_s, arrival), exit_s)
    v_in = (np.full(n, np.nan) if entry_speed_mps is None
            else np.asarray(entry_speed_mps, dtype=np.float64))
    v_out = (np.full(n, np.nan) if exit_speed_mps is None
             else np.asarray(exit_speed_mps, dtype=np.float64).copy())
    completion = "none unfinished"
    if unfinished.any():
        if remaining_m is not None and speed_now_mps is not None:
            v_in = _complete_at_free_speed(
                np.flatnonzero(unfinished), route_length_m, remaining_m, speed_now_mps,
                free_speed_mps, body, model, t_exit, fuel_raw, v_in, v_out,
                entry_speed_mps is not None,
            )
            completion = ("time and fuel so far plus the rest of the route at the free speed "
                          "(a lower bound)")
        else:
            completion = "time and fuel so far only (the plant gives no route position)"
    travel = t_exit - arrival
    if entry_free_s is not None:
        travel = travel - np.asarray(entry_free_s, dtype=np.float64)
    if boundary_entry_speed_mps is not None:
        v_in = np.asarray(boundary_entry_speed_mps, dtype=np.float64).copy()
    km = np.asarray(route_length_m, dtype=np.float64) / 1000.0
    delay = (travel - np.asarray(route_length_m) / free_speed_mps) / km
    if entry_speed_mps is None or exit_speed_mps is None:
        fuel_neutral = fuel_raw.copy()
    else:
        ok = np.isfinite(v_in) & np.isfinite(v_out)
        fuel_neutral = np.where(
            ok, neutral_fuel_g(fuel_raw, np.nan_to_num(v_in), np.nan_to_num(v_out), body, model),
            fuel_raw,
        )
    return VehicleOutcomes(
        counted=np.asarray(counted, dtype=bool),
        unfinished=unfinished,
        travel_time_s=travel,
        delay_s_per_km=delay,
        fuel_g_raw=fuel_raw,
        fuel_g=fuel_neutral,
        entry_speed_mps=v_in,
        exit_speed_mps=v_out,
        completion=completion,
    )


def _complete_at_free_speed(
    u: IntArray, route_length_m: FloatArray, remaining_m: FloatArray, speed_now_mps: FloatArray,
    free_speed_mps: float, body: VehicleBodyParams, model: FuelModel, t_exit: FloatArray,
    fuel_raw: FloatArray, v_in: FloatArray, v_out: FloatArray, entry_tracked: bool,
) -> FloatArray:
    """Complete the unfinished vehicles ``u`` at the free speed in place (exit time, raw fuel,
    exit speed); one never admitted drives its whole route from standstill. Returns the entry
    speeds (a never-admitted vehicle's is 0 where entry speeds are tracked)."""
    never = ~np.isfinite(v_in[u])
    rem = np.where(never, route_length_m[u], np.asarray(remaining_m)[u])
    v_now = np.where(never, 0.0, np.nan_to_num(np.asarray(speed_now_mps)[u]))
    dt_rest, fuel_rest = free_speed_completion(rem, v_now, free_speed_mps, body, model)
    t_exit[u] += dt_rest
    fuel_raw[u] += fuel_rest
    v_out[u] = free_speed_mps
    if entry_tracked:
        v_in = v_in.copy()
        v_in[u[never]] = 0.0
    return v_in
