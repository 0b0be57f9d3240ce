"""Benchmark the SUMO bridge against the bundled simulation on one scenario.

Run: ``.venv/bin/python bench/bench_sumo.py [--controller baseline|kuramoto|both]
[--duration S] [--out DIR] [--no-bridge] [--repeat N]``. For each controller it times the
bundled in-process run (:func:`simulator_bridge.runs.simulate.run`) and the SUMO run
(:func:`simulator_bridge.sumo.run.run_sumo`: export + netconvert + libsumo loop with our
observation, fuel and safety monitors), and prints wall time, vehicle-steps per second, delay,
fuel and safety counts side by side.
Also times plain SUMO (``sumo -c``, no Python in the loop) on the same scenario as the floor, and
prints the ratios measured in this run: bundled Kuramoto / plain SUMO (issue 20: target <= 2.5,
stretch 1.5) and bundled baseline / plain SUMO (issue 12: target <= 1.0), in wall time and in CPU
time (user + system of the run: the host is shared, CPU time is the steadier of the two).
The two sides of these ratios are timed interleaved, ``--repeat`` times (each repeat: plain
SUMO, then each bundled controller), and the ratio printed is the median of the per-repeat
ratios with their min and max (plain SUMO alone varied 1.7-3.0 s of CPU across runs on the
shared host, so one pair of runs said little); the first repeat, which carries this process's
imports and compiled-kernel loads, is also printed on its own, and every repeat's CPU times.
It also prints each bridge run's ratio (``sumo <controller>``, CPU of this process, the first
bridge run's imports included) to plain SUMO on the bridge's own export (no entry links),
without and with the SSM device that every bridge run carries
(:func:`simulator_bridge.sumo.ssm.ssm_options`; on this grid it costs SUMO more than the rest
of its step). Plain SUMO drives its own drivers under the exported fixed-time lights: for
``kuramoto`` (lights off, gated insertion, fewer vehicles queued at once) it is a floor in kind,
not the same traffic.

Like for like: the bundled run drives every vehicle from its demand time along the scenario's
upstream entry link (``demand.entry_link_length_m``, 1 km on ``paper``) and runs that link's free
travel time longer (:func:`simulator_bridge.runs.simulate.run`); the plain SUMO floor gets the
same link on its entry edges and the same end (``export_scenario(..., entry_link_m=...)``), so
both sides simulate the same vehicles on the same road for the same time. (Before the entry
links, plain SUMO and the bundled run had neither.) The ``sumo <controller>`` rows are the
``kv2x sumo run`` bridge, which has no entry link.
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

from agent.scenario.model import PAPER, Scenario
from simulator_bridge.runs.simulate import run, summarize
from simulator_bridge.sumo.export import export_scenario
from simulator_bridge.sumo.run import run_sumo, summarize_sumo
from simulator_bridge.sumo.ssm import ssm_options
from simulator_bridge.sumo.tools import sumo_binary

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


def plain_sumo(
    scenario: Scenario, out: Path, entry_link_m: float, *, ssm: bool = False
) -> tuple[float, float]:
    """Wall and CPU time [s] of ``sumo -c`` on ``scenario`` exported to ``out`` with upstream
    entry links of ``entry_link_m`` (see the module note); ``ssm``: with the bridge's SSM
    device on every vehicle."""
    exp = export_scenario(scenario, out, entry_link_m=entry_link_m)
    extra = ssm_options(out / "ssm_plain.xml") if ssm else []
    t0 = time.perf_counter()
    with open(os.devnull, "wb") as devnull:
        proc = subprocess.Popen(
            [str(sumo_binary("sumo")), "-c", str(exp.config_file), "--no-step-log", "true",
             *extra],
            stdout=devnull,
            stderr=devnull,
        )
        _, status, ru = os.wait4(proc.pid, 0)  # reap it here: its rusage is the plain run's own
    if os.waitstatus_to_exitcode(status) != 0:
        raise RuntimeError(f"plain sumo failed with status {status}")
    return time.perf_counter() - t0, ru.ru_utime + ru.ru_stime


@dataclass
class Timings:
    """CPU and wall times [s] of the interleaved repeats: per side (``plain`` or a controller),
    one entry per repeat."""

    cpu: dict[str, list[float]] = field(default_factory=dict)
    wall: dict[str, list[float]] = field(default_factory=dict)

    def add(self, side: str, wall_s: float, cpu_s: float) -> None:
        """Record one run of ``side``."""
        self.wall.setdefault(side, []).append(wall_s)
        self.cpu.setdefault(side, []).append(cpu_s)

    def ratios(self, side: str, kind: str = "cpu") -> list[float]:
        """Per repeat, ``side``'s time over plain SUMO's of the same repeat."""
        times = self.cpu if kind == "cpu" else self.wall
        return [t / max(p, 1e-9) for t, p in zip(times[side], times["plain"], strict=True)]


def interleaved(
    scenario: Scenario, controllers: list[str], out: Path, link_m: float, repeat: int
) -> tuple[Timings, dict[str, dict[str, object]]]:
    """``repeat`` rounds of plain SUMO (entry links of ``link_m``) then each bundled controller;
    their times, and each controller's summary of the first round."""
    timings = Timings()
    rows: dict[str, dict[str, object]] = {}
    for r in range(repeat):
        timings.add("plain", *plain_sumo(scenario, out / "plain", link_m))
        for c in controllers:
            w0, c0 = time.perf_counter(), time.process_time()
            result = run(scenario, c, record=False)
            timings.add(c, time.perf_counter() - w0, time.process_time() - c0)
            if r == 0:
                rows[f"bundled {c}"] = summarize(result)
    return timings, rows


def _spread(values: list[float]) -> str:
    """``median (min .., max ..)`` of ``values``."""
    return f"{statistics.median(values):.2f} (min {min(values):.2f}, max {max(values):.2f})"


def print_ratios(timings: Timings, controllers: list[str]) -> None:
    """Per controller: the median, min and max over the repeats of bundled / plain SUMO CPU (and
    wall), the first repeat on its own, and the verdict on the median CPU ratio."""
    targets = {"kuramoto": (2.5, 1.5), "baseline": (1.0, None)}
    n = len(timings.cpu["plain"])
    print("plain 'sumo -c' CPU per repeat [s]: "
          + ", ".join(f"{t:.2f}" for t in timings.cpu["plain"]))
    for c in controllers:
        cpu_r, wall_r = timings.ratios(c), timings.ratios(c, "wall")
        goal, stretch = targets[c]
        verdict = "met" if statistics.median(cpu_r) <= goal else "MISSED"
        extra = f", stretch {stretch}" if stretch is not None else ""
        print(f"bundled {c} CPU per repeat [s]: " + ", ".join(f"{t:.2f}" for t in timings.cpu[c]))
        warm = f", repeats 2-{n} CPU median {_spread(cpu_r[1:])}" if n > 1 else ""
        print(
            f"ratio bundled {c} / plain SUMO over {n} interleaved repeats: CPU median "
            f"{_spread(cpu_r)}, wall median {_spread(wall_r)}; repeat 1 (imports and compiled "
            f"kernels loaded) CPU {cpu_r[0]:.2f}{warm} (target <= {goal}{extra}: {verdict} on "
            f"the median CPU of all {n})"
        )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--controller", choices=["baseline", "kuramoto", "both"], default="baseline")
    ap.add_argument("--duration", type=float, default=None, help="demand duration [s]")
    ap.add_argument("--out", default=None, help="output directory (default: a temp dir)")
    ap.add_argument(
        "--no-bridge", action="store_true", help="skip the libsumo bridge runs (ratios only)"
    )
    ap.add_argument("--repeat", type=int, default=3,
                    help="interleaved repeats of plain SUMO and the bundled runs (default 3)")
    args = ap.parse_args()
    if args.repeat < 1:
        ap.error(f"--repeat {args.repeat}: at least 1")
    scenario = PAPER
    if args.duration is not None:
        scenario = scenario.model_copy(
            update={"demand": scenario.demand.model_copy(update={"duration_s": args.duration})}
        )
    out = Path(args.out) if args.out else Path(tempfile.mkdtemp(prefix="bench_sumo_"))
    controllers = ["baseline", "kuramoto"] if args.controller == "both" else [args.controller]
    link_m = scenario.demand.entry_link_length_m
    timings, rows = interleaved(scenario, controllers, out, link_m, args.repeat)
    cpu: dict[str, float] = {}
    for c in controllers if not args.no_bridge else []:
        c0 = time.process_time()
        rows[f"sumo {c}"] = summarize_sumo(run_sumo(scenario, c, out / c))
        cpu[f"sumo {c}"] = time.process_time() - c0
    bare_s, bare_cpu_s = plain_sumo(scenario, out / "plain_no_link", 0.0)
    ssm_s, ssm_cpu_s = (0.0, 0.0) if args.no_bridge else plain_sumo(
        scenario, out / "plain_no_link_ssm", 0.0, ssm=True)
    names = list(rows)
    print(f"{'':<22}" + "".join(f"{n:>18}" for n in names))
    for k in KEYS:
        print(f"{k:<22}" + "".join(f"{str(rows[n].get(k)):>18}" for n in names))
    print(
        f"plain 'sumo -c' (no Python loop, entry links of {link_m:g} m): wall median "
        f"{statistics.median(timings.wall['plain']):.2f} s, CPU median "
        f"{statistics.median(timings.cpu['plain']):.2f} s; without them (the floor before the "
        f"links): wall {bare_s:.2f} s, CPU {bare_cpu_s:.2f} s; files in {out}"
    )
    if not args.no_bridge:
        print(f"plain 'sumo -c' without entry links, with the bridge's SSM device: wall "
              f"{ssm_s:.2f} s, CPU {ssm_cpu_s:.2f} s")
    print_ratios(timings, controllers)
    for c in controllers if not args.no_bridge else []:
        wall = float(rows[f"sumo {c}"]["wall_s"])  # type: ignore[arg-type]
        c_cpu = cpu[f"sumo {c}"]
        print(
            f"ratio sumo {c} (bridge) / plain SUMO without entry links: wall "
            f"{wall / bare_s:.2f}, CPU {c_cpu / max(bare_cpu_s, 1e-9):.2f}; with its SSM "
            f"device: wall {wall / ssm_s:.2f}, CPU {c_cpu / max(ssm_cpu_s, 1e-9):.2f}"
        )


if __name__ == "__main__":
    main()
