"""Comparing controllers fairly: the best baseline, reductions against it, confidence intervals.

* :func:`best_baseline`: of the non-Kuramoto runs, the one with the lowest mean delay (the
  strongest human-driver comparison, not a chosen straw man).
* :func:`reduction` ``= 1 - kuramoto / reference`` of a metric's means; :func:`reductions_vs` of
  the compared metrics, :func:`summary_reductions` the reduction blocks of a run summary.
* :func:`mean_ci95`: the mean and the half width of its 95 % confidence interval from Student's
  t distribution over independent seeds, ``t_{0.975, n-1} s / sqrt(n)`` (``s`` the sample
  standard deviation, ``ddof = 1``); ``None`` for the half width with fewer than two values.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

#: summary key of each compared metric
METRICS: dict[str, str] = {"fuel": "fuel_g_mean", "delay": "delay_s_per_km_mean"}


#: Runs that are not baselines: the method (the paper's, ``kuramoto``, and with half-wave slots,
#: ``kuramoto-slots``) and the reservation competitor ``aim``, which is compared on its own
#: (``reduction_vs_aim``), not taken as the best signal baseline.
NOT_BASELINES = ("kuramoto", "kuramoto-slots", "aim")


def best_baseline(runs: Mapping[str, Mapping[str, Any]]) -> str | None:
    """Name of the baseline run (not in :data:`NOT_BASELINES`) with the lowest
    ``delay_s_per_km_mean`` (None if none)."""
    cands = [
        (float(r["delay_s_per_km_mean"]), name)
        for name, r in runs.items()
        if name not in NOT_BASELINES and r.get("delay_s_per_km_mean") is not None
    ]
    return min(cands)[1] if cands else None


def reduction(kuramoto: float | None, reference: float | None) -> float | None:
    """``1 - kuramoto / reference`` (None if either is missing or the reference is 0)."""
    if kuramoto is None or reference is None or reference == 0:
        return None
    return 1.0 - float(kuramoto) / float(reference)


def reductions_vs(
    runs: Mapping[str, Mapping[str, Any]], reference: str | None, method: str = "kuramoto",
) -> dict[str, float]:
    """Fuel and delay reduction of ``runs[method]`` against ``runs[reference]`` (rounded)."""
    k = runs.get(method)
    ref = runs.get(reference) if reference is not None else None
    out: dict[str, float] = {}
    if k is None or ref is None:
        return out
    for name, key in METRICS.items():
        red = reduction(k.get(key), ref.get(key))
        if red is not None:
            out[name] = round(red, 4)
    # the fuel burnt, without the energy-neutral boundary
    # (simulator_bridge/evaluation/vehicle_outcomes.py)
    red = reduction(k.get("fuel_g_mean_raw"), ref.get("fuel_g_mean_raw"))
    if red is not None:
        out["fuel_raw"] = round(red, 4)
    # The same fuel comparison under SUMO's HBEFA model, where both runs have it.
    k_h, ref_h = k.get("hbefa"), ref.get("hbefa")
    if isinstance(k_h, Mapping) and isinstance(ref_h, Mapping):
        red = reduction(k_h.get("fuel_g_mean"), ref_h.get("fuel_g_mean"))
        if red is not None:
            out["hbefa_fuel"] = round(red, 4)
    return out


def reductions(runs: Mapping[str, Mapping[str, Any]]) -> dict[str, float]:
    """``summary['reduction']``: ``1 - kuramoto/baseline`` of the fuel and delay means (rounded to
    4 digits), for the metrics both runs have (empty if either run is missing)."""
    return {k: v for k, v in reductions_vs(runs, "baseline").items() if k in METRICS}


def summary_reductions(
    runs: Mapping[str, Mapping[str, Any]], best: str | None
) -> dict[str, object]:
    """The reduction blocks of a run summary, for the runs present: ``reduction`` (kuramoto vs
    baseline, :func:`reductions`), ``reduction_vs_best`` (vs ``best``), ``reduction_vs_aim`` and
    ``kuramoto_slots_reduction_vs`` (the slot scheduler against best, aim and kuramoto)."""
    out: dict[str, object] = {}
    if "kuramoto" in runs and "baseline" in runs:
        out["reduction"] = reductions(runs)
    if "kuramoto" in runs and best is not None:
        out["reduction_vs_best"] = reductions_vs(runs, best)
    if "kuramoto" in runs and "aim" in runs:
        out["reduction_vs_aim"] = reductions_vs(runs, "aim")
    if "kuramoto-slots" in runs:
        slot_refs = {"best": best, "aim": "aim", "kuramoto": "kuramoto"}
        out["kuramoto_slots_reduction_vs"] = {
            name: reductions_vs(runs, ref, "kuramoto-slots")
            for name, ref in slot_refs.items() if ref is not None and ref in runs
        }
    return out


def mean_ci95(values: Sequence[float]) -> tuple[float, float | None]:
    """Mean of the finite ``values`` and the half width of its 95 % t confidence interval."""
    arr = np.asarray([v for v in values if v is not None and math.isfinite(v)], dtype=np.float64)
    if arr.size == 0:
        return math.nan, None
    mean = float(arr.mean())
    if arr.size < 2:
        return mean, None
    from scipy import stats  # here: importing scipy.stats costs about a second

    half = float(stats.t.ppf(0.975, arr.size - 1) * arr.std(ddof=1) / math.sqrt(arr.size))
    return mean, half


def ci_block(values: Sequence[float], digits: int = 4) -> dict[str, object]:
    """``{"mean", "std", "ci95", "lo", "hi", "n", "values"}`` of a per-seed sample (JSON-ready;
    ``std`` is the sample standard deviation, ddof = 1)."""
    mean, half = mean_ci95(values)
    finite = [v for v in values if v is not None and math.isfinite(v)]
    std = float(np.std(finite, ddof=1)) if len(finite) > 1 else 0.0

    def rnd(x: float | None) -> float | None:
        return None if x is None or not math.isfinite(x) else round(x, digits)

    return {
        "mean": rnd(mean),
        "std": rnd(std),
        "ci95": rnd(half),
        "lo": rnd(mean - half) if half is not None else None,
        "hi": rnd(mean + half) if half is not None else None,
        "n": int(sum(1 for v in values if v is not None and math.isfinite(v))),
        "values": [rnd(v) for v in values],
    }
