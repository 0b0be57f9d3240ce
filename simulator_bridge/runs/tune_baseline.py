"""The fixed-time baseline's plan: Webster timing, offsets tuned on a calibration seed, cached.

:func:`tune_signal_plan` (``kv2x tune-baseline``):

1. the saturation flow and lost time of the plant's own drivers are measured by a
   queue-discharge test in the plant (:mod:`simulator_bridge.baselines.discharge`);
2. Webster's cycle and splits at that flow, then a search over cycles, splits and offsets
   (:mod:`simulator_bridge.baselines.plan_search`); an oversaturated demand gets the longest
   cycle of the search range and is flagged;
3. each candidate is simulated in the bundled plant on the **calibration seed**
   (``baseline.calibration_seed``, never an evaluation seed: :func:`check_evaluation_seed`)
   with ``baseline.calibration_duration_s`` of demand, and the one with the lowest mean delay
   against the speed limit [s/km] of the counted vehicles is the plan, by the evaluation's rule
   (an unfinished counted vehicle completed at the free speed,
   :func:`delay_vs_speed_limit_s_per_km`).

The plan depends on the scenario only through :func:`plan_key` (a content hash of the fields
that shape the plan, not of the evaluation seed), so one tuning serves every evaluation seed.
:func:`baseline_signal_plan` returns the cached plan of that hash: first from
``plan_cache_dir`` (default :func:`default_plan_cache_dir`: ``$KV2X_PLAN_CACHE_DIR``, else
``~/.cache/kv2x/signal_plans``), then from the plans shipped with
the package (:data:`BUNDLED_PLAN_DIR`, e.g. the paper preset's), else it tunes and writes the
cache. ``baseline.plan = "paper"`` gives the paper's plan instead (no tuning).
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import tempfile
from collections.abc import Callable
from pathlib import Path

import numpy as np

from agent.design.network_design import design
from agent.scenario.model import Scenario
from agent.scenario.seed_sets import CALIBRATION
from simulator_bridge.baselines.signal_plan import SignalPlan, paper_plan, webster_plan
from simulator_bridge.baselines.signalised import horizontal_wave_offsets

__all__ = [
    "BUNDLED_PLAN_DIR",
    "PLAN_CACHE_ENV",
    "CalibrationSeedError",
    "baseline_signal_plan",
    "calibration_scenario",
    "check_calibration_seed",
    "default_plan_cache_dir",
    "calibration_seeds",
    "check_evaluation_seed",
    "delay_vs_speed_limit_s_per_km",
    "plan_key",
    "tune_signal_plan",
]

#: Plans shipped with the package (``<plan_key>.json``), read when the cache has none.
BUNDLED_PLAN_DIR = Path(__file__).resolve().parents[1] / "signal_plans"
#: Default offset grid step when ``baseline.offset_step_s`` is 0 [s].
DEFAULT_OFFSET_STEP_S = 2.0

#: Version of the plan method in :func:`plan_key` (4: discharge test + search, drivers of issue 21,
#: simulator_bridge/baselines/plan_search.py; the drivers' code is part of the method. 5: the red
#: stop aims STOP_MARGIN_M short of the line; the key holds the designed entry speed and the
#: network's geometry. 6: amber stop-or-go judged for a stop BOX_STOP_CLEAR_M short, and a driver
#: gone on amber that can no longer rest that far short goes on into the all-red).
PLAN_VERSION = 6

_MEMO: dict[str, SignalPlan] = {}


class CalibrationSeedError(ValueError):
    """An evaluation run asked for the seed the baseline's offsets were tuned on."""


def calibration_seeds(scenario: Scenario) -> tuple[list[int], list[int]]:
    """The search's calibration seeds and the held-out calibration seeds that confirm it."""
    b = scenario.baseline
    n = b.calibration_seed_count
    return (
        [b.calibration_seed + k for k in range(n)],
        [b.calibration_seed + n + k for k in range(n)],
    )


def check_evaluation_seed(scenario: Scenario) -> None:
    """Refuse to evaluate on a calibration seed (one-line error naming the fields)."""
    b = scenario.baseline
    search, confirm = calibration_seeds(scenario)
    seed = scenario.demand.seed
    if seed in search or seed in confirm:
        raise CalibrationSeedError(
            f"demand.seed={seed} is one of the calibration seeds baseline.calibration_seed="
            f"{b.calibration_seed} .. +{2 * b.calibration_seed_count - 1} "
            "(baseline.calibration_seed_count x 2): the baseline's plan is tuned on them, "
            "evaluate on another one"
        )


def check_calibration_seed(scenario: Scenario) -> None:
    """Refuse to tune on a seed outside the calibration set
    (:data:`agent.scenario.seed_sets.CALIBRATION`):
    nothing is tuned on development or evaluation seeds."""
    seed = scenario.baseline.calibration_seed
    if seed not in CALIBRATION:
        raise CalibrationSeedError(
            f"baseline.calibration_seed={seed} is not in the calibration seed set "
            f"({CALIBRATION.label}): the baseline is tuned on calibration seeds only"
        )


def plan_key(scenario: Scenario) -> str:
    """Content hash (16 hex digits) of everything the tuned plan depends on.

    Besides the scenario's fields that shape the baseline's runs, the design's resolved values
    the plant takes from it: the entry speed ``v_d`` at which vehicles enter the upstream links
    (chosen by the operating point, so ``paper`` and ``paper-safe`` differ: 10 and 10.67 m/s) and
    the network's segment, movement and box lengths."""
    d = scenario.model_dump(mode="json")
    demand = {k: v for k, v in d["demand"].items() if k != "seed"}
    dsg = design(scenario)
    net = dsg.network
    parts = {
        "entry_speed_mps": round(float(dsg.speed_mps), 9),
        "network": {
            "segment_length_m": [round(float(x), 9) for x in net.length_m],
            "movement_length_m": [round(float(x), 9) for x in net.move_length_m],
            "box_m": [round(float(i.box_m), 9) for i in net.intersections],
            "entries": [int(e) for e in net.entries],
        },
        "grid": d["grid"],
        "demand": demand,
        "vehicle": d["vehicle"],
        "dt_s": d["sim"]["dt_s"],
        "drain_s": d["sim"]["drain_s"],
        "metrics": d["metrics"],
        "baseline": d["baseline"],
        "speed_limit_mps": scenario.speed_limit_mps,
        "entry": [d["design"]["speed_mps"], d["design"]["safety_distance_m"]],
        "version": PLAN_VERSION,
    }
    text = json.dumps(parts, sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def calibration_scenario(scenario: Scenario) -> Scenario:
    """The scenario on the calibration seed and the calibration duration."""
    b = scenario.baseline
    duration = b.calibration_duration_s or scenario.demand.duration_s
    dem = scenario.demand.model_copy(update={"seed": b.calibration_seed, "duration_s": duration})
    return scenario.model_copy(update={"demand": dem})


def delay_vs_speed_limit_s_per_km(res: object) -> float:
    """Mean delay [s/km] against the speed limit of the counted vehicles of a run, by the rule of
    the evaluation (:meth:`simulator_bridge.runs.result.RunResult.outcomes`): every vehicle of the
    counting window, an unfinished one completed at the free speed (a lower bound)."""
    out = res.outcomes()  # type: ignore[attr-defined]
    return float(out.delay_s_per_km[out.counted].mean()) if out.counted.any() else math.inf


#: Runs the fixed-time baseline of a scenario under a candidate plan, without trajectories
#: (:func:`simulator_bridge.runs.simulate.run_baseline_plan`; passed in, since the simulator
#: itself asks this module for its plan).
RunBaseline = Callable[[Scenario, SignalPlan], object]


def tune_signal_plan(
    scenario: Scenario,
    run_baseline: RunBaseline,
    progress: Callable[[str], None] | None = None,
) -> SignalPlan:
    """The plan timed for the plant's own drivers: discharge test, Webster at the measured flow,
    cycle/split/offset search on the calibration seed
    (:func:`simulator_bridge.baselines.plan_search.search_signal_plan`)."""
    from simulator_bridge.baselines.plan_search import search_signal_plan

    cal = calibration_scenario(scenario)
    search, confirm = calibration_seeds(scenario)

    def on_seeds(seeds: list[int]) -> Callable[[SignalPlan], float]:
        def evaluate(plan: SignalPlan) -> float:
            vals = []
            for seed in seeds:
                dem = cal.demand.model_copy(update={"seed": seed})
                sc = cal.model_copy(update={"demand": dem})
                res = run_baseline(sc, plan)
                vals.append(delay_vs_speed_limit_s_per_km(res))
            return float(np.mean(vals))

        return evaluate

    plan = search_signal_plan(scenario, on_seeds(search), progress, confirm=on_seeds(confirm))
    return plan.with_offsets(
        np.asarray(plan.offsets_s),
        method=plan.method,
        plan_key=plan_key(scenario),
        calibration_seed=scenario.baseline.calibration_seed,
        calibration_seeds_search=search,
        calibration_seeds_confirm=confirm,
        calibration_duration_s=cal.demand.duration_s,
    )


#: The environment variable naming the signal plan cache (over ``~/.cache/kv2x/signal_plans``).
PLAN_CACHE_ENV = "KV2X_PLAN_CACHE_DIR"


def default_plan_cache_dir() -> Path:
    """Where tuned plans are cached when no ``plan_cache_dir`` is given: the directory named by
    ``$KV2X_PLAN_CACHE_DIR`` (a shared or per-job cache), else ``~/.cache/kv2x/signal_plans``."""
    env = os.environ.get(PLAN_CACHE_ENV, "")
    return Path(env) if env else Path.home() / ".cache/kv2x/signal_plans"


def _writable_cache(cache: Path, given: bool) -> None:
    """Make ``cache`` or refuse it by name, before any tuning (so no tuned plan is lost)."""
    where = ("plan_cache_dir (--plan-cache)" if given
             else f"${PLAN_CACHE_ENV}" if os.environ.get(PLAN_CACHE_ENV) else "the plan cache")
    try:
        cache.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise ValueError(f"{where}={str(cache)!r}: must be a writable directory ({err})") from err
    if not os.access(cache, os.W_OK | os.X_OK):
        raise ValueError(f"{where}={str(cache)!r}: must be a writable directory (no write "
                         "permission)")


def _write(path: Path, plan: SignalPlan) -> None:
    """Write ``plan`` to ``path`` atomically (a temporary file in the same directory, then
    renamed): two processes tuning the same plan at once never leave a half-written file for a
    third to read."""
    fd, tmp = tempfile.mkstemp(prefix=f".{path.stem}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as f:
            f.write(plan.model_dump_json(indent=2) + "\n")
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def _read(path: Path) -> SignalPlan | None:
    if not path.is_file():
        return None
    return SignalPlan.model_validate_json(path.read_text(encoding="utf-8"))


def baseline_signal_plan(
    scenario: Scenario,
    plan_cache_dir: str | Path | None = None,
    progress: Callable[[str], None] | None = None,
    *,
    tune: bool = True,
    run_baseline: RunBaseline | None = None,
) -> SignalPlan:
    """The fixed-time baseline's plan of ``scenario`` (module note: paper, cached or tuned).

    ``tune=False``: without a cached plan return Webster's timing with all offsets 0 (not
    cached; for exports whose fixed-time program is not run, e.g. SUMO's Kuramoto runs).
    Tuning runs the candidates with ``run_baseline`` (required when no plan is cached)."""
    spec = scenario.baseline
    if spec.plan == "paper":
        net = design(scenario).network
        wave = horizontal_wave_offsets(net, spec.cycle_s, scenario.speed_limit_mps)
        return paper_plan(net, spec, wave)
    key = plan_key(scenario)
    if key in _MEMO:
        return _MEMO[key]
    cache = Path(plan_cache_dir) if plan_cache_dir else default_plan_cache_dir()
    plan = _read(cache / f"{key}.json") or _read(BUNDLED_PLAN_DIR / f"{key}.json")
    if plan is None and not tune:
        net = design(scenario).network
        return webster_plan(net, scenario.demand, spec).with_offsets(
            np.zeros(len(net.intersections)), method="Webster cycle and splits; offsets not tuned"
        )
    if plan is None:
        if run_baseline is None:
            raise ValueError(f"no cached plan {key} for this scenario and no run_baseline to tune "
                             "one (simulator_bridge.runs.simulate.scenario_baseline_plan tunes)")
        _writable_cache(cache, plan_cache_dir is not None and str(plan_cache_dir) != "")
        plan = tune_signal_plan(scenario, run_baseline, progress)
        _write(cache / f"{key}.json", plan)
    _MEMO[key] = plan
    return plan
