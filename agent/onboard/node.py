"""Onboard agent process: one vehicle's Kuramoto controller over Zenoh (lockstep clock).

``kv2x agent --vehicle ID --connect tcp/HOST:PORT --network NAME [--latency-ms L] [--loss P]
[--seed S] [--report FILE.json] [--zenoh-config FILE.json5] [--config-file FILE.toml]
[--topology all|radius:R|knn:K|corridor|aggregate] [--aggregator-id rsu]
[--scenario paper|FILE]``

The control step itself (no zenoh) is :class:`agent.onboard.control.AgentRun`, with its parts in
:mod:`agent.onboard.peers` (peer store, selection, barrier), :mod:`agent.onboard.aggregate`
(roadside aggregation) and :mod:`agent.onboard.metrics`; this module is the loop over Zenoh and
the CLI. Zenoh's threads: ``zenoh_runtime`` (:mod:`agent.runtime.zenoh_runtime`).

Scenario: ``--scenario`` (default ``paper``) gives the network, design and controller; before
its first step (once the plant's token is seen, at the latest on the first state) the agent
fetches the plant's design from the ``design`` queryable and refuses to run (exit 2, one line)
unless its hash is the own scenario's (:mod:`agent.runtime.design_check`).

The flags are the fields of :class:`agent.runtime.process_config.AgentConfig`; every setting
may also come from ``KV2X_<FIELD>`` (``KV2X_VEHICLE``, ``KV2X_CONNECT``, ...) or a TOML/JSON5
file (``[agent]`` table), flags first (see :mod:`agent.runtime.process_config`). Connecting
over plain ``tcp/`` without a certificate is logged as a warning (insecure).

``--zenoh-config`` starts the session config from a zenoh client config file (e.g. the
``vehicle-<id>.json5`` of ``kv2x pki init``, with the vehicle's certificate, key and the CA for
mutual TLS); ``--connect`` endpoints, if given, replace the file's (``tls/HOST:PORT`` for a TLS
router). Scouting stays off. See :func:`session_config`.

Per plant step ``k`` the agent

1. takes the plant's :class:`~wire.StateMsg` for its vehicle (``kv2x/<net>/state/<id>``);
   it carries ``active_ids``, the vehicles of step ``k`` whose agents are alive,
2. selects its phase (eq. grDef on entering a segment) and publishes it as the phase *at* step
   ``k`` (``PhaseMsg.step = k``, stamp ``t_k``, with its last plan and its position),
3. **barrier**: waits (on the inbox's condition, at most ``--barrier-ms``) until it holds every
   active peer's phase for step ``k``; a timeout is counted as a barrier miss and the peers'
   latest phases are used, moved by ``omega * (now - stamp)`` (latency compensation),
4. forms the mean field ``(r, Psi)`` over the own phase and the peers the topology selects
   (``--topology all|radius:R|knn:K|corridor``), in the plant's vehicle order, applies the
   spacing reset (eq. resetting) against every peer ahead on its segment, and runs
   :meth:`agent.controller.kuramoto.KuramotoController.step` for its vehicle (a batch of one, plus
   the leader as a second row seeded with the leader's broadcast phase and plan, and the leader's
   acceleration from the state, so that the tracker predicts the leader as the in-process
   controller does),
5. publishes its :class:`~wire.CmdMsg` for the step.

``--topology aggregate`` (roadside aggregation, :mod:`infrastructure.roadside.aggregator`): the
agent subscribes to ``aggregate/*`` (one message per intersection and step, whatever the number
of vehicles) and to the phase keys of the intersections around it (``AgentRun.
local_intersections``: the vehicles ahead in its lane and its leader, for the spacing reset and
the leader's plan) instead of ``phase/**``. The barrier of step ``k`` waits for every
intersection's aggregate of ``k``, as many phases at the own intersection as its aggregate counts
and the leader's phase; the mean field, the sum over all intersections (own phase included), is
the paper's all-to-all one (tested against the in-process run); without every aggregate the
step runs open loop (``aggregate_misses``).

``--controller kuramoto-slots`` (the half-wave clock of :mod:`agent.safety.wave_slot_reservation`):
the agent also subscribes to its slot grants (``slot_grant/<roadside_id>/<vehicle>``, from the
plant node's scheduler); before each step it takes the grant its state names
(``StateMsg.grant_id``, waiting at most ``--barrier-ms`` for it) and rides the granted crest;
after a slot miss it publishes a re-grant request (``slot_request``) before its command; without
a grant for its segment it holds its vehicle before the stop line
(:mod:`agent.onboard.crest_grants`).

Router loss: without a router no state arrives, so the lockstep waits; the agent takes loss and
reconnection as zenoh's transport events (``ZenohNode.router_link``: an outage shorter than a
step counts too; zenoh retries every 0.25-1 s and re-declares subscribers and tokens), logs and
counts both; it exits on a vanished plant token only after ``plant_grace_s`` with the router up.

Zenoh's thread only queues samples (:class:`agent.runtime.zenoh_inbox.PeerPhaseInbox`); this loop
owns its thread and absorbs them, idle too. The agent exits when its vehicle leaves the network,
when the plant's token disappears, or on SIGINT/SIGTERM, and writes a JSON report of its counters.

Determinism: with the barrier every agent computes step ``k`` from exactly the phases, plans and
states the in-process simulator uses for that step, so ``kv2x up`` reproduces
:func:`simulator_bridge.runs.simulate.run` on the same demand (tests/agent/onboard/test_node.py
states the tolerance). Without the barrier (``--barrier-ms 0``) or with injected loss, peers'
phases may be a step old (``peer_phase_age_steps``) and runs differ.
"""

from __future__ import annotations

import argparse
import logging
import os
import threading
import time
from collections.abc import Mapping
from typing import TYPE_CHECKING, Any

from agent import wire
from agent.onboard.control import AgentRun
from agent.onboard.peers import EXIT_ID, PeerSelection
from agent.runtime.agent_settings import AgentSettings, agent_settings
from agent.runtime.design_check import check_design, fetch_design, scenario_loads
from agent.runtime.node_main import run_node
from agent.runtime.process import Absence, Subcommand
from agent.runtime.session import session_config, zenoh_config_loads
from agent.runtime.settings_errors import SettingError
from agent.runtime.zenoh_runtime import use_zenoh_runtime

if TYPE_CHECKING:
    from agent.runtime.process_config import AgentConfig
    from agent.runtime.zenoh_inbox import LinkImpairment
    from agent.runtime.zenoh_io import ZenohNode
    from agent.runtime.zenoh_presence import PresenceTracker
    from agent.scenario.model import Scenario

__all__ = ["AgentRun", "PeerSelection", "build_parser", "main", "options", "register",
           "run_agent"]

LOG = logging.getLogger("kv2x.agent")


def run_agent(cfg: AgentSettings | AgentConfig, stop: threading.Event,
              scenario: Scenario | None = None, *, own_process: bool = False) -> dict[str, Any]:
    """Run the agent until its vehicle leaves, the plant disappears or ``stop`` is set.

    ``cfg``: the validated settings (an ``AgentConfig`` is converted to its msgspec twin
    :class:`~agent.runtime.agent_settings.AgentSettings`, which the loop runs on).
    ``scenario`` defaults to ``cfg.scenario`` loaded; before its first step the agent checks
    that the plant's design has its hash (:class:`agent.runtime.design_check.DesignMismatch`
    otherwise, raised before any command is sent). ``own_process`` (the entry points): the
    process is the agent's own, so ``cfg.zenoh_runtime`` goes into its environment (zenoh reads
    it at the first session; an in-process caller's later children must not inherit it)."""
    from agent.runtime.zenoh_inbox import LinkImpairment
    from agent.runtime.zenoh_io import ZenohNode

    cfg = agent_settings(cfg)
    if scenario is None:
        from agent.scenario.model import load_scenario

        scenario = load_scenario(cfg.scenario)
    agent = AgentRun(cfg, scenario)
    impairment = None
    if cfg.latency_ms > 0 or cfg.loss > 0:
        impairment = LinkImpairment(fixed_latency_ns=round(cfg.latency_ms * 1e6),
                                    loss_prob=cfg.loss, seed=cfg.seed)
    if own_process:
        use_zenoh_runtime(cfg.zenoh_runtime, os.environ)
    with ZenohNode(session_config(cfg.connect, cfg.zenoh_config, cfg.zenoh_batch_bytes)) as node:
        links = _AgentLinks(cfg, agent, node, impairment)
        exit_reason = _AgentLoop(cfg, stop, scenario, agent, node, links).run()
        inbox_counts = links.inbox_counts()
    rep = agent.report()
    rep.update(inbox_counts)
    rep["exit_reason"] = exit_reason
    return rep


class _AgentLinks:
    """The agent's subscriptions, presence trackers, publishers and token on one Zenoh node,
    declared in this order (the token last: the plant waits for it)."""

    def __init__(
        self, cfg: AgentSettings, agent: AgentRun, node: ZenohNode,
        impairment: LinkImpairment | None,
    ) -> None:
        import zenoh

        net, vid = cfg.network, agent.vid
        self.cfg, self.agent, self.node, self.impaired = cfg, agent, node, impairment is not None
        self.sim_now_ns = 0
        """The simulation time of the step being run [ns] (set by the loop)."""
        # Without the barrier the lockstep does not wait for phases, so it may run many steps
        # per wall-clock millisecond: an injected latency counted on the wall clock would then
        # be many steps long on one machine and none on another. It is counted on the
        # simulation clock instead (a phase of step k is visible from t_k + latency on); with
        # the barrier the lockstep waits out a wall-clock latency.
        phase_clock: dict[str, Any] = {}
        if impairment is not None and cfg.barrier_timeout_s <= 0:
            phase_clock["clock_ns"] = lambda: self.sim_now_ns
        # keep_all (as for phases below): a forged state must not replace the genuine one unseen
        self.state_box = node.inbox(wire.state_key(net, vid), keep_all=True)
        # the roadside's misbehaviour reports (keep_all: a forged report must not hide one)
        self.report_box = node.inbox(wire.misbehaviour_subscription(net), keep_all=True)
        # the roadside's proxies of vehicles without their agent (published before the states
        # of their step); keep_all as for states
        self.proxy_box = node.inbox(wire.proxy_subscription(net), keep_all=True)
        self.local: frozenset[str] = frozenset()
        """``--topology aggregate``: the intersections whose phases are subscribed to."""
        self.roadside: PresenceTracker | None = None
        if agent.aggregate:
            # O(1) in N: every intersection's aggregate, plus the phases of the intersections
            # around the vehicle for the local terms (re-subscribed on segment changes)
            # (keep_all: another sender on an aggregate key must not replace the aggregator's
            # message of the step before the receive filter has screened both)
            self.phase_box = node.inbox(
                wire.aggregate_subscription(net), impairment=impairment, keep_all=True,
                remote_only=True, **phase_clock,
            )
            self.follow(None)
            self.roadside = node.presence(wire.alive_subscription(net, "rsu"))
            if not self.roadside.wait_until(
                lambda keys: any(k.endswith("/" + cfg.aggregator_id) for k in keys),
                timeout_s=cfg.aggregator_wait_s,
            ):
                LOG.warning("agent %s: roadside aggregator %r not alive after %.1f s; mean "
                            "field off until its aggregates arrive", vid, cfg.aggregator_id,
                            cfg.aggregator_wait_s)
        else:
            # keep_all: a phase forged on a peer's key must not replace the peer's own message
            # of the step before the receive filter has screened both (as for aggregates);
            # remote_only: not the own phases, which the agent publishes on the same session
            self.phase_box = node.inbox(
                wire.phase_subscription(net), impairment=impairment, keep_all=True,
                remote_only=True, **phase_clock,
            )
        self.plant = node.presence(wire.alive_subscription(net, "plant"))
        self.grant_box: Any = None
        self.request_pub: Any = None
        if agent.crests is not None:
            self._slot_links()
        self.cmd_pub = node.publisher(
            wire.cmd_key(net, vid),
            congestion_control=zenoh.CongestionControl.BLOCK,
            priority=zenoh.Priority.INTERACTIVE_HIGH,
            express=True,
        )
        # One publisher per phase key, declared up front: a publisher declared on the fly when
        # the vehicle moves to the next intersection can deliver its first sample late.
        self.phase_pubs: dict[str, Any] = {}
        for inter in [*(i.id for i in agent.dsg.network.intersections), EXIT_ID]:
            key = wire.phase_key(net, inter, vid)
            self.phase_pubs[key] = self._phase_publisher(key)
        node.token(wire.alive_key(net, "agent", vid))

    def _slot_links(self) -> None:
        """``kuramoto-slots``: the slot scheduler's grants (the plant node's, manager
        ``roadside_id``; keep_all as for states) and the re-grant requests, on the commands'
        lane (ahead of the command)."""
        import zenoh

        net, vid, node = self.cfg.network, self.agent.vid, self.node
        self.grant_box = node.inbox(
            wire.slot_vehicle_subscription(net, wire.KeyKind.SLOT_GRANT, vid), keep_all=True)
        self.request_pub = node.publisher(
            wire.slot_key(net, wire.KeyKind.SLOT_REQUEST, self.cfg.roadside_id, vid),
            congestion_control=zenoh.CongestionControl.BLOCK,
            priority=zenoh.Priority.INTERACTIVE_HIGH,
            express=True,
        )

    def _phase_publisher(self, key: str) -> Any:
        """With the barrier a lost phase costs every peer a timeout, so phases block under
        congestion (lockstep); without it they are beacons that drop (a newer one follows)."""
        import zenoh

        if self.cfg.barrier_timeout_s > 0:
            # not express: the router may batch a step's phases to one agent (one wake; issue 24)
            return self.node.publisher(
                key,
                congestion_control=zenoh.CongestionControl.BLOCK,
                priority=zenoh.Priority.REAL_TIME,
                express=False,
            )
        return self.node.phase_publisher(key)

    def publish_phase(self, msg: wire.PhaseMsg) -> None:
        """Publish ``msg`` on its key (a publisher declared on the fly if not up front)."""
        key = wire.key_for(self.cfg.network, msg)
        pub = self.phase_pubs.get(key)
        if pub is None:
            pub = self.phase_pubs[key] = self._phase_publisher(key)
        pub.publish(msg)

    def follow(self, segment_id: str | None) -> None:
        """``--topology aggregate``: subscribe to the phases of the intersections around the
        vehicle on ``segment_id`` (:meth:`AgentRun.local_intersections`), drop the others."""
        net, phase_box = self.cfg.network, self.phase_box
        want = self.agent.local_intersections(segment_id)
        for inter in sorted(want - self.local):
            phase_box.subscribe(self.node.session, wire.phase_subscription(net, inter))
        for inter in sorted(self.local - want):
            phase_box.unsubscribe(wire.phase_subscription(net, inter))
        self.local = want

    def inbox_counts(self) -> dict[str, Any]:
        """The subscriptions and the inboxes' counters, for the report."""
        return {
            "phase_subscriptions": sorted(self.local) if self.agent.aggregate else ["**"],
            "phase_inbox": dict(self.phase_box.counts),
            "state_inbox": dict(self.state_box.counts),
            "report_inbox": dict(self.report_box.counts),
            "proxy_inbox": dict(self.proxy_box.counts),
            **({} if self.grant_box is None else {"grant_inbox": dict(self.grant_box.counts)}),
        }


class _AgentLoop:
    """The lockstep loop over :class:`_AgentLinks`: wait for the own state, check the plant's
    design once, run the step (phase, barrier, reports and proxies, command); watch the
    router, the plant and (``--topology aggregate``) the aggregator meanwhile."""

    def __init__(
        self, cfg: AgentSettings, stop: threading.Event, scenario: Scenario, agent: AgentRun,
        node: ZenohNode, links: _AgentLinks,
    ) -> None:
        self.cfg, self.stop, self.scenario, self.agent, self.node, self.links = (
            cfg, stop, scenario, agent, node, links
        )
        self.checked = False
        """Whether the plant's design was checked against the own scenario."""
        self.plant_presence = Absence(cfg.plant_grace_s)
        self.router = node.router_link()
        self.link_seen = self.router.state()  # its counters at the last look (_router_ok)
        self.pause = threading.Event()  # never set: bounded waits for impaired (delayed) phases

    def run(self) -> str:
        """Step until the vehicle leaves, the plant is gone or ``stop``; the exit reason."""
        agent, state_box = self.agent, self.links.state_box
        while not self.stop.is_set():
            if not state_box.wait_for_arrival(self.cfg.idle_timeout_s):
                if self._idle():
                    return "plant_gone"
                continue
            self._router_ok()
            st: wire.StateMsg | None = None
            for item in state_box.drain():
                st = agent.take_state(item.key_expr, item.payload, time.monotonic_ns()) or st
            if st is None:
                continue
            if not self.checked:  # the plant is up (it sent a state): its design must be ours
                self._check_design()
            agent.loop.step_began()
            t_loop = time.perf_counter_ns()
            self.plant_presence.seen = True
            if st.left_network:
                agent.left = True
                return "left_network"
            self._step(st)
            agent.loop.loop_ns.add(time.perf_counter_ns() - t_loop)
            agent.loop.step_ended()
        return "stopped"

    def _idle(self) -> bool:
        """No state within ``idle_timeout_s``: watch the router, check the design once the
        plant's token is up; True when the plant is gone (after ``plant_grace_s``)."""
        ln = self.links  # an idle agent drains no inbox: absorb, to keep their bound
        for box in filter(None, (ln.phase_box, ln.report_box, ln.proxy_box, ln.grant_box)):
            box.absorb()
        if not self._router_ok():
            return False
        plant = ln.plant
        if not self.checked and plant.alive_ids("plant"):
            # the plant serves its design before its token: check it now, not in step 0
            self._check_design()
        return self.plant_presence.update(bool(plant.alive_ids("plant")))

    def _check_design(self) -> None:
        """The plant's design must carry the own scenario's hash (DesignMismatch)."""
        cfg, net = self.cfg, self.cfg.network
        check_design(f"agent {self.agent.vid}", self.scenario, cfg.scenario,
                     fetch_design(self.node.session, net, cfg.design_timeout_s, self.stop), net)
        self.checked = True

    def _router_ok(self) -> bool:
        """Take the router link's events (:class:`agent.runtime.zenoh_link.RouterLink`: every
        outage counted, however short); log each loss and reconnection."""
        agent, st, seen = self.agent, self.router.state(), self.link_seen
        if st.outages > seen.outages:
            agent.loop.router_losses += st.outages - seen.outages
            LOG.warning("agent %s: lost the router at step %d; no states, so the lockstep "
                        "waits (held phase, it advances at omega_n once steps resume); "
                        "reconnecting", agent.vid, agent.last_step)
        if st.recoveries > seen.recoveries:
            agent.loop.reconnects += st.recoveries - seen.recoveries
            agent.loop.outage_s += st.outage_s - seen.outage_s
            self.plant_presence.restart()
            LOG.warning("agent %s: reconnected to the router after %.2f s", agent.vid,
                        st.last_outage_s)
        self.link_seen = st
        return st.up

    def _watch_aggregator(self) -> None:
        """Follow the aggregator's token (a vanished aggregator's steps run open loop)."""
        agent, cfg, roadside = self.agent, self.cfg, self.links.roadside
        assert roadside is not None
        alive = cfg.aggregator_id in roadside.alive_ids("rsu")
        if agent.agg.alive and not alive:
            agent.agg.losses += 1
            LOG.warning("agent %s: roadside aggregator %r gone at step %d; coupling off "
                        "(open loop at omega_n) until it is back", agent.vid, cfg.aggregator_id,
                        agent.last_step)
        elif alive and not agent.agg.alive:
            LOG.warning("agent %s: roadside aggregator %r back at step %d", agent.vid,
                        cfg.aggregator_id, agent.last_step)
        agent.agg.alive = alive

    def _step(self, st: wire.StateMsg) -> None:
        """One lockstep step on the own state ``st``: the phase out, the peers' in (barrier),
        the roadside's reports and proxies, the command out."""
        agent, links = self.agent, self.links
        now_ns = round(st.t_s * 1e9)
        links.sim_now_ns = now_ns
        if agent.aggregate:
            links.follow(st.segment_id)
            self._watch_aggregator()
        if links.grant_box is not None:
            self._take_grants(st, now_ns)
        links.publish_phase(agent.begin_step(st))
        self._take_phases(now_ns)
        if self.cfg.barrier_timeout_s > 0 and st.active_ids is not None:
            self._barrier(st, now_ns)
        reports = links.report_box.drain()
        if reports:
            agent.take_reports([(i.key_expr, i.payload) for i in reports],
                               time.monotonic_ns())
        proxied = links.proxy_box.drain()
        if proxied:
            agent.take_proxies([(i.key_expr, i.payload) for i in proxied],
                               time.monotonic_ns())
        cmd = agent.finish_step(st)
        if agent.slot_request is not None and links.request_pub is not None:
            links.request_pub.publish(agent.slot_request)  # before the command: in by then
            agent.slot_request = None
        links.cmd_pub.publish(cmd)

    def _take_grants(self, st: wire.StateMsg, now_ns: int) -> None:
        """``kuramoto-slots``: take the grants in, waiting (at most ``barrier_timeout_s``) for
        the one the state names (sent before it, on another subscription); without it the
        agent holds its vehicle (:mod:`agent.onboard.crest_grants`)."""
        crests, box = self.agent.crests, self.links.grant_box
        assert crests is not None and box is not None
        end = time.monotonic() + self.cfg.barrier_timeout_s
        while True:
            items = box.drain()
            if items:
                crests.take([(i.key_expr, i.payload) for i in items], now_ns)
            left = end - time.monotonic()
            if not crests.waiting_for(st) or left <= 0 or self.stop.is_set():
                return
            box.wait_for_arrival(left)

    def _take_phases(self, now_ns: int) -> None:
        drained = self.links.phase_box.drain()
        if drained:
            self.agent.take_phases(
                [(i.key_expr, i.payload) for i in drained], now_ns, rx_wall_ns=time.time_ns()
            )

    def _barrier(self, st: wire.StateMsg, now_ns: int) -> None:
        """Lockstep barrier: wait (at most ``barrier_timeout_s``) for every active peer's
        phase of this step; a timeout is a barrier miss."""
        agent, phase_box = self.agent, self.links.phase_box
        agent.loop.barrier_waits += 1
        end = time.monotonic() + self.cfg.barrier_timeout_s
        while not agent.barrier_complete(st) and not self.stop.is_set():
            left = end - time.monotonic()
            if left <= 0:
                agent.loop.barrier_misses += 1
                LOG.info("agent %s: barrier timeout at step %d, missing %s", agent.vid,
                         st.step, agent.barrier_missing(st))
                break
            if self.links.impaired:
                if phase_box.pending():
                    self.pause.wait(min(left, 0.001))  # delayed items are not signalled
                else:
                    phase_box.wait_for_arrival(left)
            else:  # one wake for the messages still missing, not one per message
                phase_box.wait_for_count(agent.barrier_wanted(st), left)
            self._take_phases(now_ns)


def _add_arguments(p: argparse.ArgumentParser) -> None:
    from agent.runtime.process_config import AgentConfig, add_config_arguments

    add_config_arguments(p, AgentConfig)  # the flags are AgentConfig's fields


def check_topology(cfg: AgentConfig) -> None:
    """Config check: ``topology`` parses (:meth:`PeerSelection.parse`); SettingError."""
    try:
        PeerSelection.parse(cfg.topology)
    except ValueError as exc:
        raise SettingError("topology", str(exc)) from None


def options(args: argparse.Namespace | None, env: Mapping[str, str]) -> AgentConfig:
    """Resolve the agent's settings (flags > ``KV2X_*`` > file > defaults, see
    :mod:`agent.runtime.process_config`); ConfigError naming a bad one."""
    from agent.runtime.process_config import AgentConfig, load_config

    return load_config(AgentConfig, cli=args, env=env,
                       checks=(check_topology, scenario_loads, zenoh_config_loads))


def _run(args: argparse.Namespace) -> int:
    return run_node(
        "agent", "agent", lambda: options(args, os.environ),
        lambda cfg, stop: run_agent(cfg, stop, own_process=True),
        report_path=lambda cfg: cfg.report,
    )


COMMAND = Subcommand(
    "agent", "Run one vehicle's onboard agent.",
    "run one vehicle's onboard agent (Zenoh client)",
    _add_arguments, _run, fast_exit=True,
)
build_parser, register, main = COMMAND.entry_points(__name__)
