"""SPaT broadcaster process: ``kv2x spat``.

``kv2x spat --connect tcp/HOST:PORT --network NAME [--rate-hz 10] [--feed-timeout-ms 500]
[--clock wall|sim] [--scenario paper] [--report FILE.json] [--zenoh-config FILE.json5]
[--controller kuramoto|kuramoto-slots] [--plant-id plant]``

The flags are the fields of :class:`agent.runtime.process_config.SpatConfig`; each may also
come from ``KV2X_<FIELD>`` (``KV2X_CONNECT``, ``KV2X_CLOCK``, ...) or a TOML/JSON5 file
(``--config-file``, ``[spat]`` table), flags first (:mod:`agent.runtime.process_config`).

``--zenoh-config`` starts the session config from a zenoh client config file (e.g. the
``spat.json5`` of ``kv2x pki init``: the broadcaster's certificate for mutual TLS);
``--connect``, if given, replaces its endpoints (:func:`agent.runtime.session.session_config`).

The roadside unit that shows the Kuramoto schedule to human drivers. It

1. subscribes to every agent's :class:`~wire.PhaseMsg` (``kv2x/<net>/phase/**``) through a
   :class:`~agent.runtime.zenoh_inbox.PeerPhaseInbox` (the callback only stores bytes) and screens
   them with a :class:`~wire.ReceiveFilter` (malformed, spoofed, stale, ... are counted and
   dropped),
2. at ``--rate-hz`` forms the network order parameter ``r exp(i Psi)`` over the latest phase of
   every vehicle, each moved to now by ``omega * (now - stamp)`` (latency compensation),
3. derives the SPaT of every intersection with :func:`infrastructure.spat.build.build_spat` from
the
   per-intersection :class:`~infrastructure.spat.windows.IntersectionSignalSpec` built by
   :func:`signal_specs`, checks it with
   :func:`~infrastructure.spat.check.assert_no_conflicting_greens`
   (a message that fails is *refused*, counted, and replaced by the failsafe) and publishes one
   :class:`SpatWireMsg` per intersection on ``kv2x/<net>/spat/<intersection>``; every
   published payload is decoded again and re-checked by a :class:`SpatAudit` (counts per
   intersection, all-red-flash messages and messages with conflicting greens, which must stay
   0; the ``audit`` entry of ``--report``),
4. answers ``get()`` on ``kv2x/<net>/spat/*`` with the latest message of every matching
   intersection (late joiners), and holds a liveliness token ``kv2x/<net>/alive/spat/<id>``,
5. with pycrate installed (the ``etsi`` extra) and unless ``--no-etsi``, publishes beside
   each JSON message its SPATEM (ETSI TS 103 301, UPER) on
   ``kv2x/<net>/etsi/spatem/<intersection>`` and, every second, each intersection's MAPEM on
   ``kv2x/<net>/etsi/mapem/<intersection>``; ``get()`` on ``kv2x/<net>/etsi/**`` answers
   the latest of each (:mod:`infrastructure.spat.etsi_view`).

``--controller kuramoto-slots`` (``kv2x up --controller kuramoto-slots`` passes it, with
``--plant-id``; needs ``--clock sim``): the lights follow the plant's half-wave slot grants
instead of the mean phase. The broadcaster also subscribes to ``kv2x/<net>/slot_grant/<plant>/*``
and ``slot_revoke/<plant>/*`` and a :class:`~infrastructure.spat.grant_feed.GrantFeed` screens
them (malformed, spoofed, duplicated, stale ones and other managers' counted and dropped), keeps
the newest grant per vehicle (:class:`~infrastructure.spat.grant_ledger.GrantLedger`) and builds
every intersection's SPaT with the
:class:`~infrastructure.spat.grant_build.GrantSpatBroadcaster` (each checked for conflicting
greens; the failsafe before a grant's clock, while the phase feed is silent, or when one box
instant is held twice). The phases then only keep the feed alive (and give ``coherence_r``);
the grants' stamps move the sim clock too. The same :class:`SpatAudit` re-checks what is
published; the report says ``source: grants`` and holds the feed's counters (``grants``).

Failsafe: when no valid phase arrived for more than ``--feed-timeout-ms`` or the coherence ``r``
is below the timing's ``min_coherence``, every intersection broadcasts the flashing-red
:func:`~infrastructure.spat.build.failsafe_spat` (``failureFlash`` + ``failureMode`` status bits)
until the feed returns; both transitions are logged (WARNING on loss, INFO on recovery) and the
intersection's ``revision`` is bumped.

Clocks (``--clock``): ``wall`` (default) takes ``now`` from ``time.time_ns`` -- the wire's
``stamp_ns`` is ns since the Unix epoch. The lockstep runtime (``kv2x up``) stamps phases with the
*simulation* time instead; ``sim`` then takes ``now`` from the feed: the largest ``stamp_ns`` of a
decodable phase (screening, latency compensation and the SPaT TimeMarks, which then read the
simulation time as seconds after the Unix epoch), while feed silence is still measured on the
monotonic wall clock. A phase stamped far in the future drags the feed time forward, so the
other phases look stale and the broadcaster falls back to the failsafe: the conservative
direction.

Shutdown: SIGINT/SIGTERM set a :class:`threading.Event`; the loop waits on it with the time left
in the period (never sleeps), then undeclares everything, closes the session and returns 0.

Wire model: :class:`wire.SpatWireMsg` (one intersection per message), bound to the ``spat``
kind of :data:`wire.REGISTRY` when :mod:`wire` is imported, so ``wire.decode`` and
``wire.ReceiveFilter`` accept SPaT payloads in any process; :func:`register_wire_model` binds it
in a private registry.
"""

from __future__ import annotations

import argparse
import logging
import os
import queue
import threading
import time
from collections.abc import Callable, Mapping, Sequence
from typing import Any

from pydantic import ValidationError

from agent import wire
from agent.design.network_design import design
from agent.runtime.process import Subcommand
from agent.runtime.process_config import (
    ConfigError,
    SettingError,
    SpatConfig,
    add_config_arguments,
    load_config,
)
from infrastructure.spat.audit import SpatAudit
from infrastructure.spat.broadcast import FeedClock, SpatBroadcaster
from infrastructure.spat.etsi_view import MAPEM_PERIOD_S, EtsiView
from infrastructure.spat.grant_feed import GrantFeed, grant_subscriptions
from infrastructure.spat.plan import SpatNodeConfig, signal_specs, timing_params
from infrastructure.spat.windows import derive_windows

__all__ = [
    "FeedClock",
    "SpatAudit",
    "SpatBroadcaster",
    "SpatWireMsg",
    "build_parser",
    "main",
    "register",
    "register_wire_model",
    "run_spat",
]

LOG = logging.getLogger("kv2x.spat")

# --------------------------------------------------------------------------------------------
# Wire model
# --------------------------------------------------------------------------------------------


SpatWireMsg = wire.SpatWireMsg
"""The wire model of the broadcaster (defined in :mod:`agent.wire.spat_msg`, registered at
import)."""


def register_wire_model(registry: wire.Registry = wire.REGISTRY) -> wire.KeyBinding:
    """Bind :class:`SpatWireMsg` to the ``spat`` key kind (intersection chunk bound to
    ``intersection_id``) in ``registry``; idempotent. :data:`wire.REGISTRY` holds the binding
    from import on; a private :class:`wire.Registry` (tests) gets it here."""
    return registry.register(
        wire.KeyKind.SPAT,
        SpatWireMsg,
        fields={"intersection": "intersection_id"},
        subject="intersection",
    )



# --------------------------------------------------------------------------------------------
# Process
# --------------------------------------------------------------------------------------------


class _LatestStore:
    """Latest encoded message per spat key, shared with the query responder."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._latest: dict[str, bytes] = {}

    def put(self, key: str, payload: bytes) -> None:
        with self._lock:
            self._latest[key] = payload

    def items(self) -> list[tuple[str, bytes]]:
        with self._lock:
            return list(self._latest.items())


def _serve_queries(queries: queue.Queue[Any], store: _LatestStore, counts: dict[str, int]) -> None:
    """Responder thread: answer each queued query with every matching latest message."""
    import zenoh

    while True:
        query = queries.get()
        if query is None:
            return
        try:
            selector = zenoh.KeyExpr(str(query.key_expr))
            for key, payload in store.items():
                if selector.intersects(zenoh.KeyExpr(key)):
                    query.reply(key, payload)
                    counts["replies"] += 1
            counts["queries"] += 1
        except Exception:  # a bad query must not stop the responder
            counts["query_errors"] += 1
            LOG.exception("failed to answer query %s", getattr(query, "selector", "?"))
        finally:
            query.drop()


class _SpatOutputs:
    """What the broadcaster publishes: one JSON SPaT publisher per intersection and, with the
    ETSI view, a SPATEM and a MAPEM publisher per intersection; every payload is also kept in
    ``store`` for the late joiners' queries, and every JSON one re-checked by ``audit``."""

    def __init__(self, node: Any, net: str, specs: Sequence[Any], etsi: EtsiView | None,
                 store: _LatestStore) -> None:
        import zenoh

        self.net = net
        self.etsi = etsi
        self.store = store
        self.audit = SpatAudit(specs)
        self.sent = 0
        self.pubs = {
            s.intersection_id: node.publisher(
                wire.spat_key(net, s.intersection_id),
                congestion_control=zenoh.CongestionControl.DROP,
                priority=zenoh.Priority.DATA_HIGH,
            )
            for s in specs
        }
        self.etsi_pubs: dict[str, Any] = {}
        if etsi is not None:
            for s in specs:
                for key in (wire.spatem_key(net, s.intersection_id),
                            wire.mapem_key(net, s.intersection_id)):
                    self.etsi_pubs[key] = node.publisher(
                        key, congestion_control=zenoh.CongestionControl.DROP,
                        priority=zenoh.Priority.DATA_HIGH,
                    )
        self.next_mapem = time.monotonic()

    def spat(self, msg: wire.SpatWireMsg) -> None:
        """Publish one intersection's SPaT (and its SPATEM)."""
        key = wire.spat_key(self.net, msg.intersection_id)
        payload = wire.encode(msg)
        self.pubs[msg.intersection_id].put(payload)
        self.store.put(key, payload)
        self.audit.record(key, payload)
        self.sent += 1
        if self.etsi is not None and (uper := self.etsi.spatem(msg)) is not None:
            self._etsi(wire.spatem_key(self.net, msg.intersection_id), uper)

    def mapem_if_due(self) -> None:
        """Every ``MAPEM_PERIOD_S``: publish every intersection's MAPEM."""
        if self.etsi is None or time.monotonic() < self.next_mapem:
            return
        for iid, uper in self.etsi.mapem.items():
            self._etsi(wire.mapem_key(self.net, iid), uper)
            self.etsi.counts["mapem"] += 1
        self.next_mapem = time.monotonic() + MAPEM_PERIOD_S

    def _etsi(self, key: str, uper: bytes) -> None:
        self.etsi_pubs[key].put(uper)
        self.store.put(key, uper)


class _Period:
    """The broadcaster's tick schedule: a wait for the time left in the period; an overrun
    restarts the schedule (counted in ``late_ticks``) rather than bursting."""

    def __init__(self, period_s: float) -> None:
        self.period_s = period_s
        self.next_tick = time.monotonic()
        self.late_ticks = 0

    def start(self) -> None:
        self.next_tick = time.monotonic()

    def wait(self, stop: threading.Event) -> None:
        self.next_tick += self.period_s
        wait_s = self.next_tick - time.monotonic()
        if wait_s < 0.0:  # overran: restart the schedule rather than burst
            self.late_ticks += 1
            self.next_tick = time.monotonic()
            wait_s = 0.0
        stop.wait(wait_s)


def _declare_queryables(node: Any, net: str, queries: queue.Queue[Any], etsi: bool) -> list[Any]:
    """The queryables of the latest SPaT (and, with ``etsi``, SPATEM/MAPEM) messages; each
    query only goes into ``queries`` (answered by :func:`_serve_queries`)."""
    out = [node.session.declare_queryable(f"kv2x/{net}/spat/*", queries.put, complete=True)]
    if etsi:
        out.append(node.session.declare_queryable(
            wire.etsi_subscription(net), queries.put, complete=True
        ))
    return out


def run_spat(
    opts: SpatConfig,
    stop: threading.Event,
    *,
    on_ready: Callable[[], None] | None = None,
) -> dict[str, Any]:
    """Run the broadcaster until ``stop`` is set; return its counters.

    Once a plant is alive it fetches the plant's design (served before the plant's token) and
    raises :class:`agent.runtime.design_check.DesignMismatch` unless it has the own scenario's hash
    (the plant waits for the broadcaster before its step 0; without a plant, e.g. a feed of
    phases from elsewhere, there is no design to check)."""
    from agent.runtime.design_check import check_design, fetch_design
    from agent.runtime.session import session_config
    from agent.runtime.zenoh_io import ZenohNode
    from agent.scenario.model import load_scenario

    scenario = load_scenario(opts.scenario)
    dsg = design(scenario)
    node_cfg = _node_config(opts)
    specs = signal_specs(dsg, region=node_cfg.region)
    checked = False
    etsi = (EtsiView.create(dsg.network, specs, speed_limit_mps=scenario.speed_limit_mps)
            if opts.etsi else None)
    bc, grants = _broadcasters(opts, scenario, dsg, specs, node_cfg)
    clock = FeedClock(opts.clock)
    net = opts.network
    period = _Period(1.0 / opts.rate_hz)
    store = _LatestStore()
    queries: queue.Queue[Any] = queue.Queue()
    q_counts = {"queries": 0, "replies": 0, "query_errors": 0}
    responder = threading.Thread(
        target=_serve_queries, args=(queries, store, q_counts), name="spat-queries", daemon=True
    )
    with ZenohNode(session_config(opts.connect, opts.zenoh_config)) as node:
        inbox = node.inbox(wire.phase_subscription(net), keep_all=True)  # the filter sees all
        plants = node.presence(wire.alive_subscription(net, "plant"))
        grant_boxes = [] if grants is None else [
            node.inbox(k, keep_all=True) for k in grant_subscriptions(net, opts.plant_id)]
        out = _SpatOutputs(node, net, specs, etsi, store)
        queryables = _declare_queryables(node, net, queries, etsi is not None)
        responder.start()
        try:
            node.token(wire.alive_key(net, "spat", opts.node_id))
            LOG.info("spat broadcaster up: network %s, %d intersections, %.3g Hz, feed timeout "
                     "%g ms, clock %s, lights from the %s", net, len(specs), opts.rate_hz,
                     opts.feed_timeout_ms, opts.clock, "mean phase" if grants is None else
                     f"grants of {opts.plant_id}")
            if on_ready is not None:
                on_ready()
            period.start()
            while not stop.is_set():
                if not checked and plants.alive_ids("plant"):  # its design is served first
                    check_design(f"spat {opts.node_id}", scenario, opts.scenario,
                                 fetch_design(node.session, net, opts.design_timeout_s, stop),
                                 net)
                    checked = True
                _tick(bc, clock, [(i.key_expr, i.payload) for i in inbox.drain()], out,
                      sim_clock=opts.clock == "sim", grants=grants,
                      grant_items=[(i.key_expr, i.payload) for b in grant_boxes
                                   for i in b.drain()])
                period.wait(stop)
            LOG.info("spat broadcaster stopping after %d messages", out.sent)
        finally:
            for queryable in queryables:
                queryable.undeclare()
            queries.put(None)
            responder.join(timeout=5.0)
        rep = _report(bc, inbox, out, grants, grant_boxes)
    rep.update(
        sent=out.sent, late_ticks=period.late_ticks, clock=opts.clock, rate_hz=opts.rate_hz,
        **q_counts,
    )
    return rep


def _broadcasters(
    opts: SpatConfig, scenario: Any, dsg: Any, specs: Sequence[Any], node_cfg: SpatNodeConfig
) -> tuple[SpatBroadcaster, GrantFeed | None]:
    """The phase broadcaster and, under ``kuramoto-slots``, the grant feed."""
    bc = SpatBroadcaster(
        specs, timing_params(dsg, scenario, node_cfg),
        feed_timeout_ns=round(opts.feed_timeout_ms * 1e6),
        max_skew_ns=round(opts.max_skew_ms * 1e6), sender_id=opts.node_id,
    )
    grants = None if opts.controller != "kuramoto-slots" else GrantFeed(
        scenario, dsg, specs, node_cfg, network=opts.network, plant_id=opts.plant_id,
        sender_id=opts.node_id)
    return bc, grants


def _report(bc: SpatBroadcaster, inbox: Any, out: _SpatOutputs, grants: GrantFeed | None,
            grant_boxes: Sequence[Any]) -> dict[str, Any]:
    """The counters of the run (``source``: what the lights followed)."""
    rep = bc.report()
    rep["inbox"] = dict(inbox.counts)
    rep["audit"] = out.audit.report()
    rep["source"] = "phases" if grants is None else "grants"
    if grants is not None:
        rep["grants"] = {**grants.report(), "inbox": [dict(b.counts) for b in grant_boxes]}
        rep["counts"] = dict(grants.broadcaster.counts)  # what was published
        rep["failsafe_reason"] = None  # the phase side's; the grants decide the lights
    rep["etsi"] = None if out.etsi is None else dict(out.etsi.counts)
    return rep


def _tick(bc: SpatBroadcaster, clock: FeedClock, items: Sequence[tuple[str, bytes]],
          out: _SpatOutputs, *, sim_clock: bool, grants: GrantFeed | None = None,
          grant_items: Sequence[tuple[str, bytes]] = ()) -> None:
    """One period: take the drained phases (with the sim clock, first move the feed clock to
    their stamps and the grants'), publish every SPaT message due (with ``grants``: the
    grant-derived ones, the phases only telling whether the feed is alive), and the MAPEMs when
    due."""
    if sim_clock:
        _observe_stamps(clock, items)
        if grants is not None:
            for stamp_ns in grants.grant_stamps(grant_items):
                clock.observe(stamp_ns)
    now_ns = clock.now_ns()
    quiet_ns = clock.silence_ns(now_ns)
    bc.take_phases(items, now_ns, silence_ns=quiet_ns)
    if grants is None:
        msgs = bc.tick(now_ns, silence_ns=quiet_ns)
    else:
        grants.take(grant_items, now_ns)
        feed_ok = (bc.last_valid_ns is not None
                   and quiet_ns - bc.last_valid_ns <= bc.feed_timeout_ns)
        r, _psi, _n = bc.mean_field(now_ns)
        msgs = grants.tick(now_ns * 1e-9, feed_ok=feed_ok, coherence_r=r)
    for msg in msgs:
        out.spat(msg)
    out.mapem_if_due()


def _observe_stamps(clock: FeedClock, items: Sequence[tuple[str, bytes]]) -> None:
    """Sim clock: advance the feed clock to the latest decodable phase stamp."""
    for key, payload in items:
        try:
            msg = wire.decode(key, payload)
        except wire.WireError:
            continue  # the receive filter counts it
        if isinstance(msg, wire.PhaseMsg):
            clock.observe(msg.stamp_ns)


# --------------------------------------------------------------------------------------------
# CLI
# --------------------------------------------------------------------------------------------


def _add_arguments(p: argparse.ArgumentParser) -> None:
    add_config_arguments(p, SpatConfig)  # the flags are SpatConfig's fields


def _node_config(cfg: SpatConfig) -> SpatNodeConfig:
    """The broadcaster's timing choices of ``cfg`` (unset: :class:`SpatNodeConfig`'s defaults);
    SettingError naming the bad one."""
    given = {k: getattr(cfg, k) for k in ("amber_s", "min_coherence")}
    try:
        return SpatNodeConfig.model_validate({k: v for k, v in given.items() if v is not None})
    except ValidationError as exc:
        err = exc.errors()[0]
        raise SettingError(str(err["loc"][0]), f"{err['msg']} (got {err['input']!r})") from None


def options(args: argparse.Namespace | None, env: Mapping[str, str]) -> SpatConfig:
    """Resolve the broadcaster's settings (flags > ``KV2X_*`` > file > defaults, see
    :mod:`agent.runtime.process_config`); ConfigError naming a bad one (the broadcaster's timing
    choices are checked by :func:`_node_config`)."""
    from agent.runtime.design_check import scenario_loads
    from agent.runtime.session import zenoh_config_loads

    return load_config(
        SpatConfig, cli=args, env=env, checks=(_node_config, scenario_loads, zenoh_config_loads)
    )


def _run(args: argparse.Namespace) -> int:
    import zenoh

    from agent.design.network_design import DesignError
    from agent.runtime.node_main import run_node
    from agent.scenario.model import ScenarioError, load_scenario

    def load() -> SpatConfig:
        opts = options(args, os.environ)
        try:  # fail early: a scenario whose signal timing is unusable
            scenario = load_scenario(opts.scenario)
            dsg = design(scenario)
            timing = timing_params(dsg, scenario, _node_config(opts))
            for spec in signal_specs(dsg):
                derive_windows(spec, timing)
        except (ValueError, ScenarioError, DesignError) as exc:
            raise ConfigError("scenario", repr(opts.scenario), str(exc)) from None
        return opts

    return run_node(
        "spat", "spat", load, run_spat, report_path=lambda opts: opts.report,
        fatal=(zenoh.ZError,),
    )


COMMAND = Subcommand(
    "spat", "Broadcast SPaT from the mean phase (or the slot grants).",
    "broadcast SPaT derived from the vehicles' mean phase, or with --controller "
    "kuramoto-slots from the plant's slot grants",
    _add_arguments, _run, fast_exit=True,
)
build_parser, register, main = COMMAND.entry_points(__name__)
