"""The fair-comparison part of ``report.md`` and its plots (issue 10).

* :func:`fair_section`: the delay reference (speed limit), every baseline with how its plan was
  obtained (``runs.<c>.signal_plan`` when the run carries one), the best baseline and the
  reductions against it, the designed gap against the measured PET, slot misses, and why these
  numbers differ from the paper's.
* :func:`plot_fuel_spread`: per-vehicle fuel distribution of every run (the paper's point cloud
  as a histogram, std in the legend); :func:`plot_pet_histogram`; :func:`plot_tradeoff`: the
  paper's Section III trade-off between speed, wavelength, flow and gap with the design marked.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from agent.design.operating_point import capacity_veh_h, safety_gap_s

#: Why the fair numbers differ from the paper's (also in the README).
WHY_DIFFERENT = (
    "The paper's -57 % delay and our earlier -97.7 % compare a controller whose vehicles cruise "
    "at the design speed v_d against Gipps drivers (Aimsun's) given the desired speed of the "
    "road, with delay measured against 'the minimum travel time had it cruised at the desired "
    "speed of the road' (paper, Section IV), i.e. v_d, so a phase-locked vehicle has zero "
    "delay by construction, and against one "
    "fixed-time green wave that served only the horizontal roads. Here delay is measured "
    "against the road's speed limit for every controller, the tracker may not exceed it, and "
    "Kuramoto is compared with the best (lowest-delay) of the baselines that exist in this "
    "build. A Kuramoto vehicle still cruises at v_d < speed limit, so it now carries a delay of "
    "(1/v_d - 1/v_limit) per km even when it never waits, and a safe design (gap >= 1 s) needs "
    "a longer wavelength, which lowers v_d or the capacity: the delay gain is expected to "
    "shrink, most at low demand where lights cost little; the fuel gain comes mostly from not "
    "stopping. The tables above are what this run measured."
)


def _f(x: object, digits: int = 3) -> str:
    if isinstance(x, bool) or x is None:
        return "–" if x is None else str(x)
    if isinstance(x, int):
        return str(x)
    if isinstance(x, float):
        return "–" if math.isnan(x) else f"{x:.{digits}f}"
    return str(x)


def _plan_text(run: Mapping[str, Any]) -> str:
    plan = run.get("signal_plan")
    if plan is None:
        return "no signal plan in the run (scenario's fixed-time settings)"
    if isinstance(plan, Mapping):
        how = plan.get("method") or plan.get("obtained") or plan.get("source")
        keys = ", ".join(
            f"{k}={_f(v, 1)}" for k, v in plan.items() if isinstance(v, int | float | str)
        )
        return f"{how}: {keys}" if how else keys
    return str(plan)


def fair_section(summary: Mapping[str, Any]) -> list[str]:
    """Markdown lines of the fair-comparison section."""
    runs: Mapping[str, Any] = summary.get("runs") or {}
    scen = summary.get("scenario")
    scen = scen if isinstance(scen, Mapping) else {}
    dsg = summary.get("design") or {}
    best = summary.get("best_baseline")
    lines = ["## Fair comparison (speed-limit reference, best baseline)", ""]
    lines.append(
        f"- delay reference speed: the speed limit, {_f(scen.get('speed_limit_mps'), 2)} m/s, "
        "for every controller"
    )
    if dsg:
        lines.append(
            f"- design: lambda = {_f(dsg.get('wavelength_m'))} m, v_d = "
            f"{_f(dsg.get('speed_mps'))} m/s, capacity {_f(dsg.get('capacity_veh_h'), 0)} veh/h "
            f"(busiest segment {_f(dsg.get('max_segment_demand_veh_h'), 0)} veh/h), design gap "
            f"g = {_f(dsg.get('safety_gap_s'))} s"
            + (
                f" (chosen for G = {dsg.get('target_gap_s')} s)"
                if dsg.get("target_gap_s") is not None
                else " (lambda and v_d as given)"
            )
        )
    lines.append(f"- best baseline (lowest mean delay): `{best}`")
    lines += ["", "| run | delay [s/km] | fuel neutral [g] | fuel raw [g] | stops/veh | "
              "stopped [s] | PET min [s] | PET p1 [s] | slot misses | plan |",
              "|---|---:|---:|---:|---:|---:|---:|---:|---:|---|"]
    for name, r in runs.items():
        plan = "Kuramoto phase mapping" if name == "kuramoto" else _plan_text(r)
        lines.append(
            f"| {name} | {_f(r.get('delay_s_per_km_mean'), 2)} | {_f(r.get('fuel_g_mean'), 2)} | "
            f"{_f(r.get('fuel_g_mean_raw'), 2)} | "
            f"{_f(r.get('stops_mean'), 2)} | {_f(r.get('stopped_time_s_mean'), 1)} | "
            f"{_f(r.get('pet_s_min'), 3)} | {_f(r.get('pet_s_p01'), 3)} | "
            f"{_f(r.get('slot_misses'))} | {plan} |"
        )
    red = summary.get("reduction_vs_best") or {}
    if red:
        lines += [
            "",
            f"Kuramoto against `{best}`: fuel {100 * red.get('fuel', math.nan):+.1f} %, delay "
            f"{100 * red.get('delay', math.nan):+.1f} % reduction (1 - K/B).",
        ]
        if red.get("hbefa_fuel") is not None:
            lines += [
                "",
                f"The same trajectories under SUMO's HBEFA4 fuel model (emissionsDrivingCycle, "
                f"an independent fuel model): {100 * red['hbefa_fuel']:+.1f} % fuel reduction.",
            ]
    seeds = summary.get("seeds") or {}
    sred = seeds.get("reduction_vs_best") if isinstance(seeds, Mapping) else None
    if sred:
        lines += ["", f"Over seeds {seeds.get('seeds')} against `{seeds.get('best_baseline')}` "
                  "(mean, 95 % t-interval):", ""]
        for name, blk in sred.items():
            if blk.get("mean") is not None:
                lines.append(
                    f"- {name}: {100 * blk['mean']:.1f} % +/- {100 * (blk['ci95'] or 0):.1f} %"
                )
    k = runs.get("kuramoto")
    g = dsg.get("safety_gap_s")
    if k and g is not None and k.get("pet_s_min") is not None:
        ok = k["pet_s_min"] >= g - 1e-9
        lines += [
            "",
            f"Gap check: Kuramoto's minimum post-encroachment time {k['pet_s_min']} s "
            f"({k.get('pet_method', 'sampled')} zone entry and exit) against the design gap "
            f"g = {_f(g)} s, no allowance: {'met' if ok else 'NOT met'}.",
        ]
    from simulator_bridge.report.plans import plan_section

    lines += ["", *plan_section(summary)]
    lines += ["", "### Why these numbers differ from the paper's", "", WHY_DIFFERENT, ""]
    return lines


def _plt() -> Any:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _histograms(
    data: Mapping[str, np.ndarray],
    bins: np.ndarray,
    label: Callable[[str, np.ndarray], str],
    axes: tuple[str, str],
    path: Path,
    marks: Callable[[Any], None] | None = None,
) -> Path:
    """One translucent histogram per run on shared ``bins`` (``marks`` draws on the axes),
    ``axes`` = (x label, y label), saved to ``path``."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(6.4, 3.8))
    for name, v in data.items():
        ax.hist(v, bins=bins, alpha=0.5, label=label(name, v))
    if marks is not None:
        marks(ax)
    ax.set_xlabel(axes[0])
    ax.set_ylabel(axes[1])
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def plot_fuel_spread(fuel_by_run: Mapping[str, np.ndarray], path: Path) -> Path | None:
    """Histogram of per-vehicle fuel [g] of each run, mean and std in the legend."""
    data = {k: np.asarray(v, dtype=np.float64) for k, v in fuel_by_run.items() if len(v)}
    if not data:
        return None
    hi = max(float(np.percentile(v, 99.5)) for v in data.values())
    return _histograms(
        data,
        np.linspace(0.0, hi, 50),
        lambda name, v: f"{name}: mean {v.mean():.1f} g, std {v.std():.1f}",
        ("fuel per counted vehicle [g]", "vehicles"),
        path,
    )


def plot_pet_histogram(
    pet_by_run: Mapping[str, Sequence[float]], design_gap_s: float | None, path: Path
) -> Path | None:
    """Histogram of the post-encroachment times [s] of every run, design gap marked."""
    data = {k: np.asarray(v, dtype=np.float64) for k, v in pet_by_run.items() if len(v)}
    if not data:
        return None
    hi = min(max(float(np.percentile(v, 99)) for v in data.values()), 30.0)
    bins = np.linspace(min(0.0, min(float(v.min()) for v in data.values())), hi, 60)

    def marks(ax: Any) -> None:
        if design_gap_s is not None:
            ax.axvline(design_gap_s, color="black", ls="--", lw=1.0, label="design gap g")
        ax.axvline(1.0, color="red", ls=":", lw=1.0, label="1 s (serious conflict below)")

    return _histograms(
        data,
        bins,
        lambda name, v: f"{name} (min {v.min():.2f} s, n = {v.size})",
        ("post-encroachment time [s]", "crossing pairs"),
        path,
        marks,
    )


def plot_tradeoff(
    *,
    wavelengths_m: Sequence[float],
    safety_distance_m: float,
    speed_limit_mps: float,
    demand_veh_h: float,
    chosen: tuple[float, float],
    target_gap_s: float | None,
    path: Path,
) -> Path:
    """Section III trade-off: capacity and gap against v_d for each admissible wavelength."""
    plt = _plt()
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(9.6, 3.8))
    v = np.linspace(0.5, speed_limit_mps, 200)
    for lam in wavelengths_m:
        if lam / 2 <= safety_distance_m:
            continue
        v_any: Any = v  # the formulas are elementwise: an array of speeds gives an array
        a1.plot(v, capacity_veh_h(v_any, lam), lw=1.0, label=f"lambda {lam:.1f} m")
        a2.plot(v, safety_gap_s(lam, safety_distance_m, v_any), lw=1.0)
    lam_c, v_c = chosen
    a1.plot([v_c], [capacity_veh_h(v_c, lam_c)], "k*", ms=12, label="design")
    a2.plot([v_c], [safety_gap_s(lam_c, safety_distance_m, v_c)], "k*", ms=12)
    a1.axhline(demand_veh_h, color="grey", ls="--", lw=1.0, label="busiest segment demand")
    if target_gap_s is not None:
        a2.axhline(target_gap_s, color="red", ls=":", lw=1.0, label=f"target gap {target_gap_s} s")
    a2.axhline(1.0, color="grey", ls="--", lw=0.8, label="1 s")
    a1.set_xlabel("design speed v_d [m/s]")
    a1.set_ylabel("capacity 3600 v_d / lambda [veh/h]")
    a2.set_xlabel("design speed v_d [m/s]")
    a2.set_ylabel("gap (lambda/2 - S) / v_d [s]")
    a2.set_ylim(0, 5)
    a1.legend(fontsize=7)
    a2.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def write_fair_plots(results: Mapping[str, Any], out_dir: Path) -> list[Path]:
    """Fuel spread, PET histogram and trade-off plots of a set of :class:`RunResult`."""
    from agent.design.network_design import mapping_origin_spacing_m
    from agent.design.operating_point import candidate_wavelengths

    out: list[Path] = []
    if not results:
        return out
    fuel = {}
    pet = {}
    for name, res in results.items():
        fuel[name] = res.outcomes().fuel_g[res.counted]  # energy-neutral, every counted vehicle
        pet[name] = res.safety.pet_s
    any_res = next(iter(results.values()))
    dsg, sc = any_res.design, any_res.scenario
    gap = dsg.safety_gap_s if dsg is not None else any_res.extra.get("design_gap_s")
    for p in (
        plot_fuel_spread(fuel, out_dir / "fuel_spread.png"),
        plot_pet_histogram(pet, gap, out_dir / "pet_histogram.png"),
        None if dsg is None else plot_tradeoff(
            wavelengths_m=candidate_wavelengths(
                mapping_origin_spacing_m(dsg.network), 2.0 * sc.design.safety_distance_m, 1000.0
            )[:6],
            safety_distance_m=sc.design.safety_distance_m,
            speed_limit_mps=sc.speed_limit_mps,
            demand_veh_h=dsg.max_segment_demand_veh_h,
            chosen=(dsg.wavelength_m, dsg.speed_mps),
            target_gap_s=dsg.target_gap_s,
            path=out_dir / "tradeoff.png",
        ),
    ):
        if p is not None:
            out.append(p)
    return out
