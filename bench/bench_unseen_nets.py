"""The held-out random networks of issue 22: ``kv2x sumo run --net`` on each network of
:data:`simulator_bridge.sumo.example_nets.UNSEEN_RAND_SEEDS` (never developed or tuned on) at
each demand, every controller asked for; prints safety (SUMO collisions, conflicts, least PET),
teleports, throughput (finished / counted) and delay side by side, and writes them as JSON.

Run: ``.venv/bin/python bench/bench_unseen_nets.py [--rates 300 500 750] [--duration 300]
[--demand-seed 3] [--scenario paper-safe] [--controllers kuramoto baseline] [--jobs 2]
[--out DIR]``. Each run is a separate ``kv2x sumo run --net`` process (its own output directory
under ``--out``); a run that fails is reported with its exit code and the last line it printed.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any

from simulator_bridge.sumo.example_nets import UNSEEN_RAND_SEEDS, build_unseen

COLUMNS = ("collisions", "conflicts", "pet_s_min", "teleports", "vehicles_finished",
           "vehicles_counted", "delay_s_per_km_mean")


def _run(net: Path, rate: float, controller: str, args: argparse.Namespace) -> dict[str, Any]:
    out = Path(args.out) / f"{net.stem.split('.')[0]}_{rate:g}_{controller}"
    cmd = [sys.executable, "-m", "kv2x.cli", "sumo", "run", "--net", str(net), "--scenario",
           args.scenario, "--controller", controller, "--rate-veh-h", f"{rate:g}",
           "--duration", f"{args.duration:g}", "--seed", str(args.demand_seed), "--no-plots",
           "--out", str(out)]
    proc = subprocess.run(cmd, capture_output=True, text=True, check=False)
    row: dict[str, Any] = {"net": net.name, "rate_veh_h": rate, "controller": controller,
                           "exit": proc.returncode}
    summary = out / "summary.json"
    if proc.returncode != 0 or not summary.is_file():
        lines = (proc.stderr or proc.stdout).strip().splitlines()
        row["error"] = lines[-1][:300] if lines else ""
        return row
    run = json.loads(summary.read_text())["runs"][controller]
    row.update({k: run.get(k) for k in COLUMNS})
    return row


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="bench_unseen_nets.py")
    p.add_argument("--rates", type=float, nargs="+", default=[300.0, 500.0, 750.0])
    p.add_argument("--duration", type=float, default=300.0)
    p.add_argument("--demand-seed", type=int, default=3)
    p.add_argument("--scenario", default="paper-safe")
    p.add_argument("--controllers", nargs="+", default=["kuramoto", "baseline"])
    p.add_argument("--net-seeds", type=int, nargs="+", default=list(UNSEEN_RAND_SEEDS))
    p.add_argument("--jobs", type=int, default=2)
    p.add_argument("--out", default="unseen-nets")
    args = p.parse_args(argv)
    if args.jobs < 1:
        p.error(f"--jobs must be >= 1, got {args.jobs}")
    nets = [build_unseen(s, Path(args.out) / "nets") for s in args.net_seeds]
    tasks = [(n, r, c) for n in nets for r in args.rates for c in args.controllers]
    with ThreadPoolExecutor(max_workers=args.jobs) as pool:
        rows = list(pool.map(lambda t: _run(t[0], t[1], t[2], args), tasks))
    head = ("net", "veh/h", "controller", *COLUMNS)
    print(" | ".join(head))
    for r in rows:
        cells = [r["net"], f"{r['rate_veh_h']:g}", r["controller"]]
        cells += [str(r.get(k)) for k in COLUMNS] if "error" not in r else [
            f"exit {r['exit']}: {r['error']}"]
        print(" | ".join(cells))
    unsafe = sum((r.get("collisions") or 0) + (r.get("conflicts") or 0) for r in rows)
    print(f"collisions + conflicts over every run: {unsafe}")
    (Path(args.out) / "unseen_nets.json").write_text(json.dumps(rows, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
