"""``kv2x spat-export --controller kuramoto-slots``: a short paper-safe run (development seed 0,
60 s of demand) whose grant-derived SPaT passes the audit of conflicting greens on every message,
whose automated vehicles all cross their stop lines inside a green or amber of their own
signal group, and whose timetables (read back from the CSV, independently of the audit) never
show the two approaches of an intersection in a proceed state at once."""

from __future__ import annotations

import csv
import json
from pathlib import Path
from typing import Any

import pytest

from kv2x.cli import main

PROCEED = frozenset({"protected-Movement-Allowed", "protected-clearance"})
"""The proceed states the grant windows use (green, amber)."""
SEED = 0
"""A development seed (agent/scenario/seed_sets.py)."""


@pytest.fixture(scope="module")
def export(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict[str, Any]]:
    out = tmp_path_factory.mktemp("slots")
    rc = main(["spat-export", "--controller", "kuramoto-slots", "--scenario", "paper-safe",
               "--seed", str(SEED), "--duration-s", "60", "--out", str(out)])
    report = json.loads((out / "spat_grants.json").read_text())
    assert rc == 0, report
    return out, report


@pytest.mark.slow  # one whole-scenario run (about 10 s)
def test_every_message_passes_the_audit(export: tuple[Path, dict[str, Any]]) -> None:
    _out, rep = export
    b = rep["broadcaster"]
    audit = b["audit"]
    assert audit["messages"] == b["counts"]["ticks"] * 9
    assert audit["conflicting_green_messages"] == 0 and audit["undecodable"] == 0
    assert b["counts"]["refused"] == 0 and b["counts"]["errors"] == 0
    # no instant shown green to one movement was re-granted to a conflicting one
    assert b["commit"]["suppressed"] == 0
    assert audit["normal"] > 0.4 * audit["messages"]  # the clock starts with the first vehicle
    assert rep["safety"] == {"collisions": 0, "conflicts": 0, "headway_violations": 0}


@pytest.mark.slow  # one whole-scenario run (about 10 s)
def test_vehicles_cross_inside_their_own_green(export: tuple[Path, dict[str, Any]]) -> None:
    _out, rep = export
    c = rep["stop_line_crossings"]
    assert c["in_window"] > 100 and c["outside"] == 0, c
    assert c["min_margin_s"] > 0.0
    d = rep["display"]
    assert d["early_end"] == 0 and d["bad_transition"] == 0, d


@pytest.mark.slow  # one whole-scenario run (about 10 s)
def test_timetables_never_show_conflicting_proceed_states(
    export: tuple[Path, dict[str, Any]]
) -> None:
    out, _rep = export
    files = sorted(out.glob("timetable_*.csv"))
    assert len(files) == 9
    greens_seen = 0
    for f in files:
        rows = list(csv.DictReader(f.open()))
        iv: dict[int, list[tuple[float, float]]] = {1: [], 2: []}
        for r in rows:
            if r["state"] in PROCEED:
                iv[int(r["signal_group"])].append((float(r["t_start_s"]), float(r["t_end_s"])))
        greens_seen += len(iv[1]) + len(iv[2])
        for a0, a1 in iv[1]:
            for b0, b1 in iv[2]:
                assert max(a0, b0) >= min(a1, b1), (f.name, (a0, a1), (b0, b1))
    assert greens_seen > 50


@pytest.mark.parametrize(
    ("flags", "needle"),
    [(["--format", "etsi"], "--format etsi"), (["--rate-hz", "0"], "--rate-hz"),
     (["--duration-s", "0.5"], "--duration-s"), (["--horizon-s", "0"], "horizon_s")],
)
def test_bad_flags_are_refused_before_the_run(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], flags: list[str], needle: str
) -> None:
    assert main(["spat-export", "--controller", "kuramoto-slots", *flags,
                 "--out", str(tmp_path)]) == 2
    assert needle in capsys.readouterr().err
    assert not (tmp_path / "spat_grants.json").exists()
