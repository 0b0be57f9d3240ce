"""Capacity of each controller from a demand sweep's rows (issue 22's demand sweep), pure.

From the tidy rows of :mod:`simulator_bridge.runs.sweep` (one per demand level, seed and
controller), :func:`capacity_report` gives, per controller and level, the mean and spread over
the seeds of the delay [s/km], the energy-neutral fuel [g], the throughput share, the unfinished
counts and the safety counters, and applies the issue's rules:

* **undersaturated** at a level: every seed ran (``status = "ok"``), no counted vehicle is left
  unfinished on any seed, and the mean delay over the seeds is under
  :data:`DELAY_FACTOR` (2) times the controller's own mean delay at the reference level
  (250 veh/h per entry, or the lowest level of the sweep when 250 is not among them; the report
  names the level used). At the reference level the ratio is 1, so it is undersaturated there
  exactly when all its counted vehicles finish.
* **capacity** [veh/h per entry]: the highest level ``L`` such that the controller is
  undersaturated at every level up to and including ``L`` (it "stays" under the bound); None
  when it is not undersaturated at the reference level. ``capacity_lower_bound`` is True when
  no level above ``L`` was run for the controller (the sweep's top level, or the levels above
  ran nothing, e.g. the design refused the demand): the sweep did not see it fail.
* **below the best human baseline**: at each level the best human baseline is the controller
  of :data:`simulator_bridge.baselines.drivers.HUMAN_CONTROLLERS` with the lowest mean delay;
  every other controller (Kuramoto, ``aim``, a future one) is checked for a mean delay below
  that baseline's at every level where that baseline is undersaturated. A controller that did
  not run at such a level fails the check there.

A row that did not run (``status != "ok"``, e.g. ``"infeasible"``) enters no mean. No I/O.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from typing import Any

from simulator_bridge.baselines.drivers import HUMAN_CONTROLLERS
from simulator_bridge.evaluation.compare import mean_ci95

#: A level is undersaturated while the delay stays under this factor times the reference's.
DELAY_FACTOR = 2.0
#: The issue's reference demand [veh/h per entry] (the lowest level when it is not swept).
REFERENCE_RATE_VEH_H = 250.0

#: Per-run metrics averaged over the seeds (mean, sample std, 95 % t half width).
MEAN_METRICS = (
    "delay_s_per_km_mean",
    "fuel_g_mean",
    "throughput_share",
    "entry_delay_s_mean",
    "entry_wait_s_mean",
    "stops_mean",
)
#: Safety counters summed over the seeds (an invariant: all zero).
SAFETY_COUNTERS = ("collisions", "headway_violations", "conflicts")
#: Gaps whose minimum over the seeds is reported [s].
MIN_GAPS = ("min_conflict_gap_s", "pet_s_min")
#: The designed operating point of the level (chosen from the demand).
DESIGN_KEYS = ("wavelength_m", "design_speed_mps", "safety_gap_s")


def throughput_share(row: Mapping[str, Any]) -> float | None:
    """Share of the counted vehicles that finished: ``1 - counted_unfinished /
    vehicles_counted`` (None without counted vehicles)."""
    n = row.get("vehicles_counted")
    left = row.get("counted_unfinished")
    if not isinstance(n, int | float) or not n or not isinstance(left, int | float):
        return None
    return 1.0 - float(left) / float(n)


def reference_rate(rates: Iterable[float]) -> float:
    """The reference level: :data:`REFERENCE_RATE_VEH_H` if swept, else the lowest level."""
    levels = sorted(set(rates))
    if not levels:
        raise ValueError("no demand levels: the sweep has no rows")
    return REFERENCE_RATE_VEH_H if REFERENCE_RATE_VEH_H in levels else levels[0]


def level_stats(rows: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
    """The statistics of one controller at one level from its rows (one per seed)."""
    ok = [r for r in rows if r.get("status") == "ok"]
    out: dict[str, Any] = {
        "seeds": sorted(int(r["seed"]) for r in rows),
        "seeds_run": len(ok),
        "status": "ok" if rows and len(ok) == len(rows) else _not_run_status(rows),
    }
    if len(ok) < len(rows):
        out["reason"] = next(
            (str(r.get("reason")) for r in rows if r.get("status") != "ok"), None
        )
    for key in MEAN_METRICS:
        vals = [
            float(v) for r in ok
            if (v := (throughput_share(r) if key == "throughput_share" else r.get(key)))
            is not None
        ]
        out[key] = _spread(vals)
    out["counted_unfinished_total"] = sum(int(r.get("counted_unfinished") or 0) for r in ok)
    out["counted_unfinished_max"] = max((int(r.get("counted_unfinished") or 0) for r in ok),
                                        default=None)
    out["vehicles_counted_total"] = sum(int(r.get("vehicles_counted") or 0) for r in ok)
    for key in SAFETY_COUNTERS:
        vals_i = [r.get(key) for r in ok]
        out[key] = sum(int(v) for v in vals_i if v is not None) if ok else None
        if any(v is None for v in vals_i):
            out[key + "_missing_seeds"] = sum(v is None for v in vals_i)
    for key in MIN_GAPS:
        gaps = [float(r[key]) for r in ok if r.get(key) is not None]
        out[key] = min(gaps) if gaps else None
    for key in DESIGN_KEYS:  # the level's operating point (the same on every seed)
        out[key] = next((r[key] for r in rows if r.get(key) is not None), None)
    return out


def _not_run_status(rows: Sequence[Mapping[str, Any]]) -> str:
    statuses = {str(r.get("status")) for r in rows if r.get("status") != "ok"}
    if not rows:
        return "missing"
    return statuses.pop() if len(statuses) == 1 else "mixed"


def _spread(vals: Sequence[float]) -> dict[str, float | int | None]:
    """Mean, sample standard deviation and 95 % t half width over the seeds."""
    finite = [v for v in vals if math.isfinite(v)]
    if not finite:
        return {"mean": None, "std": None, "ci95": None, "n": 0}
    mean, half = mean_ci95(finite)
    n = len(finite)
    std = math.sqrt(sum((v - mean) ** 2 for v in finite) / (n - 1)) if n > 1 else None
    return {"mean": mean, "std": std, "ci95": half, "n": n}


def saturation(stats: Mapping[str, Any], reference_delay: float | None) -> dict[str, Any]:
    """Whether one level's ``stats`` (:func:`level_stats`) is undersaturated against the
    controller's mean delay at the reference level ``reference_delay`` [s/km], and why not."""
    delay = stats["delay_s_per_km_mean"]["mean"]
    if stats["status"] != "ok":
        return {"undersaturated": False, "delay_ratio": None,
                "why_not": f"not run: {stats['status']} ({stats.get('reason')})"}
    ratio = None
    if delay is not None and reference_delay is not None and reference_delay > 0:
        ratio = float(delay) / float(reference_delay)
    if stats["counted_unfinished_total"] > 0:
        return {"undersaturated": False, "delay_ratio": ratio,
                "why_not": f"{stats['counted_unfinished_total']} counted vehicles unfinished"}
    if reference_delay is None:
        return {"undersaturated": False, "delay_ratio": None,
                "why_not": "no undersaturated reference level"}
    if ratio is None:
        return {"undersaturated": False, "delay_ratio": None,
                "why_not": f"delay {delay} against reference {reference_delay}"}
    if not ratio < DELAY_FACTOR:
        return {"undersaturated": False, "delay_ratio": ratio,
                "why_not": f"delay {ratio:.2f} x the reference level's (limit {DELAY_FACTOR:g})"}
    return {"undersaturated": True, "delay_ratio": ratio, "why_not": None}


def controller_capacity(levels: Mapping[float, Mapping[str, Any]]) -> dict[str, Any]:
    """Capacity of one controller from its levels (level -> stats with the
    :func:`saturation` fields), by the rule of the module note."""
    order = sorted(levels)
    capacity = None
    failed_at = None
    for rate in order:
        if levels[rate]["undersaturated"]:
            capacity = rate
            continue
        failed_at = rate
        break
    above = [r for r in order if capacity is None or r > capacity]
    ran_above = any(levels[r]["status"] == "ok" for r in above)
    return {
        "capacity_veh_h": capacity,
        "capacity_lower_bound": capacity is not None and not ran_above,
        "first_level_over": failed_at,
        "why_over": None if failed_at is None else levels[failed_at]["why_not"],
    }


def best_human(levels_by_c: Mapping[str, Mapping[float, Mapping[str, Any]]],
               rate: float) -> str | None:
    """The human baseline with the lowest mean delay at ``rate`` (None if none ran)."""
    cands = []
    for c in HUMAN_CONTROLLERS:
        st = levels_by_c.get(c, {}).get(rate)
        if st is not None and st["status"] == "ok":
            d = st["delay_s_per_km_mean"]["mean"]
            if d is not None:
                cands.append((float(d), c))
    return min(cands)[1] if cands else None


def versus_best_human(
    levels_by_c: Mapping[str, Mapping[float, Mapping[str, Any]]], rates: Sequence[float]
) -> dict[str, Any]:
    """Per level the best human baseline and whether it is undersaturated; per other
    controller whether its mean delay is below that baseline's at every level where it is
    undersaturated (None: no such level)."""
    per_level = []
    checked: list[float] = []
    for rate in rates:
        best = best_human(levels_by_c, rate)
        st = levels_by_c[best][rate] if best is not None else None
        under = bool(st is not None and st["undersaturated"])
        entry: dict[str, Any] = {
            "rate_veh_h": rate,
            "best_human": best,
            "best_human_delay_s_per_km": None if st is None else st["delay_s_per_km_mean"]["mean"],
            "best_human_undersaturated": under,
            "below_best_human": {},
        }
        if under:
            checked.append(rate)
        per_level.append(entry)
    verdicts: dict[str, Any] = {}
    for c in levels_by_c:
        if c in HUMAN_CONTROLLERS:
            continue
        fails = []
        for entry in per_level:
            if not entry["best_human_undersaturated"]:
                continue
            st = levels_by_c[c].get(entry["rate_veh_h"])
            d = None if st is None or st["status"] != "ok" else st["delay_s_per_km_mean"]["mean"]
            below = d is not None and float(d) < float(entry["best_human_delay_s_per_km"])
            entry["below_best_human"][c] = below
            if not below:
                fails.append(entry["rate_veh_h"])
        verdicts[c] = {
            "below_at_every_checked_level": (not fails) if checked else None,
            "levels_failed": fails,
        }
    return {"levels": per_level, "levels_checked": checked, "controllers": verdicts}


def capacity_report(rows: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
    """The sweep's capacity block (JSON-ready): the reference level, per controller its levels
    and capacity, the comparison with the best human baseline, and the safety total."""
    rates = sorted({float(r["rate_veh_h"]) for r in rows})
    ref = reference_rate(rates)
    controllers = list(dict.fromkeys(str(r["controller"]) for r in rows))
    levels_by_c: dict[str, dict[float, dict[str, Any]]] = {}
    out_c: dict[str, Any] = {}
    for c in controllers:
        levels: dict[float, dict[str, Any]] = {}
        for rate in rates:
            at = [r for r in rows if r["controller"] == c and float(r["rate_veh_h"]) == rate]
            levels[rate] = level_stats(at)
        ref_st = levels[ref]
        ref_delay = ref_st["delay_s_per_km_mean"]["mean"]
        ref_ok = ref_st["status"] == "ok" and ref_st["counted_unfinished_total"] == 0
        for st in levels.values():
            st.update(saturation(st, ref_delay if ref_ok else None))
        levels_by_c[c] = levels
        out_c[c] = {
            "reference_delay_s_per_km": ref_delay if ref_ok else None,
            **controller_capacity(levels),
            "levels": [{"rate_veh_h": rate, **levels[rate]} for rate in rates],
        }
    safety = {k: sum(int(st.get(k) or 0) for lv in levels_by_c.values() for st in lv.values())
              for k in SAFETY_COUNTERS}
    vs = versus_best_human(levels_by_c, rates)
    return {
        "rates_veh_h": rates,
        "reference_rate_veh_h": ref,
        "delay_factor": DELAY_FACTOR,
        "human_controllers": [c for c in HUMAN_CONTROLLERS if c in levels_by_c],
        "rule": (
            "undersaturated: every seed ran, no counted vehicle unfinished, mean delay < "
            f"{DELAY_FACTOR:g} x the controller's mean delay at {ref:g} veh/h; capacity: the "
            "highest level up to which it is undersaturated at every level"
        ),
        "controllers": out_c,
        "versus_best_human": vs,
        "kuramoto_below_best_human": (vs["controllers"].get("kuramoto") or {}).get(
            "below_at_every_checked_level"),
        "safety_totals": safety,
    }
