"""Runtime benchmark of the lockstep Zenoh system (``kv2x up``) with N agent processes.

``python bench/bench_runtime.py [--agents 10 25] [--steps 300] [--pace-hz 10] [--secure]
[--compare] [--no-spat] [--clock lockstep|realtime] [--topology all aggregate] [--no-floor]
[--scenario bench|paper|FILE] [--warmup-steps 250] [--min-active-share 0.8] [--py-spy OUT]``

The load is the agents that drive a vehicle. The default scenario (``--scenario bench``,
:func:`bench_scenario`) is the paper's with the point-queue entry
(``demand.entry_link_length_m = 0``: a vehicle is admitted to the network at its demand time
when its entry is clear, instead of driving the 1 km entry link first, about 100 s, so that
with the paper's link no vehicle reaches the network within 300 steps and the run measures
idle agents), a demand just under the segments' capacity (``rate_veh_h`` 1750 per entry
of 1800: the 50 vehicles within about 20 s) and no right turns (every route crosses the
grid, 500 m, about 50 s at the design speed). The entries admit the N vehicles over the
first ~20 s, so each run first steps ``--warmup-steps`` (default 250) that are not
measured, then the ``--steps`` measured ones: the missed deadlines, the commands and the
active share are counted over the measured steps only (the plant's per-step counts,
``lockstep.by_step``), and the process CPU shares from the warm-up's end on (the agents'
own ``cpu_ms_per_step`` and the plant step wall times cover the whole run). The share of
the measured agent-steps in which the agent drove a vehicle (``active_share``, with
``vehicles_active_mean``) is printed; a run below ``--min-active-share`` (default 0.8) or
without any vehicle step fails the bench (a message naming the run, no floor and no "largest
N" from it; the other runs go on, then exit 3), so that it never reports a figure of idle
agents as a measurement.

``--py-spy OUT`` profiles the middle agent (``agent-<N//2>``) over the measured steps with
py-spy (``pip install py-spy``; every thread apart, collapsed stacks to
``OUT.<topology>.agent-K.txt``). On a loaded machine py-spy counts a thread that waits for a
core as active: read the loop thread's and the agents' own CPU figures beside it.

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
* the agents' own CPU accounting (``cpu_ms_per_step`` of their reports, median over the
  agents): process CPU per step from the first step on (``agent_cpu_ms_per_step``, all
  threads), the loop thread's share (``agent_loop_cpu_ms_per_step``; the rest is Zenoh's
  threads) and the CPU spent before the first step (``agent_cpu_start_s``); and the
  middle agent's CPU per thread over the measured steps, from ``/proc/<pid>/task``
  (``agent_threads_ms_per_step``: ``main``, the control loop; ``app-N``, zenoh's tokio
  workers; ``python``, the other threads), in ms per plant step,
* CPU [% of one core] and RSS (VmRSS at the last sample, VmHWM peak) per agent process, the
  agents' median RssAnon (their own memory) and RssFile (the code and library pages they
  mapped, shared between processes that map the same files: ``rss_file_mb_median``), and
  the CPU and VmHWM of the plant, router, SPaT broadcaster and aggregator processes
  (``plant_cpu_pct`` ...), read from ``/proc/<pid>/stat`` and ``/proc/<pid>/status`` every
  0.5 s. The CPU share counts from the first sample (once every child is spawned), so it
  includes most of an agent's start (imports, session): ``agent_cpu_ms_per_step`` does not.

The project's packages are byte-compiled first (:func:`compile_project`). First line
(``agent-import``): the agent entry module's import in a fresh interpreter
(:func:`agent_import_footprint`): wall and CPU time, VmRSS and VmHWM after it, the heavy
packages it loaded.

The floor (not with ``--no-floor``; plain TCP runs only): after each run, the same traffic with
nothing but Zenoh (``bench/zenoh_floor.py``: router, plant, N agents, SPaT and aggregator
stand-ins; every agent active over the same steps as in the run, at the same rate, with the
payload sizes a client of the run measured per family), what the transport alone costs here.
Three lines per run: ``kv2x`` (ours), ``floor`` and ``ratio`` (ours / floor).

Before / after a change: ``bench/bench_runtime_ab.py --baseline DIR`` runs this script from a
baseline checkout and from this one, interleaved, and prints the ratios.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import tempfile
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parent))  # its sibling: bench/runtime_probes.py

from runtime_probes import FAMILIES, AgentProfile, ProcSampler, SizeSniffer  # noqa: E402

from kv2x.up import run_up  # noqa: E402

_IMPORT_PROBE = """
import re, sys, time
t0, c0 = time.perf_counter(), time.process_time()
import agent.onboard.node
import zenoh
t1, c1 = time.perf_counter(), time.process_time()
st = open("/proc/self/status").read()
mem = {k: int(re.search(k + r":\\s+(\\d+)", st).group(1)) for k in ("VmRSS", "VmHWM")}
heavy = sorted({m.split(".")[0] for m in sys.modules} & {%s})
print(round(t1 - t0, 3), round(c1 - c0, 3), mem["VmRSS"], mem["VmHWM"], ",".join(heavy) or "-")
"""
HEAVY = ("scipy", "numba", "llvmlite", "matplotlib", "osqp", "daqp", "pydantic", "numpy",
         "msgspec", "sumolib", "traci", "libsumo", "pycrate", "yaml", "cryptography")


def compile_project() -> None:
    """Byte-compile the project's packages where they are imported from, as an installed
    onboard unit has them: with ``PYTHONDONTWRITEBYTECODE`` set (as in some shells) every
    process would otherwise compile its modules from source at each start (about 0.1 s of
    CPU per agent here)."""
    import compileall
    import importlib.util

    for pkg in ("agent", "infrastructure", "simulator_bridge", "kv2x"):
        spec = importlib.util.find_spec(pkg)
        for where in (spec.submodule_search_locations or []) if spec else []:
            compileall.compile_dir(where, quiet=1)


def agent_import_footprint() -> dict[str, Any]:
    """Import ``agent.onboard.node`` (and zenoh, which it opens its session with) in a fresh
    interpreter: wall and CPU seconds, VmRSS and VmHWM after it [MB], the heavy packages
    loaded (of :data:`HEAVY`)."""
    import subprocess

    code = _IMPORT_PROBE % ", ".join(repr(h) for h in HEAVY)
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True, timeout=120).stdout.split()
    return {"import_wall_s": float(out[0]), "import_cpu_s": float(out[1]),
            "rss_mb": round(int(out[2]) / 1024, 1), "hwm_mb": round(int(out[3]) / 1024, 1),
            "heavy": out[4]}


BENCH_DEMAND = {"entry_link_length_m": 0.0, "rate_veh_h": 1750.0, "right_turn_share": 0.0}
"""The demand of ``--scenario bench`` over the paper's (module docstring)."""


def bench_scenario(where: Path, name: str = "bench") -> str:
    """The scenario a run gets (``kv2x up --scenario``): ``bench`` is the paper's with
    :data:`BENCH_DEMAND`, written to ``where/bench_scenario.json``; any other name (a preset
    or a file) as given."""
    if name != "bench":
        return name
    from agent.scenario.model import PAPER, scenario_from_mapping

    data = PAPER.model_dump(mode="json")
    data["name"] = "bench"
    data["demand"].update(BENCH_DEMAND)
    path = where / "bench_scenario.json"
    path.write_text(scenario_from_mapping(data, "bench").model_dump_json(), encoding="utf-8")
    return str(path)


class IdleAgentsError(RuntimeError):
    """A run whose agents drove too few vehicle steps to be a measurement of agents."""


def check_active(out: dict[str, Any], min_share: float) -> None:
    """Raise :class:`IdleAgentsError` (naming the run) when the run had no vehicle step, or
    its agents drove a vehicle in fewer than ``min_share`` of the agent-steps
    (``vehicles_active_mean / agents``)."""
    run = (f"run agents={out['agents']} topology={out['topology']} clock={out['clock']} "
           f"security={out['security']} steps={out['steps']}")
    vsteps, n, steps = out.get("vehicle_steps") or 0, int(out["agents"]), out.get("steps") or 0
    whole = (f" (whole run: vehicle_steps_total={out.get('vehicle_steps_total')}, "
             f"orphaned={out.get('orphaned')}, missed_deadlines_total="
             f"{out.get('missed_deadlines_total')})")
    if vsteps <= 0 or steps <= 0:
        raise IdleAgentsError(f"{run}: no vehicle step (vehicle_steps={vsteps}){whole}: every "
                              "agent idled, the figures measure nothing; check the scenario's "
                              "entry (demand.entry_link_length_m), --steps and --warmup-steps, "
                              "and whether the vehicles were orphaned (towed) before")
    share = vsteps / (n * steps)
    if share < min_share:
        raise IdleAgentsError(
            f"{run}: agents drove a vehicle in {share:.1%} of the agent-steps (vehicle_steps="
            f"{vsteps}, vehicles_active_mean={vsteps / steps:.2f} of {n}){whole}, below "
            f"--min-active-share {min_share:g}: the figures are of idle agents")


def bench(
    n_agents: int, steps: int, pace_hz: float, secure: bool = False,
    clock: str = "lockstep", topology: str = "all", spat: bool = True,
    timeout_s: float | None = None, scenario: str = "bench", warmup_steps: int = 0,
    profile: Path | None = None,
) -> tuple[dict[str, Any], dict[str, Any]]:
    """One paced (or realtime) run of ``warmup_steps`` + ``steps`` steps: the numbers to
    print (the missed deadlines and active share of the measured steps), and what the floor
    needs (the active schedule, the message sizes, the intersections)."""
    realtime = clock == "realtime"
    sampler = ProcSampler(threads_of=f"agent-{n_agents // 2}")
    net = f"bench{n_agents}"
    warm_s = warmup_steps / max(pace_hz, 1e-9)
    spy = None if profile is None else AgentProfile(
        profile, f"agent-{n_agents // 2}", steps / max(pace_hz, 1e-9))

    def measured_from(t_first: float) -> None:
        sampler.measure_from(t_first + warm_s)
        if spy is not None:
            spy.start_at(t_first + warm_s)

    def children(pids: dict[str, int]) -> None:
        sampler.start(pids)
        if spy is not None:
            spy.pid = pids.get(spy.name)

    sniffer = None if secure else SizeSniffer(net, on_first_state=measured_from)
    with tempfile.TemporaryDirectory(prefix=f"kv2x-bench-{n_agents}-") as tmp:
        try:
            res = run_up(
                n_agents, Path(tmp) / "run", network=net,
                pace_hz=0.0 if realtime else pace_hz, clock=clock,
                rate_hz=pace_hz if realtime else 0.0, topology=topology,
                max_steps=warmup_steps + steps, trajectories=False,
                timeout_s=timeout_s or (warmup_steps + steps) / max(pace_hz, 1) + 180
                + 3.0 * n_agents,
                on_children=children, secure=secure, spat=spat,
                on_started=None if sniffer is None else sniffer.start,
                scenario=bench_scenario(Path(tmp), scenario),
            )
        finally:
            proc = sampler.finish()
            if sniffer is not None:
                sniffer.finish()
            if spy is not None:
                spy.finish()
    s = res.summary
    reps = [r for r in s["agents"].values() if r]
    lat = [r["phase_latency_ms"] for r in reps if r["phase_latency_ms"]["n"]]
    loop = [r["loop_latency_ms"] for r in reps if r["loop_latency_ms"]["n"]]
    agg = [r["aggregate_latency_ms"] for r in reps if r.get("aggregate_latency_ms", {}).get("n")]
    med = statistics.median

    def agents_median(key: str) -> float | None:
        vals = [r[key] for r in reps if isinstance(r.get(key), (int, float))]
        return round(med(vals), 3) if vals else None

    win = measured_window(s["lockstep"], warmup_steps)
    out = {
        "agents": n_agents,
        "security": "mtls+acl" if secure else "tcp",
        "clock": clock,
        "topology": topology,
        "warmup_steps": warmup_steps,
        "steps": win["steps"],
        "steps_total": s["steps"],
        "vehicle_steps": win["cmds_expected"],
        "vehicle_steps_total": s["vehicle_steps"],
        # agents whose vehicle has not entered yet only wait: this is the load that matters
        "vehicles_active_mean": round(win["cmds_expected"] / max(win["steps"], 1), 2),
        "active_share": round(win["cmds_expected"] / max(win["steps"] * n_agents, 1), 3),
        "phase_lat_p50_ms": round(med(x["p50"] for x in lat), 3) if lat else None,
        "phase_lat_p99_ms_median": round(med(x["p99"] for x in lat), 3) if lat else None,
        "phase_lat_p99_ms_max": round(max(x["p99"] for x in lat), 3) if lat else None,
        "agg_lat_p50_ms": round(med(x["p50"] for x in agg), 3) if agg else None,
        "agg_lat_p99_ms_median": round(med(x["p99"] for x in agg), 3) if agg else None,
        "loop_p50_ms": round(med(x["p50"] for x in loop), 3) if loop else None,
        "loop_p99_ms_max": round(max(x["p99"] for x in loop), 3) if loop else None,
        "plant_step_p50_ms": s["lockstep"]["step_wall_ms_p50"],
        "plant_step_p99_ms": s["lockstep"]["step_wall_ms_p99"],
        "missed_deadlines": win["missed"],
        "missed_fraction": round(win["missed"] / win["cmds_expected"], 5)
        if win["cmds_expected"] else None,
        "missed_deadlines_total": s["missed_deadlines"],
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
        # orphans given back to their agent (slow agents answering again, restarted ones), towed
        "rejoins": sum(len(o["rejoined_steps"]) for o in (s.get("orphans") or {}).values()),
        "towed": sum(o["towed_step"] is not None for o in (s.get("orphans") or {}).values()),
        "fallback_orphan_steps": (s.get("fallback") or {}).get("orphan_steps"),
        "headway_violations": s.get("headway_violations"),
        # the agents' own CPU accounting (agent.onboard.metrics.LoopCounters): process CPU per
        # step from the first step on (all threads), of which the loop's thread; CPU at start
        "agent_cpu_ms_per_step": agents_median("cpu_ms_per_step"),
        "agent_loop_cpu_ms_per_step": agents_median("loop_thread_cpu_ms_per_step"),
        "agent_cpu_start_s": agents_median("cpu_start_s"),
        **proc,
        # the middle agent's CPU per thread over the measured steps [ms per plant step]:
        # ``main`` (the control loop), ``app-N`` (zenoh's tokio workers), ``python`` (the
        # others: zenoh-python's handler threads, BLAS)
        "agent_threads_ms_per_step": ",".join(
            f"{name}:{pct * 10.0 / max(pace_hz, 1e-9):.3f}"
            for name, pct in sampler.thread_cpu_pct().items()) or None,
    }
    # the floor replays each agent's active steps: the plant sent it a state per step from its
    # entry on (until it left or was orphaned), the last one of step ``last_step`` (an agent
    # that fell behind skips states but takes the newest: its own ``steps`` undercount)
    schedule = []
    for i in range(n_agents):
        rep = s["agents"].get(str(i)) or {}
        k = int((rep.get("state_inbox") or {}).get("received") or 0)
        last = rep.get("last_step")
        schedule.append((int(last) - k + 1, int(last)) if k and last is not None else (1, 0))
    floor_in = {
        "schedule": schedule, "steps": s["steps"], "measure_from": warmup_steps,
        "sizes": sniffer.sizes() if sniffer is not None else {},
        "n_aggregates": (sniffer.keys("aggregate") or sniffer.keys("spat") or 10)
        if sniffer is not None else 10,
    }
    return out, floor_in


def measured_window(lock: dict[str, Any], warmup_steps: int) -> dict[str, int]:
    """The plant's per-step counts (``lockstep.by_step``) summed over the steps from
    ``warmup_steps`` on: steps, commands needed (= vehicle steps of agents), missed."""
    by = lock.get("by_step") or {"step": [], "cmds_expected": [], "missed": []}
    keep = [i for i, k in enumerate(by["step"]) if k >= warmup_steps]
    return {"steps": len(keep), "cmds_expected": sum(by["cmds_expected"][i] for i in keep),
            "missed": sum(by["missed"][i] for i in keep)}


FLOOR = Path(__file__).resolve().parent / "zenoh_floor.py"


def floor(n_agents: int, topology: str, spat: bool, rate_hz: float,
          floor_in: dict[str, Any]) -> dict[str, Any]:
    """The bare-Zenoh floor of one run (:mod:`zenoh_floor`): the same processes, rate, active
    schedule and message sizes with nothing but Zenoh; missed deadlines, CPU and memory."""
    import subprocess

    from kv2x.up_processes import free_port, wait_listening

    sizes = {f: floor_in["sizes"].get(f, 256) for f in FAMILIES}
    sizes_arg = json.dumps(sizes)
    n_agg = int(floor_in["n_aggregates"])
    sampler = ProcSampler()
    procs: dict[str, subprocess.Popen[bytes]] = {}
    py = [sys.executable, str(FLOOR)]
    with tempfile.TemporaryDirectory(prefix=f"kv2x-floor-{n_agents}-") as tmp:
        port = free_port("127.0.0.1")
        ep = f"tcp/127.0.0.1:{port}"
        common = ["--connect", ep, "--sizes", sizes_arg, "--n-aggregates", str(n_agg)]
        try:
            procs["router"] = subprocess.Popen([*py, "router", "--port", str(port)],
                                               stdin=subprocess.PIPE,
                                               stdout=subprocess.DEVNULL)
            wait_listening("127.0.0.1", port, procs["router"], 60.0)
            roadside = (["spat"] if spat else []) + (["aggregator"] if topology == "aggregate"
                                                      else [])
            for role in roadside:
                procs[role] = subprocess.Popen([*py, role, *common])
            for i in range(n_agents):
                procs[f"agent-{i}"] = subprocess.Popen(
                    [*py, "agent", "--id", str(i), "--topology", topology, *common])
            sched = Path(tmp) / "schedule.json"
            sched.write_text(json.dumps(floor_in["schedule"]))
            report = Path(tmp) / "plant.json"
            procs["plant"] = subprocess.Popen([
                *py, "plant", *common, "--schedule", str(sched), "--steps",
                str(floor_in["steps"]), "--measure-from", str(floor_in.get("measure_from", 0)),
                "--rate-hz", str(rate_hz), "--expect-alive",
                str(n_agents + len(roadside)), "--report", str(report)])
            sampler.start({name: p.pid for name, p in procs.items()})
            sampler.measure_from(time.monotonic() + floor_in.get("measure_from", 0) / rate_hz)
            procs["plant"].wait(timeout=floor_in["steps"] / rate_hz + 240)
            for name, p in procs.items():
                if name != "router":
                    try:
                        p.wait(timeout=10.0)
                    except subprocess.TimeoutExpired:
                        p.kill()
            plant = json.loads(report.read_text()) if report.is_file() else {}
        finally:
            proc = sampler.finish()
            router = procs.get("router")
            if router is not None and router.stdin is not None:
                router.stdin.close()
            for p in procs.values():
                try:
                    p.wait(timeout=5.0)
                except subprocess.TimeoutExpired:
                    p.kill()
                    p.wait(timeout=5.0)
    return {"missed_fraction": plant.get("missed_fraction"),
            "vehicle_steps": plant.get("cmds_expected"),
            "plant_step_p50_ms": plant.get("step_wall_ms_p50"),
            "plant_step_p99_ms": plant.get("step_wall_ms_p99"),
            "sizes": "/".join(f"{f}:{sizes[f]}" for f in FAMILIES), **proc}


RATIO_KEYS = ("cpu_pct_median", "cpu_pct_max", "hwm_mb_max", "plant_cpu_pct",
              "router_cpu_pct", "spat_cpu_pct", "aggregator_cpu_pct", "plant_step_p50_ms")


def ratios(ours: dict[str, Any], base: dict[str, Any]) -> dict[str, Any]:
    """ours / floor for the keys both have (None where the floor is 0 or missing)."""
    out: dict[str, Any] = {}
    for key in RATIO_KEYS:
        a, b = ours.get(key), base.get(key)
        if isinstance(a, (int, float)) and isinstance(b, (int, float)) and b > 0:
            out[key] = round(a / b, 2)
    return out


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
    p.add_argument("--timeout-s", type=float, default=None,
                   help="give up a run after this long (default: its steps at the pace, plus "
                        "180 s, plus 3 s per agent for the start-up of an overloaded machine)")
    p.add_argument("--topology", nargs="+", default=["all"], choices=["all", "aggregate"])
    p.add_argument("--scenario", default="bench",
                   help="'bench' (the paper's with the point-queue entry and a dense demand: "
                        "module docstring), a preset or a scenario file")
    p.add_argument("--py-spy", type=Path, default=None, metavar="OUT",
                   help="profile the middle agent over the measured steps with py-spy "
                        "(collapsed stacks per thread to OUT.agent-K.txt)")
    p.add_argument("--warmup-steps", type=int, default=250,
                   help="steps before the measured ones, not measured (the entries admitting "
                        "the vehicles)")
    p.add_argument("--min-active-share", type=float, default=0.8,
                   help="fail a run whose agents drove a vehicle in fewer of the agent-steps")
    p.add_argument("--no-floor", dest="floor", action="store_false",
                   help="without the bare-Zenoh floor run after each N (bench/zenoh_floor.py)")
    args = p.parse_args(argv)
    compile_project()
    print("agent-import " + " ".join(f"{k}={v}" for k, v in agent_import_footprint().items()),
          flush=True)
    modes = [False, True] if args.compare else [args.secure]
    best: dict[str, int | None] = dict.fromkeys(args.topology)
    failed: list[str] = []
    for n in args.agents:
        for topo in args.topology:
            for secure in modes:
                out, floor_in = bench(n, args.steps, args.pace_hz, secure, args.clock, topo,
                                      args.spat, args.timeout_s, args.scenario,
                                      args.warmup_steps,
                                      None if args.py_spy is None
                                      else args.py_spy.with_name(
                                          f"{args.py_spy.name}.{topo}"))
                print("kv2x  " + " ".join(f"{k}={v}" for k, v in out.items()), flush=True)
                try:
                    check_active(out, args.min_active_share)
                except IdleAgentsError as err:
                    print(f"bench_runtime: FAILED: {err}", file=sys.stderr, flush=True)
                    failed.append(str(err).split(":", 1)[0])
                    continue  # no floor, no "largest N" from a run of idle agents
                if args.floor and floor_in["sizes"]:
                    base = floor(n, topo, args.spat, args.pace_hz, floor_in)
                    print("floor " + " ".join(f"{k}={v}" for k, v in base.items()), flush=True)
                    print("ratio " + " ".join(f"{k}={v}" for k, v in ratios(out, base).items()),
                          flush=True)
                frac = out["missed_fraction"]
                if frac is not None and frac < 0.01 and n > (best[topo] or 0):
                    best[topo] = n
    if args.clock == "realtime":
        for topo, n in best.items():
            print(f"largest N with < 1% missed deadlines at {args.pace_hz:g} Hz, topology {topo}:"
                  f" {n if n is not None else 'none of ' + str(args.agents)}", flush=True)
    if failed:
        print(f"bench_runtime: FAILED {len(failed)} run(s) of idle agents: " + "; ".join(failed),
              file=sys.stderr, flush=True)
        return 3
    return 0


if __name__ == "__main__":
    sys.exit(main())
