"""``kv2x up``: router, SPaT broadcaster, plant node and one agent process per vehicle, lockstep,
on loopback.

The settings are one :class:`~kv2x.up_config.UpConfig` (``kv2x up --help``): its own fields
and every child's fields that ``kv2x up`` does not wire, derived from the child's config model
(flags under the child's own names, or prefixed ``--spat-`` / ``--aggregator-``). Each child's
command line is generated from its model (:func:`child_configs`, :func:`child_argv`), so a new
field of a process model reaches ``kv2x up`` and the process without code of its own.
``--scenario`` reaches every child; the plant caps it to ``--vehicles`` and ``--drain-s`` and
serves it with its hash, which the others check before their first step.

``--clock realtime`` runs the plant on the wall clock (``kv2x plant --clock realtime``) and
caps the agents' barrier at half the step period and the aggregator's wait at a third of it,
so that a step's commands can make it within the period; misses are counted.

``--topology aggregate`` also starts the roadside aggregator (``python -m
infrastructure.roadside.aggregator``, role ``roadside``) before the agents and stops it with the
others;
its counters go to ``summary["aggregator"]``.

Starts ``python -m infrastructure.roadside.router``, ``python -m infrastructure.spat.node`` (the
SPaT
broadcaster, ``--clock sim``: the lockstep runtime stamps phases with the simulation time; the
plant waits for it (``--wait-spat``) so it hears the phases from step 0; not with
``--no-spat``), one ``python -m agent.onboard.node`` per vehicle and
``python -m simulator_bridge.plant_process.node`` as separate OS processes (``subprocess``, never a
fork
of a process with an open zenoh session), waits for the plant to finish, stops every child
(SIGTERM, then SIGKILL after a timeout; also on Ctrl-C or a failing child) and writes
``DIR/summary.json``: the plant's metrics (as ``simulate.summarize``), ``processes`` (pid,
role, exit code), the per-agent message counters, the missed deadlines and ``spat``: the
broadcaster's report (``DIR/spat.json``; its ``audit`` holds the SPaT messages it published per
intersection, the all-red-flash ones and those with conflicting greens, which must be 0 --
``kv2x up`` exits 1 otherwise). The broadcaster publishes at 10 Hz of *wall* time, so the number
of SPaT messages per simulated second depends on how fast the lockstep runs.

Without ``--secure`` every link is plain TCP on loopback (one WARNING on start says that plain
TCP without mTLS is for development only; the router gets ``--insecure``). The children get
every setting as a flag and no ``KV2X_*`` variable. With
``--secure`` it creates a PKI for the fleet in ``DIR/pki``
(:func:`infrastructure.security.pki.init_pki`,
replacing an earlier one there), starts the router with the generated mutual-TLS + ACL config
listening on ``tls/127.0.0.1:<port>`` and every client with its own identity's config
(``--zenoh-config DIR/pki/<name>.json5``: ``plant``, ``spat``, ``vehicle-<id>``); the summary's
``up.security`` says which.
"""

from __future__ import annotations

import argparse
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

from pydantic import BaseModel

from agent.runtime.process import Subcommand, write_json_atomic
from agent.runtime.process_config import (
    ConfigError,
    SettingError,
)
from kv2x.cli_common import out_dir_problem
from kv2x.up_children import (
    ROLE,
    PkiSetupError,
    child_argv,
    child_configs,
    make_pki,
    router_names,
)
from kv2x.up_config import UpConfig, add_up_arguments, up_config
from kv2x.up_summary import build_summary, spat_problem

__all__ = [
    "DEV_ONLY_NOTICE", "SECURITY_INSECURE", "SECURITY_MTLS_ACL", "UpConfig", "UpError",
    "UpResult", "check_up", "child_argv", "child_configs", "free_port", "main", "register",
    "run_up", "spat_problem",
]

LOG = logging.getLogger("kv2x.up")
SECURITY_MTLS_ACL = "mTLS + ACL"
SECURITY_INSECURE = "insecure (plain TCP)"
DEV_ONLY_NOTICE = "plain TCP without mTLS is for development only"
"""Logged once (WARNING) when ``kv2x up`` starts without ``--secure``."""


class UpError(RuntimeError):
    """The run could not complete (a child failed, or a timeout). ``result``: the partial
    summary written (None if the run stopped before its children started)."""

    result: UpResult | None = None


class UpInterrupted(UpError):
    """The run was stopped by a signal (``signum``); the children were stopped and a summary
    with ``"complete": false`` written."""

    def __init__(self, reason: str, signum: int) -> None:
        super().__init__(f"stopped by {reason}")
        self.signum = signum


class _Signalled(KeyboardInterrupt):
    """SIGINT/SIGTERM while ``kv2x up`` runs (raised once by its handler)."""

    def __init__(self, signum: int) -> None:
        super().__init__(f"signal {signum}")
        self.signum = signum


STOP_GRACE_S = 0.9
"""After a signal, how long the children get to stop and write their reports before SIGKILL
[s] (``kv2x up`` exits within 2 s of SIGTERM/SIGINT)."""


def _signal_name(exc: BaseException) -> str:
    signum = getattr(exc, "signum", signal.SIGINT)
    return signal.Signals(signum).name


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


def _stop_children(
    children: Sequence[_Child], timeout_s: float = 5.0, *, together: bool = False
) -> None:
    """SIGTERM every live child (router last, unless ``together``: all at once, as after a
    signal, when ``kv2x up`` must exit fast), wait up to ``timeout_s`` (half of it for the
    router), then SIGKILL the stragglers."""
    order = [c for c in children if c.role != "router"] + [
        c for c in children if c.role == "router"
    ]
    split = not together and order and order[-1].role == "router"
    groups = (order[:-1], order[-1:]) if split else (order,)
    for i, group in enumerate(groups):
        for c in group:
            if c.proc.poll() is None:
                c.proc.terminate()
        # the router (last group) only has to close its sockets
        end = time.monotonic() + (timeout_s if i == 0 else timeout_s / 2)
        for c in group:
            try:
                c.proc.wait(timeout=max(0.01, end - time.monotonic()))
            except subprocess.TimeoutExpired:
                pass
        stragglers = [c for c in group if c.proc.poll() is None]
        for c in stragglers:
            c.proc.kill()
        for c in stragglers:
            c.proc.wait(timeout=timeout_s)
    for c in children:
        c.log.close()


def run_up(
    config: UpConfig | int = 12,
    out_dir: str | Path | None = None,
    *,
    python: str = sys.executable,
    on_started: Callable[[str], None] | None = None,
    on_children: Callable[[dict[str, int]], None] | None = None,
    allow_agent_failures: bool = False,
    allow_roadside_failure: bool = False,
    **settings: Any,
) -> UpResult:
    """Run the whole system once; return the merged summary (also in ``out/summary.json``).

    ``config``: the :class:`~kv2x.up_config.UpConfig`, or the number of vehicles with the
    other settings as keywords (``out_dir`` and the flat names of
    :meth:`~kv2x.up_config.UpConfig.from_flat`: ``latency_ms``, ``barrier_ms``, ``topology``,
    ``deadline_ms``, ``max_steps``, ``aggregator_deadline_ms``, ``scenario``, ...).

    ``on_children(pids by name)`` is called once every process is spawned and
    ``on_started(endpoint)`` after it (tests inject traffic or kill an agent). Raises
    :class:`UpError` if a child fails (an agent only with ``fail_on_agent_exit`` and not
    ``allow_agent_failures``) or the run exceeds ``timeout_s``; every child is stopped in any
    case, and ``summary.json`` is written (``"complete": false`` on a failure). With
    ``restart_agents`` an agent that exits with an error is started again (at most
    ``max_agent_restarts`` times per vehicle; ``summary["up"]["agent_restarts"]``) and its
    vehicle rejoins the lockstep unless the plant towed it meanwhile. With ``restart_router``
    a router that exits during the run is started again on the same endpoint (the clients
    reconnect, the plant pauses the lockstep meanwhile; ``summary["up"]["router_restarts"]``).
    ``allow_roadside_failure``: an aggregator that exits does not fail the run (the aggregate
    agents run open loop without it).
    """
    if isinstance(config, UpConfig):
        if out_dir is not None or settings:
            raise TypeError("run_up(UpConfig) takes no out_dir or settings keywords")
        cfg = config
    else:
        flat = {"vehicles": config, **settings}
        if out_dir is not None:
            flat["out"] = out_dir
        try:
            cfg = UpConfig.from_flat(**flat)
        except ValueError as exc:  # ValidationError included
            raise UpError(f"bad settings: {exc}") from None
    out = Path(cfg.out)
    (out / "logs").mkdir(parents=True, exist_ok=True)
    (out / "agents").mkdir(parents=True, exist_ok=True)
    host = "127.0.0.1"
    if cfg.port is None:
        ports = [free_port(host) for _ in range(cfg.routers)]
    else:
        ports = [cfg.port + k for k in range(cfg.routers)]
    endpoints = [f"{'tls' if cfg.secure else 'tcp'}/{host}:{p}" for p in ports]
    endpoint = endpoints[0]
    mesh = dict(zip(router_names(cfg.routers), ports, strict=True))  # router name -> port
    security = SECURITY_MTLS_ACL if cfg.secure else SECURITY_INSECURE
    aggregate = cfg.agent.topology == "aggregate"  # type: ignore[attr-defined]

    def identity(name: str) -> Path | None:
        return None

    if cfg.secure:
        pki_dir = (out / "pki").resolve()
        try:
            conf_of = make_pki(pki_dir, cfg.vehicles, cfg.network, endpoints,
                               rsu_client=aggregate)
        except PkiSetupError as exc:
            raise UpError(str(exc)) from exc

        def identity(name: str) -> Path | None:
            return conf_of(name)

        LOG.info("kv2x up: security: %s (PKI in %s, router %s)", security, pki_dir, endpoint)
    else:
        LOG.warning("kv2x up: security: %s; router %s: %s (use --secure for mTLS + ACL)",
                    security, endpoint, DEV_ONLY_NOTICE)
    configs = child_configs(cfg, endpoints, out, identity)
    children: list[_Child] = []
    t0 = time.perf_counter()

    def spawn(name: str, child: BaseModel) -> _Child:
        log = open(out / "logs" / f"{name}.log", "wb")  # closed in _stop_children
        proc = subprocess.Popen(
            [python, "-m", *child_argv(child)], stdout=log, stderr=subprocess.STDOUT,
            stdin=subprocess.DEVNULL, env=child_env(os.environ),
        )
        c = _Child(ROLE[type(child)], name, proc, log)
        children.append(c)
        return c

    # never report an earlier run's children
    for stale in (out / "plant.json", out / "spat.json", out / "aggregator.json",
                  *(out / f"{name}.json" for name in mesh),
                  out / "summary.json", *(out / "agents").glob("*.json")):
        stale.unlink(missing_ok=True)
    router_restarts = 0
    restarts_of: dict[str, int] = dict.fromkeys(mesh, 0)
    agent_restarts = {n: 0 for n in configs if n.startswith("agent-")}
    stop_reason: str | None = None
    failure: UpError | None = None
    try:
        routers = {name: spawn(name, configs[name]) for name in mesh}  # latest per router
        for name, rport in mesh.items():
            _wait_listening(host, rport, routers[name].proc, 30.0)
        # the SPaT broadcaster and the aggregator before the agents (an aggregate-topology
        # agent waits for the aggregator's token), the plant last
        plant: _Child | None = None
        for name, child in configs.items():
            if name not in mesh:
                plant = spawn(name, child)
        assert plant is not None and plant.role == "plant"
        agents_now = {c.name: c for c in children if c.role == "agent"}  # latest per vehicle
        if on_children is not None:
            on_children({c.name: c.proc.pid for c in children})
        if on_started is not None:
            on_started(endpoint)
        end = time.monotonic() + cfg.timeout_s
        while True:
            try:
                plant.proc.wait(timeout=0.5)
                break
            except subprocess.TimeoutExpired:
                pass
            gone = [n for n, r in routers.items() if r.proc.poll() is not None]
            if cfg.restart_router and gone:
                for name in gone:
                    router_restarts += 1
                    restarts_of[name] += 1
                    old = routers[name]
                    LOG.warning("kv2x up: %s (pid %d) exited with code %s; starting it again on"
                                " port %d", name, old.proc.pid, old.proc.returncode, mesh[name])
                    # the first router's restarts keep their old names (router-1, router-2, ...)
                    again = (f"router-{restarts_of[name]}" if name == "router"
                             else f"{name}-r{restarts_of[name]}")
                    routers[name] = spawn(again, configs[name])
                    _wait_listening(host, mesh[name], routers[name].proc, 30.0)
                continue
            failed = [
                c for c in children
                if c.proc.poll() not in (None, 0)
                and not (c.role == "agent" and (allow_agent_failures
                                                or not cfg.fail_on_agent_exit))
                and not (allow_roadside_failure and c.role == "roadside")
                and not (cfg.restart_router and c.role == "router"
                         and all(c is not r for r in routers.values()))
                # a meshed router may go: the clients fail over to the others
                and not (cfg.routers > 1 and c.role == "router")
            ]
            if failed:
                c = failed[0]
                raise UpError(
                    f"{c.name} (pid {c.proc.pid}) exited with code {c.proc.returncode}"
                    f"; see {out / 'logs' / (c.name + '.log')}"
                )
            if cfg.restart_agents and not cfg.fail_on_agent_exit:
                for name, c in list(agents_now.items()):
                    if c.proc.poll() in (None, 0) or agent_restarts[name] >= cfg.max_agent_restarts:
                        continue
                    agent_restarts[name] += 1
                    LOG.warning("kv2x up: %s (pid %d) exited with code %s; starting it again"
                                " (restart %d)", c.name, c.proc.pid, c.proc.returncode,
                                agent_restarts[name])
                    agents_now[name] = spawn(f"{name}-r{agent_restarts[name]}", configs[name])
            if time.monotonic() > end:
                raise UpError(f"run did not finish within {cfg.timeout_s} s")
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
    except KeyboardInterrupt as exc:
        stop_reason = _signal_name(exc)
        LOG.warning("kv2x up: %s: stopping every child", stop_reason)
        failure = UpInterrupted(stop_reason, getattr(exc, "signum", signal.SIGINT))
    except UpError as exc:
        stop_reason = str(exc)
        failure = exc
    finally:
        # after a signal the children get STOP_GRACE_S to write their reports, then SIGKILL
        _stop_children(children, STOP_GRACE_S if stop_reason else 5.0,
                       together=failure is not None and isinstance(failure, UpInterrupted))
    summary = build_summary(
        cfg, out, processes=[
            {"pid": c.proc.pid, "role": c.role, "name": c.name, "returncode": c.proc.returncode}
            for c in children
        ],
        configs=configs, endpoint=endpoint, security=security, router_restarts=router_restarts,
        wall_s=time.perf_counter() - t0, stop_reason=stop_reason,
        agent_restarts={n: k for n, k in agent_restarts.items() if k},
    )
    write_json_atomic(out / "summary.json", summary)
    result = UpResult(summary, [c.proc.pid for c in children], out)
    if failure is not None:
        failure.result = result
        raise failure
    return result


def _add_arguments(p: argparse.ArgumentParser) -> None:
    add_up_arguments(p)  # UpConfig's fields and the children's settings


def check_up(cfg: UpConfig) -> None:
    """The checks the children make on their settings (scenario, rate, topology), made on
    ``cfg`` before any child starts; ConfigError naming the ``kv2x up`` flag."""
    from agent.onboard.node import check_topology
    from agent.runtime.design_check import scenario_loads
    from simulator_bridge.plant_process.node import check_misbehaviour, check_rate

    out = Path(cfg.out)
    configs = child_configs(cfg, "tcp/127.0.0.1:1", out)
    checks: list[tuple[Callable[[Any], None], BaseModel]] = [
        (scenario_loads, configs["plant"]), (check_rate, configs["plant"]),
        (check_misbehaviour, configs["plant"]),
        (check_topology, configs["agent-0"]),
    ]
    for check, child in checks:
        try:
            check(child)
        except SettingError as exc:
            value = getattr(child, exc.setting, None)
            flag = f"--{exc.setting.replace('_', '-')}"
            raise ConfigError(exc.setting, f"flag {flag}={value!r}", str(exc)) from None
    problem = out_dir_problem(out / "logs")  # writable before anything starts
    if problem is not None:
        raise ConfigError("out", f"flag --out={str(out)!r}", problem)


def _interrupt_once() -> Callable[[int, FrameType | None], None]:
    """A SIGINT/SIGTERM handler raising :class:`_Signalled` at the first signal only (a second
    one must not break the stopping of the children)."""
    seen: list[int] = []

    def handler(signum: int, frame: FrameType | None) -> None:
        if not seen:
            seen.append(signum)
            raise _Signalled(signum)

    return handler


def _outcome(res: UpResult, *, spat: bool) -> int:
    """Print the run's one-line result (and the SPaT audit's); the exit code it calls for."""
    s = res.summary
    print(
        f"kv2x up: {s['vehicles_finished']}/{s['vehicles_total']} vehicles finished, "
        f"collisions {s['collisions']}, conflicts {s['conflicts']}, missed deadlines "
        f"{s['missed_deadlines']}, security {s['up']['security']}, {s['up']['wall_s']} s; "
        f"summary in {res.out_dir}/summary.json"
    )
    if s["collisions"] or s["conflicts"]:
        print(f"kv2x up: safety violation: collisions {s['collisions']}, conflicts "
              f"{s['conflicts']} (limit 0)", file=sys.stderr)
        return 1
    if not spat:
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


def _run(args: argparse.Namespace) -> int:
    try:
        cfg = up_config(args, os.environ)
        check_up(cfg)
    except ConfigError as exc:
        print(f"kv2x up: error: {exc}", file=sys.stderr)
        return 2
    if not logging.getLogger().handlers:
        logging.basicConfig(level=logging.INFO, format="%(message)s", stream=sys.stderr)
    LOG.setLevel(logging.INFO)
    previous: dict[int, Any] = {}
    if threading.current_thread() is threading.main_thread():
        # SIGTERM and SIGINT stop the run: run_up stops every child and writes the summary
        handler = _interrupt_once()
        for signum in (signal.SIGINT, signal.SIGTERM):
            previous[signum] = signal.signal(signum, handler)
    try:
        res = run_up(cfg)
    except UpInterrupted as exc:
        print(f"kv2x up: {exc}; children stopped; partial summary in {cfg.out}/summary.json",
              file=sys.stderr)
        return 128 + exc.signum
    except UpError as exc:
        where = f"; partial summary in {cfg.out}/summary.json" if exc.result else ""
        print(f"kv2x up: {exc}{where}", file=sys.stderr)
        return 1
    finally:
        for sig, old in previous.items():
            signal.signal(sig, old)
    return _outcome(res, spat=cfg.spat)


COMMAND = Subcommand(
    "up", "Run router, SPaT broadcaster, plant and agents.",
    "run router, SPaT broadcaster, plant node and one agent process per vehicle",
    _add_arguments, _run,
)
build_parser, register, main = COMMAND.entry_points(__name__)
