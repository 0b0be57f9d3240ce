"""The road designer's gaps as the safety monitor measures them (issue 22, session 11):
``infrastructure.roads.rows.row_gaps_s`` / ``demote_below_gap`` and ``design_road_graph`` on
hand-built graphs, against hand-computed values. No SUMO needed."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from agent.coordination.phase import TWO_PI
from agent.design.milp import DesignOptError
from agent.scenario.model import load_scenario
from infrastructure.roads.design import GAP_TOL_S, RoadDesignParams, design_road_graph
from infrastructure.roads.graph import RoadGraph
from infrastructure.roads.report import road_design_report
from infrastructure.roads.rows import Row, demote_below_gap, row_gaps_s
from infrastructure.roads.yield_rule import zone_extent_m
from kv2x.cli_design_net import net_design_params
from tests.helpers import three_flows_graph

#: paper-safe on a road network: g = 1 s at v_d = 10 m/s, a 4.0 x 1.8 m car, dt = 0.1 s:
#: lambda = 2 (2 W + L + (g + dt) v_d) = 2 (7.6 + 11) = 37.2 m
SAFE = RoadDesignParams(
    wavelength_m=37.2, speed_mps=10.0, safety_distance_m=6.0, speed_limit_mps=13.89,
    band_ratio=0.25, tolerance_rad=1e-9, rate_veh_h=500.0, turn_share=0.2,
    vehicle_length_m=4.0, vehicle_width_m=1.8, sample_s=0.1, target_gap_s=1.0,
)


def _row(d_m: float = 4.0) -> Row:
    """A slot row of approaches 0 and 1 meeting ``d_m`` past both stop lines."""
    return Row("servicing", "J", 0, 1, -d_m, d_m, 2.0 * math.pi / 3.0, 0, 1)


def test_the_monitor_zone_is_two_widths_and_a_length() -> None:
    assert zone_extent_m(1.8, 4.0) == (1.8, 5.8)
    assert SAFE.zone_occupancy_m == pytest.approx(7.6)
    assert SAFE.nominal_gap_s == pytest.approx(1.1) and SAFE.gap_s == pytest.approx(1.0)


def test_the_rand_seed77_row_is_0_31_s_and_is_demoted() -> None:
    """Session 10's pair: service phases 2 pi / 3 apart on 32 m waves at 10 m/s. Offsets
    phi_a = 0, phi_b = 2 pi / 3 (both conflict points 4 m past the stop lines, so the
    service phases are 2 pi / 3 apart too): PET (32 / 3 - 7.6) / 10 = 0.3067 s, not the
    (32 / 3 - 6) / 10 = 0.467 s the design stated. Held, it is demoted below g + dt = 1.1 s
    and also below the 0.467 s of the old report; its residual is the phase it lacks."""
    omega = TWO_PI * 10.0 / 32.0
    gaps = row_gaps_s([_row()], np.array([0.0, TWO_PI / 3.0]), np.array([32.0, 32.0]), omega,
                      1.8, 5.8)
    assert gaps[0] == pytest.approx((32.0 / 3.0 - 7.6) / 10.0, abs=1e-9)
    for need in (1.1, 0.467):
        held, below, res = demote_below_gap(np.array([True]), np.array([0.0]), gaps, need,
                                            omega)
        assert not held[0] and below[0]
        assert res[0] == pytest.approx(omega * (need - 0.30667), abs=1e-4)


def test_a_row_half_a_wave_apart_keeps_g_plus_dt_and_stays_held() -> None:
    """pi apart on 37.2 m at 10 m/s: (18.6 - 7.6) / 10 = 1.1 s = g + dt: held (within
    GAP_TOL_S); a continuity row (nan gap) is never demoted."""
    omega = TWO_PI * 10.0 / 37.2
    cont = Row("continuity", "J", 0, 1, 0.0, 50.0, 0.0, 0)
    gaps = row_gaps_s([_row(), cont], np.array([0.0, math.pi]), np.array([37.2, 37.2]), omega,
                      1.8, 5.8)
    assert gaps[0] == pytest.approx(1.1, abs=1e-12) and math.isnan(gaps[1])
    held, below, res = demote_below_gap(np.array([True, True]), np.zeros(2), gaps,
                                        1.1 - GAP_TOL_S, omega)
    assert held.tolist() == [True, True] and not below.any() and np.all(res == 0.0)


def _three_flows() -> RoadGraph:
    return three_flows_graph()


def test_three_mutually_conflicting_flows_cannot_all_keep_one_second() -> None:
    """At g = 1 s each pair needs pi (omega (g + dt) + 2 pi (2 W + L) / lambda = pi on the
    37.2 m band floor), so the three slots 2 pi / 3 apart of the old design (0.31 s
    measured) are refused: two rows hold at pi, the third (its two flows share a slot) is
    violated and its yielder is a fallback movement. The stated gap is g."""
    d = design_road_graph(_three_flows(), SAFE)
    assert d.slots["J"]["k"] == 3 and d.slots["J"]["slot_rad"] == pytest.approx(math.pi)
    rows = [r for r in d.rows if r.row.kind == "servicing"]
    assert sorted(r.held for r in rows) == [False, True, True]
    assert d.violated_rows == 1 and len(d.fallbacks) == 1
    assert "slot separation" in d.fallbacks[0].reason
    for r in rows:
        if r.held:
            assert r.gap_s == pytest.approx((37.2 / 2 - 7.6) / 10.0, abs=1e-6)
    assert d.safety_gap_s == pytest.approx(1.0, abs=1e-6)
    rep = road_design_report(d)
    assert rep["target_gap_s"] == pytest.approx(1.0) and rep["zone_occupancy_m"] == 7.6
    assert rep["safety_gap_s"] == pytest.approx(1.0, abs=1e-6)


def test_without_a_target_the_paper_wave_states_its_measured_gap() -> None:
    """The paper's 20 m at 10 m/s without target_gap_s: g = (10 - 7.6) / 10 - 0.1 = 0.14 s
    (S = 6 m gave 0.4 s); the three flows get two slots at pi, never 2 pi / 3 (whose pairs
    would overlap: 20 / 3 < 7.6 m)."""
    paper = dataclasses.replace(SAFE, wavelength_m=20.0, target_gap_s=None)
    assert paper.gap_s == pytest.approx(0.14)
    d = design_road_graph(_three_flows(), paper)
    assert d.violated_rows == 1
    assert d.safety_gap_s == pytest.approx(0.14, abs=1e-6)
    # the crossings booked by time (yield rule, fallback slots, AIM) keep the paper's own
    # (lambda / 2 - S) / v_d = 0.4 s: the longer zone does not shrink their margin
    assert d.booking_gap_s == pytest.approx(0.4)


def test_the_booked_crossings_keep_the_target_gap() -> None:
    d = design_road_graph(_three_flows(), SAFE)
    assert d.booking_gap_s == pytest.approx(max(d.safety_gap_s, 1.0))
    assert d.booking_gap_s >= 1.0 - GAP_TOL_S


def test_a_wave_too_short_for_g_as_measured_is_refused() -> None:
    """The old nominal wave of paper-safe on a road network, 2 (S + g v_d) = 32 m: keeping g
    + dt = 1.1 s with 7.6 m of zone needs lambda_p >= 7.6 / (1/2 - 1.1 omega / 2 pi) = 48.6 m,
    above the band's 40 m: refused, naming the bound."""
    with pytest.raises(DesignOptError, match=r"gap \(lambda_p/2 - S\)/v_p >= 1.1 s with S = "
                                             r"7.6 m of the box occupied needs lambda_p >= 48\.6"):
        design_road_graph(_three_flows(), dataclasses.replace(SAFE, wavelength_m=32.0))
    with pytest.raises(DesignOptError, match=r"crossing gap .* = -0\.110 s must be > 0"):
        design_road_graph(_three_flows(),
                          dataclasses.replace(SAFE, wavelength_m=15.0, target_gap_s=None))


def test_paper_safe_on_a_road_network_designs_for_g_as_measured() -> None:
    p = net_design_params(load_scenario("paper-safe"))
    assert p.wavelength_m == pytest.approx(2.0 * (7.6 + 1.1 * 10.0))
    assert (p.vehicle_length_m, p.vehicle_width_m, p.sample_s) == (4.0, 1.8, 0.1)
    assert p.gap_s == pytest.approx(1.0)


def test_a_row_below_the_gap_makes_its_yielder_a_fallback_movement_with_the_reason() -> None:
    """A slot row that reaches its slot but not the gap (``below_gap``, the post-solve check)
    is listed like a violated one: the yielder of its conflict (movement 1 here, SUMO's
    response) yields at its stop line, the reason naming the gap."""
    from infrastructure.roads.rows import RowResult, design_rows, movement_fallbacks

    g = _three_flows()
    rows, _ = design_rows(g, math.pi)
    results = [RowResult(r, 0.0, 0.0, math.pi, True, 1.1) for r in rows]
    q = next(i for i, r in enumerate(rows) if (r.movement, r.movement_b) == (0, 1))
    results[q] = RowResult(rows[q], 0.5, 0.1, math.pi, False, 0.307, True)
    fb = movement_fallbacks(g, results)
    assert [f.movement for f in fb] == ["in1->out1"] and fb[0].fallback == "yield"
    assert "its gap 0.307 s at the monitor's conflict zone is below the design's g + dt" in \
        fb[0].reason
