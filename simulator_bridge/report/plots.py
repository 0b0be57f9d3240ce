"""Plots of simulation runs (paper Section "Simulation Studies").

:func:`write_plots` draws, from :class:`~simulator_bridge.runs.simulate.RunResult` objects keyed by
controller name, the counterparts of the paper's figures:

* ``junction_<controller>.png``: distance to the centre intersection vs time for the vehicles on
  its two approaches (Fig. posTrajectoriesJunction / posTrajectoriesJunctionBaseline);
* ``state_trajectory.png``: position, speed and acceleration of one Kuramoto vehicle travelling
  through several intersections (Fig. StateTrajectories);
* ``fuel_vs_delay.png``: per-vehicle delay vs fuel of the counted vehicles (Fig. FuelAndDelay);
* ``energy_losses.png``: mean brake / drag / rolling energy losses (Fig. EnergyExp);
* ``coherence.png``: the Kuramoto order parameter r(t).

:func:`plot_capacity` draws a demand sweep's ``sweep_capacity.png`` (``kv2x sweep``): delay
against demand per controller with each controller's capacity marked.

``kv2x simulate`` and ``kv2x sumo run`` (SUMO as the plant, trajectories observed from SUMO) both
draw their plots with it. matplotlib (Agg backend) is imported lazily inside the plotting
functions, so importing this module stays cheap.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

if TYPE_CHECKING:
    from simulator_bridge.runs.simulate import RunResult

#: Paper colours: baseline green, proposed strategy blue.
CONTROLLER_COLOURS = {"baseline": "tab:green", "kuramoto": "tab:blue"}
_FALLBACK_COLOURS = ("tab:orange", "tab:purple", "tab:brown", "tab:gray")

#: Paper line styles: horizontal roads dashed red, vertical roads solid blue.
H_STYLE = {"color": "tab:red", "linestyle": "--"}
V_STYLE = {"color": "tab:blue", "linestyle": "-"}

#: Length of the junction-plot window [s] and its preferred start (after the transient).
JUNCTION_WINDOW_S = 60.0
JUNCTION_START_S = 200.0
#: How far past the stop line a vehicle is still drawn in the junction plot [m].
JUNCTION_PAST_M = 30.0
#: Minimum number of intersections crossed by the vehicle of the state-trajectory plot.
STATE_MIN_CROSSINGS = 3


# --------------------------------------------------------------------------- helpers
def _pyplot() -> Any:
    import matplotlib

    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    return plt


def warm_font_cache() -> None:
    """Load matplotlib's font list, building its cache file (``fontlist-*.json`` in
    matplotlib's cache directory, ~/.cache/matplotlib) if there is none: a few seconds of CPU
    on a fresh home. ``kv2x simulate`` runs this in a pool worker that has no run left, so the
    plots that follow load the cache instead of building it after the runs."""
    import matplotlib.font_manager  # noqa: F401 - importing it loads (or builds) the cache


def _colour(controller: str, order: int) -> str:
    return CONTROLLER_COLOURS.get(controller, _FALLBACK_COLOURS[order % len(_FALLBACK_COLOURS)])


def _save(fig: Any, path: Path) -> Path:
    plt = _pyplot()
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def _by_vehicle(vehicle: NDArray[np.int64]) -> dict[int, NDArray[np.int64]]:
    """Row indices of each vehicle, in recording (time) order."""
    if vehicle.size == 0:
        return {}
    order = np.argsort(vehicle, kind="stable")
    v_sorted = vehicle[order]
    cuts = np.flatnonzero(v_sorted[1:] != v_sorted[:-1]) + 1
    return {int(vehicle[g[0]]): g for g in np.split(order, cuts)}


def _runs(mask: NDArray[np.bool_]) -> list[tuple[int, int]]:
    """[start, stop) index pairs of the contiguous True runs of ``mask``."""
    if mask.size == 0:
        return []
    d = np.diff(np.r_[0, mask.astype(np.int8), 0])
    return list(zip(np.flatnonzero(d == 1).tolist(), np.flatnonzero(d == -1).tolist(), strict=True))


def _segment_runs(seg: NDArray[np.int64]) -> list[tuple[int, int]]:
    """[start, stop) index pairs of the stretches spent on one segment."""
    if seg.size == 0:
        return []
    cuts = np.flatnonzero(seg[1:] != seg[:-1]) + 1
    starts = np.r_[0, cuts]
    stops = np.r_[cuts, seg.size]
    return list(zip(starts.tolist(), stops.tolist(), strict=True))


def _axis_style(
    horizontal: bool, drawn: dict[str, bool], labels: tuple[str, str]
) -> tuple[dict[str, str], str | None]:
    """Line style of a horizontal or vertical road and its legend label (``labels`` = horizontal,
    vertical), the label only the first time that axis is drawn (``drawn`` is updated)."""
    key = "h" if horizontal else "v"
    label = None
    if not drawn[key]:
        label = labels[0] if horizontal else labels[1]
        drawn[key] = True
    return (H_STYLE if horizontal else V_STYLE), label


def _centre_intersection(res: RunResult) -> Any:
    assert res.design is not None
    net = res.design.network
    rows = max(i.row for i in net.intersections) + 1
    cols = max(i.col for i in net.intersections) + 1
    for inter in net.intersections:
        if inter.row == rows // 2 and inter.col == cols // 2:
            return inter
    return net.intersections[len(net.intersections) // 2]


def junction_window(t_max_s: float) -> tuple[float, float]:
    """The ~60 s junction-plot window: [200, 260] s if the run is long enough, else the middle."""
    if t_max_s >= JUNCTION_START_S + JUNCTION_WINDOW_S:
        return JUNCTION_START_S, JUNCTION_START_S + JUNCTION_WINDOW_S
    mid = t_max_s / 2.0
    lo = max(0.0, mid - JUNCTION_WINDOW_S / 2.0)
    return lo, min(t_max_s, lo + JUNCTION_WINDOW_S)


def _t_max(res: RunResult) -> float:
    t = res.trajectories.get("t_s")
    return float(t.max()) if t is not None and t.size else 0.0


def _counted_finished(res: RunResult) -> NDArray[np.bool_]:
    return np.asarray(res.counted & res.finished, dtype=bool)


# --------------------------------------------------------------------------- plots
def plot_junction(res: RunResult, path: Path, window: tuple[float, float]) -> Path | None:
    """Distance to the centre intersection vs time for vehicles on its two approaches.

    The distance is the signed distance to the approach's stop line (negative before it); after
    the stop line the vehicle is followed onto its next segment for ``JUNCTION_PAST_M`` metres
    (distance then = path length travelled past the stop line). Horizontal approaches are dashed
    red with the sign flipped, vertical ones solid blue, as in the paper.
    """
    tr = res.trajectories
    if not tr or tr["t_s"].size == 0 or res.design is None:
        return None
    net = res.design.network
    inter = _centre_intersection(res)
    move_len = {(m.from_segment, m.to_segment): m.length_m for m in net.movements}
    t_lo, t_hi = window
    t_all = tr["t_s"]
    seg_all = tr["segment"]
    s_all = tr["s_m"]
    approaches = {int(inter.approach_h): -1.0, int(inter.approach_v): 1.0}
    on_app = np.isin(seg_all, list(approaches)) & (t_all >= t_lo) & (t_all <= t_hi)
    vehicles = np.unique(tr["vehicle"][on_app])
    groups = _by_vehicle(tr["vehicle"])
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(8, 4.5))
    drawn = {"h": False, "v": False}
    for vid in vehicles.tolist():
        rows = groups[int(vid)]
        seg = seg_all[rows]
        for a, b in _segment_runs(seg):
            app = int(seg[a])
            if app not in approaches:
                continue
            t = t_all[rows[a:b]]
            d = s_all[rows[a:b]]
            if b < seg.size:  # follow the vehicle past the stop line onto its next segment
                nxt = int(seg[b])
                c = b
                while c < seg.size and seg[c] == nxt:
                    c += 1
                extra = s_all[rows[b:c]] + float(net.length_m[nxt]) + move_len.get((app, nxt), 0.0)
                keep = extra <= JUNCTION_PAST_M
                t = np.r_[t, t_all[rows[b:c]][keep]]
                d = np.r_[d, extra[keep]]
            in_w = (t >= t_lo) & (t <= t_hi)
            if not in_w.any():
                continue
            style, label = _axis_style(
                approaches[app] < 0,
                drawn,
                ("horizontal approach (sign flipped)", "vertical approach"),
            )
            ax.plot(t[in_w], approaches[app] * d[in_w], lw=1.2, label=label, **style)
    ax.axhline(0.0, color="black", lw=0.8)
    ax.set_xlim(t_lo, t_hi)
    ax.set_xlabel("time [s]")
    ax.set_ylabel("distance to stop line [m]")
    ax.set_title(
        f"{res.controller}: vehicles approaching {inter.id} (centre), "
        f"t = {t_lo:.0f}-{t_hi:.0f} s, {vehicles.size} vehicles"
    )
    if drawn["h"] or drawn["v"]:
        ax.legend(loc="upper right", fontsize=8)
    else:
        ax.text(0.5, 0.5, "no vehicles in the window", ha="center", transform=ax.transAxes)
    ax.grid(alpha=0.3)
    return _save(fig, path)


def pick_state_vehicle(res: RunResult) -> tuple[int, int] | None:
    """(vehicle, intersections crossed) for the state-trajectory plot.

    The first (in entry order) counted finished vehicle among those crossing the most
    intersections, preferring vehicles that cross at least ``STATE_MIN_CROSSINGS``; if no counted
    finished vehicle exists, any recorded vehicle is considered.
    """
    tr = res.trajectories
    if not tr or tr["t_s"].size == 0:
        return None
    crossings = (res.demand.routes >= 0).sum(axis=1) - 1
    recorded = np.zeros(crossings.size, dtype=bool)
    recorded[np.unique(tr["vehicle"])] = True
    for pool in (_counted_finished(res) & recorded, res.finished & recorded, recorded):
        if pool.any():
            c = np.where(pool, crossings, -1)
            vid = int(np.argmax(c))  # argmax returns the first maximum: entry order
            return vid, int(c[vid])
    return None


def plot_state_trajectory(res: RunResult, path: Path) -> Path | None:
    """Position (to the next stop line), speed and acceleration of one vehicle vs time."""
    pick = pick_state_vehicle(res)
    if pick is None or res.design is None:
        return None
    vid, crossings = pick
    tr = res.trajectories
    rows = np.flatnonzero(tr["vehicle"] == vid)
    dsg = res.design
    net = dsg.network
    seg = tr["segment"][rows]
    t = tr["t_s"][rows]
    series = (
        (tr["s_m"][rows], "s to next stop line [m]"),
        (tr["speed_mps"][rows], "speed [m/s]"),
        (tr["accel_mps2"][rows], "acceleration [m/s²]"),
    )
    plt = _pyplot()
    fig, axes = plt.subplots(3, 1, figsize=(8, 7.5), sharex=True)
    drawn = {"h": False, "v": False}
    for a, b in _segment_runs(seg):
        style, label = _axis_style(
            net.segments[int(seg[a])].axis.name == "HORIZONTAL",
            drawn,
            ("horizontal segment", "vertical segment"),
        )
        for j, (ax, (y, _)) in enumerate(zip(axes, series, strict=True)):
            # Speed and acceleration are continuous across a stop line: join to the next sample.
            end = b if j == 0 else min(b + 1, t.size)
            ax.plot(t[a:end], y[a:end], lw=1.3, label=label, **style)
    axes[0].axhline(0.0, color="black", lw=0.6)
    axes[1].axhline(dsg.speed_mps, color="black", ls=":", lw=1.0, label="design speed v_d")
    axes[2].axhline(0.0, color="black", lw=0.6)
    for ax, (_, ylabel) in zip(axes, series, strict=True):
        ax.set_ylabel(ylabel)
        ax.grid(alpha=0.3)
    axes[0].legend(loc="lower right", fontsize=8)
    axes[1].legend(loc="lower right", fontsize=8)
    axes[-1].set_xlabel("time [s]")
    route = [net.segments[int(s)].id for s in res.demand.routes[vid] if s >= 0]
    note = "" if crossings >= STATE_MIN_CROSSINGS else f" (fewer than {STATE_MIN_CROSSINGS})"
    axes[0].set_title(
        f"{res.controller} vehicle {vid + 1}: {crossings} intersections{note}\n"
        + " → ".join(route),
        fontsize=9,
    )
    return _save(fig, path)


def plot_fuel_vs_delay(results: Mapping[str, RunResult], path: Path) -> Path | None:
    """Per-vehicle delay [s/km] vs fuel [g] of the counted finished vehicles, means marked."""
    if not results:
        return None
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(7, 5))
    for k, (name, res) in enumerate(results.items()):
        m = _counted_finished(res)
        if not m.any():
            continue
        x = res.delay_s_per_km[m]
        y = res.fuel_g[m]
        col = _colour(name, k)
        ax.scatter(x, y, s=10, alpha=0.45, color=col, label=f"{name} (n={int(m.sum())})")
        ax.scatter(
            [x.mean()], [y.mean()], s=160, marker="X", color=col, edgecolors="black", zorder=5,
            label=f"{name} mean: {x.mean():.1f} s/km, {y.mean():.1f} g",
        )
    ax.set_xlabel("delay [s/km]")
    ax.set_ylabel("fuel [g]")
    ax.set_title("Delay and fuel per counted vehicle")
    ax.grid(alpha=0.3)
    if ax.get_legend_handles_labels()[0]:
        ax.legend(fontsize=8)
    else:  # no counted vehicle finished in any run
        ax.text(0.5, 0.5, "no counted vehicle finished", ha="center", transform=ax.transAxes)
    return _save(fig, path)


def plot_energy_losses(results: Mapping[str, RunResult], path: Path) -> Path | None:
    """Grouped bars of the mean brake / drag / rolling energy losses [kJ] per controller."""
    if not results:
        return None
    kinds = ("brake", "drag", "rolling")
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(7, 4.5))
    n = len(results)
    width = 0.8 / n
    x = np.arange(len(kinds))
    for k, (name, res) in enumerate(results.items()):
        m = _counted_finished(res)
        vals = [
            float(arr[m].mean() / 1000.0) if m.any() else 0.0
            for arr in (res.brake_j, res.drag_j, res.rolling_j)
        ]
        pos = x + (k - (n - 1) / 2) * width
        bars = ax.bar(pos, vals, width, color=_colour(name, k), label=name)
        ax.bar_label(bars, fmt="%.1f", fontsize=8)
    ax.set_xticks(x, list(kinds))
    ax.set_ylabel("mean energy loss per vehicle [kJ]")
    ax.set_title("Energy losses by type (counted finished vehicles)")
    ax.grid(alpha=0.3, axis="y")
    ax.legend()
    return _save(fig, path)


def plot_coherence(res: RunResult, path: Path) -> Path | None:
    """Kuramoto order parameter r(t) (only the steps where it was computed)."""
    coh = np.asarray(res.coherence, dtype=np.float64)
    if coh.size == 0:
        return None
    ok = np.isfinite(coh[:, 1])
    if not ok.any():
        return None
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(8, 3.5))
    ax.plot(coh[ok, 0], coh[ok, 1], color="tab:blue", lw=1.0)
    ax.set_ylim(0.0, 1.05)
    ax.set_xlabel("time [s]")
    ax.set_ylabel("order parameter r")
    ax.set_title(f"{res.controller}: phase coherence r(t), mean {coh[ok, 1].mean():.3f}")
    ax.grid(alpha=0.3)
    return _save(fig, path)


def _baseline_first(results: Mapping[str, RunResult]) -> dict[str, RunResult]:
    order = sorted(results, key=lambda n: (n != "baseline", n != "kuramoto"))
    return {n: results[n] for n in order}


def write_plots(results: dict[str, RunResult], out_dir: Path) -> list[Path]:
    """Write the report's PNGs into ``out_dir`` (created if needed); returns the written paths.

    Plots whose controller is absent (or whose data is empty) are skipped.
    """
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    written: list[Path] = []

    def add(p: Path | None) -> None:
        if p is not None:
            written.append(p)

    with_traj = [r for r in results.values() if r.trajectories]
    window = junction_window(min(_t_max(r) for r in with_traj)) if with_traj else (0.0, 0.0)
    for name, res in results.items():
        add(plot_junction(res, out_dir / f"junction_{name}.png", window))
    kur = results.get("kuramoto")
    if kur is not None:
        add(plot_state_trajectory(kur, out_dir / "state_trajectory.png"))
    ordered = _baseline_first(results)  # baseline drawn first, Kuramoto cloud on top
    add(plot_fuel_vs_delay(ordered, out_dir / "fuel_vs_delay.png"))
    add(plot_energy_losses(ordered, out_dir / "energy_losses.png"))
    if kur is not None:
        add(plot_coherence(kur, out_dir / "coherence.png"))
    from simulator_bridge.report.fair import write_fair_plots

    written += write_fair_plots(results, out_dir)
    return written


def plot_capacity(report: Mapping[str, Any], path: Path, title: str) -> Path | None:
    """Delay [s/km] against demand per controller (mean, error bars one sample standard
    deviation over the seeds) from a sweep's capacity block
    (:func:`simulator_bridge.runs.capacity.capacity_report`), each controller's capacity
    marked by a ring (a ring with an arrow when it is only a lower bound), its limit
    (twice its delay at the reference level) as a dotted line, and a level where no
    controller ran (the design refused its demand) as a dashed line; None when nothing ran."""
    ctrls = report.get("controllers") or {}
    if not any(lv["status"] == "ok" for blk in ctrls.values() for lv in blk["levels"]):
        return None
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(6.4, 4.2))
    factor = float(report.get("delay_factor", 2.0))
    for k, (c, blk) in enumerate(ctrls.items()):
        colour = _colour(c, k)
        pts = [lv for lv in blk["levels"] if lv["delay_s_per_km_mean"]["mean"] is not None]
        if not pts:
            continue
        x = [lv["rate_veh_h"] for lv in pts]
        y = [lv["delay_s_per_km_mean"]["mean"] for lv in pts]
        err = [lv["delay_s_per_km_mean"]["std"] or 0.0 for lv in pts]
        cap = blk.get("capacity_veh_h")
        label = c + (" (capacity below the reference)" if cap is None else
                     f" (capacity {'>= ' if blk.get('capacity_lower_bound') else ''}{cap:g})")
        ax.errorbar(x, y, yerr=err, marker="o", ms=4, capsize=3, color=colour, label=label)
        over = [lv for lv in pts if not lv["undersaturated"]]
        if over:
            ax.scatter([lv["rate_veh_h"] for lv in over],
                       [lv["delay_s_per_km_mean"]["mean"] for lv in over],
                       marker="x", s=50, color=colour, zorder=4)
        ref = blk.get("reference_delay_s_per_km")
        if ref is not None:
            ax.hlines(factor * ref, min(x), max(x), colors=colour, linestyles=":", lw=0.9)
        if cap is not None:
            y_cap = next(lv["delay_s_per_km_mean"]["mean"] for lv in pts
                         if lv["rate_veh_h"] == cap)
            ax.scatter([cap], [y_cap], s=180, facecolors="none", edgecolors=colour,
                       linewidths=1.8, zorder=5)
            if blk.get("capacity_lower_bound"):
                ax.annotate("", xy=(cap + 60, y_cap), xytext=(cap + 8, y_cap),
                            arrowprops={"arrowstyle": "->", "color": colour})
    for rate in report.get("rates_veh_h") or []:  # levels where no controller ran
        if all(lv["status"] != "ok" for blk in ctrls.values() for lv in blk["levels"]
               if lv["rate_veh_h"] == rate):
            ax.axvline(rate, color="grey", linestyle="--", lw=0.8)
            ax.text(rate, 0.5, " not run (no design)", transform=ax.get_xaxis_transform(),
                    rotation=90, ha="right", va="center", fontsize=7, color="grey")
    ax.set_xlabel("demand per entry [veh/h]")
    ax.set_ylabel("delay [s/km]")
    ax.set_title(f"{title}: ring = capacity, x = over it, dotted = "
                 f"{factor:g} x delay at {report.get('reference_rate_veh_h', 0):g} veh/h",
                 fontsize=8)
    ax.legend(fontsize=7)
    return _save(fig, path)
