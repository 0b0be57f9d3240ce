"""Benchmark the SUMO bridge against the bundled simulation on one scenario.

Run: ``.venv/bin/python bench/bench_sumo.py [--controller baseline|kuramoto|both]
[--duration S] [--out DIR]``. For each controller it times the bundled in-process run
(:func:`simulator_bridge.simulate.run`) and the SUMO run (:func:`simulator_bridge.sumo_run.
run_sumo`: export + netconvert + libsumo loop with our observation, fuel and safety monitors),
and prints wall time, vehicle-steps per second, delay, fuel and safety counts side by side.
Also times plain SUMO (``sumo -c``, no Python in the loop) for the baseline as the floor.
"""

from __future__ import annotations

import argparse
import subprocess
import tempfile
import time
from pathlib import Path

from core.scenario import PAPER
from simulator_bridge.simulate import run, summarize
from simulator_bridge.sumo_export import export_scenario, sumo_binary
from simulator_bridge.sumo_run import run_sumo, summarize_sumo

KEYS = (
    "vehicles_counted",
    "delay_s_per_km_mean",
    "travel_time_s_mean",
    "fuel_g_mean",
    "sumo_fuel_g_mean",
    "collisions",
    "conflicts",
    "teleports",
    "wall_s",
    "vehicle_steps_per_s",
)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--controller", choices=["baseline", "kuramoto", "both"], default="baseline")
    ap.add_argument("--duration", type=float, default=None, help="demand duration [s]")
    ap.add_argument("--out", default=None, help="output directory (default: a temp dir)")
    args = ap.parse_args()
    scenario = PAPER
    if args.duration is not None:
        scenario = scenario.model_copy(
            update={"demand": scenario.demand.model_copy(update={"duration_s": args.duration})}
        )
    out = Path(args.out) if args.out else Path(tempfile.mkdtemp(prefix="bench_sumo_"))
    controllers = ["baseline", "kuramoto"] if args.controller == "both" else [args.controller]
    rows: dict[str, dict[str, object]] = {}
    for c in controllers:
        rows[f"bundled {c}"] = summarize(run(scenario, c, record=False))
        rows[f"sumo {c}"] = summarize_sumo(run_sumo(scenario, c, out / c))
    exp = export_scenario(scenario, out / "plain")
    t0 = time.perf_counter()
    subprocess.run(
        [str(sumo_binary("sumo")), "-c", str(exp.config_file), "--no-step-log", "true"],
        check=True,
        capture_output=True,
    )
    plain_s = time.perf_counter() - t0
    names = list(rows)
    print(f"{'':<22}" + "".join(f"{n:>18}" for n in names))
    for k in KEYS:
        print(f"{k:<22}" + "".join(f"{str(rows[n].get(k)):>18}" for n in names))
    print(f"plain 'sumo -c' baseline (no Python loop): {plain_s:.2f} s; files in {out}")


if __name__ == "__main__":
    main()
