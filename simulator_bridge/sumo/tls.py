"""SUMO traffic-light programs: the bundled baseline's fixed-time plan and the actuated controller.

:func:`baseline_tl_logics` writes one static ``tlLogic`` per intersection
(``programID="baseline"``) with the bundled baseline's plan
(:func:`simulator_bridge.runs.tune_baseline.baseline_signal_plan`: the same cycle, greens and
offsets),
and :func:`actuated_tl_logics` one ``type="actuated"`` program (``programID="actuated"``)
with the bundled actuated controller's parameters."""

from __future__ import annotations

import xml.etree.ElementTree as ET
from pathlib import Path

from agent.design.network import Axis
from agent.design.network_design import Design
from agent.scenario.model import Scenario
from simulator_bridge.baselines.signal_plan import SignalPlan
from simulator_bridge.runs.tune_baseline import baseline_signal_plan
from simulator_bridge.sumo.tools import fmt_num

BASELINE_PROGRAM = "baseline"
ACTUATED_PROGRAM = "actuated"


def baseline_plan(
    scenario: Scenario, plan_cache_dir: str | Path | None = None, *, tune: bool = True
) -> SignalPlan:
    """The bundled fixed-time baseline's plan (cycle, greens, offsets per intersection);
    ``tune=False``: Webster's untuned timing where no plan is cached."""
    if tune:
        from simulator_bridge.runs.simulate import scenario_baseline_plan

        return scenario_baseline_plan(scenario, plan_cache_dir)
    return baseline_signal_plan(scenario, plan_cache_dir, tune=False)


def _axes_state(axes: list[int]) -> object:
    def state(h: str, v: str) -> str:
        return "".join(h if a == int(Axis.HORIZONTAL) else v for a in axes)

    return state


def baseline_tl_logics(
    dsg: Design, plan: SignalPlan, link_axes: dict[str, list[int]]
) -> ET.Element:
    """``<additional>`` with one static program per intersection.

    ``link_axes[tls_id][i]`` is the axis (0 horizontal, 1 vertical) of the approach that SUMO link
    index ``i`` leaves from. Horizontal links are green in ``[0, G_h)`` of the local cycle, amber
    in ``[G_h, G_h + amber)``, all-red, then the vertical ones
    (:func:`simulator_bridge.baselines.signal_plan.plan_signal_timing`); ``offset`` = the time the
    horizontal green starts, which is SUMO's meaning of a static program's offset (phase 0
    starts at ``offset + k cycle``).
    """
    root = ET.Element("additional")
    y, ar = plan.amber_s, plan.all_red_s
    for inter in dsg.network.intersections:
        state = _axes_state(link_axes[inter.id])
        k = inter.index
        tl = ET.SubElement(
            root,
            "tlLogic",
            {
                "id": inter.id,
                "type": "static",
                "programID": BASELINE_PROGRAM,
                "offset": fmt_num(float(plan.offsets_s[k]) % plan.cycle_s),
            },
        )
        phases = [
            (plan.green_h_s[k], state("G", "r")),  # type: ignore[operator]
            (y, state("y", "r")),  # type: ignore[operator]
            (ar, state("r", "r")),  # type: ignore[operator]
            (plan.green_v_s[k], state("r", "G")),  # type: ignore[operator]
            (y, state("r", "y")),  # type: ignore[operator]
            (ar, state("r", "r")),  # type: ignore[operator]
        ]
        for dur, st in phases:
            if dur > 0:
                ET.SubElement(tl, "phase", {"duration": fmt_num(dur), "state": st})
    return root


def actuated_tl_logics(
    dsg: Design, scenario: Scenario, link_axes: dict[str, list[int]]
) -> ET.Element:
    """``<additional>`` with SUMO's gap-based ``actuated`` program per intersection.

    Parameters of :mod:`simulator_bridge.baselines.actuated`: green phases ``minDur = min_green_s``,
    ``maxDur = max_green_s``; ``max-gap = passage_s``; SUMO places its detectors
    ``detector-gap`` seconds of travel at the lane speed upstream of the stop line, so
    ``detector-gap = detector_distance_m / speed_limit`` puts them at our distance. Amber and
    all-red phases are fixed. Offset 0: both start with the horizontal green at t = 0.
    """
    a, b = scenario.actuated, scenario.baseline
    root = ET.Element("additional")
    gap_s = a.detector_distance_m / scenario.speed_limit_mps
    for inter in dsg.network.intersections:
        state = _axes_state(link_axes[inter.id])
        tl = ET.SubElement(
            root,
            "tlLogic",
            {"id": inter.id, "type": "actuated", "programID": ACTUATED_PROGRAM, "offset": "0"},
        )
        for key, val in (
            ("max-gap", fmt_num(a.passage_s)),
            ("detector-gap", f"{gap_s:.6f}"),
            ("show-detectors", "false"),
            ("file", "NULL"),
        ):
            ET.SubElement(tl, "param", {"key": key, "value": val})
        green = {
            "duration": fmt_num(a.min_green_s),
            "minDur": fmt_num(a.min_green_s),
            "maxDur": fmt_num(a.max_green_s),
        }
        for h, v, attrs in (
            ("G", "r", green),
            ("y", "r", {"duration": fmt_num(b.amber_s)}),
            ("r", "r", {"duration": fmt_num(b.all_red_s)}),
            ("r", "G", green),
            ("r", "y", {"duration": fmt_num(b.amber_s)}),
            ("r", "r", {"duration": fmt_num(b.all_red_s)}),
        ):
            if float(attrs["duration"]) > 0:
                ET.SubElement(tl, "phase", {**attrs, "state": state(h, v)})  # type: ignore[operator]
    return root


__all__ = [
    "ACTUATED_PROGRAM",
    "BASELINE_PROGRAM",
    "actuated_tl_logics",
    "baseline_plan",
    "baseline_tl_logics",
]
