"""`kv2x design` from the command line."""

from __future__ import annotations

import json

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
    assert main(["design", "--target-gap-s", "3"]) == 2
    err = capsys.readouterr().err
    assert "no operating point with gap >= 3.0 s" in err and "lambda=100 m" in err


def test_design_paper_notes_small_gap(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["design"]) == 0
    assert "below the ~1 s post-encroachment time" in capsys.readouterr().out
