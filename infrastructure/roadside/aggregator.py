"""Roadside aggregator: per-intersection order-parameter sums, ``kv2x aggregate``.

``kv2x aggregate --connect tcp/HOST:PORT --network NAME [--id rsu] [--deadline-ms D]
[--report FILE.json] [--zenoh-config FILE.json5]``

``--zenoh-config`` starts from a client config file, e.g. one for the ``rsu`` identity of
``kv2x pki init`` (mutual TLS; ``kv2x up --secure --topology aggregate`` writes it).

The roadside node of the aggregation topology (``kv2x agent --topology aggregate``). It
subscribes to every vehicle's phase (``kv2x/<net>/phase/**``) and to the plant's states
(``kv2x/<net>/state/*``, for ``StateMsg.active_ids``: the vehicles of step ``k`` whose agents are
alive), and per plant step ``k``

1. waits until it holds the phase of step ``k`` of every active vehicle, or ``--deadline-ms``
   after it first saw a state of step ``k`` (then the step is published with ``complete=False``
   and counted as a deadline miss),
2. sums ``cos theta``, ``sin theta`` and the count per intersection the vehicles approach
   (:func:`agent.coordination.communication.phase_sums`, in the plant's vehicle order; vehicles on
   an exit segment
   form the ``exit`` group),
3. publishes one :class:`~wire.AggregateMsg` per intersection and ``exit`` on
   ``kv2x/<net>/aggregate/<I>`` (``step = k``, stamp ``t_k``), also for an intersection with no
   vehicle, so an agent knows the step is complete when it holds every intersection's message.

A vehicle the roadside misbehaviour detector reports (``kv2x/<net>/misbehaviour/*``, from the
plant, ``--roadside-id``) is left out of the sums and not waited for, as every agent leaves it
out of its own mean field; reports from any other sender are dropped and counted.

An agent adds the sums of every intersection
(:func:`agent.coordination.communication.mean_field_from_sums`): the
network mean field of the paper from a number of messages that depends on the road network, not
on the number of vehicles. Phases are screened by :class:`wire.ReceiveFilter` (malformed,
spoofed, stale, replayed ones are counted and dropped); a phase of a step already published is
counted as ``late``. The node declares the liveliness token ``alive/rsu/<id>`` after its
subscribers, exits when the plant's token disappears or on SIGINT/SIGTERM, and writes a JSON
report of its counters.

:class:`AggregatorCore` is the whole per-step logic without zenoh.
"""

from __future__ import annotations

import argparse
import logging
import os
import threading
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from agent import wire
from agent.coordination.communication import phase_sums
from agent.runtime.process import Absence, Subcommand
from agent.runtime.process_config import (
    AggregatorConfig,
    add_config_arguments,
    load_config,
)

if TYPE_CHECKING:
    from agent.scenario.model import Scenario

__all__ = [
    "AggregatorCore", "build_parser", "main", "register", "run_aggregator",
]

LOG = logging.getLogger("kv2x.aggregate")

EXIT_ID = "exit"
"""Intersection id of the phase key of a vehicle on an exit segment (as ``agent.onboard.node``)."""

ALIVE_ROLE = "rsu"
"""Liveliness role of the aggregator: it runs as the roadside unit (the ``rsu`` identity of
:mod:`infrastructure.security.pki`, whose ACL lets it put ``aggregate/*``)."""

_MAX_STEPS_BUFFERED = 8
_MAX_SAMPLES = 200_000


class AggregatorCore:
    """Per-step aggregation over screened messages; no I/O.

    Feed it :meth:`take_state` and :meth:`take_phase`; :meth:`pending_step` is the next step to
    publish, :meth:`ready` says whether every active vehicle's phase of it is in, and
    :meth:`publish` builds the messages of the step (one per intersection id).
    """

    def __init__(self, intersection_ids: Sequence[str], sender_id: str = "rsu",
                 roadside_id: str = "plant") -> None:
        self.ids = tuple(wire.validate_id(i, "intersection id") for i in intersection_ids)
        if len(set(self.ids)) != len(self.ids) or not self.ids:
            raise ValueError(f"intersection ids must be distinct and not empty: {self.ids}")
        self.index = {i: k for k, i in enumerate(self.ids)}
        self.sender_id = wire.validate_id(sender_id, "aggregator id")
        self.active: dict[int, tuple[str, ...]] = {}
        """Active vehicle ids by step (from the plant's states)."""
        self.t_ns: dict[int, int] = {}
        self.phases: dict[int, dict[str, wire.PhaseMsg]] = {}
        """Buffered lockstep phases by step and vehicle."""
        self.last_published = -1
        self.seq = dict.fromkeys(self.ids, 0)
        self.epoch = wire.new_epoch()
        self.reports = wire.ReportScreen(f"aggregator {self.sender_id}", roadside_id)
        """The roadside's misbehaviour reports: a reported vehicle's phase is left out of the
        sums (as every agent leaves it out of its mean field) and not waited for."""
        self.counts: dict[str, int] = dict.fromkeys(
            ("steps_published", "steps_incomplete", "phases_used", "late_phases",
             "phases_without_step", "unknown_intersection", "phases_ahead_dropped",
             "phases_excluded"), 0
        )

    def take_state(self, st: wire.StateMsg) -> None:
        """Record the active set of ``st.step`` (the first state of a step with it wins)."""
        if st.active_ids is None or st.step <= self.last_published or st.step in self.active:
            return
        self.active[st.step] = st.active_ids
        self.t_ns[st.step] = round(st.t_s * 1e9)
        while len(self.active) > _MAX_STEPS_BUFFERED:
            old = min(self.active)
            del self.active[old]
            self.t_ns.pop(old, None)

    def take_phase(self, msg: wire.PhaseMsg) -> None:
        """Buffer a lockstep phase for its step (late or step-less phases are counted)."""
        if msg.step is None:
            self.counts["phases_without_step"] += 1
            return
        if msg.step <= self.last_published:
            self.counts["late_phases"] += 1
            return
        if msg.intersection_id not in self.index:
            self.counts["unknown_intersection"] += 1
            return
        self.phases.setdefault(msg.step, {})[msg.vehicle_id] = msg
        while len(self.phases) > _MAX_STEPS_BUFFERED:
            del self.phases[max(self.phases)]  # the furthest ahead is the least plausible
            self.counts["phases_ahead_dropped"] += 1

    def pending_step(self) -> int | None:
        """The lowest step after the last published one whose active set is known."""
        later = [k for k in self.active if k > self.last_published]
        return min(later) if later else None

    def take_reports(self, items: Sequence[tuple[str, bytes]], rx_ns: int) -> None:
        """Screen drained misbehaviour reports (``rx_ns``: this process's monotonic clock)."""
        self.reports.take(items, rx_ns, self.last_published)

    def counted(self, step: int) -> list[str]:
        """Active vehicles of ``step`` the sums count: those the roadside does not report."""
        return [v for v in self.active.get(step, ()) if v not in self.reports.excluded]

    def missing(self, step: int) -> list[str]:
        """Counted vehicles of ``step`` whose phase of ``step`` is not in."""
        got = self.phases.get(step, {})
        return [v for v in self.counted(step) if v not in got]

    def ready(self, step: int) -> bool:
        """Every active vehicle's phase of ``step`` is in."""
        return step in self.active and not self.missing(step)

    def publish(self, step: int, wall_ns: int | None = None) -> list[wire.AggregateMsg]:
        """The step's aggregate per intersection (in :attr:`ids` order, stamped with the
        publish wall clock ``wall_ns`` if given); forgets the step and every earlier one."""
        counted = self.counted(step)
        got = self.phases.get(step, {})
        used = [got[v] for v in counted if v in got]
        complete = len(used) == len(counted)
        self.counts["phases_excluded"] += sum(
            1 for v in self.active.get(step, ()) if v in self.reports.excluded and v in got)
        theta = np.asarray([m.phase_rad for m in used], dtype=np.float64)
        group = np.asarray([self.index[m.intersection_id] for m in used], dtype=np.int64)
        c, s, n = phase_sums(theta, group, len(self.ids))
        t_ns = self.t_ns.get(step, max((m.stamp_ns for m in used), default=0))
        out = []
        for k, inter in enumerate(self.ids):
            members = [m for m in used if m.intersection_id == inter]
            cnt = int(n[k])
            r = min(1.0, float(np.hypot(c[k], s[k])) / cnt) if cnt else 0.0
            out.append(wire.AggregateMsg(
                sender_id=self.sender_id, epoch=self.epoch, seq=self.seq[inter], stamp_ns=t_ns,
                intersection_id=inter, r=r,
                psi_rad=float(np.arctan2(s[k], c[k])) if cnt else 0.0,
                n_vehicles=cnt,
                window_start_ns=min((m.stamp_ns for m in members), default=t_ns),
                window_end_ns=max((m.stamp_ns for m in members), default=t_ns),
                sum_cos=float(c[k]), sum_sin=float(s[k]), step=step, complete=complete,
                wall_ns=wall_ns,
            ))
            self.seq[inter] += 1
        self.counts["steps_published"] += 1
        self.counts["phases_used"] += len(used)
        if not complete:
            self.counts["steps_incomplete"] += 1
        self.last_published = step
        for d in (self.active, self.t_ns, self.phases):
            for old in [k for k in d if k <= step]:
                del d[old]
        return out


def _quantiles_ms(samples_ns: Sequence[int]) -> dict[str, float | int]:
    if not samples_ns:
        return {"n": 0}
    a = np.asarray(samples_ns, dtype=np.float64) / 1e6
    return {"n": int(a.size), "p50": round(float(np.percentile(a, 50)), 4),
            "p99": round(float(np.percentile(a, 99)), 4), "max": round(float(a.max()), 4)}


@dataclass
class _AggregatorRun:
    """The receiving and publishing of one :func:`run_aggregator` run around its
    :class:`AggregatorCore`: the receive filters, each step's deadline, the design check on the
    first state, the router and plant watch, and the timing samples."""

    opts: AggregatorConfig
    scenario: Scenario
    core: AggregatorCore
    node: Any
    pubs: dict[str, Any]
    plant: Any
    stop: threading.Event
    phase_filter: wire.ReceiveFilter = field(init=False)
    state_filter: wire.ReceiveFilter = field(init=False)
    plant_presence: Absence = field(init=False)
    checked: bool = field(default=False, init=False)
    now_ns: int = field(default=0, init=False)
    step_deadline: dict[int, float] = field(default_factory=dict, init=False)
    first_seen: dict[int, int] = field(default_factory=dict, init=False)
    publish_ns: list[int] = field(default_factory=list, init=False)
    lost_at: float | None = field(default=None, init=False)
    outage: dict[str, int] = field(
        default_factory=lambda: {"router_losses": 0, "reconnects": 0}, init=False
    )

    def __post_init__(self) -> None:
        dt_ns = round(self.scenario.sim.dt_s * 1e9)
        self.phase_filter = wire.ReceiveFilter(max_age_ns=round(1e9), max_skew_ns=2 * dt_ns)
        # States carry the plant's simulation time: seq order only, re-synced after 1 s of
        # silence.
        self.state_filter = wire.ReceiveFilter(max_age_ns=None, stream_ttl_ns=1_000_000_000)
        self.plant_presence = Absence(self.opts.plant_grace_s)

    def wait_s(self) -> float:
        """How long to wait for the next arrival: the idle timeout, or less to the pending
        step's deadline."""
        k = self.core.pending_step()
        wait_s = self.opts.idle_timeout_s
        if k is not None:
            wait_s = max(0.0, min(wait_s, self.step_deadline[k] - time.monotonic()))
        return wait_s

    def take(self, items: Sequence[Any]) -> None:
        """Screen and take drained states and phases."""
        for item in items:
            kind = item.key_expr.split("/")[2] if item.key_expr.count("/") >= 2 else ""
            if kind == wire.KeyKind.STATE.value:
                self._take_state(item)
                continue
            pm = self.phase_filter.accept(item.key_expr, item.payload, self.now_ns)
            if isinstance(pm, wire.PhaseMsg):
                self.core.take_phase(pm)

    def _take_state(self, item: Any) -> None:
        from agent.runtime.design_check import check_design, fetch_design

        opts, net = self.opts, self.opts.network
        st = self.state_filter.accept(item.key_expr, item.payload, time.monotonic_ns())
        if not isinstance(st, wire.StateMsg):
            return
        if not self.checked:
            check_design(f"aggregator {opts.node_id}", self.scenario, opts.scenario,
                         fetch_design(self.node.session, net, opts.design_timeout_s, self.stop),
                         net)
            self.checked = True
        self.now_ns = max(self.now_ns, round(st.t_s * 1e9))
        self.core.take_state(st)
        if st.step in self.core.active and st.step not in self.step_deadline:
            self.step_deadline[st.step] = time.monotonic() + opts.deadline_s
            self.first_seen[st.step] = time.perf_counter_ns()

    def plant_gone(self) -> bool:
        """While idle: count a lost and a regained router; whether the plant's token has been
        gone for its grace (after it was seen)."""
        up = self.node.connected()
        if not up and self.lost_at is None:
            self.lost_at = time.monotonic()
            self.outage["router_losses"] += 1
            LOG.warning("aggregator: lost the router after step %d; reconnecting",
                        self.core.last_published)
        elif up and self.lost_at is not None:
            self.outage["reconnects"] += 1
            LOG.warning("aggregator: reconnected after %.2f s", time.monotonic() - self.lost_at)
            self.lost_at = None
            self.plant_presence.restart()
        return self.plant_presence.update(bool(self.plant.alive_ids("plant")), counting=up)

    def publish_due(self) -> None:
        """Publish every step that is complete, or whose deadline passed."""
        core = self.core
        while (k := core.pending_step()) is not None:
            timed_out = time.monotonic() >= self.step_deadline[k]
            if not (core.ready(k) or timed_out):
                break
            if not core.ready(k):
                LOG.info("aggregator: deadline at step %d, missing %s", k, core.missing(k))
            for msg in core.publish(k, wall_ns=time.time_ns()):
                self.pubs[msg.intersection_id].publish(msg)
            if len(self.publish_ns) < _MAX_SAMPLES:
                self.publish_ns.append(time.perf_counter_ns() - self.first_seen[k])
            for d in (self.step_deadline, self.first_seen):
                for old in [s for s in d if s <= k]:
                    del d[old]
            self.plant_presence.seen = True

    def report(self, ids: Sequence[str], inbox: dict[str, int],
               exit_reason: str) -> dict[str, Any]:
        core = self.core
        return {
            "aggregator_id": self.opts.node_id,
            "intersections": list(ids),
            **core.counts,
            "last_step": core.last_published,
            "state_to_publish_ms": _quantiles_ms(self.publish_ns),
            "phase_rx": self.phase_filter.summary(),
            "state_rx": self.state_filter.summary(),
            "misbehaviour": core.reports.report(),
            "rx_drops_by_stream": {
                "phase": self.phase_filter.stream_drops(),
                "state": self.state_filter.stream_drops(),
                "misbehaviour": core.reports.filter.stream_drops(),
            },
            "inbox": inbox,
            **self.outage,
            "exit_reason": exit_reason,
        }


def run_aggregator(opts: AggregatorConfig, stop: threading.Event) -> dict[str, Any]:
    """Run until the plant's token disappears (after it was seen) or ``stop`` is set.

    The intersections and the step come from ``opts.scenario``; on the first state (the plant
    is up) the aggregator fetches the plant's design and raises
    :class:`agent.runtime.design_check.DesignMismatch` unless it has the own scenario's hash."""
    import zenoh

    from agent.design.network_design import design
    from agent.runtime.session import session_config
    from agent.runtime.zenoh_io import ZenohNode
    from agent.scenario.model import load_scenario

    net = opts.network
    scenario = load_scenario(opts.scenario)
    ids = [*(i.id for i in design(scenario).network.intersections), EXIT_ID]
    core = AggregatorCore(ids, opts.node_id, opts.roadside_id)
    exit_reason = "stopped"
    with ZenohNode(session_config(opts.connect, opts.zenoh_config)) as node:
        box = node.inbox(wire.phase_subscription(net), keep_all=True)  # the filter sees every one
        box.subscribe(node.session, f"{wire.PREFIX}/{net}/{wire.KeyKind.STATE.value}/*")
        # the roadside's misbehaviour reports (keep_all: a forged report must not hide one)
        report_box = node.inbox(wire.misbehaviour_subscription(net), keep_all=True)
        plant = node.presence(wire.alive_subscription(net, "plant"))
        # not express: a step's aggregates (one per intersection) may leave in one batch,
        # so each agent's zenoh thread wakes once for them (as the agents' phases; issue 24)
        pubs = {
            i: node.publisher(
                wire.aggregate_key(net, i),
                congestion_control=zenoh.CongestionControl.BLOCK,
                priority=zenoh.Priority.REAL_TIME,
                express=False,
            )
            for i in ids
        }
        node.token(wire.alive_key(net, ALIVE_ROLE, opts.node_id))
        LOG.info("aggregator %s: aggregating %d intersections of network %s",
                 opts.node_id, len(ids), net)
        run = _AggregatorRun(opts, scenario, core, node, pubs, plant, stop)
        while not stop.is_set():
            k = core.pending_step()
            arrived = box.wait_for_arrival(run.wait_s())
            reports = report_box.drain()
            if reports:
                core.take_reports([(i.key_expr, i.payload) for i in reports],
                                  time.monotonic_ns())
            if arrived:
                run.take(box.drain())
            elif k is None and run.plant_gone():
                exit_reason = "plant_gone"
                break
            run.publish_due()
        inbox = dict(box.counts)
    return run.report(ids, inbox, exit_reason)


def _add_arguments(p: argparse.ArgumentParser) -> None:
    add_config_arguments(p, AggregatorConfig)  # the flags are AggregatorConfig's fields


def _run(args: argparse.Namespace) -> int:
    from agent.runtime.design_check import scenario_loads
    from agent.runtime.node_main import run_node
    from agent.runtime.session import zenoh_config_loads

    def load() -> AggregatorConfig:
        return load_config(
            AggregatorConfig, cli=args, env=os.environ,
            checks=(zenoh_config_loads, scenario_loads),
        )

    return run_node(
        "aggregate", "aggregator", load, run_aggregator, report_path=lambda cfg: cfg.report
    )


COMMAND = Subcommand(
    "aggregate", "Run the roadside aggregator.",
    "run the roadside aggregator (per-intersection order parameters for --topology aggregate)",
    _add_arguments, _run, fast_exit=True,
)
build_parser, register, main = COMMAND.entry_points(__name__)
