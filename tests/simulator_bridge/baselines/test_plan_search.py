"""The baseline plan timed for its own drivers (simulator_bridge/baselines/plan_search.py,
issue 21)."""

from __future__ import annotations

from typing import Any

import pytest

from agent.design.network_design import design
from agent.scenario.model import PAPER
from simulator_bridge.baselines.discharge import DischargeResult
from simulator_bridge.baselines.plan_search import (
    measured_spec,
    plan_summary,
    search_signal_plan,
    split_plan,
    webster_measured_plan,
)
from simulator_bridge.baselines.signal_plan import approach_flows_veh_h, webster_cycle_s

MEASURED = DischargeResult(
    saturation_flow_veh_h=2400.0,
    saturation_headway_s=1.5,
    startup_lost_time_s=2.0,
    lost_time_per_phase_s=4.5,
    headways_s=(),
    served=(),
    greens_s=(),
    seeds=(),
)


def test_webster_uses_the_measured_flow_and_lost_time() -> None:
    net = design(PAPER).network
    spec = measured_spec(PAPER.baseline, MEASURED)
    assert spec.saturation_flow_veh_h == 2400.0 and spec.lost_time_per_phase_s == 4.5
    plan, over, log = webster_measured_plan(net, PAPER.demand, spec)
    q = approach_flows_veh_h(net, PAPER.demand)
    big_y = (q / 2400.0).sum(axis=1).max()
    c0 = webster_cycle_s(9.0, float(big_y))  # (1.5 * 2 * 4.5 + 5) / (1 - Y)
    assert not over
    assert plan.cycle_s == pytest.approx(float(int(c0) + (c0 > int(c0))))
    assert log["webster_cycle_s"] == plan.cycle_s


def test_an_oversaturated_demand_gets_the_longest_cycle_and_says_so() -> None:
    # A demand the drivers cannot serve: at 1,300 veh/h of saturation flow the paper's
    # busiest intersection's flow ratios sum to about 1.27.
    sc = PAPER
    low = MEASURED.__class__(**{**MEASURED.__dict__, "saturation_flow_veh_h": 1300.0})
    calls: list[float] = []

    def evaluate(plan):  # noqa: ANN001, ANN202
        calls.append(plan.cycle_s)
        return 100.0 + sum(plan.offsets_s) * 1e-3

    plan = search_signal_plan(sc, evaluate, discharge=low, confirm=evaluate)
    assert plan.cycle_s == sc.baseline.search_max_cycle_s == 150.0
    assert plan.details["oversaturated"] is True
    assert "OVERSATURATED" in plan.method
    assert set(calls) == {150.0}  # the cycle is not searched, offsets are
    summary = plan_summary(plan)
    assert summary["oversaturated"] is True
    assert summary["saturation_flow_veh_h_used"] == 1300.0
    assert summary["cycle_s"] == 150.0
    web: Any = plan.details["webster"]
    assert any(y >= 1.0 for y in web["flow_ratio_sum"].values())


def test_search_finds_the_best_cycle_in_both_directions_and_confirms_it() -> None:
    """A made-up objective with its minimum at a 84 s cycle (Webster gives about 60 s)."""

    def evaluate(plan):  # noqa: ANN001, ANN202
        return (plan.cycle_s - 84.0) ** 2 + abs(plan.details.get("split_shift_s", 0.0))

    plan = search_signal_plan(PAPER, evaluate, discharge=MEASURED, confirm=evaluate)
    assert abs(plan.cycle_s - 84.0) <= 3.0
    assert plan.details["oversaturated"] is False
    d: Any = plan.details
    assert d["objective_value"] <= d["webster_calibration_delay_s_per_km"]
    cands = d["search"]["candidates"]
    tried = {c["cycle_s"] for c in cands.values()}
    skipped = set(d["search"]["skipped_cycles_s (degree of saturation > 1)"])
    # Both ends of the range were looked at (tried, or skipped because x > 1 there).
    assert 150.0 in tried and 30.0 in tried | skipped
    assert any(c < 60.0 for c in tried) and any(c > 84.0 for c in tried)


def test_split_plan_keeps_the_cycle_and_the_minimum_green() -> None:
    net = design(PAPER).network
    spec = measured_spec(PAPER.baseline, MEASURED)
    p = split_plan(net, PAPER.demand, spec, 40.0, shift_s=-30.0)
    assert min(p.green_h_s) == spec.min_green_s
    with pytest.raises(ValueError, match="cycle_s=20"):
        split_plan(net, PAPER.demand, spec, 20.0)
