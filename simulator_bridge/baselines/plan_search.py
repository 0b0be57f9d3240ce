"""The fixed-time baseline's plan timed for its own drivers: Webster at the measured flow, search.

:func:`search_signal_plan` (called by :func:`simulator_bridge.runs.tune_baseline.tune_signal_plan`):

1. **Measure** the drivers' saturation flow ``s`` and lost time per phase ``l`` in the plant
   (:func:`simulator_bridge.baselines.discharge.measure_discharge`, on the calibration seeds).
2. **Webster at the measured flow**: flow ratios ``y = q / s``, ``C0 = (1.5 L + 5) / (1 - Y)``
   with ``L = 2 l`` (:func:`simulator_bridge.baselines.signal_plan.webster_cycle_s`), clipped to the
   search
   range ``[baseline.search_min_cycle_s, baseline.search_max_cycle_s]``. Where the demand exceeds
   the capacity at this flow (``Y >= 1`` at some intersection) no cycle serves it: the plan runs
   the longest cycle of the range with greens in proportion to the flow ratios and is flagged
   ``oversaturated`` (the method text says so).
3. **Cycle search** (not oversaturated): every cycle of the range on a grid of
   ``baseline.search_cycle_step_s``, plus Webster's ``C0``, each with Webster's splits for that
   cycle (:func:`split_plan`) and offsets from the flow-profile model
   (:func:`model_offsets`), is simulated in the bundled plant on the calibration seed; cycles
   whose degree of saturation exceeds 1 at the measured flow are skipped (logged). The best
   cycle is then refined by half and quarter grid steps on both sides.
4. **Split search**: at the best cycle every intersection's horizontal green is moved by
   ``+-SPLIT_STEPS_S`` (the vertical green takes the rest), both directions, in the plant.
5. **Offset search**: the flow-profile coordinate descent from all-zero offsets and from the
   horizontal green wave, and the green wave itself, in the plant.
6. **Confirmation**: the ``CONFIRM_TOP`` best candidates and Webster's plan are re-run on
   held-out calibration seeds; the least mean delay there is the plan (so it is never worse
   there than Webster's plan at the measured flow, and the choice is not the luckiest of many
   noisy draws).

Every comparison is the mean delay of the counted vehicles against the speed limit [s/km] over
calibration seeds (:func:`simulator_bridge.runs.tune_baseline.delay_vs_speed_limit_s_per_km`,
:func:`simulator_bridge.runs.tune_baseline.calibration_seeds`). Evaluation seeds are never used.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from agent.design.network import Network
from agent.scenario.controllers import BaselineSpec
from agent.scenario.model import Scenario
from agent.scenario.specs import DemandSpec
from simulator_bridge.baselines.discharge import DischargeResult, measure_discharge
from simulator_bridge.baselines.signal_plan import (
    SignalPlan,
    approach_flows_veh_h,
    degree_of_saturation,
    webster_cycle_s,
)

__all__ = [
    "SPLIT_STEPS_S",
    "measured_spec",
    "model_offsets",
    "search_signal_plan",
    "split_plan",
    "webster_measured_plan",
]

#: Candidates of the search re-run on the held-out calibration seeds (with Webster's plan).
CONFIRM_TOP = 3
#: Green shifts [s] of the split search (horizontal green + shift, vertical green - shift).
SPLIT_STEPS_S = (-4.0, -2.0, 2.0, 4.0)


def measured_spec(spec: BaselineSpec, dis: DischargeResult) -> BaselineSpec:
    """``spec`` with the measured saturation flow and lost time per phase."""
    return spec.model_copy(
        update={
            "saturation_flow_veh_h": round(dis.saturation_flow_veh_h, 1),
            "lost_time_per_phase_s": round(max(dis.lost_time_per_phase_s, 0.0), 3),
        }
    )


def split_plan(
    net: Network, demand: DemandSpec, spec: BaselineSpec, cycle_s: float, shift_s: float = 0.0
) -> SignalPlan:
    """A plan of cycle ``cycle_s`` with Webster's splits (effective greens in proportion to the
    flow ratios at ``spec.saturation_flow_veh_h``), the horizontal greens moved by ``shift_s``,
    offsets 0. Greens stay at least ``spec.min_green_s``."""
    q = approach_flows_veh_h(net, demand)
    y = q / spec.saturation_flow_veh_h
    big_y = np.maximum(y.sum(axis=1), 1e-12)
    lost = 2.0 * spec.lost_time_per_phase_s
    inter = 2.0 * (spec.amber_s + spec.all_red_s)
    avail = cycle_s - inter
    if avail < 2.0 * spec.min_green_s:
        raise ValueError(
            f"cycle_s={cycle_s} leaves {avail} s of green, less than 2 * min_green_s="
            f"{2.0 * spec.min_green_s}"
        )
    g_eff = max(cycle_s - lost, 0.0) * y / big_y[:, None]
    green = g_eff + spec.lost_time_per_phase_s - spec.amber_s - spec.all_red_s
    gh = np.clip(np.round(green[:, 0] + shift_s, 3), spec.min_green_s, avail - spec.min_green_s)
    gv = avail - gh
    return SignalPlan(
        cycle_s=float(cycle_s),
        amber_s=spec.amber_s,
        all_red_s=spec.all_red_s,
        intersections=tuple(i.id for i in net.intersections),
        green_h_s=tuple(float(g) for g in gh),
        green_v_s=tuple(float(g) for g in gv),
        offsets_s=tuple(0.0 for _ in net.intersections),
        method="Webster splits",
        details={"split_shift_s": shift_s},
    )


def webster_measured_plan(
    net: Network, demand: DemandSpec, spec: BaselineSpec
) -> tuple[SignalPlan, bool, dict[str, object]]:
    """Webster's cycle and splits at ``spec``'s (measured) flow, clipped to the search range.

    Returns the plan (offsets 0), whether the demand is oversaturated (``Y >= 1`` somewhere:
    then the longest cycle of the range) and the per-intersection ``C0`` / ``Y`` log."""
    q = approach_flows_veh_h(net, demand)
    big_y = (q / spec.saturation_flow_veh_h).sum(axis=1)
    lost = 2.0 * spec.lost_time_per_phase_s
    over = bool((big_y >= 1.0).any())
    c0 = {
        i.id: (round(webster_cycle_s(lost, float(yy)), 3) if yy < 1.0 else None)
        for i, yy in zip(net.intersections, big_y, strict=True)
    }
    lo, hi = spec.search_min_cycle_s, spec.search_max_cycle_s
    if over:
        cycle = float(hi)
    else:
        cycle = float(math.ceil(min(max(max(v for v in c0.values() if v is not None), lo), hi)))
    log: dict[str, object] = {
        "webster_c0_s": c0,
        "flow_ratio_sum": {
            i.id: round(float(v), 4) for i, v in zip(net.intersections, big_y, strict=True)
        },
        "webster_cycle_s": cycle,
        "oversaturated": over,
    }
    return split_plan(net, demand, spec, cycle), over, log


def model_offsets(
    net: Network, demand: DemandSpec, spec: BaselineSpec, plan: SignalPlan, speed_mps: float
) -> dict[str, np.ndarray]:
    """Offset candidates [s] of ``plan``: the horizontal green wave at ``speed_mps`` and the
    flow-profile coordinate descent (:mod:`simulator_bridge.baselines.offset_search`) from zeros and
    from that wave (duplicates dropped)."""
    from simulator_bridge.baselines.offset_search import FlowProfileModel, search_offsets
    from simulator_bridge.baselines.signalised import horizontal_wave_offsets

    model = FlowProfileModel.build(net, demand, spec, plan, speed_mps)
    step = spec.offset_step_s or max(1.0, round(plan.cycle_s / 12.0))
    wave = horizontal_wave_offsets(net, plan.cycle_s, speed_mps)
    out: dict[str, np.ndarray] = {"green wave": wave}
    best_label, best_val = "", math.inf
    for label, start in (("zeros", np.zeros(len(net.intersections))), ("green wave", wave)):
        off, val, _ = search_offsets(model, start, step, spec.offset_sweeps)
        if not any(np.allclose(off, c) for c in out.values()):
            out[f"flow-profile descent from {label}"] = off
        if val < best_val:
            best_label, best_val = f"flow-profile descent from {label}", val
    if best_label in out:
        out = {"model best": out[best_label], **out}
    return out


@dataclass
class _Trials:
    """The candidates of one search: each scored on the calibration seeds, in order."""

    net: Network
    demand: DemandSpec
    spec: BaselineSpec
    speed_mps: float
    evaluate: Callable[[SignalPlan], float]
    say: Callable[[str], None]
    tried: dict[str, dict[str, object]] = field(default_factory=dict)
    scored: list[tuple[float, str, SignalPlan]] = field(default_factory=list)

    def score(self, plan: SignalPlan, label: str) -> float:
        """The plan's objective on the calibration seeds, logged under ``label``."""
        self.say(f"calibration run: {label}")
        val = self.evaluate(plan)
        self.tried[label] = {
            "cycle_s": plan.cycle_s,
            "calibration_delay_s_per_km": round(val, 4) if math.isfinite(val) else None,
        }
        self.scored.append((val, label, plan))
        return val

    def offsets(self, plan: SignalPlan) -> dict[str, np.ndarray]:
        """The offset candidates of ``plan`` (:func:`model_offsets`)."""
        return model_offsets(self.net, self.demand, self.spec, plan, self.speed_mps)

    def with_best_offsets(self, plan: SignalPlan, label: str) -> tuple[SignalPlan, float]:
        """``plan`` with the flow-profile model's best offsets, scored."""
        off = self.offsets(plan)
        first = next(iter(off))
        p = plan.with_offsets(off[first], method=plan.method, offsets=first)
        return p, self.score(p, f"{label}, offsets {first}")

    def tried_cycle(self, c: float) -> bool:
        return any(abs(c - float(t["cycle_s"])) < 1e-9 for t in self.tried.values())  # type: ignore[arg-type]


def _search_cycles_and_splits(
    trials: _Trials, best: SignalPlan, best_val: float, base_cycle_s: float,
    flows: np.ndarray, skipped: list[float],
) -> tuple[SignalPlan, float]:
    """Steps 3 and 4 of the module note: every cycle of the grid (Webster's splits, model
    offsets), refined by half and quarter steps around the best, then the split shifts at it."""
    net, dem, spec = trials.net, trials.demand, trials.spec
    lo, hi = spec.search_min_cycle_s, spec.search_max_cycle_s
    step = spec.search_cycle_step_s
    grid = sorted({float(c) for c in np.arange(lo, hi + 1e-9, step)} - {base_cycle_s})

    def cycle_try(c: float) -> None:
        nonlocal best, best_val
        if trials.tried_cycle(c):
            return
        try:
            plan = split_plan(net, dem, spec, c)
        except ValueError:
            skipped.append(c)
            return
        if degree_of_saturation(plan, flows, spec)["max"] > 1.0:  # type: ignore[operator]
            skipped.append(c)
            return
        p, val = trials.with_best_offsets(plan, f"cycle {c:g}")
        if val < best_val:
            best, best_val = p, val

    for c in grid:
        cycle_try(c)
    for frac in (0.5, 0.25):
        centre = best.cycle_s
        for c in (centre - frac * step, centre + frac * step):
            if lo - 1e-9 <= c <= hi + 1e-9:
                cycle_try(float(round(c)))
    # Splits, both directions, at the best cycle (offsets re-derived for each).
    centre_plan = best
    for shift in SPLIT_STEPS_S:
        try:
            plan = split_plan(net, dem, spec, centre_plan.cycle_s, shift)
        except ValueError:
            continue
        p, val = trials.with_best_offsets(
            plan, f"cycle {plan.cycle_s:g}, split shift {shift:+g} s"
        )
        if val < best_val:
            best, best_val = p, val
    return best, best_val


def _search_offsets(
    trials: _Trials, best: SignalPlan, best_val: float
) -> tuple[SignalPlan, float]:
    """Step 5: every offset candidate of the final cycle and splits."""
    shift = float(best.details.get("split_shift_s", 0.0))  # type: ignore[arg-type]
    final = split_plan(trials.net, trials.demand, trials.spec, best.cycle_s, shift)
    for label, off in trials.offsets(final).items():
        if label == "model best":
            continue
        p = final.with_offsets(off, method=final.method, offsets=label)
        if np.allclose(np.asarray(p.offsets_s), np.asarray(best.offsets_s)):
            continue
        val = trials.score(p, f"cycle {p.cycle_s:g}, split shift {shift:+g} s, offsets {label}")
        if val < best_val:
            best, best_val = p, val
    return best, best_val


def _confirm_best(
    trials: _Trials, confirm: Callable[[SignalPlan], float]
) -> tuple[SignalPlan, float, float]:
    """Step 6: the ``CONFIRM_TOP`` best candidates and Webster's plan (the first scored) on
    the held-out calibration seeds; the least there is the plan. Returns it, its value there
    and Webster's."""
    scored = trials.scored
    webster_label = scored[0][1]
    ranked = sorted(scored, key=lambda x: x[0])[:CONFIRM_TOP]
    if all(lab != webster_label for _, lab, _ in ranked):
        ranked.append(scored[0])
    confirmed: dict[str, float] = {}
    for _, lab, plan in ranked:
        trials.say(f"confirmation run: {lab}")
        val = confirm(plan)
        confirmed[lab] = val
        trials.tried[lab]["confirmation_delay_s_per_km"] = round(val, 4)
    pick = min(confirmed, key=lambda k: confirmed[k])
    best = next(p for _, lab, p in scored if lab == pick)
    return best, confirmed[pick], confirmed[webster_label]


def search_signal_plan(
    scenario: Scenario,
    evaluate: Callable[[SignalPlan], float],
    progress: Callable[[str], None] | None = None,
    discharge: DischargeResult | None = None,
    confirm: Callable[[SignalPlan], float] | None = None,
) -> SignalPlan:
    """Measured flow -> Webster -> cycle, split and offset search (module note).

    ``evaluate(plan)``: the plan's objective on the calibration seeds (lower is better).
    ``confirm(plan)``: the objective on held-out calibration seeds; when given, the
    ``CONFIRM_TOP`` best candidates of the search and Webster's plan are run on them and the
    least of those values decides (the minimum over many noisy candidates is biased low)."""
    from agent.design.network_design import design

    say = progress or (lambda _msg: None)
    net = design(scenario).network
    dem = scenario.demand
    if discharge is None:
        say("discharge test (saturation flow, lost time)")
        discharge = measure_discharge(scenario)
    spec = measured_spec(scenario.baseline, discharge)
    flows = approach_flows_veh_h(net, dem)
    base, over, wlog = webster_measured_plan(net, dem, spec)
    trials = _Trials(net, dem, spec, scenario.speed_limit_mps, evaluate, say)
    best, best_val = trials.with_best_offsets(
        base, f"Webster at the measured flow, C={base.cycle_s:g}"
    )
    webster_val = best_val
    skipped: list[float] = []
    if not over:
        best, best_val = _search_cycles_and_splits(
            trials, best, best_val, base.cycle_s, flows, skipped
        )
    best, best_val = _search_offsets(trials, best, best_val)
    if confirm is not None:
        best, best_val, webster_val = _confirm_best(trials, confirm)
    return _searched_plan(
        best, best_val, webster_val, trials, over, spec, discharge, wlog, skipped,
        confirmed=confirm is not None,
    )


def _searched_plan(  # noqa: PLR0913 - the search's record, flat
    best: SignalPlan, best_val: float, webster_val: float, trials: _Trials, over: bool,
    spec: BaselineSpec, discharge: DischargeResult, wlog: dict[str, object],
    skipped: list[float], *, confirmed: bool,
) -> SignalPlan:
    """The chosen plan with the record of how it was found (method, measured flow, Webster's
    log and value, every candidate, the objective)."""
    how = (
        "OVERSATURATED at the measured saturation flow (flow ratios sum to >= 1): the longest "
        f"cycle of the search range ({spec.search_max_cycle_s:g} s), greens in proportion to "
        "the flow ratios, offsets searched on calibration seeds"
        if over
        else "Webster at the measured saturation flow, then cycle, split and offset search on "
        "calibration seeds, the least mean delay on held-out calibration seeds"
    )
    return best.with_offsets(
        np.asarray(best.offsets_s),
        method=how,
        oversaturated=over,
        saturation_flow_veh_h=spec.saturation_flow_veh_h,
        lost_time_per_phase_s=spec.lost_time_per_phase_s,
        measured=discharge.as_dict(),
        webster=wlog,
        webster_calibration_delay_s_per_km=round(webster_val, 4),
        search={
            "cycle_range_s": [spec.search_min_cycle_s, spec.search_max_cycle_s],
            "cycle_step_s": spec.search_cycle_step_s,
            "split_steps_s": list(SPLIT_STEPS_S),
            "skipped_cycles_s (degree of saturation > 1)": skipped,
            "candidates": trials.tried,
        },
        objective="mean delay of the counted vehicles against the speed limit [s/km]",
        objective_value=round(best_val, 4),
        objective_seeds="held-out calibration seeds" if confirmed else "calibration seeds",
        chosen=next(lab for _, lab, p in trials.scored if p is best),
    )


def plan_timing_spec(spec: BaselineSpec, plan: SignalPlan) -> BaselineSpec:
    """``spec`` with the saturation flow and lost time ``plan`` was timed with (if recorded)."""
    upd = {
        k: float(plan.details[k])  # type: ignore[arg-type]
        for k in ("saturation_flow_veh_h", "lost_time_per_phase_s")
        if isinstance(plan.details.get(k), int | float)
    }
    return spec.model_copy(update=upd) if upd else spec


def plan_summary(plan: SignalPlan | Mapping[str, Any]) -> dict[str, object]:
    """The ``baseline_plan`` block of ``summary.json``: measured flow and lost time, the plan
    (cycle, greens, offsets), whether it is oversaturated, and how it was tuned. ``plan``: the
    plan or its ``as_dict()`` (``runs.baseline.signal_plan``)."""
    d: Mapping[str, Any] = plan.as_dict() if isinstance(plan, SignalPlan) else plan
    measured = d.get("measured") if isinstance(d.get("measured"), Mapping) else {}
    search = d.get("search") if isinstance(d.get("search"), Mapping) else {}
    inters = d.get("intersections") if isinstance(d.get("intersections"), Mapping) else {}
    assert isinstance(measured, Mapping) and isinstance(search, Mapping)
    assert isinstance(inters, Mapping)
    return {
        "saturation_flow_veh_h_measured": measured.get("saturation_flow_veh_h_measured"),
        "lost_time_s_measured": measured.get("lost_time_s_measured"),
        "startup_lost_time_s_measured": measured.get("startup_lost_time_s_measured"),
        "saturation_flow_veh_h_used": d.get("saturation_flow_veh_h"),
        "lost_time_per_phase_s_used": d.get("lost_time_per_phase_s"),
        "cycle_s": d.get("cycle_s"),
        "green_h_s": [g.get("green_h_s") for g in inters.values()],
        "green_v_s": [g.get("green_v_s") for g in inters.values()],
        "offsets_s": [g.get("offset_s") for g in inters.values()],
        "oversaturated": bool(d.get("oversaturated", False)),
        "method": d.get("method"),
        "webster": d.get("webster"),
        "webster_calibration_delay_s_per_km": d.get("webster_calibration_delay_s_per_km"),
        "calibration_seed": d.get("calibration_seed"),
        "objective_value": d.get("objective_value"),
        "candidates_tried": len(search.get("candidates", {}) or {}),
    }
