"""`kv2x design` from the command line."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest

from kv2x.cli import main


def test_design_text(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["design"]) == 0
    out = capsys.readouterr().out
    assert "capacity q" in out and "1800 veh/h" in out and "safety gap g" in out


def test_design_json(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["design", "--json"]) == 0
    rep = json.loads(capsys.readouterr().out)
    assert len(rep["segments"]) == 24 and len(rep["intersections"]) == 9
    assert rep["wavelength_m"] == 20.0


def test_design_bad_file(tmp_path, capsys: pytest.CaptureFixture[str]) -> None:  # type: ignore[no-untyped-def]
    p = tmp_path / "s.json"
    p.write_text('{"grid": {"rowz": 3}}')
    assert main(["design", "--scenario", str(p)]) == 2
    assert "grid.rowz" in capsys.readouterr().err


def test_design_target_gap_chooses_and_marks(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["design", "--target-gap-s", "1.0"]) == 0
    out = capsys.readouterr().out
    assert "safety gap g           1.000 s" in out
    assert "* lambda  33.333 m  v_d  10.67 m/s" in out


def test_design_target_gap_json_and_refusal(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["design", "--scenario", "paper-safe", "--json"]) == 0
    rep = json.loads(capsys.readouterr().out)
    assert rep["safety_gap_s"] >= 1.0 - 1e-9 and rep["target_gap_s"] == 1.0
    assert any(c["ok"] for c in rep["operating_point"]["candidates"])
    assert main(["design", "--target-gap-s", "3"]) == 0  # over capacity: designed, warned
    out = capsys.readouterr().out
    assert "warning                demand exceeds capacity: segment" in out
    assert "* lambda  50.000 m  v_d   6.33 m/s  q    456 veh/h" in out


def test_design_refuses_a_gap_no_wavelength_meets(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    f = tmp_path / "big_s.toml"
    f.write_text("[design]\ntarget_gap_s = 1.0\nsafety_distance_m = 60.0\n", encoding="utf-8")
    assert main(["design", "--scenario", str(f)]) == 2
    err = capsys.readouterr().err
    assert "no operating point with gap >= 1.0 s" in err and "candidates: none" in err


def test_design_paper_notes_small_gap(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["design"]) == 0
    assert "below the ~1 s post-encroachment time" in capsys.readouterr().out


SCENARIOS = Path(__file__).resolve().parents[2] / "simulator_bridge" / "scenarios"


def test_design_grid_120m_is_exact_with_one_wavelength(capsys: pytest.CaptureFixture[str]) -> None:
    """Issue 14: the paper grid with 120 m links (6.5 waves between boxes) is designed."""
    assert main(["design", "--scenario", str(SCENARIOS / "grid-120m.toml"), "--json"]) == 0
    rep = json.loads(capsys.readouterr().out)
    assert rep["max_servicing_residual_rad"] <= 1e-6
    assert rep["max_continuity_residual_rad"] <= 1e-6
    assert rep["design_method"] == "milp" and rep["wavelength_m"] == 20.0
    assert rep["segment_wavelengths_m"] == [20.0] * 24
    assert all(abs(r["residual_rad"]) <= 1e-6 for r in rep["residuals"])
    turns = rep["movements_without_phase_constraint"]
    assert len(turns) == 9 and {t["kind"] for t in turns} == {"right"}
    assert all("spacing reset" in t["fallback"] for t in turns)
    for seg in rep["segments"]:
        assert seg["capacity_veh_h"] == 1800.0 and seg["gap_s"] == pytest.approx(0.4)
        assert 0.0 <= seg["offset_rad"] < 2 * math.pi


def test_design_irregular_grid_per_segment_wavelengths(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["design", "--scenario", str(SCENARIOS / "grid-irregular.toml")]) == 0
    out = capsys.readouterr().out
    assert "design method          milp" in out and "per segment: see lambda_m" in out
    assert main(["design", "--scenario", str(SCENARIOS / "grid-irregular.toml"), "--json"]) == 0
    rep = json.loads(capsys.readouterr().out)
    lams = rep["segment_wavelengths_m"]
    assert len(set(lams)) > 1 and min(lams) >= 20.0 and max(lams) <= 25.0
    assert rep["max_continuity_residual_rad"] <= 1e-6
    assert rep["max_servicing_residual_rad"] <= 1e-6
    assert rep["safety_gap_s"] >= 0.4 - 1e-9


def test_design_infeasible_names_the_constraint(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    p = tmp_path / "tight.toml"
    p.write_text(
        '[grid]\nrows = 2\ncols = 2\nlink_length_m = 120.0\n'
        'link_length_overrides_m = { "H0-1" = 125.0 }\n'
        "[design]\noptimise = true\nwavelength_band_ratio = 0.0\n"
    )
    assert main(["design", "--scenario", str(p)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("kv2x design: no offsets and wavelengths in [20, 20] m")
    assert "worst: " in err and " between segments " in err


# ---------------------------------------------------------------------------- --net (SUMO)
NETS = Path(__file__).resolve().parents[2] / "simulator_bridge" / "nets"
DESIGN_KEYS = {
    "intersections", "segments", "wavelength_m", "max_servicing_residual_rad",
    "max_continuity_residual_rad", "capacity_veh_h", "safety_gap_s",
}


@pytest.mark.sumo
def test_design_net_json_has_the_design_keys_rows_and_fallbacks(
    capsys: pytest.CaptureFixture[str],
) -> None:
    assert main(["design", "--net", str(NETS / "two-way-grid.net.xml"), "--json"]) == 0
    rep = json.loads(capsys.readouterr().out)
    assert DESIGN_KEYS <= set(rep)
    assert len(rep["intersections"]) == 4 and len(rep["segments"]) == 24
    assert len(rep["segment_wavelengths_m"]) == 24
    for row in rep["residuals"]:
        assert {"kind", "intersection", "seg_a", "seg_b", "residual_rad", "residual_m",
                "held"} <= set(row)
        if row["held"]:
            assert abs(row["residual_rad"]) <= 1e-6
    # the two-way boxes cannot have all four straight pairs half a wave apart (see
    # tests/simulator_bridge/sumo/test_sumo_import.py): each violated row is a listed fallback
    violated = [r for r in rep["residuals"] if not r["held"]]
    assert violated and rep["violated_constraints"] == len(violated)
    assert rep["max_servicing_residual_rad"] == max(r["residual_rad"] for r in violated)
    fb = rep["fallback_movements"]
    assert sum("slot separation" in f["reason"] for f in fb) == len(violated)
    lefts = [f for f in fb if f["direction"] == "l"]
    assert lefts and all(f["fallback"] == "yield" for f in lefts)


@pytest.mark.sumo
def test_design_net_text_and_bad_input(tmp_path, capsys: pytest.CaptureFixture[str]) -> None:  # type: ignore[no-untyped-def]
    assert main(["design", "--net", str(NETS / "rand-seed11.net.xml")]) == 0
    out = capsys.readouterr().out
    assert "fallback movements" in out and "max held residual" in out
    for path, msg in (
        (tmp_path / "none.net.xml", "no such file"),
        (NETS.parent / "scenarios" / "grid-120m.toml", "not XML"),
    ):
        assert main(["design", "--net", str(path)]) == 2
        err = capsys.readouterr().err
        assert msg in err and err.count("\n") == 1
    assert main(["design", "--net", str(NETS / "rand-seed11.net.xml"),
                 "--target-gap-s", "1"]) == 2
    assert "--target-gap-s" in capsys.readouterr().err


@pytest.mark.sumo
def test_design_net_multi_lane_refused(tmp_path, capsys: pytest.CaptureFixture[str]) -> None:  # type: ignore[no-untyped-def]
    import subprocess

    from simulator_bridge.sumo.tools import sumo_binary

    subprocess.run(
        [str(sumo_binary("netgenerate")), "--grid", "--grid.number", "2",
         "--default.lanenumber", "2", "-o", "g.net.xml"],
        cwd=tmp_path, check=True, capture_output=True,
    )
    assert main(["design", "--net", str(tmp_path / "g.net.xml")]) == 2
    err = capsys.readouterr().err
    assert "has 2 lanes" in err and "--lanes rightmost" in err and err.count("\n") == 1
    assert main(["design", "--net", str(tmp_path / "g.net.xml"), "--lanes", "rightmost",
                 "--json"]) == 0
    rep = json.loads(capsys.readouterr().out)
    assert rep["lane_policy"] == "rightmost" and rep["links_not_modelled"]


@pytest.mark.sumo
def test_design_net_with_a_target_gap_takes_the_shortest_wave_with_it(
    capsys: pytest.CaptureFixture[str],
) -> None:
    """paper-safe (G = 1 s, v_d = 10 m/s, a 4.0 x 1.8 m car, dt = 0.1 s) on a SUMO net: a
    crossing car occupies 2 W + L = 7.6 m of a conflict zone (the monitor's, not S = 6 m)
    and the monitor samples every dt, so lambda_0 = 2 (2 W + L + (G + dt) v_d) = 37.2 m; the
    report states the gap as the monitor reads it, G."""
    assert main(["design", "--net", str(NETS / "two-way-grid.net.xml"), "--scenario",
                 "paper-safe", "--json"]) == 0
    rep = json.loads(capsys.readouterr().out)
    assert rep["wavelength_m"] == pytest.approx(2.0 * (7.6 + 1.1 * 10.0))
    assert rep["zone_occupancy_m"] == pytest.approx(7.6) and rep["target_gap_s"] == 1.0
    assert rep["safety_gap_s"] == pytest.approx(1.0, abs=1e-6)
    held = [r for r in rep["residuals"] if r["kind"] == "servicing" and r["held"]]
    assert held and min(r["gap_s"] for r in held) >= 1.1 - 1e-6  # g + dt in continuous time
    assert rep["capacity_veh_h"] == pytest.approx(3600 * 10.0 / 37.2)
    assert main(["design", "--net", str(NETS / "two-way-grid.net.xml"), "--scenario",
                 "paper-safe"]) == 0
    assert ("safety gap g           1.000 s as the monitor reads it (target 1.000 s: pairs "
            "served by phase 1.100 s apart") in capsys.readouterr().out
    assert rep["held_rows_above_tolerance"] == 0
