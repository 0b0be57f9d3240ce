"""The onboard agent's report: its counters, latencies, receive drops and misbehaviour screen
for the run summary."""

from __future__ import annotations

from typing import Any


def agent_report(self: Any) -> dict[str, Any]:
    """Counters of an :class:`agent.onboard.control.AgentRun` (``self``; not imported, it
    calls this) for the run summary."""
    return {
        "vehicle_id": self.vid,
        "topology": str(self.selection),
        "steps": self.steps,
        "last_step": self.last_step,
        "left_network": self.left,
        "phases_sent": self.phase_seq,
        "cmds_sent": self.cmd_seq,
        "step_errors": self.step_errors,
        "spacing_resets": self.resets,
        "supervisor": None if self.supervisor is None else self.supervisor.report.as_dict(),
        "proxy": self.px.report(),
        "plant_driven": self.driven.report(),
        "tracker_paths": dict(self.paths),
        "control_s": round(self.control_s, 4),
        "barrier_waits": self.loop.barrier_waits,
        "barrier_misses": self.loop.barrier_misses,
        "r_used_mean": round(self.r_sum / self.steps, 6) if self.steps else None,
        "peers_used_mean": round(self.peers_used_sum / self.steps, 3) if self.steps else None,
        "peer_last_step": dict(sorted(self.peer_last_step.items())),
        "aggregate_misses": self.agg.misses,
        "aggregate_incomplete": self.agg.incomplete,
        "foreign_aggregates": self.agg.foreign,
        "aggregator_losses": self.agg.losses,
        "router_losses": self.loop.router_losses,
        "reconnects": self.loop.reconnects,
        "outage_s": round(self.loop.outage_s, 3),
        "peer_phase_age_steps": dict(sorted(self.peer_age_steps.items())),
        "phase_latency_ms": self.latency_ns.quantiles_ms(),
        "aggregate_latency_ms": self.agg.latency.quantiles_ms(),
        "loop_latency_ms": self.loop.loop_ns.quantiles_ms(),
        **self.loop.cpu_report(self.steps),
        "phase_rx": self.phase_filter.summary(),
        "state_rx": self.state_filter.summary(),
        "misbehaviour": {
            **self.reports.report(),
            "excluded_peer_steps": self.excluded_peer_steps,
            "fault": self.cfg.fault if self.cfg.lies else "none",
        },
        "rx_drops_by_stream": {
            "phase": self.phase_filter.stream_drops(),
            "state": self.state_filter.stream_drops(),
            "proxy": self.px.filter.stream_drops(),
            "misbehaviour": self.reports.filter.stream_drops(),
        },
        "proxy_rx": self.px.filter.summary(),
        "controller": self.cfg.controller,
        "crest_grants": None if self.crests is None else self.crests.report(),
    }
