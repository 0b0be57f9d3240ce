"""Longitudinal power demand, fuel consumption and energy losses of a small gasoline car.

This is the evaluation model of the paper's Section "Fuel Consumption and Delay Time Results":
the wheel power needed to follow a speed/acceleration trajectory is computed from the
longitudinal dynamics on a level road,

    F_trac = k_m m a + 0.5 rho C_d A v^2 + C_r m g [v > 0]          [N]
    P_wheel = F_trac v                                              [W]
    P_engine = P_wheel / eta_t   if P_wheel > 0,  else 0            [W]

(``k_m`` is the rotational mass factor, 1 in the paper's model), and the fuel rate is the
minimum fuel rate the engine needs for that power, i.e. a point on the optimal
fuel-rate-versus-power line (paper, Fig. optimalFuel). A negative wheel power is dissipated by
the friction brakes; the engine then idles (no fuel cut-off is modelled).

The fuel model is pluggable (:class:`FuelModel`): the default :class:`OptimalLineFuelModel`
is a Willans-type affine line, :class:`TabulatedFuelModel` interpolates any measured
(power, fuel rate) line.

Energy losses follow the paper's energy balance (Fig. EnergyExp): over a trajectory, the work
of the negative part of the required tractive force (braking), of aerodynamic drag and of
rolling resistance [J].

Integration convention: arrays of samples taken every ``dt_s`` seconds; each sample's power or
rate is held over its step (rectangle rule), so ``sum(P(v_k, a_k)) * dt_s``. A NaN speed marks
a vehicle that is not in the network at that sample and contributes nothing. All functions
are vectorised: speed and acceleration arrays of any matching shape, typically ``(N,)`` for
one simulator step or ``(N, T)`` (vehicles x time) for whole trajectories.
"""

from __future__ import annotations

from typing import NamedTuple, Protocol, runtime_checkable

import numpy as np
from numpy.typing import ArrayLike, NDArray
from pydantic import BaseModel, ConfigDict, Field, model_validator

from agent.arrays import FloatArray


# --------------------------------------------------------------------------------------------
# Vehicle body
# --------------------------------------------------------------------------------------------
class VehicleBodyParams(BaseModel):
    """Road-load parameters of one vehicle (level road, no wind)."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    mass_kg: float = Field(gt=0.0, description="Vehicle mass including driver [kg].")
    drag_coefficient: float = Field(gt=0.0, description="Aerodynamic drag coefficient C_d [-].")
    frontal_area_m2: float = Field(gt=0.0, description="Frontal area A [m^2].")
    rolling_resistance_coefficient: float = Field(
        ge=0.0, description="Rolling resistance coefficient C_r [-]."
    )
    air_density_kgpm3: float = Field(gt=0.0, description="Air density rho [kg/m^3].")
    gravity_mps2: float = Field(gt=0.0, description="Gravitational acceleration g [m/s^2].")
    rotational_mass_factor: float = Field(
        default=1.0,
        ge=1.0,
        description="Equivalent-mass factor k_m for rotating parts [-]; 1 = paper's model.",
    )
    transmission_efficiency: float = Field(
        gt=0.0, le=1.0, description="Wheel power / engine power when driving, eta_t [-]."
    )


SMALL_HATCHBACK_1L2 = VehicleBodyParams(
    mass_kg=1100.0,
    drag_coefficient=0.32,
    frontal_area_m2=2.1,
    rolling_resistance_coefficient=0.010,
    air_density_kgpm3=1.225,
    gravity_mps2=9.80665,
    rotational_mass_factor=1.0,
    transmission_efficiency=0.90,
)
"""B-segment hatchback with a 1.2 l gasoline engine (the paper gives no vehicle data).

- ``mass_kg = 1100``: assumption. EU "mass in running order" (which includes a 75 kg driver
  and 90 % fuel, Regulation (EU) No 1230/2012) of 1.2 l B-segment hatchbacks is roughly
  1,050-1,150 kg in manufacturers' data sheets; 1,100 kg is a round mid value.
- ``drag_coefficient = 0.32``: assumption, typical of manufacturer-quoted C_d of 2010s
  B-segment hatchbacks (about 0.30-0.34).
- ``frontal_area_m2 = 2.1``: assumption, the rule of thumb A ~ 0.85 x width x height for cars
  applied to 1.68 m x 1.46 m.
- ``rolling_resistance_coefficient = 0.010``: low-speed value of the passenger-car tyre
  relation f_r = 0.01 (1 + V / 160 km/h) on hard roads, J.Y. Wong, *Theory of Ground
  Vehicles* (Wiley), chapter 1; urban speeds make the speed term negligible.
- ``air_density_kgpm3 = 1.225``: ISO 2533 standard atmosphere at sea level, 15 degC.
- ``gravity_mps2 = 9.80665``: standard gravity (3rd CGPM, 1901).
- ``rotational_mass_factor = 1.0``: the paper's model F = m a + ...; real cars are about
  1.03-1.10 in the higher gears (Wong, chapter 3), set it to include rotating inertia.
- ``transmission_efficiency = 0.90``: assumption (the paper assumes "an efficiency ratio"
  without a value); manual gearbox plus final drive, part load.
"""


def _as_float(x: ArrayLike) -> FloatArray:
    return np.asarray(x, dtype=np.float64)


def drag_force_n(speed_mps: ArrayLike, params: VehicleBodyParams) -> FloatArray:
    """Aerodynamic drag ``0.5 rho C_d A v^2`` [N] for speeds ``speed_mps`` [m/s] (v >= 0)."""
    v = _as_float(speed_mps)
    return 0.5 * params.air_density_kgpm3 * params.drag_coefficient * params.frontal_area_m2 * v**2


def rolling_force_n(speed_mps: ArrayLike, params: VehicleBodyParams) -> FloatArray:
    """Return rolling resistance ``C_r m g`` [N] while moving (``v > 0`` [m/s]), zero at rest."""
    v = _as_float(speed_mps)
    force = params.rolling_resistance_coefficient * params.mass_kg * params.gravity_mps2
    return np.where(v > 0.0, force, 0.0)


def tractive_force_n(
    speed_mps: ArrayLike, accel_mps2: ArrayLike, params: VehicleBodyParams
) -> FloatArray:
    """Return the required tractive force at the wheels [N], level road.

    ``F = k_m m a + 0.5 rho C_d A v^2 + C_r m g [v > 0]`` for speed [m/s] and acceleration
    [m/s^2]; negative when the vehicle must brake.
    """
    a = _as_float(accel_mps2)
    inertial = params.rotational_mass_factor * params.mass_kg * a
    return inertial + drag_force_n(speed_mps, params) + rolling_force_n(speed_mps, params)


def wheel_power_w(
    speed_mps: ArrayLike, accel_mps2: ArrayLike, params: VehicleBodyParams
) -> FloatArray:
    """Wheel power ``F v`` [W] (negative while braking) for speed [m/s], accel [m/s^2]."""
    return tractive_force_n(speed_mps, accel_mps2, params) * _as_float(speed_mps)


def engine_power_w(
    speed_mps: ArrayLike, accel_mps2: ArrayLike, params: VehicleBodyParams
) -> FloatArray:
    """Engine power [W]: ``P_wheel / eta_t`` when positive, else 0 (friction brakes)."""
    p = wheel_power_w(speed_mps, accel_mps2, params)
    return np.where(p > 0.0, p / params.transmission_efficiency, 0.0)


# --------------------------------------------------------------------------------------------
# Fuel models
# --------------------------------------------------------------------------------------------
@runtime_checkable
class FuelModel(Protocol):
    """Anything that maps engine power [W] to a fuel mass flow [g/s], elementwise."""

    def fuel_rate_gps(self, engine_power_w: FloatArray) -> FloatArray:
        """Fuel rate [g/s] for engine power ``engine_power_w`` [W] (same shape)."""
        ...


GASOLINE_LHV_JPKG = 43.4e6
"""Lower heating value of gasoline [J/kg].

Argonne National Laboratory GREET fuel specifications for conventional (E0) gasoline:
116,090 Btu/gal at 2,819 g/gal, i.e. 43.4 MJ/kg (the same 116,090 Btu/gal is the upper end
of the LHV range quoted by the US DOE Alternative Fuels Data Center, "Gasoline and Diesel
Gallon Equivalency Methodology", citing GREET).
"""


class OptimalLineFuelModel(BaseModel):
    """Willans-type optimal fuel line: idle flow, then affine in engine power.

    ``mdot_f = idle_fuel_rate_gps``                                     for ``P <= 0``,
    ``mdot_f = idle_fuel_rate_gps + 1e3 P / (marginal_efficiency LHV)``  for ``P > 0``,

    with ``P`` [W], ``LHV`` [J/kg] and ``mdot_f`` [g/s]. The slope is the marginal
    (Willans) efficiency of the best operating points; the offset is the fuel needed to
    overcome friction and pumping losses at idle. This assumes (as the paper does) that the
    transmission lets the engine run at the most efficient torque/speed for each power.
    """

    model_config = ConfigDict(frozen=True, extra="forbid")

    idle_fuel_rate_gps: float = Field(ge=0.0, description="Fuel rate at zero power [g/s].")
    marginal_efficiency: float = Field(
        gt=0.0, le=1.0, description="d(power)/d(fuel power) on the optimal line [-]."
    )
    lower_heating_value_jpkg: float = Field(gt=0.0, description="Fuel LHV [J/kg].")

    @property
    def marginal_fuel_gpj(self) -> float:
        """Extra fuel per unit of engine energy on the line [g/J]."""
        return 1e3 / (self.marginal_efficiency * self.lower_heating_value_jpkg)

    def fuel_rate_gps(self, engine_power_w: FloatArray) -> FloatArray:
        """Fuel rate [g/s] for engine power [W]; idle rate for ``P <= 0``."""
        p = np.maximum(_as_float(engine_power_w), 0.0)
        return self.idle_fuel_rate_gps + self.marginal_fuel_gpj * p


SMALL_CAR_1L2_GASOLINE_LINE = OptimalLineFuelModel(
    # 0.16 gal/h * (1.2 l / 2.0 l) * 3.7854 l/gal * 0.745 kg/l / 3.6 (kg/h -> g/s)
    idle_fuel_rate_gps=0.0752,
    marginal_efficiency=0.36,
    lower_heating_value_jpkg=GASOLINE_LHV_JPKG,
)
"""Optimal fuel line for a ~1.2 l port-injected gasoline engine (paper's map is not public).

- ``idle_fuel_rate_gps = 0.0752``: US DOE Vehicle Technologies Office, Fact #861
  (23 Feb 2015), from Argonne National Laboratory's idling worksheet: a gasoline compact
  sedan with a 2.0 l engine burns 0.16 gal/h at idle with no accessory load. Scaled to 1.2 l
  in proportion to displacement (assumption: idle fuel covers friction and pumping work,
  which scale with swept volume) and converted with a density of 0.745 kg/l (mid value of
  the EN 228 range): 0.096 gal/h = 0.36 l/h = 0.0752 g/s.
- ``marginal_efficiency = 0.36``: assumption. The best brake efficiency of naturally
  aspirated small gasoline engines is about 0.33-0.37 (e.g. J.B. Heywood, *Internal
  Combustion Engine Fundamentals*, McGraw-Hill); with the idle offset above this slope
  gives an average (brake) efficiency of 0.34 at 20 kW and 0.35 at 50 kW.
- ``lower_heating_value_jpkg = 43.4e6``: :data:`GASOLINE_LHV_JPKG` (GREET).
"""


class TabulatedFuelModel(BaseModel):
    """Fuel rate interpolated linearly in a tabulated (engine power, fuel rate) line.

    Below the first power point the first rate is used (idle, including all negative power);
    between points the line is interpolated linearly; above the last point it is extrapolated
    with the slope of the last segment, so an over-demand is never free.
    """

    model_config = ConfigDict(frozen=True, extra="forbid")

    power_points_w: tuple[float, ...] = Field(
        min_length=2, description="Strictly increasing engine powers [W]."
    )
    fuel_rate_points_gps: tuple[float, ...] = Field(
        min_length=2, description="Fuel rates at those powers [g/s], >= 0."
    )

    @model_validator(mode="after")
    def _check_table(self) -> TabulatedFuelModel:
        p = np.asarray(self.power_points_w)
        f = np.asarray(self.fuel_rate_points_gps)
        if p.shape != f.shape:
            raise ValueError("power_points_w and fuel_rate_points_gps differ in length")
        if not (np.all(np.isfinite(p)) and np.all(np.isfinite(f))):
            raise ValueError("table entries must be finite")
        if np.any(np.diff(p) <= 0.0):
            raise ValueError("power_points_w must be strictly increasing")
        if np.any(f < 0.0):
            raise ValueError("fuel rates must be non-negative")
        return self

    @classmethod
    def from_model(cls, model: FuelModel, power_points_w: ArrayLike) -> TabulatedFuelModel:
        """Tabulate another fuel model at ``power_points_w`` [W]."""
        p = _as_float(power_points_w)
        f = model.fuel_rate_gps(p)
        return cls(
            power_points_w=tuple(float(x) for x in p),
            fuel_rate_points_gps=tuple(float(x) for x in f),
        )

    def fuel_rate_gps(self, engine_power_w: FloatArray) -> FloatArray:
        """Fuel rate [g/s] for engine power [W] (see class docstring for the ends)."""
        p_tab = np.asarray(self.power_points_w, dtype=np.float64)
        f_tab = np.asarray(self.fuel_rate_points_gps, dtype=np.float64)
        p = _as_float(engine_power_w)
        rate = np.interp(p, p_tab, f_tab)
        slope = (f_tab[-1] - f_tab[-2]) / (p_tab[-1] - p_tab[-2])
        above = p > p_tab[-1]
        return np.where(above, f_tab[-1] + slope * (p - p_tab[-1]), rate)


# --------------------------------------------------------------------------------------------
# Per-step accumulation and trajectory integration
# --------------------------------------------------------------------------------------------
class StepFuelAndLosses(NamedTuple):
    """Fuel and energy losses of one step, per vehicle (arrays shaped like the speed)."""

    fuel_g: FloatArray  # fuel burnt over the step [g]
    brake_j: FloatArray  # work of the negative part of the tractive force [J], >= 0
    drag_j: FloatArray  # aerodynamic drag work [J], >= 0
    rolling_j: FloatArray  # rolling resistance work [J], >= 0


class EnergyLosses(NamedTuple):
    """Energy dissipated over whole trajectories [J], summed over the time axis."""

    brake_j: FloatArray
    drag_j: FloatArray
    rolling_j: FloatArray


class _StepLoads(NamedTuple):
    present: NDArray[np.bool_]
    speed_mps: FloatArray
    force_n: FloatArray
    drag_n: FloatArray
    rolling_n: FloatArray


def _step_loads(
    speed_mps: ArrayLike, accel_mps2: ArrayLike, params: VehicleBodyParams
) -> _StepLoads:
    v_raw = _as_float(speed_mps)
    present = np.isfinite(v_raw)
    v = np.where(present, np.maximum(v_raw, 0.0), 0.0)
    a = np.where(present, _as_float(accel_mps2), 0.0)
    drag = drag_force_n(v, params)
    rolling = rolling_force_n(v, params)
    force = params.rotational_mass_factor * params.mass_kg * a + drag + rolling
    return _StepLoads(present, v, force, drag, rolling)


def step_fuel_and_losses(
    speed_mps: ArrayLike,
    accel_mps2: ArrayLike,
    dt_s: float | ArrayLike,
    params: VehicleBodyParams,
    model: FuelModel,
) -> StepFuelAndLosses:
    """Fuel [g] and brake/drag/rolling losses [J] of one step of length ``dt_s`` [s].

    ``speed_mps`` [m/s] and ``accel_mps2`` [m/s^2] are the samples at the start of the step
    (shape ``(N,)`` for a simulator step, any shape works); the power is held over the step.
    The distance over the step is ``v dt``, so e.g. ``brake_j = max(-F_trac, 0) v dt``.
    A NaN speed (vehicle absent) gives zeros; NaN accelerations of absent vehicles are ignored.
    """
    loads = _step_loads(speed_mps, accel_mps2, params)
    dt = _as_float(dt_s)
    p_wheel = loads.force_n * loads.speed_mps
    p_engine = np.where(p_wheel > 0.0, p_wheel / params.transmission_efficiency, 0.0)
    fuel = np.where(loads.present, model.fuel_rate_gps(p_engine) * dt, 0.0)
    dist = loads.speed_mps * dt
    return StepFuelAndLosses(
        fuel_g=fuel,
        brake_j=np.maximum(-loads.force_n, 0.0) * dist,
        drag_j=loads.drag_n * dist,
        rolling_j=loads.rolling_n * dist,
    )


def integrate_fuel_g(
    speed_mps: ArrayLike,
    accel_mps2: ArrayLike,
    dt_s: float,
    params: VehicleBodyParams,
    model: FuelModel,
) -> FloatArray:
    """Fuel [g] burnt along trajectories sampled every ``dt_s`` [s].

    ``speed_mps`` [m/s] and ``accel_mps2`` [m/s^2] have shape ``(..., T)`` (e.g. vehicles x
    time); the result sums over the last (time) axis, shape ``(...)``. NaN speeds (vehicle
    not in the network) contribute nothing.
    """
    step = step_fuel_and_losses(speed_mps, accel_mps2, dt_s, params, model)
    return np.sum(step.fuel_g, axis=-1)


def energy_losses_j(
    speed_mps: ArrayLike,
    accel_mps2: ArrayLike,
    dt_s: float,
    params: VehicleBodyParams,
) -> EnergyLosses:
    """Braking, drag and rolling energies [J] along trajectories sampled every ``dt_s`` [s].

    Shapes as in :func:`integrate_fuel_g`; sums over the last axis. Braking is the work of the
    negative part of the required tractive force, ``sum(max(-F_trac, 0) v dt)``.
    """
    loads = _step_loads(speed_mps, accel_mps2, params)
    dist = loads.speed_mps * _as_float(dt_s)
    return EnergyLosses(
        brake_j=np.sum(np.maximum(-loads.force_n, 0.0) * dist, axis=-1),
        drag_j=np.sum(loads.drag_n * dist, axis=-1),
        rolling_j=np.sum(loads.rolling_n * dist, axis=-1),
    )


def accumulate_per_vehicle(
    values: ArrayLike, vehicle_index: ArrayLike, n_vehicles: int
) -> FloatArray:
    """Sum flat per-sample ``values`` into ``n_vehicles`` bins by ``vehicle_index``.

    For simulators that log flat (vehicle, step) records: e.g.
    ``accumulate_per_vehicle(step.fuel_g, ids, n)`` gives fuel per vehicle [g]. Indices
    must be integers in ``[0, n_vehicles)``; NaN values count as zero.
    """
    vals = _as_float(values).ravel()
    idx = np.asarray(vehicle_index).ravel()
    if vals.shape != idx.shape:
        raise ValueError("values and vehicle_index must have the same number of elements")
    if not np.issubdtype(idx.dtype, np.integer):
        raise TypeError("vehicle_index must be an integer array")
    return np.bincount(idx, weights=np.nan_to_num(vals, nan=0.0), minlength=n_vehicles).astype(
        np.float64
    )


__all__ = [
    "GASOLINE_LHV_JPKG",
    "SMALL_CAR_1L2_GASOLINE_LINE",
    "SMALL_HATCHBACK_1L2",
    "EnergyLosses",
    "FuelModel",
    "OptimalLineFuelModel",
    "StepFuelAndLosses",
    "TabulatedFuelModel",
    "VehicleBodyParams",
    "accumulate_per_vehicle",
    "drag_force_n",
    "energy_losses_j",
    "engine_power_w",
    "integrate_fuel_g",
    "rolling_force_n",
    "step_fuel_and_losses",
    "tractive_force_n",
    "wheel_power_w",
]
