"""Designed operating point (Section III): closed forms, the search, refusals, presets."""

from __future__ import annotations

import math

import pytest

from agent.design.network import build_grid
from agent.design.network_design import (
    DesignError,
    design,
    mapping_origin_spacing_m,
    operating_point,
)
from agent.design.operating_point import (
    OperatingPointError,
    candidate_wavelengths,
    capacity_veh_h,
    choose_operating_point,
    max_speed_for_gap,
    safety_gap_s,
)
from agent.scenario.model import (
    PAPER,
    PAPER_SAFE,
    ScenarioError,
    load_scenario,
    scenario_from_mapping,
    with_target_gap,
)

ATOL = 1e-9


def test_closed_forms() -> None:
    assert capacity_veh_h(10.0, 20.0) == pytest.approx(1800.0, abs=ATOL)
    assert safety_gap_s(20.0, 6.0, 10.0) == pytest.approx(0.4, abs=ATOL)
    v = max_speed_for_gap(50.0, 6.0, 1.0)
    assert v == pytest.approx(19.0, abs=ATOL)
    assert safety_gap_s(50.0, 6.0, v) == pytest.approx(1.0, abs=ATOL)


def test_candidate_wavelengths_divide_the_spacing() -> None:
    lams = candidate_wavelengths(100.0, 12.0, 1000.0)
    assert lams[:4] == pytest.approx([100.0, 50.0, 100 / 3, 25.0])
    assert min(lams) >= 12.0
    assert all(abs(100.0 / lam - round(100.0 / lam)) < 1e-9 for lam in lams)


def test_paper_grid_spacing_is_segment_plus_box() -> None:
    assert mapping_origin_spacing_m(build_grid(PAPER.grid)) == pytest.approx(100.0)


def test_choose_fastest_speed_that_meets_gap_and_capacity() -> None:
    # lambda = 50: v = min(13.89, 19) = 13.89, q = 1000.08 < 1.1 * 930; lambda = 100/3:
    # v = (50/3 - 6) / 1 = 10.667, q = 3600 * 10.667 / 33.33 = 1152 >= 1023.
    op = choose_operating_point(
        [100.0, 50.0, 100 / 3, 25.0],
        safety_distance_m=6.0,
        speed_limit_mps=13.89,
        target_gap_s=1.0,
        demand_veh_h=930.0,
        capacity_margin=1.1,
    )
    assert op.wavelength_m == pytest.approx(100 / 3)
    assert op.speed_mps == pytest.approx(32 / 3)
    assert op.capacity_veh_h == pytest.approx(1152.0)
    assert op.gap_s == pytest.approx(1.0)
    reasons = {round(c.wavelength_m, 3): c.ok for c in op.candidates}
    assert reasons == {100.0: False, 50.0: False, 33.333: True, 25.0: False}


def test_light_demand_takes_the_speed_limit() -> None:
    op = choose_operating_point(
        [100.0, 50.0, 100 / 3],
        safety_distance_m=6.0,
        speed_limit_mps=13.89,
        target_gap_s=1.0,
        demand_veh_h=300.0,
        capacity_margin=1.1,
    )
    # 100 and 50 both allow the limit; the tie goes to the larger capacity (50 m).
    assert op.speed_mps == pytest.approx(13.89)
    assert op.wavelength_m == pytest.approx(50.0)


def test_speed_headroom_keeps_v_d_below_the_limit() -> None:
    # with 30 % headroom v_d <= 13.89 / 1.3 = 10.685 (lambda = 50: gap 1.78 s, q = 769)
    kw = dict(safety_distance_m=6.0, speed_limit_mps=13.89, target_gap_s=1.0, capacity_margin=1.1)
    op = choose_operating_point([100.0, 50.0], demand_veh_h=500.0,
                                speed_headroom_ratio=0.3, **kw)
    assert op.speed_mps == pytest.approx(13.89 / 1.3)
    assert op.wavelength_m == pytest.approx(50.0)
    assert op.gap_s == pytest.approx((25.0 - 6.0) / (13.89 / 1.3))
    # lambda = 100/3 reaches 10.667 (its gap binds), within 1 % of 10.685: a tie, and its
    # capacity (1152 veh/h against 769) wins it
    tie = choose_operating_point([100.0, 50.0, 100 / 3], demand_veh_h=500.0,
                                 speed_headroom_ratio=0.3, **kw)
    assert tie.wavelength_m == pytest.approx(100 / 3)
    assert tie.speed_mps == pytest.approx(32 / 3)
    # at 930 veh/h (1023 needed) only 100/3 has the capacity; its gap-bound speed is lower
    busy = choose_operating_point([100.0, 50.0, 100 / 3], demand_veh_h=930.0,
                                  speed_headroom_ratio=0.3, **kw)
    assert busy.speed_mps == pytest.approx(32 / 3)
    # headroom 2.0 caps v_d at 4.63 m/s: 500 veh/h < 1023 needed, the largest capacity there is
    slow = choose_operating_point([100 / 3], demand_veh_h=930.0, speed_headroom_ratio=2.0, **kw)
    assert slow.over_capacity and slow.speed_mps == pytest.approx(13.89 / 3.0)
    assert slow.capacity_veh_h == pytest.approx(3600 * 13.89 / 3.0 / (100 / 3))
    assert not busy.over_capacity


def test_inadmissible_wavelengths_are_skipped() -> None:
    op = choose_operating_point(
        [50.0, 100 / 3],
        safety_distance_m=6.0,
        speed_limit_mps=13.89,
        target_gap_s=1.0,
        demand_veh_h=300.0,
        capacity_margin=1.1,
        admissible=lambda lam: lam < 40,
    )
    assert op.wavelength_m == pytest.approx(100 / 3)


def test_over_capacity_takes_the_largest_capacity() -> None:
    """G = 3 s at 930 veh/h (1023 needed): lambda = 100 m runs at 13.89 m/s (its gap-bound speed
    44/3 = 14.67 is over the limit), q = 3600 x 13.89 / 100 = 500 veh/h; lambda = 50 m at
    19/3 = 6.33 m/s gives q = 456: neither has the capacity, the larger one is chosen and marked."""
    op = choose_operating_point(
        [100.0, 50.0],
        safety_distance_m=6.0,
        speed_limit_mps=13.89,
        target_gap_s=3.0,
        demand_veh_h=930.0,
        capacity_margin=1.1,
    )
    assert op.over_capacity and op.wavelength_m == 100.0
    assert op.capacity_veh_h == pytest.approx(500.04) and op.gap_s == pytest.approx(44 / 13.89)
    assert [c.ok for c in op.candidates] == [False, False]


def test_refuses_with_the_numbers() -> None:
    """No wavelength meets the gap (lambda/2 <= S) or the network: an error listing each."""
    kw = dict(speed_limit_mps=13.89, target_gap_s=1.0, demand_veh_h=930.0, capacity_margin=1.1)
    with pytest.raises(OperatingPointError, match=r"gap >= 1.0 s.*lambda=100 m.*lambda/2 <= S"):
        choose_operating_point([100.0, 50.0], safety_distance_m=60.0, **kw)  # type: ignore[arg-type]
    with pytest.raises(OperatingPointError, match=r"lambda=50 m.*breaks servicing"):
        choose_operating_point([50.0], safety_distance_m=6.0, admissible=lambda lam: False,
                               **kw)  # type: ignore[arg-type]


def test_paper_safe_preset() -> None:
    sc = load_scenario("paper-safe")
    assert sc is PAPER_SAFE and sc.design.target_gap_s == 1.0
    dsg = design(sc)
    assert dsg.safety_gap_s >= 1.0 - ATOL
    assert dsg.speed_mps <= sc.speed_limit_mps
    assert dsg.capacity_veh_h >= sc.design.capacity_margin * dsg.max_segment_demand_veh_h
    assert dsg.max_continuity_residual_rad <= sc.design.tolerance_rad
    assert dsg.wavelength_m == pytest.approx(100 / 3)


def test_paper_preset_keeps_its_small_gap() -> None:
    dsg = design(load_scenario("paper"))
    assert (dsg.wavelength_m, dsg.speed_mps) == (20.0, 10.0)
    assert dsg.safety_gap_s == pytest.approx(0.4)


def test_target_gap_over_capacity_demand_runs_at_the_largest_capacity() -> None:
    """paper-safe's gap at 1,000 veh/h per entry (1,240 on the busiest segment): no wavelength
    has 1.1 x that, so the design is lambda = 100/3 m at 10.67 m/s (1,152 veh/h, the most any
    admissible wavelength gives), marked over capacity with the numbers."""
    sc = scenario_from_mapping({"design": {"target_gap_s": 1.0}, "demand": {"rate_veh_h": 1000}})
    dsg = design(sc)
    assert dsg.wavelength_m == pytest.approx(100 / 3) and dsg.speed_mps == pytest.approx(32 / 3)
    assert dsg.over_capacity and dsg.max_segment_demand_veh_h > dsg.capacity_veh_h
    note = dsg.over_capacity_note
    assert note is not None and "1152 veh/h" in note and "exceeds capacity" in note
    assert not design(load_scenario("paper-safe")).over_capacity
    assert design(load_scenario("paper-safe")).over_capacity_note is None


def test_target_gap_no_wavelength_is_a_design_error() -> None:
    sc = scenario_from_mapping({"design": {"target_gap_s": 1.0, "safety_distance_m": 60.0}})
    with pytest.raises(DesignError, match="design.target_gap_s = 1.0: no operating point"):
        design(sc)


def test_with_target_gap_validates() -> None:
    assert with_target_gap(PAPER, 0.8).design.target_gap_s == 0.8
    with pytest.raises(ScenarioError, match="design.target_gap_s"):
        with_target_gap(PAPER, -1.0)
    assert operating_point(with_target_gap(PAPER, 0.8)).gap_s >= 0.8 - ATOL


def test_design_speed_above_limit_refused() -> None:
    with pytest.raises(ScenarioError, match=r"design.speed_mps=15.0 must be <= speed_limit_mps=13"):
        scenario_from_mapping({"design": {"speed_mps": 15.0}})
    with pytest.raises(ScenarioError, match="speed_limit_mps"):
        scenario_from_mapping({"speed_limit_mps": 0})
    assert math.isclose(PAPER.speed_limit_mps, 13.89)
