"""``kv2x up`` (separate processes) against the in-process ``kv2x simulate`` on the same vehicles.

Run: ``.venv/bin/python bench/bench_up_vs_simulate.py [--scenario paper-safe]
[--controller kuramoto-slots] [--vehicles 12] [--seed 3] [--drain-s 200] [--out DIR]``.

``kv2x up`` runs one agent process per vehicle (for ``kuramoto-slots`` also the roadside
wave-slot manager) on the lockstep clock, loopback, plain TCP, no SPaT, with the plant capped
to the scenario's first ``--vehicles`` arrivals of demand seed ``--seed``
(:func:`simulator_bridge.plant_process.plant_run.small_scenario`). The in-process run is
:func:`simulator_bridge.runs.simulate.run` (what ``kv2x simulate`` runs) on that same scenario
and demand. Prints both summaries (delay, fuel, entry delay, safety), the relative delay
difference (the issue's bound: 2 %) and the largest position and speed difference of the two
trajectory sets, and writes ``OUT/bench.json``. The lockstep is deterministic while no wait
expires: the deadline and barrier default to generous waits (8 s, 5 s); at the defaults (500 ms,
300 ms) a 60-vehicle run on this shared 2-core machine missed deadlines, the wave-slot link
declared its manager lost and most vehicles were never admitted.

The whole ``paper-safe`` demand (about 750 vehicles over 600 s) is one agent process per
vehicle, about 65 MB each (docs/experiments.md): some 50 GB, beyond a small machine; this
bench measures what fits (tens of vehicles). Evaluation seeds (101-120) are refused: they
are the lead's, run once at the end (agent/scenario/seed_sets.py).
"""

from __future__ import annotations

import argparse
import json
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

KEYS = ("delay_s_per_km_mean", "fuel_g_mean", "entry_delay_s_mean", "travel_time_s_mean",
        "stops_mean", "collisions", "conflicts", "headway_violations", "vehicles_finished",
        "steps")


def main(argv: Sequence[str] | None = None) -> int:
    from agent.scenario.model import load_scenario
    from agent.scenario.seed_sets import EVALUATION
    from kv2x.up import run_up
    from simulator_bridge.plant_process.plant_run import small_scenario
    from simulator_bridge.runs.simulate import run, summarize

    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--scenario", default="paper-safe")
    p.add_argument("--controller", default="kuramoto-slots",
                   choices=("kuramoto", "kuramoto-slots"))
    p.add_argument("--vehicles", type=int, default=12)
    p.add_argument("--seed", type=int, default=3, help="demand seed (a development seed)")
    p.add_argument("--drain-s", type=float, default=200.0)
    p.add_argument("--out", type=Path, default=Path("bench-up-vs-simulate"))
    p.add_argument("--deadline-ms", type=float, default=8000.0,
                   help="the plant's lockstep deadline (and the wave-slot link's timeout)")
    p.add_argument("--barrier-ms", type=float, default=5000.0,
                   help="the agents' lockstep barrier")
    args = p.parse_args(argv)
    if args.seed in EVALUATION:
        p.error(f"--seed {args.seed} is an evaluation seed ({EVALUATION.label}): not for "
                "development runs")
    base = load_scenario(args.scenario)
    base = base.model_copy(update={"demand": base.demand.model_copy(update={"seed": args.seed})})
    sc, dem = small_scenario(args.vehicles, args.drain_s, base)
    t0 = time.perf_counter()
    ref = run(sc, args.controller, demand=dem)
    t_sim = time.perf_counter() - t0
    want = summarize(ref)
    t0 = time.perf_counter()
    res = run_up(args.vehicles, args.out, scenario=args.scenario, controller=args.controller,
                 demand_seed=args.seed, drain_s=args.drain_s, clock="lockstep", spat=False,
                 timeout_s=3600.0, deadline_ms=args.deadline_ms, barrier_ms=args.barrier_ms)
    t_up = time.perf_counter() - t0
    got = res.summary
    rows: dict[str, Any] = {k: {"simulate": want.get(k), "up": got.get(k)} for k in KEYS}
    d_sim, d_up = float(want["delay_s_per_km_mean"]), float(got["delay_s_per_km_mean"])  # type: ignore[arg-type]
    rel = abs(d_up - d_sim) / abs(d_sim) if d_sim else float("nan")
    tr = np.load(args.out / "trajectories.npz")
    same = tr["t_s"].shape == ref.trajectories["t_s"].shape and bool(
        np.array_equal(tr["vehicle"], ref.trajectories["vehicle"]))
    dev = {k: float(np.max(np.abs(tr[k] - ref.trajectories[k]))) if same else None
           for k in ("s_m", "speed_mps")}
    out = {"scenario": args.scenario, "controller": args.controller, "vehicles": args.vehicles,
           "seed": args.seed, "drain_s": args.drain_s, "metrics": rows,
           "delay_rel_diff": rel, "same_rows": same, "max_abs_diff": dev,
           "wall_s": {"simulate": round(t_sim, 2), "up": round(t_up, 2)},
           "misbehaviour_detected": got.get("misbehaviour", {}).get("detected")}
    (args.out / "bench.json").write_text(json.dumps(out, indent=2))
    print(f"{args.scenario} {args.controller}, first {args.vehicles} vehicles of seed "
          f"{args.seed}, drain {args.drain_s} s")
    print(f"{'':24s} {'kv2x simulate':>14s} {'kv2x up':>14s}")
    for k, v in rows.items():
        print(f"{k:24s} {v['simulate']!s:>14s} {v['up']!s:>14s}")
    print(f"delay difference {100 * rel:.4f} % (bound 2 %); trajectories: same rows {same}, "
          f"max |ds| {dev['s_m']} m, max |dv| {dev['speed_mps']} m/s")
    print(f"wall: simulate {t_sim:.1f} s, up {t_up:.1f} s; {args.out / 'bench.json'}")
    return 0 if rel <= 0.02 and got["collisions"] == 0 else 1


if __name__ == "__main__":
    raise SystemExit(main())
