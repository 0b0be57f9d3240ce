"""``kv2x up``'s ``summary.json``: the plant's summary merged with every child's report, for a
complete run and for one that stopped early (a signal, a failed child, a timeout).

A stopped run still gets a summary: ``"complete": false``, ``"stop_reason"`` (e.g.
``"SIGTERM"``), the processes that ran with their exit codes and whichever reports the children
wrote before they were stopped (the plant writes its summary when it is stopped, so the metrics
cover the steps run).
"""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from agent.runtime.process_config import AgentConfig, AggregatorConfig, RouterConfig
from kv2x.up_config import UpConfig

__all__ = ["EXIT_CODES", "build_summary", "read_json", "spat_problem"]

EXIT_CODES: Mapping[int, str] = {
    0: "the run completed (summary.json complete)",
    1: "a safety violation (collisions or conflicts), a failed run (the plant, router or SPaT "
       "broadcaster failed, an agent with --fail-on-agent-exit, a timeout) or a SPaT audit "
       "problem (summary.json with complete=false when the run did not complete)",
    2: "bad input: a flag, variable, file or endpoint (one line on stderr; nothing started)",
    130: "stopped by SIGINT (Ctrl-C): children stopped, summary.json with complete=false",
    143: "stopped by SIGTERM: children stopped, summary.json with complete=false",
}
"""``kv2x up``'s exit codes (also in the README)."""


def read_json(path: Path) -> Any:
    """The JSON document at ``path``, or None if it is missing or unreadable (a child stopped
    while writing it)."""
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None


def _drops_by_process(
    summary: Mapping[str, Any], agents: Mapping[str, Any]
) -> dict[str, Any]:
    """Every process's receive drops per stream and cause (only processes with drops): the
    plant's (``lockstep``), the agents', the SPaT broadcaster's and the aggregator's."""
    reports: dict[str, Any] = {"plant": (summary.get("lockstep") or {})}
    reports.update({f"agent-{vid}": rep for vid, rep in agents.items() if rep})
    for name in ("spat", "aggregator"):
        if isinstance(summary.get(name), dict):
            reports[name] = summary[name]
    out = {}
    for name, rep in reports.items():
        drops = {fam: d for fam, d in (rep.get("rx_drops_by_stream") or {}).items() if d}
        if drops:
            out[name] = drops
    return out


def _proxy_totals(reps: Sequence[Mapping[str, Any]]) -> dict[str, int]:
    """The agents' proxy counters summed (:meth:`agent.onboard.control.AgentRun.report`
    ``proxy``)."""
    out = {"vehicle_steps": 0, "holds": 0, "yields": 0, "too_late": 0, "ignored": 0,
           "disrupted_segments": 0}
    for r in reps:
        px = r.get("proxy") or {}
        out["vehicle_steps"] += int(px.get("vehicle_steps", 0))
        out["disrupted_segments"] += int(px.get("disrupted_segments", 0))
        out["ignored"] += sum(int(v) for v in (px.get("ignored") or {}).values())
        for k in ("holds", "yields", "too_late"):
            out[k] += int((px.get("yield") or {}).get(k, 0))
    return out


def build_summary(
    cfg: UpConfig,
    out: Path,
    *,
    processes: Sequence[Mapping[str, Any]],
    configs: Mapping[str, Any],
    endpoint: str,
    security: str,
    router_restarts: int,
    wall_s: float,
    stop_reason: str | None,
    agent_restarts: Mapping[str, int] | None = None,
) -> dict[str, Any]:
    """The run's summary from the reports in ``out`` (``plant.json``, ``agents/<i>.json``,
    ``spat.json``, ``aggregator.json``); ``stop_reason`` None: the run completed."""
    plant = read_json(out / "plant.json")
    summary: dict[str, Any] = plant if isinstance(plant, dict) else {}
    summary["complete"] = stop_reason is None and bool(summary)
    summary["stop_reason"] = stop_reason if stop_reason else (
        None if summary["complete"] else "the plant wrote no summary"
    )
    agents, totals = _agent_reports(cfg.vehicles, out)
    summary["processes"] = [dict(p) for p in processes]
    summary["agents"] = agents
    summary["phase_rx_total"] = totals
    lock = summary.get("lockstep") or {}
    summary["missed_deadlines"] = lock.get("missed_deadlines")
    summary["missed_deadline_fraction"] = lock.get("missed_deadline_fraction")
    topology = cfg.agent.topology  # type: ignore[attr-defined]
    summary["topology"] = topology
    if topology == "aggregate":
        summary["aggregator"] = read_json(out / "aggregator.json")
    reps = [r for r in agents.values() if r]
    summary["barrier_misses"] = sum(int(r.get("barrier_misses", 0)) for r in reps)
    r_used = [r["r_used_mean"] for r in reps if r.get("r_used_mean") is not None]
    summary["agent_r_used_mean"] = round(sum(r_used) / len(r_used), 6) if r_used else None
    if isinstance(summary.get("proxy"), dict):
        # the agents' side of the roadside proxies: vehicle-steps planned around one, holds
        summary["proxy"]["agents"] = _proxy_totals(reps)
    summary["spat"] = read_json(out / "spat.json") if cfg.spat else None
    # one router: its report; a mesh (--routers N): the report of each, by router name
    names = [n for n, c in configs.items() if isinstance(c, RouterConfig)]
    summary["router"] = (
        read_json(out / f"{names[0]}.json") if len(names) == 1
        else {n: read_json(out / f"{n}.json") for n in names}
    )
    summary["rx_drops_by_stream"] = _drops_by_process(summary, agents)
    summary["up"] = _up_block(
        cfg, configs, endpoint=endpoint, security=security, router_restarts=router_restarts,
        agent_restarts=agent_restarts, wall_s=wall_s,
        agent_reports=sum(r is not None for r in agents.values()),
    )
    return summary


def _agent_reports(vehicles: int, out: Path) -> tuple[dict[str, Any], dict[str, int]]:
    """Every agent's report by vehicle id (None where it wrote none) and their ``phase_rx``
    counters summed."""
    agents: dict[str, Any] = {}
    totals: dict[str, int] = {}
    for i in range(vehicles):
        rep = read_json(out / "agents" / f"{i}.json")
        agents[str(i)] = rep if isinstance(rep, dict) else None
        for k, v in (agents[str(i)] or {}).get("phase_rx", {}).items():
            totals[k] = totals.get(k, 0) + int(v)
    return agents, totals


def _up_block(
    cfg: UpConfig, configs: Mapping[str, Any], *, endpoint: str, security: str,
    router_restarts: int, agent_restarts: Mapping[str, int] | None, wall_s: float,
    agent_reports: int,
) -> dict[str, Any]:
    """``summary["up"]``: how ``kv2x up`` ran the system (routers, security, the agents' and
    the plant's settings, the restarts, the wall time)."""
    agent0 = configs.get("agent-0")
    agg_cfg = configs.get("aggregator")
    return {
        "vehicles": cfg.vehicles,
        "endpoint": endpoint,
        "routers": [
            {"name": name, "listen": list(c.listen), "connect": list(c.connect)}
            for name, c in configs.items() if isinstance(c, RouterConfig)
        ],
        "security": security,
        "secure": cfg.secure,
        "scenario": cfg.scenario,
        "latency_ms": cfg.agent.latency_ms,  # type: ignore[attr-defined]
        "loss": cfg.agent.loss,  # type: ignore[attr-defined]
        "barrier_ms": agent0.barrier_ms if isinstance(agent0, AgentConfig) else None,
        "topology": cfg.agent.topology,  # type: ignore[attr-defined]
        "clock": cfg.plant.clock,  # type: ignore[attr-defined]
        "rate_hz": cfg.plant.rate_hz,  # type: ignore[attr-defined]
        "router_restarts": router_restarts,
        "agent_restarts": dict(agent_restarts or {}),
        "aggregator_deadline_ms": (
            agg_cfg.deadline_ms if isinstance(agg_cfg, AggregatorConfig) else None
        ),
        "wall_s": round(wall_s, 3),
        "agent_reports": agent_reports,
        "spat": cfg.spat,
    }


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
