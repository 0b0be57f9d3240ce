"""The roadside wave-slot manager of ``kuramoto-slots`` (python -m infrastructure.slots.wave_node).

``python -m infrastructure.slots.wave_node --connect tcp/HOST:PORT --network NAME --scenario S
--vehicles N [--id M] [--plant-id P] [--report FILE.json]``

A thin Zenoh adapter of :class:`~infrastructure.slots.wave_desk.WaveDesk` (the half-wave slot
scheduler with its wire side; region: the whole grid, every box). It fetches the plant's design
and refuses to run another scenario (:mod:`agent.runtime.design_check`), builds the scheduler of
the scenario (:func:`infrastructure.slots.wave_assembly.wave_slot_reservation`, on the half-wave
clock), subscribes to the agents' requests (``kv2x/<net>/slot_request/<M>/*``) and the plant's
lockstep questions (``kv2x/<net>/wave_tick/<M>/<P>``, ``wave_admit/<M>/<P>``), declares
``alive/slots/<M>`` and then answers every question in arrival order:

* a tick: the vehicles gone are forgotten, the step's requests drained and answered, the grants
  put on ``kv2x/<net>/slot_grant/<M>/<vehicle>`` and then the acknowledgement on
  ``wave_ack/<M>/<P>`` (one publisher session, one priority lane: the grants are out first);
* an admission: the acknowledgement says whether the head enters (its slots are held).

Every payload is screened (:class:`wire.ReceiveFilter`: strict models, unknown fields refused,
a foreign sender, a stale or repeated ``seq`` dropped and counted); nothing raised reaches the
loop. It runs until SIGINT/SIGTERM (or the caller's ``stop``) and writes its counters and the
scheduler's (``--report``).
"""

from __future__ import annotations

import argparse
import logging
import os
import threading
import time
from typing import Any

from agent import wire
from agent.controller.factory import tracker_params
from agent.design.network_design import design
from agent.runtime.process import Subcommand
from agent.runtime.process_config import add_config_arguments, load_config
from agent.safety.wave_clock import slot_clock
from agent.wire.slot_msgs import MAX_WAVE_LINK_BYTES, WaveAdmitMsg, WaveTickMsg
from infrastructure.slots.wave_assembly import wave_slot_reservation
from infrastructure.slots.wave_config import WaveSlotsConfig
from infrastructure.slots.wave_desk import WaveDesk

__all__ = ["ALIVE_ROLE", "WaveSlotsConfig", "build_desk", "main", "run_wave_manager"]

LOG = logging.getLogger("kv2x.slots")

ALIVE_ROLE = "slots"
"""Liveliness role of the manager (``alive/slots/<id>``; the plant waits for it)."""


def build_desk(opts: WaveSlotsConfig, scenario: Any) -> WaveDesk:
    """The desk of ``scenario`` (its half-wave clock, scheduler and tracker limits)."""
    clock = slot_clock(scenario, design(scenario))
    return WaveDesk(wave_slot_reservation(scenario, clock),
                    [str(i) for i in range(opts.vehicles)], opts.node_id,
                    tracker_params(scenario))


class _Manager:
    """The node's links and its loop (module docstring)."""

    def __init__(self, opts: WaveSlotsConfig, node: Any, desk: WaveDesk) -> None:
        import zenoh

        net, me = opts.network, opts.node_id
        self.opts, self.node, self.desk = opts, node, desk
        self.box = node.inbox(wire.wave_link_key(net, wire.KeyKind.WAVE_TICK, me,
                                                 opts.plant_id), keep_all=True)
        self.box.subscribe(node.session, wire.wave_link_key(net, wire.KeyKind.WAVE_ADMIT, me,
                                                            opts.plant_id))
        self.request_box = node.inbox(wire.slot_manager_subscription(
            net, wire.KeyKind.SLOT_REQUEST, me), keep_all=True)
        lane: dict[str, Any] = {"congestion_control": zenoh.CongestionControl.BLOCK,
                                "priority": zenoh.Priority.REAL_TIME, "express": True}
        self.grant_pubs = {v: node.publisher(wire.slot_key(net, wire.KeyKind.SLOT_GRANT, me, v),
                                             **lane) for v in desk.vids}
        self.ack_pub = node.publisher(wire.wave_link_key(net, wire.KeyKind.WAVE_ACK, me,
                                                         opts.plant_id), **lane)
        self.filter = wire.ReceiveFilter(max_age_ns=None, stream_ttl_ns=10**18,
                                         max_bytes=MAX_WAVE_LINK_BYTES)
        self.ack_seq = 0
        self.counters: dict[str, int] = {"ticks": 0, "admits": 0, "dropped": 0, "errors": 0}
        self.busy_s = 0.0

    def run(self, stop: threading.Event) -> None:
        """Answer the plant until ``stop``."""
        while not stop.is_set():
            if not self.box.wait_for_arrival(self.opts.idle_timeout_s):
                continue
            for item in self.box.drain():
                t0 = time.perf_counter()
                try:
                    self._answer(item.key_expr, item.payload)
                except Exception:  # one bad question never ends the manager; counted, logged
                    self.counters["errors"] += 1
                    LOG.exception("wave slots: question on %s not answered", item.key_expr)
                self.busy_s += time.perf_counter() - t0

    def _answer(self, key: str, payload: bytes) -> None:
        msg = self.filter.accept(key, payload, 0)
        if isinstance(msg, WaveTickMsg) and msg.plant_id == self.opts.plant_id:
            self.counters["ticks"] += 1
            items = [(i.key_expr, i.payload) for i in self.request_box.drain()]
            grants, fields = self.desk.tick(msg, items, msg.stamp_ns)
            for vid, grant in grants:
                pub = self.grant_pubs.get(vid)
                if pub is not None:
                    pub.publish(grant)
            self._ack(msg, **fields)
        elif isinstance(msg, WaveAdmitMsg) and msg.plant_id == self.opts.plant_id:
            self.counters["admits"] += 1
            self._ack(msg, admitted=self.desk.ask(msg))
        else:
            self.counters["dropped"] += 1

    def _ack(self, msg: WaveTickMsg | WaveAdmitMsg, **fields: Any) -> None:
        self.ack_pub.publish(self.desk.ack(msg, self.ack_seq, **fields))
        self.ack_seq += 1

    def report(self) -> dict[str, Any]:
        return {**self.counters, "busy_s": round(self.busy_s, 3), "rx": self.filter.summary(),
                "requests_rx": self.desk.request_filter.summary()}


def run_wave_manager(opts: WaveSlotsConfig, stop: threading.Event) -> dict[str, Any]:
    """Run the manager until ``stop``; its report (the desk's counters under
    ``slot_reservation``, the node's under ``node``)."""
    from agent.runtime.design_check import check_design, fetch_design, scenario_of
    from agent.runtime.session import session_config
    from agent.runtime.zenoh_io import ZenohNode

    scenario = scenario_of(opts)
    desk = build_desk(opts, scenario)
    with ZenohNode(session_config(opts.connect, opts.zenoh_config)) as node:
        man = _Manager(opts, node, desk)
        msg = fetch_design(node.session, opts.network, opts.startup_timeout_s, stop)
        if stop.is_set():
            return {"slot_reservation": desk.report(), "node": man.report()}
        check_design("wave-slots", scenario, opts.scenario, msg, opts.network)
        node.token(wire.alive_key(opts.network, ALIVE_ROLE, opts.node_id))
        LOG.info("wave slots %r: answering plant %r on network %r", opts.node_id,
                 opts.plant_id, opts.network)
        man.run(stop)
        return {"slot_reservation": desk.report(), "node": man.report()}


def _add_arguments(p: argparse.ArgumentParser) -> None:
    add_config_arguments(p, WaveSlotsConfig)


def _run(args: argparse.Namespace) -> int:
    from agent.runtime.node_main import run_node

    return run_node(
        "wave-slots", "wave-slots",
        lambda: load_config(WaveSlotsConfig, cli=args, env=os.environ),
        run_wave_manager, report_path=lambda cfg: cfg.report, fatal=(TimeoutError,),
    )


COMMAND = Subcommand(
    "wave-slots", "Run the roadside wave-slot manager of kuramoto-slots.",
    "run the half-wave slot scheduler of kuramoto-slots as a roadside Zenoh node",
    _add_arguments, _run, fast_exit=True,
)
build_parser, register, main = COMMAND.entry_points(
    __name__, run_module="infrastructure.slots.wave_node")
