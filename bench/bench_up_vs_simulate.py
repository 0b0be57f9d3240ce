"""``kv2x up`` (separate processes) against the in-process ``kv2x simulate`` on the same vehicles.

Run: ``.venv/bin/python bench/bench_up_vs_simulate.py [--scenario paper-safe]
[--controller kuramoto-slots] [--vehicles 12 | --duration-s D] [--seed 3] [--drain-s 200]
[--agents on-admission|all] [--max-agents 160] [--out DIR]``.

``--duration-s D`` runs every vehicle the scenario demands in its first ``D`` s (instead of
``--vehicles``) and adds a third run: the in-process run of the scenario itself with its demand
over ``D`` s and every vehicle counted (``kv2x simulate --seed S`` with ``demand.duration_s =
D``); its delay and fuel are compared too (the same vehicles: the first ``N`` arrivals of a
seed do not depend on the horizon, checked). ``--agents on-admission`` (the default) starts a
vehicle's agent shortly before its admission and stops it when the vehicle has left
(:mod:`simulator_bridge.plant_process.agent_lifecycle`); the bench reports the agents alive at
most, the plant's waits for them and the launcher's peak resident memory of its children
(``VmHWM`` summed over the agents alive, sampled every second).

``kv2x up`` runs one agent process per vehicle (for ``kuramoto-slots`` also the roadside
wave-slot manager) on the lockstep clock, loopback, plain TCP, no SPaT, with the plant capped
to the scenario's first ``--vehicles`` arrivals of demand seed ``--seed``
(:func:`simulator_bridge.plant_process.plant_run.small_scenario`). The in-process run is
:func:`simulator_bridge.runs.simulate.run` (what ``kv2x simulate`` runs) on that same scenario
and demand. Prints both summaries (delay, fuel, entry delay, safety), the relative delay
difference (the issue's bound: 2 %) and the largest position and speed difference of the two
trajectory sets, and writes ``OUT/bench.json``. The lockstep is deterministic while no wait
expires: the deadline and barrier default to generous waits (60 s, 30 s); at the defaults
(500 ms, 300 ms) a 60-vehicle run on this shared 2-core machine missed deadlines, the wave-slot
link declared its manager lost and most vehicles were never admitted, and at a load average of
about 100 on 2 cores (67 agents alive) a run with an 8 s deadline had 3 steps with missed
commands (84 in all; the last step was the one its stop interrupted; step wall p99 7.2 s).

The whole ``paper-safe`` demand (about 750 vehicles over 600 s) is one agent process per
vehicle, about 65 MB each (docs/experiments.md): with ``--agents all`` some 50 GB, beyond a
small machine; on admission only the vehicles on the network and near admission have one.
Evaluation seeds (101-120) are refused: they
are the lead's, run once at the end (agent/scenario/seed_sets.py).
"""

from __future__ import annotations

import argparse
import json
import os
import threading
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

KEYS = ("delay_s_per_km_mean", "fuel_g_mean", "entry_delay_s_mean", "travel_time_s_mean",
        "stops_mean", "collisions", "conflicts", "headway_violations", "vehicles_finished",
        "steps")


class ChildMemory:
    """Samples, every ``period_s`` on a thread, the resident memory (``VmRSS``) summed over
    this process's children (the children of ``kv2x up``'s launcher, run here in-process) and
    how many of them are agents; keeps the peaks."""

    def __init__(self, period_s: float = 1.0) -> None:
        self.period_s = period_s
        self.peak_rss_mb = 0.0
        self.peak_agents = 0
        self.samples = 0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)

    def __enter__(self) -> ChildMemory:
        self._thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self._stop.set()
        self._thread.join()

    def _run(self) -> None:
        me = str(os.getpid())
        while not self._stop.wait(self.period_s):
            rss_kb, agents = 0, 0
            for d in Path("/proc").iterdir():
                if not d.name.isdigit():
                    continue
                try:
                    status = (d / "status").read_text()
                    cmd = (d / "cmdline").read_bytes()
                except OSError:
                    continue
                fields = dict(ln.split(":", 1) for ln in status.splitlines() if ":" in ln)
                if fields.get("PPid", "").strip() != me:
                    continue
                rss_kb += int(fields.get("VmRSS", "0 kB").split()[0])
                agents += b"agent.onboard" in cmd
            self.samples += 1
            self.peak_rss_mb = max(self.peak_rss_mb, rss_kb / 1024.0)
            self.peak_agents = max(self.peak_agents, agents)


def main(argv: Sequence[str] | None = None) -> int:
    from agent.design.network_design import design
    from agent.scenario.model import load_scenario
    from agent.scenario.seed_sets import EVALUATION
    from kv2x.up import run_up
    from simulator_bridge.plant.demand import generate_demand
    from simulator_bridge.plant_process.plant_run import small_scenario
    from simulator_bridge.runs.simulate import run, summarize

    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--scenario", default="paper-safe")
    p.add_argument("--controller", default="kuramoto-slots",
                   choices=("kuramoto", "kuramoto-slots"))
    p.add_argument("--vehicles", type=int, default=12)
    p.add_argument("--duration-s", type=float, default=None,
                   help="every vehicle demanded in the first D s (replaces --vehicles)")
    p.add_argument("--seed", type=int, default=3, help="demand seed (a development seed)")
    p.add_argument("--drain-s", type=float, default=200.0)
    p.add_argument("--agents", default="on-admission", choices=("on-admission", "all"))
    p.add_argument("--max-agents", type=int, default=160)
    p.add_argument("--out", type=Path, default=Path("bench-up-vs-simulate"))
    p.add_argument("--deadline-ms", type=float, default=60000.0,
                   help="the plant's lockstep deadline (and the wave-slot link's timeout)")
    p.add_argument("--barrier-ms", type=float, default=30000.0,
                   help="the agents' lockstep barrier")
    p.add_argument("--timeout-s", type=float, default=3 * 3600.0)
    args = p.parse_args(argv)
    if args.seed in EVALUATION:
        p.error(f"--seed {args.seed} is an evaluation seed ({EVALUATION.label}): not for "
                "development runs")
    base = load_scenario(args.scenario)
    base = base.model_copy(update={"demand": base.demand.model_copy(update={"seed": args.seed})})
    whole = None
    if args.duration_s is not None:
        whole = base.model_copy(update={
            "demand": base.demand.model_copy(update={"duration_s": args.duration_s}),
            "sim": base.sim.model_copy(update={"drain_s": args.drain_s})})
        args.vehicles = generate_demand(design(whole).network, whole.demand).n
        whole = whole.model_copy(update={"metrics": whole.metrics.model_copy(
            update={"first_vehicle": 1, "last_vehicle": args.vehicles})})
    sc, dem = small_scenario(args.vehicles, args.drain_s, base)
    t0 = time.perf_counter()
    ref = run(sc, args.controller, demand=dem)
    t_sim = time.perf_counter() - t0
    want = summarize(ref)
    plain: dict[str, Any] | None = None
    if whole is not None:  # kv2x simulate on the scenario itself, demand over D s
        dem_w = generate_demand(design(whole).network, whole.demand)
        same_demand = bool(np.array_equal(dem_w.arrival_s, dem.arrival_s)
                           and np.array_equal(dem_w.routes, dem.routes))
        plain = {"same_demand": same_demand,
                 **{k: summarize(run(whole, args.controller)).get(k) for k in KEYS}}
    t0 = time.perf_counter()
    with ChildMemory() as mem:
        res = run_up(args.vehicles, args.out, scenario=args.scenario,
                     controller=args.controller, demand_seed=args.seed, drain_s=args.drain_s,
                     clock="lockstep", spat=False, timeout_s=args.timeout_s,
                     deadline_ms=args.deadline_ms, barrier_ms=args.barrier_ms,
                     agents=args.agents, max_agents=args.max_agents)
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
           "duration_s": args.duration_s, "seed": args.seed, "drain_s": args.drain_s,
           "metrics": rows, "simulate_whole_scenario": plain,
           "delay_rel_diff": rel, "same_rows": same, "max_abs_diff": dev,
           "wall_s": {"simulate": round(t_sim, 2), "up": round(t_up, 2)},
           "agents": {**got["up"]["agent_lifecycle"], "plant": got.get("agent_lifecycle"),
                      "sampled_peak_agents": mem.peak_agents,
                      "sampled_peak_children_rss_mb": round(mem.peak_rss_mb, 1)},
           "lockstep_steps": got.get("steps"),
           "misbehaviour_detected": got.get("misbehaviour", {}).get("detected")}
    (args.out / "bench.json").write_text(json.dumps(out, indent=2))
    what = (f"{args.vehicles} vehicles of the first {args.duration_s} s" if args.duration_s
            else f"first {args.vehicles} vehicles")
    print(f"{args.scenario} {args.controller}, {what} of seed {args.seed}, drain "
          f"{args.drain_s} s, agents {args.agents}")
    print(f"{'':24s} {'kv2x simulate':>14s} {'kv2x up':>14s}")
    for k, v in rows.items():
        print(f"{k:24s} {v['simulate']!s:>14s} {v['up']!s:>14s}")
    if plain is not None:
        print(f"kv2x simulate on the scenario itself (demand {args.duration_s} s): delay "
              f"{plain['delay_s_per_km_mean']}, fuel {plain['fuel_g_mean']}, same demand "
              f"{plain['same_demand']}")
    print(f"delay difference {100 * rel:.4f} % (bound 2 %); trajectories: same rows {same}, "
          f"max |ds| {dev['s_m']} m, max |dv| {dev['speed_mps']} m/s")
    print(f"agents: {out['agents']}")
    print(f"wall: simulate {t_sim:.1f} s, up {t_up:.1f} s; {args.out / 'bench.json'}")
    return 0 if rel <= 0.02 and got["collisions"] == 0 else 1


if __name__ == "__main__":
    raise SystemExit(main())
