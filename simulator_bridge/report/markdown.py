"""The data files and the Markdown report of simulation runs.

:func:`write_report_md` turns the ``summary.json`` dict into ``report.md`` (the plots are
:mod:`simulator_bridge.report.plots`') and :func:`write_trajectories_csv` writes a run's
``trajectories_<controller>.csv.gz``.
``kv2x simulate`` and ``kv2x sumo run`` (SUMO as the plant, trajectories observed from SUMO) both
write their outputs with these functions.
"""

from __future__ import annotations

import math
import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

#: The paper's reported changes of the means, Kuramoto vs baseline (Section IV.B).
PAPER_CHANGE = {"fuel": -0.48, "delay": -0.57}

# --------------------------------------------------------------------------- data files
#: Columns of ``trajectories_<controller>.csv.gz`` and their formats.
TRAJECTORY_CSV_COLUMNS: tuple[tuple[str, str], ...] = (
    ("t_s", "%.1f"),
    ("vehicle", "%d"),
    ("segment", "%d"),
    ("x_m", "%.3f"),
    ("y_m", "%.3f"),
    ("s_m", "%.3f"),
    ("speed_mps", "%.4f"),
    ("accel_mps2", "%.4f"),
)


def _decimals(fmt: str) -> int:
    """Decimals of a ``%.<d>f`` format, 0 for ``%d``."""
    return int(fmt[2:-1]) if fmt.endswith("f") else 0


#: Rows of the trajectories' CSV formatted per call (the text of one block, ~1 MB, at a time).
CSV_BLOCK_ROWS = 20000


def write_trajectories_csv(path: Path, traj: Mapping[str, Any]) -> Path:
    """Write a run's ``trajectories`` (:class:`~simulator_bridge.runs.simulate.RunResult`) as a
    gzipped CSV with :data:`TRAJECTORY_CSV_COLUMNS` (header only if nothing was recorded): the
    text of ``np.savetxt``, formatted as array operations a block of rows at a time
    (:mod:`simulator_bridge.report.csv_text`), compressed at the fastest level
    (:func:`gzip_compressor`). One worker thread compresses a block while the next is
    formatted (the compressor releases the GIL; its calls run one at a time, in order, so the
    file is the same as compressed inline)."""
    from concurrent.futures import Future, ThreadPoolExecutor

    from simulator_bridge.report.csv_text import fixed_csv_bytes

    cols = [c for c, _ in TRAJECTORY_CSV_COLUMNS]
    decimals = [_decimals(f) for _, f in TRAJECTORY_CSV_COLUMNS]
    path = Path(path)
    gz = gzip_compressor()
    with open(path, "wb") as fh:
        fh.write(gz.compress((",".join(cols) + "\n").encode("ascii")))
        if traj and np.asarray(traj["t_s"]).size:
            columns = [np.asarray(traj[c]) for c in cols]
            with ThreadPoolExecutor(max_workers=1) as worker:
                pending: Future[bytes] | None = None
                for i in range(0, columns[0].shape[0], CSV_BLOCK_ROWS):
                    block = [c[i : i + CSV_BLOCK_ROWS] for c in columns]
                    done, pending = pending, worker.submit(
                        gz.compress, fixed_csv_bytes(block, decimals)
                    )
                    if done is not None:
                        fh.write(done.result())
                if pending is not None:
                    fh.write(pending.result())
        fh.write(gz.flush())
    return path


def gzip_compressor() -> Any:
    """A compressor of one gzip member (``compress``/``flush``, header without file name or
    time, so equal text gives an equal file) at the fastest level: ISA-L's (``isal``, about 3x
    faster than zlib's level 1 and smaller) where installed, else zlib's level 1."""
    try:
        from isal import isal_zlib
    except ImportError:
        import zlib

        return zlib.compressobj(1, zlib.DEFLATED, 31)
    return isal_zlib.compressobj(1, isal_zlib.DEFLATED, 31)


# --------------------------------------------------------------------------- report.md
def _fmt(x: object, digits: int = 2) -> str:
    if x is None:
        return "–"
    if isinstance(x, bool):
        return str(x)
    if isinstance(x, int):
        return str(x)
    if isinstance(x, float):
        if math.isnan(x):
            return "–"
        return f"{x:.{digits}f}"
    return str(x)


def _pct(x: float | None) -> str:
    return "–" if x is None or not math.isfinite(x) else f"{100.0 * x:+.1f} %"


def _get(run: Mapping[str, Any], *keys: str) -> Any:
    cur: Any = run
    for k in keys:
        if not isinstance(cur, Mapping):
            return None
        cur = cur.get(k)
    return cur


#: (row label, key path in a summarize() dict, digits)
_ROWS: tuple[tuple[str, tuple[str, ...], int], ...] = (
    ("vehicles in counting window", ("vehicles_in_window",), 0),
    ("vehicles counted (= in window)", ("vehicles_counted",), 0),
    ("of which unfinished (completed at free speed)", ("vehicles_unfinished",), 0),
    ("fuel mean, energy-neutral [g]", ("fuel_g_mean",), 2),
    ("fuel mean, raw [g]", ("fuel_g_mean_raw",), 2),
    ("entry speed mean [m/s]", ("entry_speed_mps_mean",), 2),
    ("exit speed mean [m/s]", ("exit_speed_mps_mean",), 2),
    ("HBEFA4 fuel mean, raw, finished [g] (SUMO)", ("hbefa", "fuel_g_mean"), 2),
    ("delay mean [s/km]", ("delay_s_per_km_mean",), 2),
    ("delay std [s/km]", ("delay_s_per_km_std",), 2),
    ("travel time mean [s]", ("travel_time_s_mean",), 1),
    ("entry wait mean [s]", ("entry_wait_s_mean",), 2),
    ("collisions", ("collisions",), 0),
    ("headway violations", ("headway_violations",), 0),
    ("conflicts (continuous occupancy)", ("conflicts",), 0),
    ("conflicts (both inside at a sample)", ("conflicts_sampled",), 0),
    ("PET min [s] (interpolated)", ("pet_s_min",), 3),
    ("PET 1 % quantile [s]", ("pet_s_p01",), 3),
    ("share of PET < 1 s", ("pet_share_lt_1s",), 4),
    ("PET min [s] (sampled, for comparison)", ("pet_s_min_sampled",), 2),
    ("min front gap [m]", ("min_front_gap_m",), 2),
    ("brake loss mean [kJ]", ("energy_loss_kj_mean", "brake"), 1),
    ("drag loss mean [kJ]", ("energy_loss_kj_mean", "drag"), 1),
    ("rolling loss mean [kJ]", ("energy_loss_kj_mean", "rolling"), 1),
    ("coherence r after transient", ("coherence_mean_after_transient",), 3),
    ("max entry queue [veh]", ("max_entry_queue",), 0),
    ("wall time [s]", ("wall_s",), 2),
    ("vehicle-steps per wall second", ("vehicle_steps_per_s",), 0),
)


def _head_lines(summary: Mapping[str, Any], names: Sequence[str]) -> list[str]:
    """The report's first lines: unfinished counted vehicles (if any), the seeds and their set,
    the counting window, and how fuel and safety are measured."""
    runs: Mapping[str, Any] = summary.get("runs") or {}
    lines: list[str] = []
    unfinished = [(n, _get(runs[n], "vehicles_unfinished"), _get(runs[n], "vehicles_in_window"))
                  for n in names]
    late = [(n, u, w) for n, u, w in unfinished if isinstance(u, int) and u > 0]
    if late:
        lines += [
            "> **Unfinished counted vehicles:** "
            + ", ".join(f"{n} {u} of {w}" for n, u, w in late)
            + " had not left the network at the end of the run. They are counted with their "
            "delay and fuel so far plus the rest of their route at the free speed (a lower "
            "bound on their true figures).",
            "",
        ]
    scen = summary.get("scenario")
    scen = scen if isinstance(scen, Mapping) else {}
    sets = summary.get("seed_sets")
    if isinstance(sets, Mapping):
        seeds = sets.get("seeds") or []
        shown = (f"{seeds[0]}-{seeds[-1]}" if len(seeds) > 2 else ", ".join(map(str, seeds)))
        defs = sets.get("sets") or {}
        lines.append(
            f"- seeds: {shown} ({len(seeds)} seed{'s' if len(seeds) != 1 else ''}, "
            f"**{sets.get('set')}** set). Disjoint sets: "
            + "; ".join(f"{k} {v.get('seeds')}" for k, v in defs.items())
            + (f"; the baseline's offsets were tuned on seed "
               f"{sets.get('baseline_calibration_seed')} "
               f"({sets.get('baseline_calibration_seed_set')} set)."
               if sets.get("baseline_calibration_seed") is not None else ".")
        )
    metrics = scen.get("metrics") if isinstance(scen.get("metrics"), Mapping) else None
    window = (f"vehicles {metrics.get('first_vehicle')}-{metrics.get('last_vehicle')} by entry "
              "order" if metrics else "the scenario's entry-order window")
    lines += [
        f"- counted vehicles: every vehicle of the counting window ({window}) enters the means; "
        "one that has not left by the end is completed at the free speed and flagged.",
        "- fuel: `fuel_g_mean` is energy-neutral at the boundary: the fuel burnt plus the fuel "
        "model's price of the kinetic energy the vehicle brought in less what it took out "
        "(c_KE = marginal fuel per engine joule / transmission efficiency"
        + (f" = {_get(runs[names[0]], 'fuel_ke_price_g_per_j'):.4g} g/J"
           if names and isinstance(_get(runs[names[0]], "fuel_ke_price_g_per_j"), float) else "")
        + "); `fuel_g_mean_raw` is the fuel burnt.",
        "- safety: conflicts and post-encroachment times from continuous conflict-zone "
        "occupancy (entry and exit times interpolated between samples); the design gap is "
        "checked with no allowance.",
    ]
    return lines


def _reductions(summary: Mapping[str, Any]) -> dict[str, float | None]:
    """``1 - kuramoto/baseline`` for fuel and delay (from ``summary['reduction']`` if given)."""
    given = summary.get("reduction") or {}
    runs = summary.get("runs") or {}
    keys = {"fuel": "fuel_g_mean", "fuel_raw": "fuel_g_mean_raw", "delay": "delay_s_per_km_mean"}
    out: dict[str, float | None] = {}
    for name, key in keys.items():
        val = given.get(name) if isinstance(given, Mapping) else None
        if val is None:
            k = _get(runs, "kuramoto", key)
            b = _get(runs, "baseline", key)
            if isinstance(k, int | float) and isinstance(b, int | float) and b != 0:
                val = 1.0 - float(k) / float(b)
        out[name] = None if val is None else float(val)
    return out


def _numbers(x: object) -> list[float] | None:
    if isinstance(x, Sequence) and not isinstance(x, str) and x:
        if all(isinstance(v, int | float) and not isinstance(v, bool) for v in x):
            return [float(v) for v in x]
    return None


def _seed_rows(node: object, prefix: str = "") -> list[tuple[str, str, str, str]]:
    """Flatten a seeds block into (metric, values, mean, std) rows.

    Accepts, at any nesting depth (e.g. ``{controller: {metric: ...}}``), either per-seed value
    lists (``{"fuel_g_mean": [..]}``, mean/std computed here) or precomputed statistics
    (``{"fuel_g_mean": {"mean": x | [..], "std": y | [..]}}``).
    """
    rows: list[tuple[str, str, str, str]] = []
    if not isinstance(node, Mapping):
        return rows
    for key, val in node.items():
        name = f"{prefix}{key}"
        nums = _numbers(val)
        if nums is not None:
            arr = np.asarray(nums)
            std = float(arr.std(ddof=1)) if arr.size > 1 else 0.0
            vals = ", ".join(_fmt(v, 3) for v in nums)
            rows.append((name, vals, _fmt(float(arr.mean()), 3), _fmt(std, 3)))
        elif isinstance(val, Mapping) and ("mean" in val or "std" in val):

            def show(v: object) -> str:
                n = _numbers(v)
                return ", ".join(_fmt(x, 3) for x in n) if n is not None else _fmt(v, 3)

            vals = show(val.get("values")) if "values" in val else "–"
            rows.append((name, vals, show(val.get("mean")), show(val.get("std"))))
        elif isinstance(val, Mapping):
            rows.extend(_seed_rows(val, f"{name}."))
    return rows


def _demand_lines(summary: Mapping[str, Any], scenario: object) -> list[str]:
    """The network (a SUMO ``--net`` run's file) and the demand actually run."""
    lines = []
    net = summary.get("net")
    if net is not None:
        lines.append(f"- network: `{net}` (SUMO network; the scenario gives the design values)")
    dem = scenario.get("demand") if isinstance(scenario, Mapping) else None
    if isinstance(dem, Mapping):
        rate = summary.get("rate_veh_h_per_entry", dem.get("rate_veh_h"))
        entries = summary.get("entry_edges")
        where = f" on {len(entries)} entry edges" if isinstance(entries, list) else ""
        def num(v: object) -> str:
            return f"{v:g}" if isinstance(v, (int, float)) and not isinstance(v, bool) else _fmt(v)

        lines.append(
            f"- demand: {num(rate)} veh/h per entry{where} for "
            f"{num(summary.get('duration_s', dem.get('duration_s')))} s, seed "
            f"{num(summary.get('seed', dem.get('seed')))}"
        )
    return lines


def write_report_md(summary: dict[str, Any], out_dir: Path, plots: list[Path]) -> Path:
    """Write ``out_dir/report.md`` from a ``summary.json`` dict and the plot paths."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    runs: Mapping[str, Any] = summary.get("runs") or {}
    names = [n for n in ("baseline", "kuramoto") if n in runs] + [
        n for n in runs if n not in ("baseline", "kuramoto")
    ]
    from simulator_bridge.report.fair import fair_section

    lines: list[str] = [
        *_title_lines(summary, names),
        *_runs_lines(runs, names),
        *_reduction_lines(summary),
        *_seed_spread_lines(summary.get("seeds")),
        "", *fair_section(summary),
        *_notes_lines(summary.get("notes")),
        *_plot_lines(plots, out_dir),
    ]
    path = out_dir / "report.md"
    path.write_text("\n".join(lines).rstrip() + "\n", encoding="utf-8")
    return path


def _title_lines(summary: Mapping[str, Any], names: Sequence[str]) -> list[str]:
    """The title, the warnings of the head and the run's settings (scenario, demand, plant)."""
    scenario = summary.get("scenario")
    scen_name = scenario.get("name") if isinstance(scenario, Mapping) else scenario
    head = _head_lines(summary, names)
    warn = [x for x in head if x.startswith(">")]
    return [
        "# kuramoto-v2x simulation report",
        "",
        *([*warn, ""] if warn else []),
        f"- scenario: `{_fmt(scen_name)}`",
        *_demand_lines(summary, scenario),
        f"- plant: {_fmt(summary.get('plant', 'bundled'))}",
        f"- summary schema version: {_fmt(summary.get('schema_version'))}",
        *[x for x in head if x.startswith("- ")],
        "",
    ]


def _runs_lines(runs: Mapping[str, Any], names: Sequence[str]) -> list[str]:
    """``## Runs``: one column per run, the rows of :data:`_ROWS`."""
    lines = ["## Runs", ""]
    if names:
        lines.append("| metric | " + " | ".join(names) + " |")
        lines.append("|---|" + "---:|" * len(names))
        for label, keys, digits in _ROWS:
            cells = [_fmt(_get(runs[n], *keys), digits) for n in names]
            lines.append(f"| {label} | " + " | ".join(cells) + " |")
    else:
        lines.append("_No runs in the summary._")
    return lines


def _reduction_lines(summary: Mapping[str, Any]) -> list[str]:
    """``## Kuramoto vs baseline``: the fuel and delay reductions beside the paper's."""
    lines = ["", "## Kuramoto vs baseline", ""]
    red = _reductions(summary)
    lines += [
        "| metric | reduction 1 − K/B | change K/B − 1 | paper change |",
        "|---|---:|---:|---:|",
    ]
    for key, label in (("fuel", "fuel (mean)"), ("fuel_raw", "fuel raw (mean)"),
                       ("delay", "delay (mean)")):
        r = red[key]
        change = None if r is None else -r
        lines.append(
            f"| {label} | {'–' if r is None else f'{100.0 * r:.1f} %'} | "
            f"{_pct(change)} | {_pct(PAPER_CHANGE[key.removesuffix('_raw')])} |"
        )
    lines += [
        "",
        "K = mean of the Kuramoto run, B = mean of the baseline run (every counted vehicle; "
        "fuel energy-neutral, and raw: the fuel burnt, as the paper's). "
        "The paper reports a 48 % fuel and a 57 % delay reduction for its scenario "
        "(Section IV.B, Fig. FuelAndDelay).",
        "",
    ]
    return lines


def _seed_spread_lines(seeds: object) -> list[str]:
    """``## Seed spread``: per-seed values, mean and std of every metric (``summary["seeds"]``)."""
    lines = ["## Seed spread", ""]
    seed_rows = _seed_rows(seeds) if isinstance(seeds, Mapping) else []
    if seed_rows:
        seed_list = _numbers(seeds.get("seeds")) if isinstance(seeds, Mapping) else None
        if seed_list is not None:
            lines += ["seeds: " + ", ".join(str(int(s)) for s in seed_list), ""]
        lines += ["| metric | per-seed values | mean | std |", "|---|---|---:|---:|"]
        lines += [f"| {m} | {v} | {mu} | {sd} |" for m, v, mu, sd in seed_rows if m != "seeds"]
    else:
        lines.append("_Single seed: no seed spread in this summary._")
    return lines


def _notes_lines(notes: Any) -> list[str]:
    """``## Notes``: ``summary["notes"]`` (a string or a list), one bullet each."""
    lines = ["", "## Notes", ""]
    notes = notes or []
    if isinstance(notes, str):
        notes = [notes]
    lines += [f"- {n}" for n in notes] if notes else ["_No notes._"]
    return lines


def _plot_lines(plots: Sequence[Path], out_dir: Path) -> list[str]:
    """``## Plots``: each plot embedded by its path relative to ``out_dir``."""
    lines = ["", "## Plots", ""]
    if plots:
        for p in plots:
            rel = Path(os.path.relpath(Path(p), out_dir)).as_posix()
            lines += [f"### {Path(p).stem}", "", f"![{Path(p).stem}]({rel})", ""]
    else:
        lines += ["_No plots._", ""]
    return lines
