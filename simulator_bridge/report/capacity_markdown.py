"""The Markdown of a demand sweep's capacity block (:mod:`simulator_bridge.runs.capacity`)."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any


def _num(x: object, fmt: str = ".1f") -> str:
    return "-" if not isinstance(x, int | float) else format(x, fmt)


def _mean_sd(block: Mapping[str, Any], fmt: str = ".1f", scale: float = 1.0) -> str:
    m, s = block.get("mean"), block.get("std")
    if not isinstance(m, int | float):
        return "-"
    text = format(scale * m, fmt)
    return text + (f" ± {format(scale * s, fmt)}" if isinstance(s, int | float) else "")


def capacity_markdown(report: Mapping[str, Any], title: str) -> str:
    """Three tables: every controller and level, the capacities, Kuramoto (and every other
    automated controller) against the best human baseline where it is undersaturated."""
    ref = report["reference_rate_veh_h"]
    lines = [
        f"# {title}: demand sweep and capacity",
        "",
        f"Rule: {report['rule']}. Mean ± sample standard deviation over the seeds; "
        "throughput = counted vehicles that finished / counted vehicles; entry delay = time "
        "lost before the first box, entry queue included; safety counters "
        "summed over the seeds (collisions / headway violations / conflicts); min PET over "
        "the seeds.",
        "",
        "| controller | veh/h | seeds | delay [s/km] | / ref | fuel [g] | throughput [%] "
        "| entry delay [s] | unfinished | coll / hw / confl | min PET [s] | undersaturated |",
        "|---|---:|---:|---:|---:|---:|---:|---:|---:|---|---:|---|",
    ]
    for c, blk in report["controllers"].items():
        for lv in blk["levels"]:
            if lv["status"] != "ok":
                lines.append(f"| {c} | {lv['rate_veh_h']:g} | 0 | {lv['status']}: "
                             f"{str(lv.get('reason'))[:80]} | | | | | | | | no |")
                continue
            safety = " / ".join(_num(lv.get(k), "d") for k in
                                ("collisions", "headway_violations", "conflicts"))
            lines.append(
                f"| {c} | {lv['rate_veh_h']:g} | {lv['seeds_run']} "
                f"| {_mean_sd(lv['delay_s_per_km_mean'])} | {_num(lv['delay_ratio'], '.2f')} "
                f"| {_mean_sd(lv['fuel_g_mean'])} "
                f"| {_mean_sd(lv['throughput_share'], '.1f', 100.0)} "
                f"| {_mean_sd(lv['entry_delay_s_mean'])} "
                f"| {lv['counted_unfinished_total']} | {safety} | {_num(lv['pet_s_min'], '.2f')} "
                f"| {'yes' if lv['undersaturated'] else 'no: ' + str(lv['why_not'])} |"
            )
    points = []
    first: Mapping[str, Any] = next(iter(report["controllers"].values()), {})
    for lv in first.get("levels", []):
        if lv.get("wavelength_m") is not None:
            points.append(f"{lv['rate_veh_h']:g} veh/h: lambda = {lv['wavelength_m']:.1f} m, "
                          f"v_d = {lv['design_speed_mps']:.2f} m/s, g = {lv['safety_gap_s']:.2f} s")
    if points:
        lines += ["", "Designed operating point per level (chosen from the demand): "
                  + "; ".join(points) + "."]
    lines += ["", f"Capacity (reference level {ref:g} veh/h per entry):", "",
              "| controller | capacity [veh/h per entry] | first level over | why |",
              "|---|---:|---:|---|"]
    for c, blk in report["controllers"].items():
        cap = blk["capacity_veh_h"]
        cap_s = "below the reference level" if cap is None else (
            f">= {cap:g} (no level above it ran)" if blk["capacity_lower_bound"] else f"{cap:g}")
        lines.append(f"| {c} | {cap_s} | {_num(blk['first_level_over'], 'g')} "
                     f"| {blk['why_over'] or '-'} |")
    vs = report["versus_best_human"]
    others = list(vs["controllers"])
    lines += ["", "Against the best human baseline (lowest mean delay of "
              f"{', '.join(report['human_controllers'])}) where it is undersaturated:", "",
              "| veh/h | best human | its delay [s/km] | undersaturated | "
              + " | ".join(f"{c} below" for c in others) + " |",
              "|---:|---|---:|---|" + "---|" * len(others)]
    for e in vs["levels"]:
        cells = [("yes" if e["below_best_human"][c] else "NO") if c in e["below_best_human"]
                 else "(not checked)" for c in others]
        lines.append(f"| {e['rate_veh_h']:g} | {e['best_human'] or '-'} "
                     f"| {_num(e['best_human_delay_s_per_km'])} "
                     f"| {'yes' if e['best_human_undersaturated'] else 'no'} | "
                     + " | ".join(cells) + " |")
    words = {True: "**yes**", False: "**no**", None: "not checked (no such level)"}
    verdicts = ", ".join(f"{c} {words[v['below_at_every_checked_level']]}"
                         for c, v in vs["controllers"].items()) or "-"
    lines += ["", "Below the best human baseline at every level where that baseline is "
              f"undersaturated: {verdicts}"
              + f" (levels checked: {', '.join(f'{r:g}' for r in vs['levels_checked']) or '-'}).",
              f"Safety totals over every run: {report['safety_totals']}.", ""]
    return "\n".join(lines)
