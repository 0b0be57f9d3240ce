"""What ``kv2x sumo run`` on the grid writes and prints: the summary (:func:`grid_run_summary`,
the keys of ``kv2x simulate``'s plus SUMO's), the ``--compare`` check against the bundled plant
(:func:`compare_delays`) and the console tables (:func:`print_run_outcome`, :func:`print_table`).
The argument handling is :mod:`kv2x.cli_sumo`'s.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

from kv2x.cli_common import design_block, sumo_summary_head

SUMO_RUN_NOTES = (
    "SUMO Krauss drivers (sigma, tau in sumo_config; per-vehicle speedFactor = the bundled "
    "drivers' factor) under the exported programs: baseline = the bundled baseline's plan "
    "(cycle, greens, offsets), actuated = SUMO's actuated tlLogic with the bundled "
    "parameters; lengths forced to the model's.",
    "fuel_g_mean: our fuel model on SUMO's per-step speed/acceleration (+ idle fuel during "
    "insertion delay); sumo_fuel_g_mean: SUMO's HBEFA fuel (emissions device).",
    "collisions: SUMO's own detection (physical overlap, junctions checked); "
    "monitor_collisions/headway_violations/conflicts: our safety monitors on SUMO states.",
    "sumo_ssm: SUMO's SSM device on every vehicle (TTC < 3 s or PET < 2 s logged): the "
    "independent check of our pet_s_min / pet_s_p01 (simulator_bridge/sumo/ssm.py).",
)
"""``summary['notes']`` of ``kv2x sumo run`` on the grid."""

#: The keys of a bundled run that ``--compare`` keeps beside SUMO's.
BUNDLED_KEYS = ("fuel_g_mean", "delay_s_per_km_mean", "travel_time_s_mean", "collisions",
                "conflicts", "vehicles_counted", "wall_s")


def grid_run_summary(
    scenario: object,
    cfg: object,
    runs: dict[str, object],
    results: Mapping[str, object],
    controllers: list[str],
    *,
    compare: bool,
) -> dict[str, object]:
    """``summary.json`` of a grid run: the SUMO head, the seed sets, the runs, the comparison
    keys, with ``compare`` the bundled runs and their check, and the notes."""
    from agent.scenario.seed_sets import seed_sets_block

    summary: dict[str, object] = {
        **sumo_summary_head(scenario, cfg),
        "seed_sets": seed_sets_block(
            [scenario.demand.seed],  # type: ignore[attr-defined]
            scenario.baseline.calibration_seed,  # type: ignore[attr-defined]
        ),
        "runs": runs,
    }
    _add_comparison(summary, runs, results, controllers)
    if compare:
        summary["bundled"] = bundled_runs(scenario, controllers)
        summary["compare"] = compare_delays(runs, summary["bundled"])  # type: ignore[arg-type]
    summary["notes"] = list(SUMO_RUN_NOTES)
    return summary


def bundled_runs(scenario: object, controllers: list[str]) -> dict[str, dict[str, object]]:
    """``--compare``: every controller on the bundled plant, its :data:`BUNDLED_KEYS`."""
    from simulator_bridge.runs.simulate import run, summarize

    bundled = {}
    for c in controllers:
        b = summarize(run(scenario, c, record=False))  # type: ignore[arg-type]
        bundled[c] = {k: b.get(k) for k in BUNDLED_KEYS}
    return bundled


def print_run_outcome(summary: Mapping[str, object], runs: dict[str, object]) -> list[str]:
    """Print the runs' table, the bundled runs, the reduction and the comparisons; the
    controllers whose comparison failed."""
    print_table(runs, [  # type: ignore[arg-type]
        "vehicles_counted", "fuel_g_mean", "sumo_fuel_g_mean", "delay_s_per_km_mean",
        "travel_time_s_mean", "collisions", "teleports", "pet_s_min", "sumo_ssm.pet_s_min",
        "sumo_ssm.ttc_s_min", "wall_s",
    ])
    if "bundled" in summary:
        for c, b in summary["bundled"].items():  # type: ignore[attr-defined]
            print(f"bundled {c}: " + ", ".join(f"{k}={v}" for k, v in b.items()))
    if "reduction" in summary:
        print(
            "reduction (1 - kuramoto/baseline): "
            + ", ".join(f"{k} {100 * v:.1f}%" for k, v in summary["reduction"].items())  # type: ignore[attr-defined]
        )
    failed = []
    for c, chk in summary.get("compare", {}).items():  # type: ignore[attr-defined]
        verdict = "ok" if chk["within_tolerance"] else "FAILED"
        print(
            f"compare {c}: SUMO delay {chk['sumo_delay_s_per_km']} vs bundled "
            f"{chk['bundled_delay_s_per_km']} s/km, relative difference "
            f"{chk['relative_difference']} (limit {chk['tolerance']}): {verdict}"
        )
        if not chk["within_tolerance"]:
            failed.append(c)
    return failed


#: ``--compare``: a bundled human-driver baseline agrees with SUMO's when their mean delays
#: differ by at most this share of SUMO's.
COMPARE_TOLERANCE = 0.25
#: Controllers whose bundled run is checked against SUMO's (same plan, same demand).
COMPARED_CONTROLLERS = ("baseline", "actuated")


def compare_delays(
    runs: dict[str, dict[str, object]], bundled: dict[str, dict[str, object]]
) -> dict[str, dict[str, object]]:
    """Per checked controller: both mean delays, ``|bundled - sumo| / sumo`` and the verdict."""
    out: dict[str, dict[str, object]] = {}
    for c in COMPARED_CONTROLLERS:
        if c not in runs or c not in bundled:
            continue
        s = runs[c].get("delay_s_per_km_mean")
        b = bundled[c].get("delay_s_per_km_mean")
        if not isinstance(s, (int, float)) or not isinstance(b, (int, float)) or s == 0:
            rel = None
        else:
            rel = round(abs(float(b) - float(s)) / abs(float(s)), 4)
        out[c] = {
            "sumo_delay_s_per_km": s,
            "bundled_delay_s_per_km": b,
            "relative_difference": rel,
            "tolerance": COMPARE_TOLERANCE,
            "within_tolerance": rel is not None and rel <= COMPARE_TOLERANCE,
        }
    return out


def print_table(runs: Mapping[str, Mapping[str, object]], keys: Sequence[str]) -> None:
    """One column per run (its name on top), one row per summary key."""
    print(f"{'':<22}" + "".join(f"{c:>14}" for c in runs))
    def get(r: Mapping[str, object], key: str) -> object:
        cur: object = r
        for part in key.split("."):  # "sumo_ssm.pet_s_min": a key of a nested block
            cur = cur.get(part) if isinstance(cur, Mapping) else None
        return cur

    for k in keys:
        print(f"{k:<22}" + "".join(f"{str(get(r, k)):>14}" for r in runs.values()))


def _add_comparison(
    summary: dict[str, object],
    runs: dict[str, object],
    results: Mapping[str, object],
    controllers: list[str],
) -> None:
    """The comparison keys of ``kv2x simulate``'s summary for SUMO runs: ``design``,
    ``best_baseline``, ``baselines``, ``baseline_plan`` and the reductions
    (:func:`simulator_bridge.evaluation.compare.summary_reductions`)."""
    from simulator_bridge.evaluation.compare import (
        NOT_BASELINES,
        best_baseline,
        summary_reductions,
    )

    if results:
        summary["design"] = design_block(next(iter(results.values())).design)  # type: ignore[attr-defined]
    best = best_baseline(runs)  # type: ignore[arg-type]
    summary["best_baseline"] = best
    summary["baselines"] = [c for c in controllers if c not in NOT_BASELINES]
    base = runs.get("baseline")
    if isinstance(base, dict) and isinstance(base.get("signal_plan"), dict):
        from simulator_bridge.baselines.plan_search import plan_summary

        summary["baseline_plan"] = base.get("baseline_plan") or plan_summary(
            base["signal_plan"]
        )
    summary.update(summary_reductions(runs, best))  # type: ignore[arg-type]
