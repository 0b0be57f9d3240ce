"""Cost against network size: vehicle-steps per second and peak memory, ours beside SUMO.

Run: ``.venv/bin/python bench/bench_scale.py [--sizes 3 5 10 20] [--duration S]
[--controllers kuramoto baseline] [--no-sumo] [--untuned-sumo-plan]``.

For each ``n x n`` grid (the paper scenario with ``grid.rows = grid.cols = n``, the paper's
per-entry demand over ``--duration`` seconds, default 200 s) it runs, each in a fresh process:

* the bundled simulation (:func:`simulator_bridge.runs.simulate.run`, no recording) under each
  controller;
* plain SUMO (``sumo -c`` on the exported scenario: same network, same demand, same step; its
  vehicle-steps are summed from its ``--summary-output``).

and prints a table of wall time, CPU time (user + system of that process: the host is shared, CPU
time is the steadier measure), vehicle-steps, microseconds per vehicle-step, vehicle-steps per CPU
second, the CPU time inside ``run`` alone (without interpreter start and imports), peak RSS,
safety counts, and the ratio of our CPU cost per vehicle-step to SUMO's on the
same grid (the issue's target at 20x20: at most 3, stretch 1).

``--untuned-sumo-plan``: SUMO's fixed-time programs get the baseline's Webster cycle and greens
without the offset tuning (:func:`simulator_bridge.runs.tune_baseline.baseline_signal_plan`
``tune=False``). Tuning a 20x20 grid's offsets takes more than 20 CPU minutes; the SUMO row
measures what a vehicle-step costs SUMO on that network and demand, its delays are not compared.
The bundled baseline tunes its plan in any case (leave it out of large grids with
``--controllers kuramoto``).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
import xml.etree.ElementTree as ET
from collections.abc import Sequence
from pathlib import Path

from agent.scenario.model import PAPER, Scenario

HERE = Path(__file__).resolve()


def scenario_for(n: int, duration_s: float) -> Scenario:
    """The paper scenario on an ``n x n`` grid with the given demand duration."""
    return PAPER.model_copy(
        update={
            "name": f"grid{n}x{n}",
            "grid": PAPER.grid.model_copy(update={"rows": n, "cols": n}),
            "demand": PAPER.demand.model_copy(update={"duration_s": duration_s}),
        }
    )


def _child(controller: str, n: int, duration_s: float) -> int:
    """Run one bundled simulation and print its numbers as one JSON line."""
    from simulator_bridge.runs.simulate import run

    t0 = time.perf_counter()
    c0 = time.process_time()
    res = run(scenario_for(n, duration_s), controller, record=False)
    out = {
        "wall_s": time.perf_counter() - t0,
        "cpu_s": time.process_time() - c0,
        "vehicle_steps": res.vehicle_steps,
        "collisions": res.safety.collisions,
        "headway_violations": res.safety.headway_violations,
        "conflicts": res.safety.conflicts,
    }
    print(json.dumps(out))
    return 0


#: Started by a small launcher interpreter, not forked from this (large) one: Linux carries a
#: process's peak RSS across exec, so a child forked from the benchmark would report at least
#: the benchmark's own RSS. The launcher (a bare interpreter, ~10 MiB) forks and execs the
#: command, reaps it and writes its rusage (CPU [s], peak RSS [KiB]) on the fd given first.
_LAUNCH = (
    "import os, sys\n"
    "fd = int(sys.argv[1])\n"
    "pid = os.fork()\n"
    "if pid == 0:\n"
    "    os.close(fd)\n"
    "    os.execvp(sys.argv[2], sys.argv[2:])\n"
    "_, status, ru = os.wait4(pid, 0)\n"
    "os.write(fd, f'{ru.ru_utime + ru.ru_stime} {ru.ru_maxrss}'.encode())\n"
    "sys.exit(os.waitstatus_to_exitcode(status))\n"
)


def _run_measured(cmd: list[str]) -> tuple[str, float, float, int]:
    """Run ``cmd``: its stdout, wall [s], CPU [s] and peak RSS [KiB] (its own rusage, through
    :data:`_LAUNCH`)."""
    t0 = time.perf_counter()
    r_fd, w_fd = os.pipe()
    with tempfile.TemporaryFile() as out_f, tempfile.TemporaryFile() as err_f:
        proc = subprocess.Popen(
            [sys.executable, "-S", "-c", _LAUNCH, str(w_fd), *cmd], stdout=out_f,
            stderr=err_f, pass_fds=(w_fd,),
        )
        os.close(w_fd)
        proc.wait()
        wall = time.perf_counter() - t0
        with os.fdopen(r_fd, "rb") as r:
            usage = r.read().decode().split()
        out_f.seek(0)
        err_f.seek(0)
        out, err = out_f.read().decode(), err_f.read().decode()
    if proc.returncode != 0 or len(usage) != 2:
        raise RuntimeError(f"{' '.join(cmd[:4])} failed ({proc.returncode}): {err[-2000:]}")
    return out, wall, float(usage[0]), int(usage[1])


def ours(controller: str, n: int, duration_s: float) -> dict[str, float]:
    """One bundled run in a fresh process."""
    cmd = [sys.executable, str(HERE), "--child", controller, str(n), str(duration_s)]
    out, wall, cpu, rss = _run_measured(cmd)
    row = json.loads(out.strip().splitlines()[-1])
    row.update({"proc_wall_s": wall, "proc_cpu_s": cpu, "rss_mib": rss / 1024.0})
    return row


def sumo(n: int, duration_s: float, work: Path, tune: bool = True) -> dict[str, float]:
    """Plain SUMO on the exported scenario (export and netconvert not timed); ``tune=False``:
    the baseline plan without its offset tuning."""
    from simulator_bridge.sumo.export import export_scenario
    from simulator_bridge.sumo.tools import sumo_binary

    exp = export_scenario(scenario_for(n, duration_s), work / f"sumo{n}", tune_baseline=tune)
    summary = work / f"sumo{n}" / "summary.xml"
    cmd = [
        str(sumo_binary("sumo")),
        "-c",
        str(exp.config_file),
        "--no-step-log",
        "true",
        "--summary-output",
        str(summary),
    ]
    _, wall, cpu, rss = _run_measured(cmd)
    steps = sum(int(float(e.get("running", "0"))) for e in ET.parse(summary).getroot())
    return {
        "wall_s": wall,
        "cpu_s": cpu,
        "proc_wall_s": wall,
        "proc_cpu_s": cpu,
        "vehicle_steps": steps,
        "rss_mib": rss / 1024.0,
    }


def main(argv: Sequence[str] | None = None) -> int:
    """Run the size sweep and print the table."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[3, 5, 10, 20])
    ap.add_argument("--duration", type=float, default=200.0, help="demand duration [s]")
    ap.add_argument(
        "--controllers",
        nargs="+",
        default=["kuramoto", "baseline"],
        choices=["kuramoto", "baseline"],
    )
    ap.add_argument("--no-sumo", action="store_true", help="skip the SUMO column")
    ap.add_argument("--untuned-sumo-plan", action="store_true",
                    help="SUMO's signal plan without the offset tuning (see the docstring)")
    ap.add_argument(
        "--child", nargs=3, metavar=("CONTROLLER", "N", "DURATION"), help=argparse.SUPPRESS
    )
    args = ap.parse_args(argv)
    if args.child:
        return _child(args.child[0], int(args.child[1]), float(args.child[2]))
    work = Path(tempfile.mkdtemp(prefix="bench_scale_"))
    hdr = (
        f"{'grid':>6} {'who':<9} {'veh-steps':>10} {'wall_s':>8} {'cpu_s':>8} {'us/vs(cpu)':>10} "
        f"{'vs/cpu-s':>10} {'run_cpu_s':>9} {'peak_MiB':>9} {'coll/hw/conf':>13} "
        f"{'cpu ratio to SUMO':>18}"
    )
    print(f"paper per-entry demand over {args.duration:g} s; each row one fresh process"
          + ("; SUMO with the untuned baseline plan" if args.untuned_sumo_plan else ""))
    print(hdr)
    ratios: dict[tuple[int, str], float] = {}
    peaks: dict[tuple[int, str], float] = {}
    for n in args.sizes:
        rows: dict[str, dict[str, float]] = {}
        if not args.no_sumo:
            try:
                rows["sumo"] = sumo(n, args.duration, work, tune=not args.untuned_sumo_plan)
            except RuntimeError as exc:  # e.g. SUMO refusing the exported network
                print(f"{n:>3}x{n:<2} sumo      failed: {str(exc).splitlines()[0][-160:]}")
        for c in args.controllers:
            rows[c] = ours(c, n, args.duration)
        ref = rows.get("sumo")
        ref_us = ref["proc_cpu_s"] / max(ref["vehicle_steps"], 1) * 1e6 if ref else None
        for who, r in rows.items():
            us = r["proc_cpu_s"] / max(r["vehicle_steps"], 1) * 1e6
            safety = (
                "-"
                if who == "sumo"
                else f"{r['collisions']}/{r['headway_violations']}/{r['conflicts']}"
            )
            ratio = f"{us / ref_us:.2f}" if ref_us else "-"
            peaks[(n, who)] = r["rss_mib"]
            if ref_us and who != "sumo":
                ratios[(n, who)] = us / ref_us
            print(
                f"{n:>3}x{n:<2} {who:<9} {int(r['vehicle_steps']):>10} {r['proc_wall_s']:>8.2f} "
                f"{r['proc_cpu_s']:>8.2f} {us:>10.2f} {r['vehicle_steps'] / r['proc_cpu_s']:>10.0f}"
                " "
                f"{r['cpu_s']:>9.2f} {r['rss_mib']:>9.1f} {safety:>13} {ratio:>18}",
                flush=True,
            )
    big = max(args.sizes)
    for c in args.controllers:
        if (big, c) in ratios:
            verdict = "met" if ratios[(big, c)] <= 3.0 else "MISSED"
            print(
                f"{big}x{big} {c}: CPU per vehicle-step / SUMO's = {ratios[(big, c)]:.2f} "
                f"(target <= 3, stretch 1: {verdict}); peak RSS {peaks[(big, c)]:.0f} MiB "
                f"(SUMO {peaks.get((big, 'sumo'), float('nan')):.0f} MiB)"
            )
    print(f"SUMO files in {work}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
