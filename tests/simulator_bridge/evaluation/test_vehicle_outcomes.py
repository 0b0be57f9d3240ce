"""Energy-neutral fuel and unfinished vehicles (simulator_bridge/evaluation/vehicle_outcomes.py)
against
closed forms, and on a short run: every counted vehicle enters the means."""

from __future__ import annotations

import functools

import numpy as np
import pytest

from agent.scenario.model import PAPER_SAFE, Scenario
from simulator_bridge.evaluation.vehicle_outcomes import (
    free_speed_completion,
    kinetic_energy_j,
    neutral_fuel_g,
    remaining_route_m,
    vehicle_outcomes,
    wheel_work_fuel_g_per_j,
)
from simulator_bridge.plant.fuel import (
    GASOLINE_LHV_JPKG,
    SMALL_CAR_1L2_GASOLINE_LINE,
    SMALL_HATCHBACK_1L2,
    TabulatedFuelModel,
    integrate_fuel_g,
)
from simulator_bridge.runs.simulate import RunResult, run, summarize
from simulator_bridge.runs.tune_baseline import delay_vs_speed_limit_s_per_km

BODY, MODEL = SMALL_HATCHBACK_1L2, SMALL_CAR_1L2_GASOLINE_LINE
#: the bundled model's price of a wheel joule by hand: 1e3 g/kg / (eta_m LHV) / eta_t
C_KE = 1e3 / (0.36 * GASOLINE_LHV_JPKG) / 0.90


def test_ke_price_from_the_models_constants() -> None:
    assert wheel_work_fuel_g_per_j(MODEL, BODY) == pytest.approx(C_KE, rel=1e-12)
    assert C_KE == pytest.approx(7.1116e-5, rel=1e-4)
    # a tabulated copy of the line has the same slope (secant of its table)
    tab = TabulatedFuelModel.from_model(MODEL, [0.0, 5e3, 3e4, 6e4])
    assert wheel_work_fuel_g_per_j(tab, BODY) == pytest.approx(C_KE, rel=1e-9)


def test_vehicle_leaving_faster_is_credited_its_kinetic_energy() -> None:
    """Enters at 10 m/s, leaves at 13 m/s: 0.5 x 1100 kg x (169 - 100) m^2/s^2 = 37.95 kJ
    carried out, credited at c_KE; one leaving slower is charged the same way."""
    raw = np.array([20.0, 20.0, 20.0])
    v_in = np.array([10.0, 13.0, 10.0])
    v_out = np.array([13.0, 10.0, 10.0])
    out = neutral_fuel_g(raw, v_in, v_out, BODY, MODEL)
    de = 0.5 * 1100.0 * (13.0**2 - 10.0**2)
    assert de == pytest.approx(37950.0)
    np.testing.assert_allclose(out, [20.0 - C_KE * de, 20.0 + C_KE * de, 20.0], rtol=1e-12)
    assert C_KE * de == pytest.approx(2.699, abs=1e-3)


def test_neutral_fuel_of_a_speed_up_is_its_cruise_fuel() -> None:
    """A vehicle accelerating gently from 8 to 12 m/s burns its cruise fuel plus the kinetic
    energy gained at the engine's marginal rate (the accelerating steps are on the affine part
    of the line), so neutral fuel = raw - c_KE dE equals the fuel of the same trajectory without
    the inertial term, to the rectangle rule's error."""
    dt, a = 0.01, 0.4
    t = np.arange(0.0, 10.0, dt)
    v = 8.0 + a * t
    raw = float(integrate_fuel_g(v, np.full_like(v, a), dt, BODY, MODEL))
    no_inertia = float(integrate_fuel_g(v, np.zeros_like(v), dt, BODY, MODEL))
    neutral = float(neutral_fuel_g(np.array([raw]), np.array([8.0]), np.array([v[-1] + a * dt]),
                                   BODY, MODEL)[0])
    assert neutral == pytest.approx(no_inertia, rel=2e-3)
    assert raw - neutral == pytest.approx(C_KE * 0.5 * 1100.0 * (12.0**2 - 8.0**2), rel=1e-9)


def test_free_speed_completion_closed_form() -> None:
    """500 m left from standstill at 13.89 m/s: 36.0 s of cruise at the cruise fuel rate plus
    the kinetic energy of 13.89 m/s at c_KE; already at the free speed: cruise only."""
    v_f = 13.89
    t, fuel = free_speed_completion(np.array([500.0, 500.0, 0.0]), np.array([0.0, v_f, 0.0]),
                                    v_f, BODY, MODEL)
    f_road = 0.5 * 1.225 * 0.32 * 2.1 * v_f**2 + 0.010 * 1100.0 * 9.80665
    rate = MODEL.idle_fuel_rate_gps + MODEL.marginal_fuel_gpj * f_road * v_f / 0.9
    np.testing.assert_allclose(t, [500.0 / v_f, 500.0 / v_f, 0.0])
    ke = kinetic_energy_j(np.array([v_f]), BODY)[0]
    np.testing.assert_allclose(fuel, [rate * 500 / v_f + C_KE * ke, rate * 500 / v_f, 0.0],
                               rtol=1e-12)


def test_unfinished_vehicle_counted_with_a_lower_bound() -> None:
    """Vehicle 0 finished; vehicle 1 is 300 m from the exit at 5 m/s when the run ends at
    100 s; vehicle 2 never left its entry queue (whole 400 m route from standstill)."""
    v_f = 10.0
    out = vehicle_outcomes(
        counted=np.array([True, True, True]),
        arrival_s=np.array([0.0, 20.0, 50.0]),
        exit_s=np.array([60.0, np.nan, np.nan]),
        t_end_s=100.0,
        route_length_m=np.array([400.0, 400.0, 400.0]),
        free_speed_mps=v_f,
        fuel_g=np.array([30.0, 25.0, 3.0]),
        entry_speed_mps=np.array([10.0, 10.0, np.nan]),
        exit_speed_mps=np.array([10.0, 5.0, np.nan]),
        remaining_m=np.array([0.0, 300.0, 123.0]),  # vehicle 2's is ignored: never entered
        speed_now_mps=np.array([0.0, 5.0, 0.0]),
        body=BODY,
        model=MODEL,
    )
    np.testing.assert_array_equal(out.unfinished, [False, True, True])
    np.testing.assert_allclose(out.travel_time_s, [60.0, 80.0 + 30.0, 50.0 + 40.0])
    np.testing.assert_allclose(out.delay_s_per_km, [(60 - 40) / 0.4, (110 - 40) / 0.4,
                                                    (90 - 40) / 0.4])
    _t, rest = free_speed_completion(np.array([300.0, 400.0]), np.array([5.0, 0.0]), v_f,
                                     BODY, MODEL)
    np.testing.assert_allclose(out.fuel_g_raw, [30.0, 25.0 + rest[0], 3.0 + rest[1]])
    np.testing.assert_allclose(out.exit_speed_mps, [10.0, v_f, v_f])
    # vehicle 1 entered at the free speed and is completed at it: neutral = raw
    assert out.fuel_g[1] == pytest.approx(out.fuel_g_raw[1])
    # vehicle 2 "entered" from standstill and leaves at v_f: credited that kinetic energy
    ke = float(kinetic_energy_j(np.array([v_f]), BODY)[0])
    assert out.fuel_g[2] == pytest.approx(out.fuel_g_raw[2] - C_KE * ke)


def test_remaining_route() -> None:
    """Hops of (box, segment) lengths (0, 100), (10, 80), (10, 50): a vehicle 30 m before the
    end of its second segment has 30 + 10 + 50 m left."""
    length = np.array([100.0, 80.0, 50.0])
    move_len = np.array([10.0, 10.0])
    routes = np.array([[0, 1, 2, -1]])
    moves = np.array([[-1, 0, 1, -1]])
    left = remaining_route_m(routes, moves, np.array([1]), np.array([-30.0]), length, move_len)
    assert left[0] == pytest.approx(90.0)


def _short(seed: int = 5) -> Scenario:
    """paper-safe for 150 s with a 30 s drain: many counted vehicles are still on the road (the
    baseline on the paper's plan: no tuning for this short demand)."""
    sc = PAPER_SAFE
    return sc.model_copy(update={
        "baseline": sc.baseline.model_copy(update={"plan": "paper"}),
        "demand": sc.demand.model_copy(update={"duration_s": 150.0, "seed": seed}),
        "sim": sc.sim.model_copy(update={"drain_s": 30.0}),
        "metrics": sc.metrics.model_copy(update={"first_vehicle": 20, "last_vehicle": 150}),
    })


@functools.cache
def _res(controller: str) -> RunResult:
    return run(_short(), controller, record=False)


@pytest.mark.slow
@pytest.mark.parametrize("controller", ["kuramoto", "baseline", "actuated"])
def test_every_counted_vehicle_enters_the_means(controller: str) -> None:
    res = _res(controller)
    s = summarize(res)
    assert s["vehicles_counted"] == s["vehicles_in_window"] == 131
    assert s["vehicles_unfinished"] == int((res.counted & ~res.finished).sum()) > 0
    out = res.outcomes()
    c = res.counted
    assert s["delay_s_per_km_mean"] == pytest.approx(float(out.delay_s_per_km[c].mean()),
                                                     abs=1e-4)
    # the unfinished ones are completed, never dropped: the mean is above that of finished ones
    # with their time so far only (a lower bound on a lower bound)
    # (travel times exclude the entry link's free time: it lies outside the measured section)
    link_free = res.entry_free_s if res.entry_free_s is not None else 0.0
    so_far = (np.where(res.finished, res.exit_s, res.t_end_s) - res.arrival_s - link_free)[c]
    assert float(out.travel_time_s[c].mean()) > float(so_far.mean())
    # the baseline tuning uses the same rule
    assert delay_vs_speed_limit_s_per_km(res) == pytest.approx(float(out.delay_s_per_km[c].mean()))
    # neutral - raw is the kinetic-energy term, mean over every counted vehicle
    ke = kinetic_energy_j(out.entry_speed_mps[c], BODY) - kinetic_energy_j(out.exit_speed_mps[c],
                                                                        BODY)
    neutral, raw = float(s["fuel_g_mean"]), float(s["fuel_g_mean_raw"])  # type: ignore[arg-type]
    assert neutral - raw == pytest.approx(C_KE * float(ke.mean()), abs=2e-4)
    assert s["exit_speed_mps_mean"] == pytest.approx(float(out.exit_speed_mps[c].mean()),
                                                     abs=1e-4)
    assert s["pet_method"] == "interpolated"
    for key in ("pet_s_min", "pet_s_p01", "pet_share_lt_1s"):
        assert key in s


@pytest.mark.slow
def test_route_left_from_the_last_observation_matches_the_plant(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """Plants other than the bundled one (SUMO) give no end state: the route left comes from each
    vehicle's last observation less one step at its speed. On the bundled plant it must agree
    with the plant's exact end state to the step's acceleration term (|a| dt^2 / 2 <= 5 cm)."""
    import simulator_bridge.runs.simulate as sim

    seen: list[np.ndarray] = []
    real = sim._remaining_at_last_observation

    def spy(ep: object, demand: object) -> object:
        out = real(ep, demand)  # type: ignore[arg-type]
        assert out is not None
        seen.append(out)
        return out

    monkeypatch.setattr(sim, "_remaining_at_last_observation", spy)
    res = run(_short(), "kuramoto", record=False)
    assert res.end_remaining_m is not None
    inside = ~res.finished & np.isfinite(res.admit_s)
    assert inside.sum() > 5
    np.testing.assert_allclose(seen[0][inside], res.end_remaining_m[inside], atol=0.05)
    never = ~np.isfinite(res.admit_s)
    np.testing.assert_array_equal(seen[0][never], res.route_length_m[never])
