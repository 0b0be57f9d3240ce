"""``kv2x up``'s bound on the agent processes alive at once (``--max-agents``) and, with
``--agents on-admission``, the launcher's side of agents on demand: it reads the vehicle ids
the plant appends to ``OUT/agent-requests.txt``
(:mod:`simulator_bridge.plant_process.agent_lifecycle`) and starts their agents
(:class:`kv2x.up_processes.ChildProcesses`); an agent stops by itself when its vehicle has
left (its goodbye state).

Memory: an agent process is 54-66 MB resident (docs/experiments.md, ``bench/agent_memory.py``);
:data:`AGENT_RSS_MB` rounds it up. Before anything starts, the agents that may be alive at once
(``--vehicles`` with ``--agents all``, else ``--max-agents``) must fit in the host's available
memory less :data:`HOST_RESERVE_MB` (:func:`agents_problem`); during the run an agent is
started only while the host still has room for it (:func:`spawn_problem`).
"""

from __future__ import annotations

from pathlib import Path

from kv2x.up_config import UpConfig

__all__ = [
    "AGENT_RSS_MB", "HOST_RESERVE_MB", "RequestReader", "agents_problem", "available_memory_mb",
    "spawn_problem",
]

AGENT_RSS_MB = 70.0
"""Resident memory of one agent process [MB] (measured 54-66 MB, rounded up)."""
HOST_RESERVE_MB = 1024.0
"""Memory left to the router, the plant, the roadside processes and the host [MB]."""
MEMINFO = Path("/proc/meminfo")


def available_memory_mb(meminfo: Path = MEMINFO) -> float | None:
    """The host's ``MemAvailable`` [MB] (None where the kernel does not say)."""
    try:
        for line in meminfo.read_text(encoding="ascii").splitlines():
            if line.startswith("MemAvailable:"):
                return float(line.split()[1]) / 1024.0
    except (OSError, ValueError, IndexError):
        return None
    return None


def agents_problem(cfg: UpConfig, available_mb: float | None) -> str | None:
    """Why ``cfg``'s agents cannot run on a host with ``available_mb`` free (None: they
    can): ``--agents all`` starts ``--vehicles`` agents at once, which must not exceed
    ``--max-agents``; the agents alive at once at most must fit in the memory."""
    if cfg.agents == "all" and cfg.vehicles > cfg.max_agents:
        return (f"--agents all starts every one of --vehicles={cfg.vehicles} agents at once, "
                f"more than --max-agents={cfg.max_agents}; use --agents on-admission (an agent "
                "per vehicle from shortly before its admission until it has left) or raise "
                "--max-agents")
    n = cfg.vehicles if cfg.agents == "all" else min(cfg.max_agents, cfg.vehicles)
    need = n * AGENT_RSS_MB
    if available_mb is not None and need > available_mb - HOST_RESERVE_MB:
        fit = max(0, int((available_mb - HOST_RESERVE_MB) // AGENT_RSS_MB))
        flag = (f"--vehicles={cfg.vehicles}" if cfg.agents == "all" else
                f"--max-agents={cfg.max_agents} and --vehicles={cfg.vehicles}")
        return (f"{n} agent processes alive at once (limit {flag}) need about "
                f"{need:.0f} MB ({AGENT_RSS_MB:.0f} MB each), but the host has "
                f"{available_mb:.0f} MB available and keeps {HOST_RESERVE_MB:.0f} MB for the "
                f"other processes: at most {fit} agents fit")
    return None


def spawn_problem(alive: int, max_agents: int, vehicle: str,
                  available_mb: float | None) -> str | None:
    """Why the agent of ``vehicle`` cannot be started with ``alive`` agents running (None:
    it can): the bound ``--max-agents``, or a host without room for another agent."""
    if alive >= max_agents:
        return (f"the plant asked for the agent of vehicle {vehicle} with {alive} agents "
                f"alive, the limit --max-agents={max_agents}; raise --max-agents (the host's "
                "memory permitting)")
    if available_mb is not None and available_mb < AGENT_RSS_MB + HOST_RESERVE_MB / 4:
        return (f"the host has {available_mb:.0f} MB available, too little for the agent of "
                f"vehicle {vehicle} (about {AGENT_RSS_MB:.0f} MB) with {alive} alive; lower "
                "--max-agents or free memory")
    return None


class RequestReader:
    """The vehicle ids appended to ``path``, one a line, each read once (a line still being
    written is kept until its newline)."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self._pos = 0
        self._rest = b""

    def new(self) -> list[str]:
        """The ids appended since the last call, in order."""
        try:
            with open(self.path, "rb") as f:
                f.seek(self._pos)
                data = f.read()
        except FileNotFoundError:
            return []
        self._pos += len(data)
        lines = (self._rest + data).split(b"\n")
        self._rest = lines.pop()
        return [ln.decode("ascii").strip() for ln in lines if ln.strip()]
