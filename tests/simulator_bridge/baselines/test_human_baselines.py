"""Human-driver baselines in the bundled plant: safe, plan written, calibration seed apart."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from agent.scenario.model import PAPER, Scenario, scenario_from_mapping
from kv2x.cli import main
from simulator_bridge.plant.gipps import SPEED_FACTOR_CLIP, desired_speeds_mps, driver_speed_factors
from simulator_bridge.runs.simulate import run, scenario_baseline_plan, summarize
from simulator_bridge.runs.tune_baseline import CalibrationSeedError, plan_key

SAFETY_KEYS = ("collisions", "headway_violations", "conflicts")


def short(**extra: object) -> Scenario:
    data: dict[str, object] = {
        "name": "short-baselines",
        "demand": {"rate_veh_h": 600, "duration_s": 90, "seed": 4},
        "sim": {"drain_s": 150},
        "metrics": {"first_vehicle": 1, "last_vehicle": 60},
        "baseline": {"offset_sweeps": 1, "calibration_seed_count": 1, "search_cycle_step_s": 30},
    }
    data.update(extra)
    return scenario_from_mapping(data)


@pytest.fixture(scope="module")
def cache(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return tmp_path_factory.mktemp("plans")


@pytest.mark.parametrize("controller", ["baseline", "actuated"])
def test_short_run_is_safe_and_reports_plan_and_saturation(controller: str, cache: Path) -> None:
    res = run(short(), controller, record=False, plan_cache_dir=str(cache))
    s = summarize(res)
    for key in SAFETY_KEYS:
        assert s[key] == 0, (controller, key, s["first_events"])
    assert s["vehicles_counted"] == 60
    plan = s["signal_plan"]
    dos = s["degree_of_saturation"]
    assert isinstance(plan, dict) and isinstance(dos, dict)
    assert len(dos["approaches"]) == 2 * 9
    assert dos["max"] == max(dos["approaches"].values())
    assert dos["over_1"] == sorted(a for a, x in dos["approaches"].items() if x > 1.0)
    if controller == "baseline":
        assert plan["calibration_seed"] == short().baseline.calibration_seed
        assert set(plan["intersections"]) == {f"I{r}{c}" for r in range(3) for c in range(3)}
        # The least delay on the held-out calibration seeds among the confirmed candidates,
        # Webster's plan at the measured saturation flow one of them (issue 21).
        cands = plan["search"]["candidates"].values()
        key = "confirmation_delay_s_per_km"
        confirmed = [c[key] for c in cands if key in c]
        assert plan["objective_value"] == min(confirmed)
        assert plan["objective_value"] <= plan["webster_calibration_delay_s_per_km"]
        bp = s["baseline_plan"]
        assert isinstance(bp, dict)
        assert 1500.0 < bp["saturation_flow_veh_h_measured"] < 3600.0
        assert bp["saturation_flow_veh_h_used"] == plan["saturation_flow_veh_h"]
        assert dos["saturation_flow_veh_h"] == plan["saturation_flow_veh_h"]
    else:
        assert plan["detector_distance_m"] == short().actuated.detector_distance_m
        greens = [v["greens_h"] for v in plan["intersections"].values()]
        assert min(greens) >= 1


def test_plan_is_cached_by_content_not_by_evaluation_seed(cache: Path) -> None:
    a = short()
    b = short(demand={"rate_veh_h": 600, "duration_s": 90, "seed": 9})
    assert plan_key(a) == plan_key(b)
    assert (cache / f"{plan_key(a)}.json").is_file() or scenario_baseline_plan(a, cache)
    assert scenario_baseline_plan(b, cache) == scenario_baseline_plan(a, cache)
    c = short(demand={"rate_veh_h": 500, "duration_s": 90, "seed": 4})
    assert plan_key(c) != plan_key(a)


def test_plan_key_holds_the_designed_entry_speed() -> None:
    # paper and paper-safe share grid, demand and baseline but not the operating point: their
    # vehicles enter the upstream links at v_d = 10 and 10.67 m/s, so their plans differ.
    from agent.design.network_design import design
    from agent.scenario.model import PAPER, PAPER_SAFE

    assert design(PAPER).speed_mps != pytest.approx(design(PAPER_SAFE).speed_mps)
    assert plan_key(PAPER) != plan_key(PAPER_SAFE)
    # The evaluation seed is not part of it.
    other = PAPER.model_copy(update={"demand": PAPER.demand.model_copy(update={"seed": 7})})
    assert plan_key(other) == plan_key(PAPER)


@pytest.mark.parametrize("name", ["paper", "paper-safe"])
def test_the_presets_plans_are_shipped_so_a_fresh_install_does_not_tune(
    name: str, tmp_path: Path
) -> None:
    from agent.scenario.model import PRESETS
    from simulator_bridge.baselines.signal_plan import SignalPlan
    from simulator_bridge.runs.tune_baseline import BUNDLED_PLAN_DIR, baseline_signal_plan

    sc = PRESETS[name]
    key = plan_key(sc)
    path = BUNDLED_PLAN_DIR / f"{key}.json"
    assert path.is_file(), f"no shipped plan {key} for {name}: kv2x tune-baseline --scenario {name}"
    shipped = SignalPlan.model_validate_json(path.read_text(encoding="utf-8"))
    assert shipped.details["plan_key"] == key

    def no_tuning(_sc: Scenario, _plan: SignalPlan) -> object:
        raise AssertionError("tuned although the plan is shipped")

    empty = tmp_path / "empty-cache"
    plan = baseline_signal_plan(sc, empty, run_baseline=no_tuning)
    assert plan == shipped
    assert not empty.exists()  # nothing written


def test_calibration_seed_is_never_an_evaluation_seed(tmp_path: Path) -> None:
    sc = short()
    cal = sc.baseline.calibration_seed
    bad = sc.model_copy(update={"demand": sc.demand.model_copy(update={"seed": cal})})
    with pytest.raises(CalibrationSeedError, match=f"demand.seed={cal} is one of the calibration"):
        run(bad, "baseline", record=False, plan_cache_dir=str(tmp_path))
    # The CLI refuses it with one line and exit code 2.
    assert (
        main(
            [
                "simulate",
                "--controller",
                "baseline",
                "--seed",
                str(cal),
                "--no-plots",
                "--out",
                str(tmp_path / "o"),
            ]
        )
        == 2
    )
    # So is every other calibration seed of the search and its confirmation.
    last = sc.model_copy(update={"demand": sc.demand.model_copy(update={"seed": cal + 1})})
    with pytest.raises(CalibrationSeedError, match="calibration_seed_count"):
        run(last, "baseline", record=False, plan_cache_dir=str(tmp_path))
    # The paper's calibration seeds are far from the evaluation seeds 1..1000.
    assert PAPER.baseline.calibration_seed > 1000


def test_paper_preset_plan_ships_with_the_package() -> None:
    plan = scenario_baseline_plan(PAPER, "/nonexistent/kv2x-test-cache")
    b = PAPER.baseline
    assert b.search_min_cycle_s <= plan.cycle_s <= b.search_max_cycle_s
    assert plan.details["calibration_seed"] == PAPER.baseline.calibration_seed
    assert "calibration seeds" in plan.method
    measured = plan.details["measured"]
    assert isinstance(measured, dict)
    assert measured["saturation_flow_veh_h_measured"] > 2000.0  # not 1,800


def test_paper_plan_option_reproduces_the_papers_timing(tmp_path: Path) -> None:
    sc = short(baseline={"plan": "paper"})
    plan = scenario_baseline_plan(sc, tmp_path)
    assert plan.cycle_s == 60.0 and set(plan.green_h_s) == {25.0} and set(plan.green_v_s) == {25.0}
    assert not any(tmp_path.iterdir())  # nothing tuned or cached


def test_driver_speed_factors_are_seeded_clipped_and_their_own_stream() -> None:
    f = driver_speed_factors(1, 20000)
    lo, hi = SPEED_FACTOR_CLIP
    assert f.min() >= lo and f.max() <= hi
    assert abs(f.mean() - 1.0) < 0.005 and 0.09 < f.std() < 0.1
    np.testing.assert_array_equal(driver_speed_factors(1, 100), f[:100])
    assert not np.array_equal(driver_speed_factors(2, 100), f[:100])
    # Arrivals and routes use the plain seed: the first uniform draws of the demand generator
    # are not the factors' normal draws.
    sc = short()
    v = desired_speeds_mps(sc, 50)
    np.testing.assert_allclose(v, sc.speed_limit_mps * driver_speed_factors(4, 50))


def test_cli_simulate_writes_the_plan(tmp_path: Path) -> None:
    path = tmp_path / "s.json"
    path.write_text(json.dumps(short(baseline={"plan": "paper"}).model_dump(mode="json")))
    out = tmp_path / "out"
    assert (
        main(
            [
                "simulate",
                "--scenario",
                str(path),
                "--controller",
                "baseline",
                "--no-plots",
                "--out",
                str(out),
                "--plan-cache",
                str(tmp_path / "cache"),
            ]
        )
        == 0
    )
    summary = json.loads((out / "summary.json").read_text())
    plan = summary["runs"]["baseline"]["signal_plan"]
    assert plan["cycle_s"] == 60.0 and plan["method"].startswith("paper")
    assert "max" in summary["runs"]["baseline"]["degree_of_saturation"]
