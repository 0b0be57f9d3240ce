"""`kv2x spat-export`: tlLogic programs and CSV timetables from the paper design."""

from __future__ import annotations

import csv
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

from kv2x.cli import main


def test_spat_export_paper(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["spat-export", "--out", str(tmp_path), "--cycles", "2"]) == 0
    root = ET.parse(tmp_path / "kuramoto.tll.xml").getroot()
    programs = root.findall("tlLogic")
    assert len(programs) == 9
    for prog in programs:
        phases = prog.findall("phase")
        # omega = pi rad/s: one cycle of the mean phase is 2 s.
        assert sum(float(p.get("duration", "0")) for p in phases) == pytest.approx(2.0)
        for p in phases:
            state = p.get("state", "")
            # Straight movements of the two approaches are never green together.
            assert not ("G" in state[:1] and "G" in state[1:2])
    rows = list(csv.DictReader((tmp_path / "timetable_I11.csv").open()))
    for group in ("1", "2"):
        g = [r for r in rows if r["signal_group"] == group]
        assert float(g[0]["t_start_s"]) == 0.0
        assert float(g[-1]["t_end_s"]) == pytest.approx(4.0)
        for a, b in zip(g[:-1], g[1:], strict=False):
            assert a["t_end_s"] == b["t_start_s"]  # no gaps
    assert "9 tlLogic" in capsys.readouterr().out


def test_spat_export_bad_flag(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["spat-export", "--out", str(tmp_path), "--cycles", "0"]) == 2
    assert "--cycles" in capsys.readouterr().err
