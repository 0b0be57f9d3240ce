"""Benchmark the SUMO bridge against the bundled simulation on one scenario.

Run: ``.venv/bin/python bench/bench_sumo.py [--controller baseline|kuramoto|both]
[--duration S] [--out DIR] [--no-bridge]``. For each controller it times the bundled in-process run
(:func:`simulator_bridge.runs.simulate.run`) and the SUMO run (:func:`simulator_bridge.sumo.run.
run_sumo`: export + netconvert + libsumo loop with our observation, fuel and safety monitors),
and prints wall time, vehicle-steps per second, delay, fuel and safety counts side by side.
Also times plain SUMO (``sumo -c``, no Python in the loop) on the same scenario as the floor, and
prints the ratios measured in this run: bundled Kuramoto / plain SUMO (issue 20: target <= 2.5,
stretch 1.5) and bundled baseline / plain SUMO (issue 12: target <= 1.0), in wall time and in CPU
time (user + system of the run: the host is shared, CPU time is the steadier of the two).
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
import subprocess
import tempfile
import time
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


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--controller", choices=["baseline", "kuramoto", "both"], default="baseline")
    ap.add_argument("--duration", type=float, default=None, help="demand duration [s]")
    ap.add_argument("--out", default=None, help="output directory (default: a temp dir)")
    ap.add_argument(
        "--no-bridge", action="store_true", help="skip the libsumo bridge runs (ratios only)"
    )
    args = ap.parse_args()
    scenario = PAPER
    if args.duration is not None:
        scenario = scenario.model_copy(
            update={"demand": scenario.demand.model_copy(update={"duration_s": args.duration})}
        )
    out = Path(args.out) if args.out else Path(tempfile.mkdtemp(prefix="bench_sumo_"))
    controllers = ["baseline", "kuramoto"] if args.controller == "both" else [args.controller]
    rows: dict[str, dict[str, object]] = {}
    cpu: dict[str, float] = {}
    for c in controllers:
        c0 = time.process_time()
        rows[f"bundled {c}"] = summarize(run(scenario, c, record=False))
        cpu[c] = time.process_time() - c0
        if not args.no_bridge:
            c0 = time.process_time()
            rows[f"sumo {c}"] = summarize_sumo(run_sumo(scenario, c, out / c))
            cpu[f"sumo {c}"] = time.process_time() - c0
    link_m = scenario.demand.entry_link_length_m
    plain_s, plain_cpu_s = plain_sumo(scenario, out / "plain", link_m)
    bare_s, bare_cpu_s = plain_sumo(scenario, out / "plain_no_link", 0.0)
    ssm_s, ssm_cpu_s = (0.0, 0.0) if args.no_bridge else plain_sumo(
        scenario, out / "plain_no_link_ssm", 0.0, ssm=True)
    names = list(rows)
    print(f"{'':<22}" + "".join(f"{n:>18}" for n in names))
    for k in KEYS:
        print(f"{k:<22}" + "".join(f"{str(rows[n].get(k)):>18}" for n in names))
    print(
        f"plain 'sumo -c' (no Python loop, entry links of {link_m:g} m): wall {plain_s:.2f} s, "
        f"CPU {plain_cpu_s:.2f} s; without them (the floor before the links): wall "
        f"{bare_s:.2f} s, CPU {bare_cpu_s:.2f} s; files in {out}"
    )
    if not args.no_bridge:
        print(f"plain 'sumo -c' without entry links, with the bridge's SSM device: wall "
              f"{ssm_s:.2f} s, CPU {ssm_cpu_s:.2f} s")
    targets = {"kuramoto": (2.5, 1.5), "baseline": (1.0, None)}
    for c in controllers:
        wall = float(rows[f"bundled {c}"]["wall_s"])  # type: ignore[arg-type]
        goal, stretch = targets[c]
        r_wall, r_cpu = wall / plain_s, cpu[c] / max(plain_cpu_s, 1e-9)
        verdict = "met" if r_cpu <= goal else "MISSED"
        extra = f", stretch {stretch}" if stretch is not None else ""
        print(
            f"ratio bundled {c} / plain SUMO: wall {r_wall:.2f}, CPU {r_cpu:.2f} "
            f"(target <= {goal}{extra}: {verdict} on CPU)"
        )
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
