"""Webster's method, approach flows, degree of saturation, plan timing and the offset search."""

from __future__ import annotations

import numpy as np
import pytest

from agent.design.network_design import design
from agent.scenario.controllers import BaselineSpec
from agent.scenario.model import PAPER, scenario_from_mapping
from agent.scenario.specs import DemandSpec
from simulator_bridge.baselines.offset_search import FlowProfileModel, search_offsets
from simulator_bridge.baselines.signal_plan import (
    WebsterError,
    approach_flows_veh_h,
    degree_of_saturation,
    plan_signal_timing,
    segment_flows_veh_h,
    webster_cycle_s,
    webster_plan,
)

ATOL = 1e-9


def one_intersection(rate: float = 600.0, share: float = 0.0):  # type: ignore[no-untyped-def]
    sc = scenario_from_mapping(
        {
            "grid": {"rows": 1, "cols": 1},
            "demand": {"rate_veh_h": rate, "right_turn_share": share},
        }
    )
    return sc, design(sc).network


def test_webster_cycle_hand_computed() -> None:
    # L = 8 s, Y = 0.5: C0 = (1.5 * 8 + 5) / (1 - 0.5) = 34 s.
    assert webster_cycle_s(8.0, 0.5) == pytest.approx(34.0, abs=ATOL)
    # L = 10 s, Y = 0.8: C0 = 20 / 0.2 = 100 s.
    assert webster_cycle_s(10.0, 0.8) == pytest.approx(100.0, abs=ATOL)
    with pytest.raises(WebsterError, match="Y=1.000"):
        webster_cycle_s(8.0, 1.0)


def test_webster_plan_of_one_intersection_hand_computed() -> None:
    """600 veh/h on both approaches, s = 1800, l = 4 s, amber 3 + all-red 2.

    y = 1/3 each, Y = 2/3, L = 8 s: C0 = 17 / (1/3) = 51 s; g = (51 - 8) / 2 = 21.5 s;
    displayed G = g + l - amber - all-red = 20.5 s; x = 600 / (1800 * 21.5 / 51) = 0.7907.
    """
    sc, net = one_intersection()
    plan = webster_plan(net, sc.demand, sc.baseline)
    assert plan.cycle_s == pytest.approx(51.0, abs=ATOL)
    assert plan.green_h_s[0] == pytest.approx(20.5, abs=1e-3)
    assert plan.green_v_s[0] == pytest.approx(20.5, abs=1e-3)
    dos = degree_of_saturation(plan, approach_flows_veh_h(net, sc.demand), sc.baseline)
    assert dos["approaches"]["I00-h"] == pytest.approx(600 / (1800 * 21.5 / 51), abs=1e-4)
    assert dos["over_1"] == [] and not dos["oversaturated"]


def test_webster_splits_follow_flow_ratios_and_cycle_is_capped() -> None:
    """The paper grid: greens in proportion to y, the critical C0 above the cap is capped."""
    net = design(PAPER).network
    spec = PAPER.baseline
    plan = webster_plan(net, PAPER.demand, spec)
    q = approach_flows_veh_h(net, PAPER.demand)
    assert plan.cycle_s == spec.max_cycle_s
    assert max(plan.details["webster_c0_s"].values()) > spec.max_cycle_s  # type: ignore[union-attr]
    g_eff = plan.greens() + spec.amber_s + spec.all_red_s - spec.lost_time_per_phase_s
    ratio = g_eff[:, 0] / g_eff.sum(axis=1)
    np.testing.assert_allclose(ratio, q[:, 0] / q.sum(axis=1), atol=1e-4)


def test_flows_conserve_vehicles_and_split_at_right_turns() -> None:
    net = design(PAPER).network
    q = segment_flows_veh_h(net, PAPER.demand)
    exits = [s.index for s in net.segments if s.downstream < 0]
    assert q[exits].sum() == pytest.approx(len(net.entries) * PAPER.demand.rate_veh_h, rel=1e-9)
    p = PAPER.demand.right_turn_share
    for s in range(len(net.segments)):
        st, rt = int(net.next_straight[s]), int(net.next_right[s])
        if rt >= 0 and st >= 0:
            # The straight continuation carries (1 - p) of s plus what turns into it.
            into = [u for u in range(len(net.segments)) if int(net.next_right[u]) == st]
            extra = sum(q[u] * p for u in into)
            assert q[st] == pytest.approx((1 - p) * q[s] + extra, rel=1e-9)


def test_plan_timing_hand_computed_and_never_two_greens() -> None:
    sc, net = one_intersection()
    plan = webster_plan(net, sc.demand, sc.baseline).with_offsets([10.0], method="test")
    # Local time tc = t - 10: horizontal green [0, 20.5), amber [20.5, 23.5), all-red to 25.5,
    # vertical green [25.5, 46), amber [46, 49), all-red to 51.
    cases = {
        15.0: (("green", "red"), (15.5, None)),
        31.0: (("amber", "red"), (2.5, None)),
        34.0: (("red", "red"), (None, None)),
        40.0: (("red", "green"), (None, 16.0)),
        57.5: (("red", "amber"), (None, 1.5)),
    }
    for t, (states, rem) in cases.items():
        st, remaining, crossing = plan_signal_timing(t, plan)
        assert tuple(st[0]) == states, t
        for a in (0, 1):
            if rem[a] is not None:
                assert remaining[0, a] == pytest.approx(rem[a], abs=1e-6), (t, a)
    # In amber the crossing green starts after the remaining amber + all-red.
    _, _, crossing = plan_signal_timing(31.0, plan)
    assert crossing[0, 0] == pytest.approx(2.5 + 2.0, abs=1e-6)
    for t in np.arange(0.0, 120.0, 0.05):
        st, _, _ = plan_signal_timing(float(t), plan)
        assert not np.any((st == "green").all(axis=1)), t


def test_offset_search_finds_the_green_wave_of_an_arterial() -> None:
    """1 x 2 grid, one-way, no turns: the second offset trails the first by the travel time."""
    sc = scenario_from_mapping(
        {
            "grid": {"rows": 1, "cols": 2, "directions": "uniform"},
            "demand": {"rate_veh_h": 700, "right_turn_share": 0.0},
            "baseline": {"max_cycle_s": 60, "min_cycle_s": 60},
        }
    )
    net = design(sc).network
    plan = webster_plan(net, sc.demand, sc.baseline)
    model = FlowProfileModel.build(net, sc.demand, sc.baseline, plan, sc.speed_limit_mps)
    off, delay, log = search_offsets(model, np.zeros(2), 1.0, 4)
    travel = (sc.grid.box_length_m + sc.grid.link_length_m) / sc.speed_limit_mps
    lag = (off[1] - off[0]) % plan.cycle_s
    assert abs(lag - travel) <= 1.0 + 1e-9, (lag, travel)
    hist = log["model_delay_s_per_sweep"]
    assert all(b <= a + 1e-12 for a, b in zip(hist[:-1], hist[1:], strict=False))  # type: ignore[arg-type]
    assert delay < hist[0]  # type: ignore[index]


def test_baseline_spec_rejects_bad_cycle_limits() -> None:
    with pytest.raises(ValueError, match="max_cycle_s=30.0 must be >= min_cycle_s=40.0"):
        BaselineSpec(max_cycle_s=30.0)
    with pytest.raises(ValueError):
        DemandSpec(rate_veh_h=-1)
