"""Where tuned signal plans are cached (``simulator_bridge.runs.tune_baseline``): the directory
``$KV2X_PLAN_CACHE_DIR`` names, else ``~/.cache/kv2x/signal_plans``; written atomically; and the
tests' shipped plans (``tests/data/signal_plans``) are plans the tuner would read."""

from __future__ import annotations

import json
import os
from pathlib import Path

import pytest

import tests.conftest as conftest
from simulator_bridge.baselines.signal_plan import SignalPlan
from simulator_bridge.runs import tune_baseline
from simulator_bridge.runs.tune_baseline import (
    PLAN_CACHE_ENV,
    baseline_signal_plan,
    default_plan_cache_dir,
    plan_key,
)


def test_the_variable_names_the_cache_else_the_users_home(
    monkeypatch: pytest.MonkeyPatch, tmp_path: Path
) -> None:
    assert conftest.PLAN_CACHE_ENV == PLAN_CACHE_ENV
    monkeypatch.setenv(PLAN_CACHE_ENV, str(tmp_path / "plans"))
    assert default_plan_cache_dir() == tmp_path / "plans"
    monkeypatch.delenv(PLAN_CACHE_ENV)
    monkeypatch.setenv("HOME", str(tmp_path))
    assert default_plan_cache_dir() == tmp_path / ".cache/kv2x/signal_plans"
    monkeypatch.setenv(PLAN_CACHE_ENV, "")  # empty: as unset
    assert default_plan_cache_dir() == tmp_path / ".cache/kv2x/signal_plans"


def test_the_suite_runs_on_its_own_copy_of_the_shipped_plans() -> None:
    cache = Path(os.environ[PLAN_CACHE_ENV])
    assert cache != Path.home() / ".cache/kv2x/signal_plans"
    shipped = sorted(p.name for p in conftest.TEST_PLANS.glob("*.json"))
    assert shipped and set(shipped) <= {p.name for p in cache.glob("*.json")}


def test_a_cached_plan_is_read_and_a_tuned_one_written_whole(
    monkeypatch: pytest.MonkeyPatch, tmp_path: Path
) -> None:
    """The plan of the cache is what the scenario gets (no tuning); a plan tuned into an empty
    cache is written by rename (no temporary file left) and reads back equal."""
    from agent.scenario.model import scenario_from_mapping

    sc = scenario_from_mapping({"demand": {"rate_veh_h": 300, "duration_s": 40, "seed": 2},
                                "sim": {"drain_s": 30},
                                "metrics": {"first_vehicle": 1, "last_vehicle": 10}})
    shipped = next(iter(sorted(conftest.TEST_PLANS.glob("*.json"))))
    plan = SignalPlan.model_validate_json(shipped.read_text(encoding="utf-8"))
    key = plan_key(sc)
    monkeypatch.setattr(tune_baseline, "_MEMO", {})
    monkeypatch.setattr(tune_baseline, "tune_signal_plan", lambda *a, **k: plan)
    cache = tmp_path / "c"
    got = baseline_signal_plan(sc, cache, run_baseline=lambda *a, **k: None)  # type: ignore
    assert got == plan
    assert [p.name for p in cache.iterdir()] == [f"{key}.json"]
    assert SignalPlan.model_validate_json((cache / f"{key}.json").read_text("utf-8")) == plan
    monkeypatch.setattr(tune_baseline, "_MEMO", {})
    monkeypatch.setattr(tune_baseline, "tune_signal_plan", lambda *a, **k: pytest.fail("tuned"))
    assert baseline_signal_plan(sc, cache) == plan  # read, not tuned
    assert json.loads(shipped.read_text("utf-8"))["cycle_s"] == plan.cycle_s


def test_a_cache_that_is_a_file_is_refused_by_name_before_tuning(
    monkeypatch: pytest.MonkeyPatch, tmp_path: Path
) -> None:
    from agent.scenario.model import scenario_from_mapping

    sc = scenario_from_mapping({"demand": {"rate_veh_h": 300, "duration_s": 40, "seed": 2}})
    monkeypatch.setattr(tune_baseline, "_MEMO", {})
    monkeypatch.setattr(tune_baseline, "tune_signal_plan", lambda *a, **k: pytest.fail("tuned"))
    blocker = tmp_path / "plans"
    blocker.write_text("not a directory")
    monkeypatch.setenv(PLAN_CACHE_ENV, str(blocker))
    with pytest.raises(ValueError, match=r"\$KV2X_PLAN_CACHE_DIR='.*plans': must be a writable"):
        baseline_signal_plan(sc, run_baseline=lambda *a, **k: None)  # type: ignore
    with pytest.raises(ValueError, match=r"plan_cache_dir \(--plan-cache\)='.*plans': must be"):
        baseline_signal_plan(sc, blocker, run_baseline=lambda *a, **k: None)  # type: ignore
