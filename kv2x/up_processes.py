"""The child processes of one ``kv2x up`` run: spawning them (:class:`ChildProcesses`), waiting
for a router to listen, watching the run (restarting a router or an agent where the settings
ask for it, failing on any other exit) and stopping them (SIGTERM, then SIGKILL); the run's
errors (:class:`UpError`, :class:`UpInterrupted`) and result (:class:`UpResult`)."""

from __future__ import annotations

import logging
import os
import socket
import subprocess
import threading
import time
from collections.abc import Mapping, Sequence
from dataclasses import KW_ONLY, dataclass, field
from pathlib import Path
from typing import IO, Any

from pydantic import BaseModel

from kv2x.up_agents import RequestReader, available_memory_mb, spawn_problem
from kv2x.up_children import AGENT_REQUESTS, ROLE, child_argv
from kv2x.up_config import UpConfig

__all__ = [
    "Child", "ChildProcesses", "UpError", "UpInterrupted", "UpResult", "child_env", "free_port",
    "stop_children", "wait_listening",
]

LOG = logging.getLogger("kv2x.up")

ROUTER_LISTEN_TIMEOUT_S = 30.0
"""How long a (re)started router gets to listen on its port [s]."""
AGENT_LEAVE_GRACE_S = 15.0
"""After the plant finished, how long the agents get to leave on their own [s]."""


@dataclass
class UpResult:
    """What :func:`kv2x.up.run_up` produced."""

    summary: dict[str, Any]
    pids: list[int] = field(default_factory=list)
    out_dir: Path = Path(".")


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


@dataclass
class Child:
    """One started child: its role, its name (its log is ``logs/<name>.log``), the process."""

    role: str
    name: str
    proc: subprocess.Popen[bytes]
    log: IO[bytes]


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


def wait_listening(host: str, port: int, proc: subprocess.Popen[bytes], timeout_s: float) -> None:
    """Return once ``host:port`` accepts a connection; UpError if ``proc`` (the router) exits
    first or ``timeout_s`` passes."""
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


def stop_children(
    children: Sequence[Child], timeout_s: float = 5.0, *, together: bool = False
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


@dataclass
class ChildProcesses:
    """The children of one run, every one started kept in start order (restarted ones
    appended), the latest per router and per vehicle, and the restart counters.

    ``configs``: each child's config model by name, in start order; ``mesh``: router name ->
    port on ``host``. ``allow_agent_failures`` / ``allow_roadside_failure``: an agent's / the
    aggregator's exit does not fail the run.
    """

    cfg: UpConfig
    configs: Mapping[str, BaseModel]
    mesh: Mapping[str, int]
    out: Path
    _: KW_ONLY
    python: str
    host: str
    allow_agent_failures: bool
    allow_roadside_failure: bool
    children: list[Child] = field(default_factory=list, init=False)
    routers: dict[str, Child] = field(default_factory=dict, init=False)
    """The latest process per router."""
    agents: dict[str, Child] = field(default_factory=dict, init=False)
    """The latest process per vehicle."""
    router_restarts: int = field(default=0, init=False)
    agent_restarts: dict[str, int] = field(default_factory=dict, init=False)
    _restarts_of: dict[str, int] = field(default_factory=dict, init=False)
    requests: RequestReader | None = field(default=None, init=False)
    """``--agents on-admission``: the plant's requests for agents."""
    live: set[str] = field(default_factory=set, init=False)
    """The vehicles (child names) whose latest agent process has not exited yet."""
    agents_alive_max: int = field(default=0, init=False)

    def __post_init__(self) -> None:
        self._restarts_of = dict.fromkeys(self.mesh, 0)
        self.agent_restarts = {n: 0 for n in self.configs if n.startswith("agent-")}
        if self.cfg.agents == "on-admission":
            self.requests = RequestReader(self.out / AGENT_REQUESTS)
            (self.out / AGENT_REQUESTS).unlink(missing_ok=True)  # never an earlier run's

    def spawn(self, name: str, child: BaseModel) -> Child:
        """Start ``python -m <child's module> <flags>`` with its output in ``logs/<name>.log``."""
        log = open(self.out / "logs" / f"{name}.log", "wb")  # closed in stop_children
        proc = subprocess.Popen(
            [self.python, "-m", *child_argv(child)], stdout=log, stderr=subprocess.STDOUT,
            stdin=subprocess.DEVNULL, env=child_env(os.environ),
        )
        c = Child(ROLE[type(child)], name, proc, log)
        self.children.append(c)
        return c

    def start(self) -> Child:
        """Start the routers (each listening before the next child starts), then every other
        child in order: the SPaT broadcaster and the aggregator before the agents (an
        aggregate-topology agent waits for the aggregator's token), the plant last; return the
        plant."""
        self.routers = {name: self.spawn(name, self.configs[name]) for name in self.mesh}
        for name, rport in self.mesh.items():
            wait_listening(self.host, rport, self.routers[name].proc, ROUTER_LISTEN_TIMEOUT_S)
        plant: Child | None = None
        for name, child in self.configs.items():
            if name in self.mesh or (self.requests is not None and name.startswith("agent-")):
                continue  # on-admission: the agents when the plant asks for them
            plant = self.spawn(name, child)
        assert plant is not None and plant.role == "plant"
        self.agents = {c.name: c for c in self.children if c.role == "agent"}
        self.live = set(self.agents)
        self.agents_alive_max = len(self.live)
        return plant

    def serve_requests(self) -> None:
        """``--agents on-admission``: start the agent of every vehicle the plant asked for
        since the last call (each once); UpError when ``--max-agents`` are alive or the host
        has no room for another (:func:`kv2x.up_agents.spawn_problem`)."""
        assert self.requests is not None
        self._reap()
        for vid in self.requests.new():
            name = f"agent-{vid}"
            if name in self.agents:
                continue
            if name not in self.configs:
                raise UpError(f"the plant asked for the agent of vehicle {vid!r}, which this "
                              "run does not have")
            problem = spawn_problem(len(self.live), self.cfg.max_agents, vid,
                                    available_memory_mb())
            if problem is not None:
                raise UpError(problem)
            self.agents[name] = self.spawn(name, self.configs[name])
            self.live.add(name)
            self.agents_alive_max = max(self.agents_alive_max, len(self.live))

    def _reap(self) -> None:
        """Forget the agents that exited (their log closed: a run of many vehicles must not
        keep a file open per vehicle)."""
        for name in [n for n in self.live if self.agents[n].proc.poll() is not None]:
            self.live.discard(name)
            self.agents[name].log.close()

    def lifecycle_report(self) -> dict[str, Any]:
        """``summary["up"]["agent_lifecycle"]``: how the agents were started and bounded."""
        return {"mode": self.cfg.agents, "max_agents": self.cfg.max_agents,
                "started": sum(c.role == "agent" for c in self.children),
                "vehicles_with_agent": len(self.agents), "alive_max": self.agents_alive_max}

    def pids(self) -> dict[str, int]:
        """Every started child's pid by name."""
        return {c.name: c.proc.pid for c in self.children}

    def watch(self, plant: Child, timeout_s: float) -> None:
        """Wait for the plant to exit, restarting routers and agents as the settings ask;
        UpError on a failing child, a failing plant or after ``timeout_s``."""
        cfg = self.cfg
        end = time.monotonic() + timeout_s
        period = 0.5 if self.requests is None else 0.05  # on-admission: answer the plant fast
        while True:
            if self.requests is not None:
                self.serve_requests()
            try:
                plant.proc.wait(timeout=period)
                break
            except subprocess.TimeoutExpired:
                pass
            if cfg.restart_router and self._restart_gone_routers():
                continue
            failed = self._failed()
            if failed:
                c = failed[0]
                raise UpError(
                    f"{c.name} (pid {c.proc.pid}) exited with code {c.proc.returncode}"
                    f"; see {self.out / 'logs' / (c.name + '.log')}"
                )
            if cfg.restart_agents and not cfg.fail_on_agent_exit:
                self._restart_failed_agents()
            if time.monotonic() > end:
                raise UpError(f"run did not finish within {timeout_s} s")
        if plant.proc.returncode != 0:
            raise UpError(
                f"plant exited with code {plant.proc.returncode}; see "
                f"{self.out / 'logs' / 'plant.log'}"
            )

    def _restart_gone_routers(self) -> bool:
        """Start every router that exited again on its port; whether there was one."""
        gone = [n for n, r in self.routers.items() if r.proc.poll() is not None]
        for name in gone:
            self.router_restarts += 1
            self._restarts_of[name] += 1
            old = self.routers[name]
            LOG.warning("kv2x up: %s (pid %d) exited with code %s; starting it again on"
                        " port %d", name, old.proc.pid, old.proc.returncode, self.mesh[name])
            # the first router's restarts keep their old names (router-1, router-2, ...)
            again = (f"router-{self._restarts_of[name]}" if name == "router"
                     else f"{name}-r{self._restarts_of[name]}")
            self.routers[name] = self.spawn(again, self.configs[name])
            wait_listening(self.host, self.mesh[name], self.routers[name].proc,
                           ROUTER_LISTEN_TIMEOUT_S)
        return bool(gone)

    def _failed(self) -> list[Child]:
        """The children whose exit with an error fails the run."""
        cfg = self.cfg
        return [
            c for c in self.children
            if c.proc.poll() not in (None, 0)
            and not (c.role == "agent" and (self.allow_agent_failures
                                            or not cfg.fail_on_agent_exit))
            and not (self.allow_roadside_failure and c.role == "roadside")
            and not (cfg.restart_router and c.role == "router"
                     and all(c is not r for r in self.routers.values()))
            # a meshed router may go: the clients fail over to the others
            and not (cfg.routers > 1 and c.role == "router")
        ]

    def _restart_failed_agents(self) -> None:
        """Start every agent that exited with an error again, at most ``max_agent_restarts``
        times per vehicle."""
        for name, c in list(self.agents.items()):
            if (c.proc.poll() in (None, 0)
                    or self.agent_restarts[name] >= self.cfg.max_agent_restarts):
                continue
            self.agent_restarts[name] += 1
            LOG.warning("kv2x up: %s (pid %d) exited with code %s; starting it again"
                        " (restart %d)", c.name, c.proc.pid, c.proc.returncode,
                        self.agent_restarts[name])
            self.agents[name] = self.spawn(f"{name}-r{self.agent_restarts[name]}",
                                           self.configs[name])
            self.live.add(name)

    def wait_agents_leave(self, grace_s: float = AGENT_LEAVE_GRACE_S) -> None:
        """Give the agents up to ``grace_s`` in all to exit: they leave when their vehicle
        does, or when the plant's token disappears."""
        grace = time.monotonic() + grace_s
        for c in self.children:
            if c.role == "agent":
                try:
                    c.proc.wait(timeout=max(0.05, grace - time.monotonic()))
                except subprocess.TimeoutExpired:
                    pass

    def processes(self) -> list[dict[str, Any]]:
        """Every started child's pid, role, name and exit code, for the summary."""
        return [
            {"pid": c.proc.pid, "role": c.role, "name": c.name, "returncode": c.proc.returncode}
            for c in self.children
        ]
