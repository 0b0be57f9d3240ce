"""Roadside slot manager process, ``kv2x slots``: the thin Zenoh adapter of
:class:`~infrastructure.slots.manager_core.SlotManagerCore`.

``kv2x slots --connect tcp/HOST:PORT --network NAME --id M --nodes 0 --nodes 1
[--conflicts 1:2] [--conflict-sep-slots N] [--headway-sep-slots N] [--grant-ttl-s S]
[--clock wall|sim] [--report FILE.json]``

One process per box or per region (``--nodes``: the node indices it owns). It subscribes to
``kv2x/<net>/slot_{request,confirm,release}/<id>/*`` (every payload kept until screened:
``keep_all``), hands each payload to the core (screened by its :class:`wire.ReceiveFilter`;
hostile input is counted, never raised) and puts the core's answers on
``kv2x/<net>/slot_{grant,deny,revoke}/<id>/<vehicle>`` (blocking congestion control: an answer
is never dropped by this side; express). Every ``--idle-timeout-s`` it ticks the core (tentative
grants expire, over-long holds are revoked) and, with ``--revoke-on-agent-loss``, revokes the
grant of a vehicle whose agent token ``alive/agent/<vehicle>`` was seen and is gone.

Clock: ``wall`` gives the core Unix time; ``sim`` follows the plant's simulation time from its
states (``kv2x/<net>/state/*``, screened, seq order only), as a lockstep run needs.

The node declares ``alive/slots/<id>`` after its subscribers, runs until SIGINT/SIGTERM (or the
caller's ``stop``), and writes a JSON report of the core's counters.

Several managers along one route: the agent reserves them in route order
(:mod:`infrastructure.slots.route_reservation`); each manager knows only its own nodes.
"""

from __future__ import annotations

import argparse
import logging
import os
import threading
import time
from collections.abc import Callable
from typing import Any

from agent import wire
from agent.runtime.process import Subcommand
from agent.runtime.process_config import add_config_arguments, load_config
from infrastructure.slots.manager_config import SlotsConfig
from infrastructure.slots.manager_core import SlotManagerCore
from infrastructure.slots.wave_slots import WaveSlotScheduler

__all__ = ["ALIVE_ROLE", "build_core", "build_parser", "main", "register", "run_slot_manager"]

LOG = logging.getLogger("kv2x.slots")

ALIVE_ROLE = "slots"
"""Liveliness role of a slot manager (``alive/slots/<id>``)."""


def build_core(opts: SlotsConfig) -> SlotManagerCore:
    """The manager core (and its scheduler) the settings describe."""
    sched = WaveSlotScheduler(
        opts.conflict_pairs, conflict_sep_slots=opts.conflict_sep_slots,
        headway_sep_slots=opts.headway_sep_slots, grant_ttl_s=opts.grant_ttl_s,
        max_checks=opts.max_checks,
    )
    return SlotManagerCore(
        opts.node_id, opts.node_indices, sched, max_hold_s=opts.max_hold_s,
        max_request_age_s=opts.max_request_age_s, max_skew_s=opts.max_skew_s,
        max_vehicles=opts.max_vehicles,
    )


class _AgentWatch:
    """Vehicles holding a grant whose agent token was seen and then disappeared."""

    def __init__(self, tracker: Any) -> None:
        self.tracker = tracker
        self.seen: set[str] = set()

    def gone(self, holders: set[str]) -> list[str]:
        alive = self.tracker.alive_ids("agent")
        self.seen = (self.seen & holders) | (alive & holders)
        return sorted(v for v in self.seen if v not in alive)


def run_slot_manager(
    opts: SlotsConfig, stop: threading.Event, *,
    on_ready: Callable[[SlotManagerCore], None] | None = None,
) -> dict[str, Any]:
    """Serve slot requests until ``stop`` is set; the core's report (``on_ready``: called with
    the core once the subscribers and the liveliness token are declared)."""
    import zenoh

    from agent.runtime.session import session_config
    from agent.runtime.zenoh_io import ZenohNode

    net, me = opts.network, opts.node_id
    core = build_core(opts)
    sent: dict[str, int] = {"answers": 0, "put_errors": 0}
    with ZenohNode(session_config(opts.connect, opts.zenoh_config)) as node:
        box = node.inbox(wire.slot_manager_subscription(net, wire.KeyKind.SLOT_REQUEST, me),
                         keep_all=True)
        for kind in (wire.KeyKind.SLOT_CONFIRM, wire.KeyKind.SLOT_RELEASE):
            box.subscribe(node.session, wire.slot_manager_subscription(net, kind, me))
        states = None
        state_filter = wire.ReceiveFilter(max_age_ns=None, stream_ttl_ns=1_000_000_000)
        if opts.clock == "sim":
            states = node.inbox(wire.kind_subscription(net, wire.KeyKind.STATE))
        watch = (_AgentWatch(node.presence(wire.alive_subscription(net, "agent")))
                 if opts.revoke_on_agent_loss else None)
        node.token(wire.alive_key(net, ALIVE_ROLE, me))
        LOG.info("slot manager %s: nodes %s of network %s (clock %s)", me,
                 list(opts.node_indices), net, opts.clock)
        if on_ready is not None:
            on_ready(core)

        def put(out: list[wire.Message]) -> None:
            for msg in out:
                try:
                    node.session.put(wire.key_for(net, msg), wire.encode(msg),
                                     congestion_control=zenoh.CongestionControl.BLOCK,
                                     priority=zenoh.Priority.INTERACTIVE_HIGH, express=True)
                    sent["answers"] += 1
                except zenoh.ZError as exc:  # a lost router: counted, the loop goes on
                    sent["put_errors"] += 1
                    LOG.warning("slot manager %s: cannot put %s: %s", me, type(msg).__name__,
                                exc)

        while not stop.is_set():
            box.wait_for_arrival(opts.idle_timeout_s)
            now_s: float | None = time.time() if opts.clock == "wall" else None
            if states is not None:
                for item in states.drain():
                    st = state_filter.accept(item.key_expr, item.payload, time.monotonic_ns())
                    if isinstance(st, wire.StateMsg):
                        core.advance(st.t_s)
            for item in box.drain():
                put(core.take(item.key_expr, item.payload, now_s=now_s,
                              stamp_ns=time.time_ns()))
            put(core.tick(now_s=now_s, stamp_ns=time.time_ns()))
            if watch is not None:
                for vehicle in watch.gone(set(core.held())):
                    LOG.info("slot manager %s: agent %s gone, revoking its grant", me, vehicle)
                    put(core.agent_gone(vehicle, stamp_ns=time.time_ns()))
        inbox = dict(box.counts)
    return {**core.report(), **sent, "inbox": inbox,
            "state_rx": state_filter.summary() if opts.clock == "sim" else None}


def _add_arguments(p: argparse.ArgumentParser) -> None:
    add_config_arguments(p, SlotsConfig)  # the flags are SlotsConfig's fields


def _run(args: argparse.Namespace) -> int:
    from agent.runtime.node_main import run_node
    from agent.runtime.session import zenoh_config_loads

    def load() -> SlotsConfig:
        return load_config(SlotsConfig, cli=args, env=os.environ, checks=(zenoh_config_loads,))

    return run_node("slots", "slot manager", load, run_slot_manager,
                    report_path=lambda cfg: cfg.report)


COMMAND = Subcommand(
    "slots", "Run a roadside slot manager (wave slots of a box or a region, over Zenoh).",
    "run a roadside slot manager (grants wave slots of its boxes to the agents' requests)",
    _add_arguments, _run, fast_exit=True,
)
build_parser, register, main = COMMAND.entry_points(__name__)
