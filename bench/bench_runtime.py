"""Runtime benchmark of the lockstep Zenoh system (``kv2x up``) with N agent processes.

``python bench/bench_runtime.py [--agents 10 25] [--steps 300] [--pace-hz 10] [--secure]
[--compare] [--no-spat] [--clock lockstep|realtime] [--topology all aggregate]``

``--clock realtime`` runs the plant on the wall clock at ``--pace-hz`` (``kv2x up --clock
realtime --rate-hz``): a command later than the period is a missed deadline; the last lines
give, per topology, the largest N with under 1 % missed deadlines. ``--topology`` runs each N
once per topology (``aggregate`` adds the roadside aggregator process).

``--secure`` runs ``kv2x up --secure`` (mutual TLS + ACL, a fresh PKI per run); ``--compare``
runs every N twice, plain TCP then mTLS + ACL.

For each N it runs router + SPaT broadcaster (not with ``--no-spat``) + plant + N agent
processes on 127.0.0.1 (``kv2x up``), the plant paced at
``--pace-hz`` (wall clock; a step starts no earlier than ``k / pace_hz`` after the first) for
``--steps`` steps, and prints

* phase latency: a peer's ``PhaseMsg.wall_ns`` (publish, sender's wall clock) to the receiving
  agent's control loop taking it, p50/p99 pooled per agent (median of the agents' p50, max and
  median of their p99) [ms],
* aggregate latency (``--topology aggregate``): the aggregator's publish (``wall_ns``) to the
  agent's loop taking it [ms]; the phase latency then covers only the local phases,
* agent loop latency: state taken to command published (barrier wait included) [ms],
* missed-deadline fraction: commands the plant did not have by the deadline (realtime: by the
  end of the step period) over the commands it needed,
* plant step wall time p50/p99 (states out to every command in) [ms],
* CPU [% of one core] and RSS (VmRSS at the last sample, VmHWM peak) per agent process, read
  from ``/proc/<pid>/stat`` and ``/proc/<pid>/status`` every 0.5 s.
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import tempfile
import threading
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from kv2x.up import run_up

TICKS = os.sysconf("SC_CLK_TCK")


def _proc_sample(pid: int) -> tuple[float, int, int] | None:
    """(CPU seconds user+system, VmRSS kB, VmHWM kB) of a live process, None if gone."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
        status = Path(f"/proc/{pid}/status").read_text()
    except OSError:
        return None
    fields = stat.rsplit(")", 1)[1].split()
    cpu_s = (int(fields[11]) + int(fields[12])) / TICKS
    mem = {}
    for line in status.splitlines():
        key, _, val = line.partition(":")
        if key in ("VmRSS", "VmHWM"):
            mem[key] = int(val.split()[0])
    return cpu_s, mem.get("VmRSS", 0), mem.get("VmHWM", 0)


class ProcSampler:
    """Samples /proc for a set of pids every ``period_s`` in a thread (first and last kept)."""

    def __init__(self, period_s: float = 0.5) -> None:
        self.period_s = period_s
        self.stop = threading.Event()
        self.first: dict[int, tuple[float, float]] = {}
        self.last: dict[int, tuple[float, float, int, int]] = {}
        self._pids: list[int] = []
        self._thread: threading.Thread | None = None

    def start(self, pids_by_name: dict[str, int]) -> None:
        self._pids = [pid for name, pid in pids_by_name.items() if name.startswith("agent-")]
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while not self.stop.is_set():
            now = time.monotonic()
            for pid in self._pids:
                got = _proc_sample(pid)
                if got is None:
                    continue
                cpu_s, rss, hwm = got
                if rss == 0:  # exiting (zombie): keep the last live sample
                    continue
                self.first.setdefault(pid, (now, cpu_s))
                self.last[pid] = (now, cpu_s, rss, hwm)
            self.stop.wait(self.period_s)

    def finish(self) -> dict[str, float]:
        self.stop.set()
        if self._thread is not None:
            self._thread.join(timeout=5.0)
        cpu, rss, hwm = [], [], []
        for pid, (t1, c1, r, h) in self.last.items():
            t0, c0 = self.first[pid]
            if t1 > t0:
                cpu.append(100.0 * (c1 - c0) / (t1 - t0))
            rss.append(r / 1024.0)
            hwm.append(h / 1024.0)
        med = statistics.median
        return {
            "cpu_pct_median": round(med(cpu), 1) if cpu else float("nan"),
            "cpu_pct_max": round(max(cpu), 1) if cpu else float("nan"),
            "rss_mb_median": round(med(rss), 1) if rss else float("nan"),
            "hwm_mb_max": round(max(hwm), 1) if hwm else float("nan"),
        }


def bench(
    n_agents: int, steps: int, pace_hz: float, secure: bool = False,
    clock: str = "lockstep", topology: str = "all", spat: bool = True,
) -> dict[str, Any]:
    """One paced (or realtime) run; the numbers to print."""
    realtime = clock == "realtime"
    sampler = ProcSampler()
    with tempfile.TemporaryDirectory(prefix=f"kv2x-bench-{n_agents}-") as tmp:
        try:
            res = run_up(
                n_agents, Path(tmp) / "run", network=f"bench{n_agents}",
                pace_hz=0.0 if realtime else pace_hz, clock=clock,
                rate_hz=pace_hz if realtime else 0.0, topology=topology,
                max_steps=steps, trajectories=False, timeout_s=steps / max(pace_hz, 1) + 180,
                on_children=sampler.start, secure=secure, spat=spat,
            )
        finally:
            proc = sampler.finish()
    s = res.summary
    reps = [r for r in s["agents"].values() if r]
    lat = [r["phase_latency_ms"] for r in reps if r["phase_latency_ms"]["n"]]
    loop = [r["loop_latency_ms"] for r in reps if r["loop_latency_ms"]["n"]]
    agg = [r["aggregate_latency_ms"] for r in reps if r.get("aggregate_latency_ms", {}).get("n")]
    med = statistics.median
    return {
        "agents": n_agents,
        "security": "mtls+acl" if secure else "tcp",
        "clock": clock,
        "topology": topology,
        "steps": s["steps"],
        "vehicle_steps": s["vehicle_steps"],
        # agents whose vehicle has not entered yet only wait: this is the load that matters
        "vehicles_active_mean": round(s["vehicle_steps"] / max(s["steps"], 1), 2),
        "phase_lat_p50_ms": round(med(x["p50"] for x in lat), 3) if lat else None,
        "phase_lat_p99_ms_median": round(med(x["p99"] for x in lat), 3) if lat else None,
        "phase_lat_p99_ms_max": round(max(x["p99"] for x in lat), 3) if lat else None,
        "agg_lat_p50_ms": round(med(x["p50"] for x in agg), 3) if agg else None,
        "agg_lat_p99_ms_median": round(med(x["p99"] for x in agg), 3) if agg else None,
        "loop_p50_ms": round(med(x["p50"] for x in loop), 3) if loop else None,
        "loop_p99_ms_max": round(max(x["p99"] for x in loop), 3) if loop else None,
        "plant_step_p50_ms": s["lockstep"]["step_wall_ms_p50"],
        "plant_step_p99_ms": s["lockstep"]["step_wall_ms_p99"],
        "missed_deadlines": s["missed_deadlines"],
        "missed_fraction": s.get("missed_deadline_fraction"),
        "msgs_rx_per_agent_per_plant_step": round(
            med(r["phase_inbox"]["received"] for r in reps) / max(s["steps"], 1), 2
        ) if reps else None,
        "barrier_misses": s["barrier_misses"],
        "collisions": s["collisions"],
        "conflicts": s["conflicts"],
        # steps the plant's vehicle-side fallback drove for a late or missing command
        "fallback_steps": (s.get("fallback") or {}).get("steps"),
        "fallback_vehicles": (s.get("fallback") or {}).get("vehicles"),
        "fallback_orphan_bounded": (s.get("fallback") or {}).get("orphan_bounded_steps"),
        "orphaned": len(s.get("orphans") or {}),
        **proc,
    }


def main(argv: Sequence[str] | None = None) -> int:
    """Run the benchmark and print one line per N."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--agents", type=int, nargs="+", default=[10, 25])
    p.add_argument("--steps", type=int, default=300)
    p.add_argument("--pace-hz", type=float, default=10.0)
    p.add_argument("--secure", action="store_true", help="mutual TLS + ACL (kv2x up --secure)")
    p.add_argument("--compare", action="store_true", help="each N without, then with --secure")
    p.add_argument("--no-spat", dest="spat", action="store_false",
                   help="without the SPaT broadcaster (kv2x up --no-spat)")
    p.add_argument("--clock", choices=["lockstep", "realtime"], default="lockstep")
    p.add_argument("--topology", nargs="+", default=["all"], choices=["all", "aggregate"])
    args = p.parse_args(argv)
    modes = [False, True] if args.compare else [args.secure]
    best: dict[str, int | None] = dict.fromkeys(args.topology)
    for n in args.agents:
        for topo in args.topology:
            for secure in modes:
                out = bench(n, args.steps, args.pace_hz, secure, args.clock, topo, args.spat)
                print(" ".join(f"{k}={v}" for k, v in out.items()), flush=True)
                frac = out["missed_fraction"]
                if frac is not None and frac < 0.01 and n > (best[topo] or 0):
                    best[topo] = n
    if args.clock == "realtime":
        for topo, n in best.items():
            print(f"largest N with < 1% missed deadlines at {args.pace_hz:g} Hz, topology {topo}:"
                  f" {n if n is not None else 'none of ' + str(args.agents)}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
