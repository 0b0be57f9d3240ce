"""The signal plans of the baselines in ``report.md``: each plan, the measured saturation flow and
how the plan was tuned (issue 21)."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

__all__ = ["plan_section"]


def _num(x: object, digits: int = 1) -> str:
    if isinstance(x, bool) or x is None:
        return "–" if x is None else str(x)
    if isinstance(x, int | float):
        return f"{x:.{digits}f}"
    return str(x)


def plan_section(summary: Mapping[str, Any]) -> list[str]:
    """Markdown lines: one block per run that carries a ``signal_plan``."""
    runs: Mapping[str, Any] = summary.get("runs") or {}
    lines: list[str] = []
    for name, run in runs.items():
        plan = run.get("signal_plan") if isinstance(run, Mapping) else None
        if not isinstance(plan, Mapping):
            continue
        if not lines:
            lines += ["### Signal plans of the baselines", ""]
        lines += [f"**{name}**: {plan.get('method', '–')}", ""]
        bp = run.get("baseline_plan")
        if isinstance(bp, Mapping):
            lines.append(
                f"- drivers measured in the plant (queue-discharge test): saturation flow "
                f"{_num(bp.get('saturation_flow_veh_h_measured'), 0)} veh/h of green, lost time "
                f"per phase {_num(bp.get('lost_time_s_measured'), 2)} s (start-up "
                f"{_num(bp.get('startup_lost_time_s_measured'), 2)} s); Webster used "
                f"{_num(bp.get('saturation_flow_veh_h_used'), 0)} veh/h and "
                f"{_num(bp.get('lost_time_per_phase_s_used'), 2)} s"
            )
            web_raw = bp.get("webster")
            web: Mapping[str, Any] = web_raw if isinstance(web_raw, Mapping) else {}
            lines.append(
                f"- Webster's cycle at that flow: {_num(web.get('webster_cycle_s'), 0)} s; its "
                f"delay on the held-out calibration seeds "
                f"{_num(bp.get('webster_calibration_delay_s_per_km'), 2)} s/km; the tuned plan "
                f"{_num(bp.get('objective_value'), 2)} s/km ({bp.get('candidates_tried')} "
                f"candidates searched, calibration seeds from {bp.get('calibration_seed')})"
            )
            if bp.get("oversaturated"):
                lines.append(
                    "- **oversaturated**: the demand exceeds the capacity at the measured flow; "
                    "the plan runs the longest cycle of the search range"
                )
        if plan.get("cycle_s") is not None:
            lines.append(
                f"- cycle {_num(plan.get('cycle_s'), 0)} s, amber {_num(plan.get('amber_s'))} s, "
                f"all-red {_num(plan.get('all_red_s'))} s"
            )
        inters = plan.get("intersections")
        if isinstance(inters, Mapping) and inters:
            lines += ["", "| intersection | green h [s] | green v [s] | offset [s] |",
                      "|---|---:|---:|---:|"]
            for i, g in inters.items():
                if isinstance(g, Mapping):
                    gh = g.get("green_h_s", g.get("mean_green_h_s"))
                    gv = g.get("green_v_s", g.get("mean_green_v_s"))
                    lines.append(
                        f"| {i} | {_num(gh)} | {_num(gv)} | {_num(g.get('offset_s'))} |"
                    )
        if plan.get("mean_cycle_s") is not None:
            lines.append("")
            lines.append(
                f"- actuated: mean greens per cycle above; mean cycle "
                f"{_num(plan.get('mean_cycle_s'))} s"
            )
        lines.append("")
    return lines
