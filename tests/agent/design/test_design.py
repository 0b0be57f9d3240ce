"""Network design: the paper preset, constraint residuals, capacity and gap refusals."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from agent.design.network import MovementKind, build_grid
from agent.design.network_design import DesignError, design, design_report
from agent.scenario.model import PAPER, Scenario, ScenarioError, load_scenario
from agent.scenario.specs import DesignSpec, GridSpec


def test_paper_preset_geometry() -> None:
    net = build_grid(PAPER.grid)
    assert len(net.intersections) == 9
    assert len(net.segments) == 24
    assert sum(m.kind == MovementKind.RIGHT for m in net.movements) == 9
    assert sorted({s.length_m for s in net.segments}) == [90.0, 200.0]
    # Entry of H0 ends 5 m west of I00's centre.
    h00 = net.segment("H0-0")
    assert h00.stop_xy == (-5.0, 0.0) and h00.start_xy == (-205.0, 0.0)


def test_paper_preset_satisfies_constraints() -> None:
    d = design(PAPER)
    assert d.max_servicing_residual_rad < 1e-9
    assert d.max_continuity_residual_rad < 1e-9
    assert d.capacity_veh_h == pytest.approx(1800.0)
    assert d.safety_gap_s == pytest.approx((10.0 - 6.0) / 10.0)
    # Offsets 0 for horizontal, pi for vertical (paper Section IV).
    for seg, off in zip(d.network.segments, d.offsets_rad, strict=True):
        want = 0.0 if seg.road.startswith("H") else math.pi
        assert math.isclose(math.cos(off - want), 1.0, abs_tol=1e-12)
    # Crossing approaches are served half a period apart.
    for inter in d.network.intersections:
        gap = d.service_phase_rad(inter.approach_v) - d.service_phase_rad(inter.approach_h)
        assert math.isclose(math.cos(gap), -1.0, abs_tol=1e-12)


def test_computed_offsets_match_paper() -> None:
    d = design(Scenario(design=DesignSpec(horizontal_offset_rad=None, vertical_offset_rad=None)))
    assert d.max_continuity_residual_rad < 1e-9 and d.max_servicing_residual_rad < 1e-9
    v_off = d.offsets_rad[d.network.axis == 1]
    assert np.allclose(np.cos(v_off), -1.0)


def test_perturbed_geometry_refused_with_segment_named() -> None:
    bad = Scenario(grid=GridSpec(link_length_overrides_m={"V1-1": 93.0}),
                   design=DesignSpec(offsets="paper"))
    with pytest.raises(DesignError) as err:
        design(bad)
    msg = str(err.value)
    assert "V1-1" in msg and "continuity" in msg
    assert "3.0000 m" in msg  # residual in metres: 3 m of the 20 m wavelength
    assert "0.942478 rad" in msg


def test_unknown_override_refused() -> None:
    with pytest.raises(ValueError, match="unknown segment"):
        build_grid(GridSpec(link_length_overrides_m={"X9-9": 90.0}))


def test_gap_refusals_and_over_capacity() -> None:
    with pytest.raises(DesignError, match="safety gap"):
        design(Scenario(design=DesignSpec(wavelength_m=10.0, safety_distance_m=6.0,
                                          horizontal_offset_rad=None, vertical_offset_rad=None)))
    busy = design(Scenario(demand={"rate_veh_h": 1700.0}))  # type: ignore[arg-type]
    assert busy.over_capacity and busy.capacity_veh_h == pytest.approx(1800.0)  # 3600 x 10/20
    assert busy.max_segment_demand_veh_h > 1800.0
    assert "exceeds capacity" in (busy.over_capacity_note or "")
    with pytest.raises(DesignError, match="length \\+ width"):
        design(Scenario(design=DesignSpec(safety_distance_m=5.0)))


def test_bad_scenario_file_names_field(tmp_path) -> None:  # type: ignore[no-untyped-def]
    p = tmp_path / "bad.toml"
    p.write_text("[demand]\nrate_veh_hr = 700\n")
    with pytest.raises(ScenarioError, match="demand.rate_veh_hr"):
        load_scenario(str(p))
    p.write_text("[demand]\nrate_veh_h = -1\n")
    with pytest.raises(ScenarioError, match=r"demand.rate_veh_h = -1.*gt=0"):
        load_scenario(str(p))
    p2 = tmp_path / "ok.json"
    p2.write_text(json.dumps({"name": "small", "grid": {"rows": 2, "cols": 2}}))
    assert load_scenario(str(p2)).grid.rows == 2
    with pytest.raises(ScenarioError, match="not found"):
        load_scenario(str(tmp_path / "nope.toml"))


def test_design_report_keys() -> None:
    rep = design_report(design(PAPER))
    for key in ("intersections", "segments", "wavelength_m", "max_servicing_residual_rad",
                "max_continuity_residual_rad", "capacity_veh_h", "safety_gap_s"):
        assert key in rep
    json.dumps(rep)
