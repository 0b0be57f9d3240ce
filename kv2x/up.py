"""``kv2x up``: router, SPaT broadcaster, plant node and one agent process per vehicle, lockstep,
on loopback.

``kv2x up [--vehicles N] [--out DIR] [--latency-ms L] [--loss P] [--port P] [--barrier-ms B]
[--topology all|radius:R|knn:K|corridor|aggregate] [--clock lockstep|realtime] [--rate-hz F]
[--pace-hz F] [--max-steps K] [--secure] [--no-spat]``

``--clock realtime`` runs the plant on the wall clock (``kv2x plant --clock realtime``) and
caps the agents' barrier at half the step period and the aggregator's wait at a third of it,
so that a step's commands can make it within the period; misses are counted.

``--topology aggregate`` also starts the roadside aggregator (``python -m
infrastructure.aggregator``, role ``roadside``) before the agents and stops it with the others;
its counters go to ``summary["aggregator"]``.

Starts ``python -m infrastructure.router``, ``python -m infrastructure.spat_node`` (the SPaT
broadcaster, ``--clock sim``: the lockstep runtime stamps phases with the simulation time; the
plant waits for it (``--wait-spat``) so it hears the phases from step 0; not with
``--no-spat``), one ``python -m agent.node`` per vehicle and
``python -m simulator_bridge.plant_node`` as separate OS processes (``subprocess``, never a fork
of a process with an open zenoh session), waits for the plant to finish, stops every child
(SIGTERM, then SIGKILL after a timeout; also on Ctrl-C or a failing child) and writes
``DIR/summary.json``: the plant's metrics (as ``simulate.summarize``), ``processes`` (pid,
role, exit code), the per-agent message counters, the missed deadlines and ``spat``: the
broadcaster's report (``DIR/spat.json``; its ``audit`` holds the SPaT messages it published per
intersection, the all-red-flash ones and those with conflicting greens, which must be 0 --
``kv2x up`` exits 1 otherwise). The broadcaster publishes at 10 Hz of *wall* time, so the number
of SPaT messages per simulated second depends on how fast the lockstep runs.

Without ``--secure`` every link is plain TCP on loopback (logged as insecure; the router gets
``--insecure``). The children get every setting as a flag and no ``KV2X_*`` variable. With
``--secure`` it creates a PKI for the fleet in ``DIR/pki`` (:func:`infrastructure.pki.init_pki`,
replacing an earlier one there), starts the router with the generated mutual-TLS + ACL config
listening on ``tls/127.0.0.1:<port>`` and every client with its own identity's config
(``--zenoh-config DIR/pki/<name>.json5``: ``plant``, ``spat``, ``vehicle-<id>``); the summary's
``up.security`` says which.
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import signal
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from types import FrameType
from typing import IO, Any

from runtime.process import Subcommand

__all__ = [
    "SECURITY_INSECURE", "SECURITY_MTLS_ACL", "UpError", "UpResult", "free_port", "main",
    "register", "run_up", "spat_problem",
]

LOG = logging.getLogger("kv2x.up")
SECURITY_MTLS_ACL = "mTLS + ACL"
SECURITY_INSECURE = "insecure (plain TCP)"


class UpError(RuntimeError):
    """The run could not complete (a child failed, or a timeout)."""


@dataclass
class _Child:
    role: str
    name: str
    proc: subprocess.Popen[bytes]
    log: IO[bytes]


@dataclass
class UpResult:
    """What :func:`run_up` produced."""

    summary: dict[str, Any]
    pids: list[int] = field(default_factory=list)
    out_dir: Path = Path(".")


def free_port(host: str = "127.0.0.1") -> int:
    """A TCP port that was free a moment ago (bind to port 0)."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind((host, 0))
        return int(s.getsockname()[1])


def child_env(env: Mapping[str, str]) -> dict[str, str]:
    """The children's environment: ``env`` without ``KV2X_*`` (``kv2x up`` passes every
    setting as a flag; a stray ``KV2X_ZENOH_CONFIG`` or ``KV2X_CONFIG_FILE`` of the shell must
    not reach the processes)."""
    return {k: v for k, v in env.items() if not k.startswith("KV2X_")}


def _wait_listening(host: str, port: int, proc: subprocess.Popen[bytes], timeout_s: float) -> None:
    pause = threading.Event()  # never set: a timed wait between connection probes
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        if proc.poll() is not None:
            raise UpError(f"router exited with code {proc.returncode} before listening")
        try:
            with socket.create_connection((host, port), timeout=0.2):
                return
        except OSError:
            pause.wait(0.05)
    raise UpError(f"router not listening on {host}:{port} after {timeout_s} s")


def _stop_children(children: Sequence[_Child], timeout_s: float = 5.0) -> None:
    """SIGTERM every live child (router last), wait, then SIGKILL the stragglers."""
    order = [c for c in children if c.role != "router"] + [
        c for c in children if c.role == "router"
    ]
    for group in (order[:-1], order[-1:]) if order and order[-1].role == "router" else (order,):
        for c in group:
            if c.proc.poll() is None:
                c.proc.terminate()
        end = time.monotonic() + timeout_s
        for c in group:
            try:
                c.proc.wait(timeout=max(0.05, end - time.monotonic()))
            except subprocess.TimeoutExpired:
                c.proc.kill()
                c.proc.wait(timeout=timeout_s)
    for c in children:
        c.log.close()


def run_up(
    n_vehicles: int = 12,
    out_dir: str | Path = "kv2x-up",
    *,
    latency_ms: float = 0.0,
    loss: float = 0.0,
    seed: int = 0,
    network: str = "kv2x",
    port: int | None = None,
    deadline_ms: float = 500.0,
    timeout_s: float = 300.0,
    python: str = sys.executable,
    on_started: Callable[[str], None] | None = None,
    barrier_ms: float = 300.0,
    topology: str = "all",
    pace_hz: float = 0.0,
    max_steps: int | None = None,
    trajectories: bool = True,
    on_children: Callable[[dict[str, int]], None] | None = None,
    allow_agent_failures: bool = False,
    secure: bool = False,
    spat: bool = True,
    aggregator_deadline_ms: float = 200.0,
    clock: str = "lockstep",
    rate_hz: float = 0.0,
    restart_router: bool = True,
    allow_roadside_failure: bool = False,
) -> UpResult:
    """Run the whole system once; return the merged summary (also in ``out_dir/summary.json``).

    ``on_children(pids by name)`` is called once every process is spawned and
    ``on_started(endpoint)`` after it (tests inject traffic or kill an agent). Raises
    :class:`UpError` if a child fails (an agent only unless ``allow_agent_failures``) or the run
    exceeds ``timeout_s``; every child is stopped in any case. ``barrier_ms``, ``topology`` go to
    the agents (see ``kv2x agent``), ``pace_hz``, ``max_steps`` to the plant; with
    ``trajectories`` the plant writes ``out_dir/trajectories.npz``. ``secure``: mutual TLS and
    the fleet's ACL with a fresh PKI in ``out_dir/pki`` (see the module docstring). ``spat``:
    run the SPaT broadcaster (its report in ``out_dir/spat.json`` and ``summary["spat"]``).
    ``topology="aggregate"`` starts the roadside aggregator too (``aggregator_deadline_ms``:
    its per-step wait for the phases; keep it below ``barrier_ms``). With ``restart_router``
    a router that exits during the run is started again on the same endpoint (the clients
    reconnect, the plant pauses the lockstep meanwhile); ``summary["up"]["router_restarts"]``
    counts it. ``allow_roadside_failure``: an aggregator that exits does not fail the run (the
    aggregate agents run open loop without it).
    """
    aggregate = topology == "aggregate"
    if clock not in ("lockstep", "realtime"):
        raise UpError(f"clock {clock!r} is not lockstep or realtime")
    if clock == "realtime":
        period_ms = 1000.0 / (rate_hz or 10.0)
        barrier_ms = min(barrier_ms, 0.5 * period_ms)
        aggregator_deadline_ms = min(aggregator_deadline_ms, period_ms / 3.0)
    out = Path(out_dir)
    (out / "logs").mkdir(parents=True, exist_ok=True)
    (out / "agents").mkdir(parents=True, exist_ok=True)
    host = "127.0.0.1"
    port = free_port(host) if port is None else port
    endpoint = f"{'tls' if secure else 'tcp'}/{host}:{port}"
    security = SECURITY_MTLS_ACL if secure else SECURITY_INSECURE
    router_args: list[str] = ["--insecure"]  # plain TCP on loopback: explicit (and logged)
    plant_args: list[str] = []
    spat_args: list[str] = []
    aggregator_args: list[str] = []

    def agent_args(i: int) -> list[str]:
        return []

    if secure:
        pki_dir = (out / "pki").resolve()
        router_conf, client_conf = _make_pki(pki_dir, n_vehicles, network, endpoint,
                                             rsu_client=aggregate)
        router_args = ["--config", str(router_conf)]
        plant_args = ["--zenoh-config", str(client_conf("plant"))]
        spat_args = ["--zenoh-config", str(client_conf("spat"))]
        if aggregate:  # the aggregator runs as the roadside unit (rsu identity)
            aggregator_args = ["--zenoh-config", str(client_conf("rsu"))]

        def agent_args(i: int) -> list[str]:
            return ["--zenoh-config", str(client_conf(f"vehicle-{i}"))]

        LOG.info("kv2x up: security: %s (PKI in %s, router %s)", security, pki_dir, endpoint)
    else:
        LOG.info("kv2x up: security: %s; router %s (use --secure for mTLS + ACL)", security,
                 endpoint)
    children: list[_Child] = []
    t0 = time.perf_counter()

    def spawn(role: str, name: str, args: list[str]) -> _Child:
        log = open(out / "logs" / f"{name}.log", "wb")  # closed in _stop_children
        proc = subprocess.Popen(
            [python, "-m", *args], stdout=log, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
            env=child_env(os.environ),
        )
        child = _Child(role, name, proc, log)
        children.append(child)
        return child

    plant_summary = out / "plant.json"
    spat_report = out / "spat.json"
    spat_report.unlink(missing_ok=True)  # never report an earlier run's broadcaster
    router_cmd = ["infrastructure.router", "--listen", endpoint, *router_args,
                  "--log-level", "WARNING"]
    router_restarts = 0
    try:
        router = spawn("router", "router", router_cmd)
        _wait_listening(host, port, router.proc, 30.0)
        if spat:
            spawn(
                "spat",
                "spat",
                [
                    "infrastructure.spat_node",
                    "--connect",
                    endpoint,
                    "--network",
                    network,
                    "--clock",
                    "sim",
                    "--report",
                    str(spat_report),
                    *spat_args,
                ],
            )
        if aggregate:
            # before the agents: an aggregate-topology agent waits for the aggregator's token
            spawn(
                "roadside",
                "aggregator",
                [
                    "infrastructure.aggregator",
                    "--connect",
                    endpoint,
                    "--network",
                    network,
                    "--deadline-ms",
                    str(aggregator_deadline_ms),
                    "--report",
                    str(out / "aggregator.json"),
                    *aggregator_args,
                ],
            )
        for i in range(n_vehicles):
            spawn(
                "agent",
                f"agent-{i}",
                [
                    "agent.node",
                    "--vehicle",
                    str(i),
                    "--connect",
                    endpoint,
                    "--network",
                    network,
                    "--latency-ms",
                    str(latency_ms),
                    "--loss",
                    str(loss),
                    "--seed",
                    str(seed + i),
                    "--report",
                    str(out / "agents" / f"{i}.json"),
                    "--barrier-ms",
                    str(barrier_ms),
                    "--topology",
                    topology,
                    *agent_args(i),
                ],
            )
        plant = spawn(
            "plant",
            "plant",
            [
                "simulator_bridge.plant_node",
                "--connect",
                endpoint,
                "--network",
                network,
                "--vehicles",
                str(n_vehicles),
                "--deadline-ms",
                str(deadline_ms),
                "--summary",
                str(plant_summary),
                "--pace-hz",
                str(pace_hz),
                "--clock",
                clock,
                *(["--rate-hz", str(rate_hz)] if clock == "realtime" else []),
                *(["--max-steps", str(max_steps)] if max_steps is not None else []),
                *(["--trajectories", str(out / "trajectories.npz")] if trajectories else []),
                *(["--wait-spat"] if spat else []),
                *plant_args,
            ],
        )
        if on_children is not None:
            on_children({c.name: c.proc.pid for c in children})
        if on_started is not None:
            on_started(endpoint)
        end = time.monotonic() + timeout_s
        while True:
            try:
                plant.proc.wait(timeout=0.5)
                break
            except subprocess.TimeoutExpired:
                pass
            if restart_router and router.proc.poll() is not None:
                router_restarts += 1
                LOG.warning("kv2x up: router (pid %d) exited with code %s; starting it again on"
                            " %s", router.proc.pid, router.proc.returncode, endpoint)
                router = spawn("router", f"router-{router_restarts}", router_cmd)
                _wait_listening(host, port, router.proc, 30.0)
                continue
            failed = [
                c for c in children
                if c.proc.poll() not in (None, 0)
                and not (allow_agent_failures and c.role == "agent")
                and not (allow_roadside_failure and c.role == "roadside")
                and not (restart_router and c.role == "router" and c is not router)
            ]
            if failed:
                c = failed[0]
                raise UpError(
                    f"{c.name} (pid {c.proc.pid}) exited with code {c.proc.returncode}"
                    f"; see {out / 'logs' / (c.name + '.log')}"
                )
            if time.monotonic() > end:
                raise UpError(f"run did not finish within {timeout_s} s")
        if plant.proc.returncode != 0:
            raise UpError(
                f"plant exited with code {plant.proc.returncode}; see {out / 'logs' / 'plant.log'}"
            )
        # agents leave when their vehicle does, or when the plant's token disappears
        grace = time.monotonic() + 15.0
        for c in children:
            if c.role == "agent":
                try:
                    c.proc.wait(timeout=max(0.05, grace - time.monotonic()))
                except subprocess.TimeoutExpired:
                    pass
    finally:
        _stop_children(children)
    wall_s = time.perf_counter() - t0
    summary: dict[str, Any] = json.loads(plant_summary.read_text(encoding="utf-8"))
    agents: dict[str, Any] = {}
    totals: dict[str, int] = {}
    for i in range(n_vehicles):
        path = out / "agents" / f"{i}.json"
        rep = json.loads(path.read_text(encoding="utf-8")) if path.is_file() else None
        agents[str(i)] = rep
        if rep:
            for k, v in rep["phase_rx"].items():
                totals[k] = totals.get(k, 0) + int(v)
    summary["processes"] = [
        {"pid": c.proc.pid, "role": c.role, "name": c.name, "returncode": c.proc.returncode}
        for c in children
    ]
    summary["agents"] = agents
    summary["phase_rx_total"] = totals
    summary["missed_deadlines"] = summary["lockstep"]["missed_deadlines"]
    summary["missed_deadline_fraction"] = summary["lockstep"].get("missed_deadline_fraction")
    summary["topology"] = topology
    agg_path = out / "aggregator.json"
    if aggregate:
        summary["aggregator"] = (
            json.loads(agg_path.read_text(encoding="utf-8")) if agg_path.is_file() else None
        )
    reps = [r for r in agents.values() if r]
    summary["barrier_misses"] = sum(int(r.get("barrier_misses", 0)) for r in reps)
    r_used = [r["r_used_mean"] for r in reps if r.get("r_used_mean") is not None]
    summary["agent_r_used_mean"] = round(sum(r_used) / len(r_used), 6) if r_used else None
    summary["spat"] = (
        json.loads(spat_report.read_text(encoding="utf-8"))
        if spat and spat_report.is_file() else None
    )
    summary["up"] = {
        "vehicles": n_vehicles,
        "endpoint": endpoint,
        "security": security,
        "secure": secure,
        "latency_ms": latency_ms,
        "loss": loss,
        "barrier_ms": barrier_ms,
        "topology": topology,
        "clock": clock,
        "rate_hz": rate_hz,
        "router_restarts": router_restarts,
        "aggregator_deadline_ms": aggregator_deadline_ms if aggregate else None,
        "wall_s": round(wall_s, 3),
        "agent_reports": sum(r is not None for r in agents.values()),
        "spat": spat,
    }
    (out / "summary.json").write_text(json.dumps(summary, indent=1), encoding="utf-8")
    return UpResult(summary, [c.proc.pid for c in children], out)


def _make_pki(
    pki_dir: Path, n_vehicles: int, network: str, endpoint: str, rsu_client: bool = False
) -> tuple[Path, Callable[[str], Path]]:
    """A fresh PKI for the fleet in ``pki_dir``: the router's config (mTLS + ACL, listening on
    ``endpoint`` only) and the path of each identity's client config (connecting to it)."""
    from infrastructure.acl import client_config, dump_json5, router_config
    from infrastructure.pki import PkiError, init_pki

    try:
        fleet = init_pki(pki_dir, n_vehicles, network=network, force=True, zenoh_configs=False)
        router = pki_dir / "router.json5"
        router.write_text(
            dump_json5(router_config(fleet, pki_dir, listen=[endpoint]),
                       "kv2x up --secure: router (mTLS + ACL), loopback"),
            encoding="utf-8",
        )
        for ident in fleet.identities:
            if ident.name == "rsu" and not rsu_client:
                continue
            (pki_dir / f"{ident.name}.json5").write_text(
                dump_json5(client_config(fleet, ident.name, pki_dir, connect=[endpoint]),
                           f"kv2x up --secure: {ident.name} (mTLS)"),
                encoding="utf-8",
            )
    except (PkiError, OSError, ValueError) as exc:
        raise UpError(f"cannot create the PKI in {pki_dir}: {exc}") from exc
    return router, lambda name: pki_dir / f"{name}.json5"


def _add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--vehicles", type=int, default=12, help="vehicles = agent processes")
    p.add_argument("--out", default="kv2x-up", help="output directory (default kv2x-up)")
    p.add_argument("--latency-ms", type=float, default=0.0, help="injected phase latency [ms]")
    p.add_argument("--loss", type=float, default=0.0, help="injected phase loss probability")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--network", default="kv2x")
    p.add_argument("--port", type=int, default=None, help="router port (default: a free one)")
    p.add_argument("--deadline-ms", type=float, default=500.0)
    p.add_argument("--timeout-s", type=float, default=300.0)
    p.add_argument("--barrier-ms", type=float, default=300.0,
                   help="agents' lockstep barrier timeout [ms] (0: off)")
    p.add_argument("--topology", default="all",
                   help="mean-field peers: all, radius:R, knn:K, corridor or aggregate (roadside"
                   " aggregator, started too) (default all)")
    p.add_argument("--pace-hz", type=float, default=0.0,
                   help="plant steps no faster than this [Hz] (default 0: lockstep)")
    p.add_argument("--clock", choices=["lockstep", "realtime"], default="lockstep",
                   help="plant clock: lockstep (deterministic) or realtime (wall clock at"
                   " --rate-hz; late commands are missed deadlines) (default lockstep)")
    p.add_argument("--rate-hz", type=float, default=0.0,
                   help="--clock realtime: steps per second (default 0: 1/dt = 10)")
    p.add_argument("--aggregator-deadline-ms", type=float, default=200.0,
                   help="--topology aggregate: the aggregator's wait per step [ms]")
    p.add_argument("--max-steps", type=int, default=None)
    p.add_argument("--secure", action="store_true",
                   help="mutual TLS + the fleet's ACL with a fresh PKI in OUT/pki "
                   "(default: plain TCP on loopback)")
    p.add_argument("--no-spat", dest="spat", action="store_false",
                   help="do not run the SPaT broadcaster (default: run it, report in "
                   "OUT/spat.json and summary.json 'spat')")


def _raise_interrupt(signum: int, frame: FrameType | None) -> None:
    raise KeyboardInterrupt(f"signal {signum}")


def _run(args: argparse.Namespace) -> int:
    from agent.node import PeerSelection

    try:
        PeerSelection.parse(args.topology)
    except ValueError as exc:
        print(f"kv2x up: error: {exc}", file=sys.stderr)
        return 2
    bad = None
    if not 0.0 <= args.rate_hz <= 1000.0 or (args.rate_hz and args.clock != "realtime"):
        bad = f"--rate-hz {args.rate_hz}: need 0 <= value <= 1000, and only with --clock realtime"
    elif not 0.0 < args.aggregator_deadline_ms <= 60_000.0:
        bad = f"--aggregator-deadline-ms {args.aggregator_deadline_ms}: need 0 < value <= 60000"
    if bad is not None:
        print(f"kv2x up: error: {bad}", file=sys.stderr)
        return 2
    if args.vehicles < 1 or args.latency_ms < 0 or not 0.0 <= args.loss <= 1.0:
        print(
            "kv2x up: error: need --vehicles >= 1, --latency-ms >= 0, 0 <= --loss <= 1",
            file=sys.stderr,
        )
        return 2
    if not logging.getLogger().handlers:
        logging.basicConfig(level=logging.INFO, format="%(message)s", stream=sys.stderr)
    LOG.setLevel(logging.INFO)
    previous = None
    if threading.current_thread() is threading.main_thread():
        # SIGTERM stops the run like Ctrl-C: the finally of run_up stops every child
        previous = signal.signal(signal.SIGTERM, _raise_interrupt)
    try:
        res = run_up(
            args.vehicles,
            args.out,
            latency_ms=args.latency_ms,
            loss=args.loss,
            seed=args.seed,
            network=args.network,
            port=args.port,
            deadline_ms=args.deadline_ms,
            timeout_s=args.timeout_s,
            barrier_ms=args.barrier_ms,
            topology=args.topology,
            pace_hz=args.pace_hz,
            max_steps=args.max_steps,
            secure=args.secure,
            spat=args.spat,
            aggregator_deadline_ms=args.aggregator_deadline_ms,
            clock=args.clock,
            rate_hz=args.rate_hz,
        )
    except UpError as exc:
        print(f"kv2x up: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("kv2x up: interrupted; children stopped", file=sys.stderr)
        return 130
    finally:
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)
    s = res.summary
    print(
        f"kv2x up: {s['vehicles_finished']}/{s['vehicles_total']} vehicles finished, "
        f"collisions {s['collisions']}, conflicts {s['conflicts']}, missed deadlines "
        f"{s['missed_deadlines']}, security {s['up']['security']}, {s['up']['wall_s']} s; "
        f"summary in {res.out_dir}/summary.json"
    )
    if not args.spat:
        return 0
    problem = spat_problem(s["spat"])
    if problem is not None:
        print(f"kv2x up: SPaT: {problem}; see {res.out_dir}/logs/spat.log", file=sys.stderr)
        return 1
    audit = s["spat"]["audit"]
    print(
        f"kv2x up: SPaT: {audit['messages']} messages over "
        f"{len(audit['per_intersection'])} intersections ({audit['normal']} normal, "
        f"{audit['all_red_flash']} all-red flash), conflicting greens "
        f"{audit['conflicting_green_messages']}"
    )
    return 0


def spat_problem(report: dict[str, Any] | None) -> str | None:
    """Why the broadcaster's report of a run is not acceptable, or None if it is: missing,
    a published message that does not decode, or one with conflicting greens."""
    if report is None:
        return "the broadcaster wrote no report"
    audit = report["audit"]
    if audit["conflicting_green_messages"] != 0:
        return (
            f"conflicting_green_messages={audit['conflicting_green_messages']} (limit 0); "
            f"first: {audit['first_conflict']}"
        )
    if audit["undecodable"] != 0:
        return f"undecodable={audit['undecodable']} published messages (limit 0)"
    return None


COMMAND = Subcommand(
    "up", "Run router, SPaT broadcaster, plant and agents.",
    "run router, SPaT broadcaster, plant node and one agent process per vehicle",
    _add_arguments, _run,
)
build_parser, register, main = COMMAND.build_parser, COMMAND.register, COMMAND.main


if __name__ == "__main__":
    sys.exit(main())
