"""Tests of simulator_bridge.plant.fuel against closed-form energy balances."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from numpy.typing import NDArray
from pydantic import ValidationError

from simulator_bridge.plant.fuel import (
    GASOLINE_LHV_JPKG,
    SMALL_CAR_1L2_GASOLINE_LINE,
    SMALL_HATCHBACK_1L2,
    FuelModel,
    OptimalLineFuelModel,
    TabulatedFuelModel,
    VehicleBodyParams,
    accumulate_per_vehicle,
    drag_force_n,
    energy_losses_j,
    engine_power_w,
    integrate_fuel_g,
    rolling_force_n,
    step_fuel_and_losses,
    tractive_force_n,
)

RTOL = 1e-9  # pure arithmetic identities
RTOL_QUADRATURE = 1e-3  # rectangle rule at dt = 1 ms against exact integrals

P = SMALL_HATCHBACK_1L2
LINE = SMALL_CAR_1L2_GASOLINE_LINE


def _drag_const() -> float:
    return 0.5 * P.air_density_kgpm3 * P.drag_coefficient * P.frontal_area_m2


def _rolling_force() -> float:
    return P.rolling_resistance_coefficient * P.mass_kg * P.gravity_mps2


def test_forces_closed_form() -> None:
    v = np.array([0.0, 10.0, 20.0])
    np.testing.assert_allclose(drag_force_n(v, P), _drag_const() * v**2, rtol=RTOL)
    np.testing.assert_allclose(rolling_force_n(v, P), [0.0, _rolling_force(), _rolling_force()])
    a = np.array([1.0, -1.0, 0.5])
    expected = P.mass_kg * a + _drag_const() * v**2 + np.where(v > 0, _rolling_force(), 0.0)
    np.testing.assert_allclose(tractive_force_n(v, a, P), expected, rtol=RTOL)


def test_engine_power_positive_divided_by_efficiency_negative_clipped() -> None:
    v = np.array([10.0, 10.0, 0.0])
    a = np.array([1.0, -3.0, 2.0])
    p_wheel = tractive_force_n(v, a, P) * v
    assert p_wheel[0] > 0 > p_wheel[1]
    np.testing.assert_allclose(
        engine_power_w(v, a, P), [p_wheel[0] / P.transmission_efficiency, 0.0, 0.0], rtol=RTOL
    )


def test_optimal_line_closed_form() -> None:
    p = np.array([-5e3, 0.0, 10e3, 40e3])
    slope_gpj = 1e3 / (LINE.marginal_efficiency * GASOLINE_LHV_JPKG)
    expected = LINE.idle_fuel_rate_gps + slope_gpj * np.maximum(p, 0.0)
    np.testing.assert_allclose(LINE.fuel_rate_gps(p), expected, rtol=RTOL)
    # Sanity of the preset: 0.075 g/s idle, about 3.3 g/s at 50 kW (brake efficiency ~0.35).
    assert LINE.idle_fuel_rate_gps == pytest.approx(0.0752, abs=1e-4)
    eff_50kw = 50e3 / (LINE.fuel_rate_gps(np.array(50e3)) * 1e-3 * GASOLINE_LHV_JPKG)
    assert 0.33 < float(eff_50kw) < 0.36


def test_constant_speed_cruise_fuel_is_rate_times_time() -> None:
    v0, dt, duration = 13.9, 0.1, 100.0
    n = round(duration / dt)
    speed = np.full(n, v0)
    accel = np.zeros(n)
    power_engine = (_drag_const() * v0**2 + _rolling_force()) * v0 / P.transmission_efficiency
    rate = LINE.idle_fuel_rate_gps + power_engine * 1e3 / (
        LINE.marginal_efficiency * LINE.lower_heating_value_jpkg
    )
    fuel = integrate_fuel_g(speed, accel, dt, P, LINE)
    assert float(fuel) == pytest.approx(rate * duration, rel=RTOL)

    losses = energy_losses_j(speed, accel, dt, P)
    distance = v0 * duration
    assert float(losses.brake_j) == 0.0
    assert float(losses.drag_j) == pytest.approx(_drag_const() * v0**2 * distance, rel=RTOL)
    assert float(losses.rolling_j) == pytest.approx(_rolling_force() * distance, rel=RTOL)


def test_stopping_brake_energy_is_kinetic_minus_drag_and_rolling() -> None:
    v0, decel, dt = 15.0, 2.0, 1e-3
    stop_time = v0 / decel
    t = np.arange(0.0, stop_time, dt)
    speed = v0 - decel * t
    accel = np.full_like(t, -decel)
    # Tractive force is negative throughout, so all of it is braking.
    assert np.all(tractive_force_n(speed, accel, P) < 0)

    losses = energy_losses_j(speed, accel, dt, P)
    kinetic = 0.5 * P.mass_kg * v0**2
    drag_exact = _drag_const() * v0**4 / (4.0 * decel)  # int c (v0 - b t)^3 dt
    rolling_exact = _rolling_force() * v0**2 / (2.0 * decel)  # force x stopping distance
    assert float(losses.drag_j) == pytest.approx(drag_exact, rel=RTOL_QUADRATURE)
    assert float(losses.rolling_j) == pytest.approx(rolling_exact, rel=RTOL_QUADRATURE)
    assert float(losses.brake_j) == pytest.approx(
        kinetic - drag_exact - rolling_exact, rel=RTOL_QUADRATURE
    )
    # Discrete identity: brake + drag + rolling = sum(m b v dt) exactly.
    total = float(losses.brake_j + losses.drag_j + losses.rolling_j)
    assert total == pytest.approx(float(np.sum(P.mass_kg * decel * speed * dt)), rel=RTOL)
    # No traction while braking: only idle fuel.
    fuel = integrate_fuel_g(speed, accel, dt, P, LINE)
    assert float(fuel) == pytest.approx(LINE.idle_fuel_rate_gps * t.size * dt, rel=RTOL)


def test_idle_when_stopped() -> None:
    speed = np.zeros(300)
    accel = np.zeros(300)
    dt = 0.1
    assert float(integrate_fuel_g(speed, accel, dt, P, LINE)) == pytest.approx(
        LINE.idle_fuel_rate_gps * 30.0, rel=RTOL
    )
    losses = energy_losses_j(speed, accel, dt, P)
    assert float(losses.brake_j) == float(losses.drag_j) == float(losses.rolling_j) == 0.0


class _ConstantRate:
    """A plug-in fuel model that is not a pydantic model: 1 g/s + 1 g/s per kW."""

    def fuel_rate_gps(self, engine_power_w: NDArray[np.float64]) -> NDArray[np.float64]:
        return 1.0 + np.maximum(engine_power_w, 0.0) * 1e-3


def test_plug_in_model_is_used() -> None:
    model = _ConstantRate()
    assert isinstance(model, FuelModel)
    speed = np.array([0.0, 10.0])
    accel = np.array([0.0, 0.5])
    step = step_fuel_and_losses(speed, accel, 0.5, P, model)
    expected = 0.5 * (1.0 + engine_power_w(speed, accel, P) * 1e-3)
    np.testing.assert_allclose(step.fuel_g, expected, rtol=RTOL)


def test_tabulated_model_interpolates_and_extrapolates() -> None:
    table = TabulatedFuelModel.from_model(LINE, [0.0, 10e3, 20e3, 40e3])
    assert isinstance(table, FuelModel)
    p = np.array([-1e3, 0.0, 5e3, 15e3, 40e3, 60e3])
    # The optimal line is affine above zero, so its table reproduces it everywhere.
    np.testing.assert_allclose(table.fuel_rate_gps(p), LINE.fuel_rate_gps(p), rtol=1e-12)

    kinked = TabulatedFuelModel(power_points_w=(0.0, 10.0, 20.0), fuel_rate_points_gps=(1, 2, 4))
    np.testing.assert_allclose(
        kinked.fuel_rate_gps(np.array([-5.0, 5.0, 15.0, 30.0])), [1.0, 1.5, 3.0, 6.0]
    )
    step = step_fuel_and_losses(np.array([0.0]), np.array([0.0]), 2.0, P, kinked)
    np.testing.assert_allclose(step.fuel_g, [2.0])


@pytest.mark.parametrize(
    ("powers", "rates"),
    [((0.0,), (1.0,)), ((0.0, 1.0), (1.0,)), ((0.0, 0.0), (1.0, 2.0)), ((0.0, 1.0), (1.0, -1))],
)
def test_tabulated_model_rejects_bad_tables(
    powers: tuple[float, ...], rates: tuple[float, ...]
) -> None:
    with pytest.raises(ValidationError):
        TabulatedFuelModel(power_points_w=powers, fuel_rate_points_gps=rates)


def test_params_frozen_and_strict() -> None:
    with pytest.raises(ValidationError):
        setattr(P, "mass_kg", 1.0)  # noqa: B010
    with pytest.raises(ValidationError):
        VehicleBodyParams.model_validate({**P.model_dump(), "mass_kgs": 1.0})  # misspelt
    with pytest.raises(ValidationError):
        OptimalLineFuelModel(
            idle_fuel_rate_gps=0.1, marginal_efficiency=1.5, lower_heating_value_jpkg=43e6
        )


def test_two_d_arrays_nan_padding_and_flat_accumulation_agree() -> None:
    rng = np.random.default_rng(0)
    n_veh, n_t, dt = 4, 50, 0.2
    speed = rng.uniform(0.0, 15.0, (n_veh, n_t))
    accel = rng.uniform(-3.0, 2.0, (n_veh, n_t))
    speed[1, 30:] = np.nan  # vehicle 1 left the network
    accel[1, 30:] = np.nan
    fuel = integrate_fuel_g(speed, accel, dt, P, LINE)
    losses = energy_losses_j(speed, accel, dt, P)
    assert fuel.shape == (n_veh,)
    assert np.all(np.isfinite(fuel))
    np.testing.assert_allclose(
        fuel[1], integrate_fuel_g(speed[1, :30], accel[1, :30], dt, P, LINE), rtol=RTOL
    )

    # Per-step accumulation over (N,) arrays, as a simulator would do it.
    acc = np.zeros((4, n_veh))
    for k in range(n_t):
        step = step_fuel_and_losses(speed[:, k], accel[:, k], dt, P, LINE)
        acc += np.vstack(step)
    np.testing.assert_allclose(acc[0], fuel, rtol=RTOL)
    np.testing.assert_allclose(acc[1:], np.vstack(losses), rtol=RTOL)

    # Flat (vehicle, step) records summed with bincount.
    ids = np.repeat(np.arange(n_veh), n_t)
    flat = step_fuel_and_losses(speed.ravel(), accel.ravel(), dt, P, LINE)
    np.testing.assert_allclose(accumulate_per_vehicle(flat.fuel_g, ids, n_veh), fuel, rtol=RTOL)
    np.testing.assert_allclose(
        accumulate_per_vehicle(flat.brake_j, ids, n_veh + 2)[:n_veh], losses.brake_j, rtol=RTOL
    )
    with pytest.raises(TypeError):
        accumulate_per_vehicle(flat.fuel_g, ids.astype(float), n_veh)


@settings(max_examples=200, deadline=None)
@given(
    v=st.floats(0.0, 40.0),
    a=st.floats(-8.0, 4.0),
    dt=st.floats(1e-3, 2.0),
)
def test_step_outputs_nonnegative_and_at_least_idle(v: float, a: float, dt: float) -> None:
    step = step_fuel_and_losses(np.array([v]), np.array([a]), dt, P, LINE)
    for arr in step:
        assert arr.shape == (1,)
        assert arr[0] >= 0.0
    assert step.fuel_g[0] >= LINE.idle_fuel_rate_gps * dt * (1 - 1e-12)
