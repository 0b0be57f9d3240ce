"""``report.md`` of ``kv2x sumo run --sumocfg``: the scenario run, one row per controller that
ran, one line per controller that did not (and why), delay per signalised junction."""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

#: Columns of the controller table: summary key, heading.
COLUMNS: tuple[tuple[str, str], ...] = (
    ("vehicles_counted", "vehicles"),
    ("vehicles_arrived", "arrived"),
    ("delay_s_mean", "delay [s/veh]"),
    ("delay_s_per_km_mean", "delay [s/km]"),
    ("sumo_fuel_g_mean", "fuel [g/veh, arrived]"),
    ("sumo_fuel_g_total", "fuel total [g]"),
    ("teleports", "teleports"),
    ("collisions", "collisions"),
    ("sumo_ssm.conflicts_logged", "SSM conflicts"),
    ("sumo_ssm.pet_below_1s", "PET < 1 s"),
    ("sumo_ssm.ttc_s_min", "TTC min [s]"),
    ("wall_s", "wall [s]"),
)


def _get(run: Mapping[str, Any], key: str) -> object:
    cur: object = run
    for part in key.split("."):
        cur = cur.get(part) if isinstance(cur, Mapping) else None
    return cur


def sumocfg_report(summary: Mapping[str, Any]) -> str:
    """The Markdown text of the report of ``summary`` (the run's ``summary.json``)."""
    sc = summary["scenario"]
    runs: Mapping[str, Mapping[str, Any]] = summary["runs"]
    lines = [
        f"# SUMO scenario {Path(sc['config_file']).name}",
        "",
        f"- configuration: `{sc['config_file']}` ({sc['config_form']} form)",
        f"- network: `{sc['net_file']}`",
        f"- routes: {', '.join(f'`{Path(p).name}`' for p in sc['route_files']) or 'none'}; "
        f"additional: {', '.join(f'`{Path(p).name}`' for p in sc['additional_files']) or 'none'}",
        f"- window: [{sc['begin_s']:g}, {sc['end_s']:g}) s, step {sc['step_length_s']:g} s; "
        f"demand in the window: {sc['vehicles_expected']:g} vehicles (from the files)",
        f"- signals: {summary['programs']['signals']}; best baseline: "
        f"**{summary.get('best_baseline')}**",
        "",
        "| controller | " + " | ".join(h for _, h in COLUMNS) + " |",
        "|---" * (len(COLUMNS) + 1) + "|",
    ]
    for name, run in runs.items():
        lines.append(f"| {name} | " + " | ".join(str(_get(run, k)) for k, _ in COLUMNS) + " |")
    not_run: Mapping[str, str] = summary.get("not_run", {})
    if not_run:
        lines += ["", "Not run (no number is given for a run that did not happen):", ""]
        lines += [f"- **{k}**: {v}" for k, v in not_run.items()]
    junctions = sorted({j for r in runs.values() for j in r.get("junction_delay_s", {})})
    if junctions and runs:
        lines += ["", "Time loss on the edges entering each signalised junction [s, all "
                  "vehicles]:", "", "| junction | " + " | ".join(runs) + " |",
                  "|---" * (len(runs) + 1) + "|"]
        for j in junctions[:40]:
            lines.append(f"| {j} | " + " | ".join(
                str(r.get("junction_delay_s", {}).get(j, "")) for r in runs.values()) + " |")
        if len(junctions) > 40:
            lines.append(f"| ... {len(junctions) - 40} more in summary.json | |")
    lines += ["", "## Notes", ""] + [f"- {n}" for n in summary.get("notes", [])]
    return "\n".join(lines) + "\n"


def write_sumocfg_report(summary: Mapping[str, Any], out: Path) -> Path:
    """Write ``out/report.md``; its path."""
    path = out / "report.md"
    path.write_text(sumocfg_report(summary), encoding="utf-8")
    return path


__all__ = ["COLUMNS", "sumocfg_report", "write_sumocfg_report"]
