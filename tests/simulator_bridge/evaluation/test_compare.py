"""Best baseline, reductions and the 95 % t confidence interval against closed forms."""

from __future__ import annotations

import math

import pytest

from simulator_bridge.evaluation.compare import (
    best_baseline,
    ci_block,
    mean_ci95,
    reduction,
    reductions,
    reductions_vs,
    summary_reductions,
)

RUNS = {
    "kuramoto": {"fuel_g_mean": 10.0, "delay_s_per_km_mean": 20.0},
    "baseline": {"fuel_g_mean": 20.0, "delay_s_per_km_mean": 80.0},
    "actuated": {"fuel_g_mean": 16.0, "delay_s_per_km_mean": 50.0},
}


def test_best_baseline_is_lowest_delay_non_kuramoto() -> None:
    assert best_baseline(RUNS) == "actuated"
    assert best_baseline({"kuramoto": RUNS["kuramoto"]}) is None


def test_reductions_vs_best() -> None:
    assert reductions_vs(RUNS, "actuated") == {"fuel": 0.375, "delay": 0.6}
    assert reductions_vs(RUNS, None) == {}
    assert reduction(1.0, 0.0) is None


def test_reduction_vs_baseline_keeps_fuel_and_delay_only() -> None:
    runs = {
        "kuramoto": {**RUNS["kuramoto"], "fuel_g_mean_raw": 12.0},
        "baseline": {**RUNS["baseline"], "fuel_g_mean_raw": 24.0},
    }
    assert reductions_vs(runs, "baseline") == {"fuel": 0.5, "delay": 0.75, "fuel_raw": 0.5}
    assert reductions(runs) == {"fuel": 0.5, "delay": 0.75}
    assert reductions({"kuramoto": RUNS["kuramoto"], "baseline": {"fuel_g_mean": 0.0}}) == {}
    assert reductions({"kuramoto": RUNS["kuramoto"]}) == {}


def test_summary_reductions_name_the_blocks_of_the_runs_present() -> None:
    runs = {
        **RUNS,
        "aim": {"fuel_g_mean": 12.5, "delay_s_per_km_mean": 40.0},
        "kuramoto-slots": {"fuel_g_mean": 8.0, "delay_s_per_km_mean": 10.0},
    }
    assert summary_reductions(runs, "actuated") == {
        "reduction": {"fuel": 0.5, "delay": 0.75},
        "reduction_vs_best": {"fuel": 0.375, "delay": 0.6},
        "reduction_vs_aim": {"fuel": 0.2, "delay": 0.5},
        "kuramoto_slots_reduction_vs": {
            "best": {"fuel": 0.5, "delay": 0.8},
            "aim": {"fuel": 0.36, "delay": 0.75},
            "kuramoto": {"fuel": 0.2, "delay": 0.5},
        },
    }
    assert summary_reductions({"baseline": RUNS["baseline"]}, "baseline") == {}
    assert summary_reductions({"kuramoto": RUNS["kuramoto"]}, None) == {}


def test_ci_of_a_known_sample() -> None:
    # 1..5: mean 3, s = sqrt(2.5), t_{0.975,4} = 2.776445; half = t s / sqrt(5) = 1.963243.
    mean, half = mean_ci95([1.0, 2.0, 3.0, 4.0, 5.0])
    assert mean == pytest.approx(3.0)
    assert half == pytest.approx(2.7764451 * math.sqrt(2.5) / math.sqrt(5.0), rel=1e-6)
    assert half == pytest.approx(1.963243, rel=1e-6)


def test_ci_two_values_and_degenerate() -> None:
    # n = 2: t_{0.975,1} = 12.7062; s = |a - b| / sqrt 2; half = t s / sqrt 2 = 12.7062 |a-b|/2.
    _, half = mean_ci95([0.0, 1.0])
    assert half == pytest.approx(12.706205 * 0.5, rel=1e-6)
    assert mean_ci95([4.0]) == (4.0, None)
    mean, half = mean_ci95([float("nan")])
    assert math.isnan(mean) and half is None


def test_ci_block_ignores_nan() -> None:
    blk = ci_block([1.0, float("nan"), 3.0])
    assert blk["n"] == 2 and blk["mean"] == 2.0
    assert blk["lo"] == pytest.approx(2.0 - blk["ci95"])  # type: ignore[operator]
