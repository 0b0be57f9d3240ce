"""The development, calibration and evaluation seed sets (agent/scenario/seed_sets.py) are
disjoint, and every place that tunes or evaluates keeps to them."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from agent.scenario.model import PAPER, PAPER_SAFE
from agent.scenario.seed_sets import (
    CALIBRATION,
    DEVELOPMENT,
    EVALUATION,
    SEED_SETS,
    seed_set_of,
    seed_sets_block,
)
from simulator_bridge.runs.tune_baseline import CalibrationSeedError, check_calibration_seed


def test_sets_are_disjoint_and_named() -> None:
    probe = range(0, 1_100_000, 7)
    for s in (*probe, 0, 99, 100, 101, 120, 121, 999, 1000, 1_000_003):
        assert sum(s in st for st in SEED_SETS.values()) <= 1, s
    assert EVALUATION.take() == list(range(101, 121))
    assert DEVELOPMENT.take(5) == [0, 1, 2, 3, 4]
    assert CALIBRATION.take(3) == [1000, 1001, 1002]
    with pytest.raises(ValueError, match="no upper end"):
        CALIBRATION.take()
    with pytest.raises(ValueError, match="has 20 seeds, asked 21"):
        EVALUATION.take(21)
    assert seed_set_of([1, 2, 3, 4, 5]) == "development"
    assert seed_set_of(list(range(101, 121))) == "evaluation"
    assert seed_set_of([5, 101]) == "mixed"
    assert seed_set_of([100]) == "unassigned"


def test_tuning_runs_on_calibration_seeds_only() -> None:
    for sc in (PAPER, PAPER_SAFE):
        assert sc.baseline.calibration_seed in CALIBRATION
        assert sc.demand.seed in DEVELOPMENT  # the presets' own seed is a development seed
        check_calibration_seed(sc)
    bad = PAPER.model_copy(
        update={"baseline": PAPER.baseline.model_copy(update={"calibration_seed": 105})}
    )
    with pytest.raises(CalibrationSeedError, match=r"calibration_seed=105 .*1000 and up"):
        check_calibration_seed(bad)


def test_block_names_every_set() -> None:
    blk = seed_sets_block([101, 102], 1_000_003)
    assert blk["set"] == "evaluation"
    assert blk["baseline_calibration_seed_set"] == "calibration"
    sets = blk["sets"]
    assert isinstance(sets, dict)
    assert set(sets) == {"development", "calibration", "evaluation"}


def _tiny_file(tmp_path: Path) -> Path:
    data = json.loads(PAPER_SAFE.model_dump_json())
    data["demand"]["duration_s"] = 30.0
    data["sim"]["drain_s"] = 20.0
    data["metrics"] = {"first_vehicle": 1, "last_vehicle": 20}
    path = tmp_path / "tiny.json"
    path.write_text(json.dumps(data))
    return path


def test_cli_seed_set_runs_the_set(tmp_path: Path) -> None:
    from kv2x.cli import main

    out = tmp_path / "out"
    argv = ["simulate", "--scenario", str(_tiny_file(tmp_path)), "--out", str(out),
            "--no-plots", "--no-hbefa", "--controller", "kuramoto", "--jobs", "1",
            "--seed-set", "evaluation", "--seeds", "2"]
    assert main(argv) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["seed_sets"]["seeds"] == [101, 102]
    assert summary["seed_sets"]["set"] == "evaluation"
    assert summary["scenario"]["demand"]["seed"] == 101
    assert summary["seeds"]["seeds"] == [101, 102]
    md = (out / "report.md").read_text()
    assert "**evaluation** set" in md
    assert main([*argv[:-4], "--seed", "3", "--seed-set", "evaluation"]) == 2
