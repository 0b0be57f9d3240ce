"""SPaT broadcaster process: ``kv2x spat``.

``kv2x spat --connect tcp/HOST:PORT --network NAME [--rate-hz 10] [--feed-timeout-ms 500]
[--clock wall|sim] [--scenario paper] [--report FILE.json] [--zenoh-config FILE.json5]``

The flags are the fields of :class:`runtime.process_config.SpatConfig`; each may also
come from ``KV2X_<FIELD>`` (``KV2X_CONNECT``, ``KV2X_CLOCK``, ...) or a TOML/JSON5 file
(``--config-file``, ``[spat]`` table), flags first (:mod:`runtime.process_config`).

``--zenoh-config`` starts the session config from a zenoh client config file (e.g. the
``spat.json5`` of ``kv2x pki init``: the broadcaster's certificate for mutual TLS);
``--connect``, if given, replaces its endpoints (:func:`runtime.session.session_config`).

The roadside unit that shows the Kuramoto schedule to human drivers. It

1. subscribes to every agent's :class:`~wire.PhaseMsg` (``kv2x/<net>/phase/**``) through a
   :class:`~runtime.zenoh_io.PeerPhaseInbox` (the callback only stores bytes) and screens them with
   a :class:`~wire.ReceiveFilter` (malformed, spoofed, stale, ... are counted and dropped),
2. at ``--rate-hz`` forms the network order parameter ``r exp(i Psi)`` over the latest phase of
   every vehicle, each moved to now by ``omega * (now - stamp)`` (latency compensation),
3. derives the SPaT of every intersection with :func:`core.spat.build_spat` from the
   per-intersection :class:`~core.spat.IntersectionSignalSpec` built by
   :func:`signal_specs`, checks it with :func:`~core.spat.assert_no_conflicting_greens`
   (a message that fails is *refused*, counted, and replaced by the failsafe) and publishes one
   :class:`SpatWireMsg` per intersection on ``kv2x/<net>/spat/<intersection>``; every
   published payload is decoded again and re-checked by a :class:`SpatAudit` (counts per
   intersection, all-red-flash messages and messages with conflicting greens, which must stay
   0; the ``audit`` entry of ``--report``),
4. answers ``get()`` on ``kv2x/<net>/spat/*`` with the latest message of every matching
   intersection (late joiners), and holds a liveliness token ``kv2x/<net>/alive/spat/<id>``.

Failsafe: when no valid phase arrived for more than ``--feed-timeout-ms`` or the coherence ``r``
is below the timing's ``min_coherence``, every intersection broadcasts the flashing-red
:func:`~core.spat.failsafe_spat` (``failureFlash`` + ``failureMode`` status bits)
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

Wire model: :class:`SpatWireMsg` (one intersection per message). :func:`register_wire_model`
binds it to the ``spat`` kind of the :mod:`wire` registry (idempotent, no import-time side
effect), after which ``wire.decode`` and ``wire.ReceiveFilter`` accept SPaT payloads; a
subscriber process calls it once, :func:`run_spat` calls it in the broadcaster.
"""

from __future__ import annotations

import argparse
import logging
import os
import queue
import sys
import threading
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any, Literal

from pydantic import Field, ValidationError

import wire
from core.design import design
from core.phase import order_parameter
from core.spat import (
    FAILSAFE_STATUS,
    FLASHING_RED,
    ConflictFinding,
    ConflictingGreensError,
    IntersectionSignalSpec,
    SpatMessage,
    SpatTimingParams,
    assert_no_conflicting_greens,
    build_spat,
    conflicting_green_pairs,
    derive_windows,
    failsafe_spat,
    next_revision,
)
from core.spat_plan import SpatNodeConfig, signal_specs, timing_params
from runtime.process import Subcommand, stop_on_signals, write_json_atomic
from runtime.process_config import (
    ConfigError,
    SettingError,
    SpatConfig,
    add_config_arguments,
    load_config,
)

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


class SpatWireMsg(wire.MessageHeader):
    """SPaT of one intersection on ``kv2x/<net>/spat/<intersection>``.

    ``spat`` holds exactly that intersection (J2735-style :class:`SpatMessage`); the other
    fields are diagnostics of the mean field it was derived from."""

    intersection_id: wire.Id
    failsafe: bool
    """True when ``spat`` is the flashing-red failsafe."""
    coherence_r: float = Field(allow_inf_nan=False, ge=0.0, le=1.0)
    """Network coherence r used (0 when no phase is valid)."""
    mean_phase_rad: wire.PhaseRad
    """Network mean phase Psi at ``stamp_ns``, wrapped to [0, 2pi) [rad]."""
    n_phases: int = Field(ge=0, le=1_000_000)
    """Vehicles whose phases formed the mean field."""
    spat: SpatMessage


def register_wire_model(registry: wire.Registry = wire.REGISTRY) -> wire.KeyBinding:
    """Bind :class:`SpatWireMsg` to the ``spat`` key kind (intersection chunk bound to
    ``intersection_id``); idempotent. A SPaT subscriber calls it once before decoding;
    :func:`run_spat` calls it for the broadcaster's own process."""
    return registry.register(
        wire.KeyKind.SPAT,
        SpatWireMsg,
        fields={"intersection": "intersection_id"},
        subject="intersection",
    )


# --------------------------------------------------------------------------------------------
# Clock
# --------------------------------------------------------------------------------------------


class FeedClock:
    """Two clocks of the broadcaster (see the module docstring, ``--clock``).

    :meth:`now_ns` is the *feed* time used for screening, latency compensation and the SPaT
    times: ``wall_ns()`` in ``wall`` mode; in ``sim`` mode the largest observed phase stamp (the
    wall clock until one is observed). :meth:`silence_ns` is the clock on which feed silence is
    measured: the feed time in ``wall`` mode, ``mono_ns()`` in ``sim`` mode (simulation time
    stops when the feed stops, so it cannot measure the silence)."""

    def __init__(
        self,
        mode: Literal["wall", "sim"] = "wall",
        wall_ns: Callable[[], int] = time.time_ns,
        mono_ns: Callable[[], int] = time.monotonic_ns,
    ) -> None:
        self.mode = mode
        self._wall_ns = wall_ns
        self._mono_ns = mono_ns
        self._stamp_ns: int | None = None

    def now_ns(self) -> int:
        if self.mode == "wall" or self._stamp_ns is None:
            return self._wall_ns()
        return self._stamp_ns

    def silence_ns(self, now_ns: int) -> int:
        """The silence clock, given the feed time ``now_ns`` just read."""
        return now_ns if self.mode == "wall" else self._mono_ns()

    def observe(self, stamp_ns: int) -> None:
        """A received stamp (sim mode: moves the feed time forward if later)."""
        if self.mode == "sim" and (self._stamp_ns is None or stamp_ns > self._stamp_ns):
            self._stamp_ns = stamp_ns


# --------------------------------------------------------------------------------------------
# Broadcaster state (no zenoh)
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class _Feed:
    r: float
    psi_rad: float
    n: int
    ok: bool
    reason: str


class SpatBroadcaster:
    """Mean field and SPaT messages from screened phases; usable without zenoh.

    Call :meth:`take_phases` with drained payloads, then :meth:`tick` once per period. Not
    locked: owned by the publishing loop's thread.
    """

    def __init__(
        self,
        specs: Sequence[IntersectionSignalSpec],
        timing: SpatTimingParams,
        *,
        feed_timeout_ns: int,
        max_skew_ns: int = 50_000_000,
        sender_id: str = "spat",
    ) -> None:
        if feed_timeout_ns <= 0:
            raise ValueError(f"feed_timeout_ns={feed_timeout_ns} must be > 0")
        self.specs = tuple(specs)
        self.timing = timing
        self.sender_id = wire.validate_id(sender_id, "sender id")
        self.feed_timeout_ns = feed_timeout_ns
        self.filter = wire.ReceiveFilter(max_age_ns=feed_timeout_ns, max_skew_ns=max_skew_ns)
        self.phases: dict[str, wire.PhaseMsg] = {}
        self.last_valid_ns: int | None = None
        """Silence clock when the last phase was accepted [ns]."""
        self.failsafe = True
        self.failsafe_reason = "no phase received yet"
        self.revision = {s.intersection_id: 0 for s in self.specs}
        self.seq = {s.intersection_id: 0 for s in self.specs}
        self.counts: dict[str, int] = dict.fromkeys(
            ("ticks", "normal", "failsafe", "refused", "errors", "feed_lost", "feed_recovered"), 0
        )

    # ------------------------------------------------------------------ inputs
    def take_phases(
        self, items: Sequence[tuple[str, bytes]], now_ns: int, *, silence_ns: int | None = None
    ) -> int:
        """Screen payloads at feed time ``now_ns``; keep the latest accepted phase per vehicle.

        ``silence_ns`` (default ``now_ns``) is the time on the clock feed silence is measured
        on (:meth:`FeedClock.silence_ns`). Returns the number accepted."""
        accepted = 0
        for key, payload in items:
            msg = self.filter.accept(key, payload, now_ns)
            if not isinstance(msg, wire.PhaseMsg):
                continue
            accepted += 1
            old = self.phases.get(msg.vehicle_id)
            if old is None or msg.stamp_ns >= old.stamp_ns:
                self.phases[msg.vehicle_id] = msg
            self.last_valid_ns = now_ns if silence_ns is None else silence_ns
        return accepted

    def mean_field(self, now_ns: int) -> tuple[float, float, int]:
        """``(r, Psi wrapped to [0, 2pi), n)`` over the vehicles' phases moved to ``now_ns``.

        Phases older than the feed timeout (vehicles gone) are forgotten."""
        thetas = []
        for vid in list(self.phases):
            p = self.phases[vid]
            moved = wire.advance_phase(
                p.phase_rad,
                p.stamp_ns,
                now_ns,
                p.omega_rad_s,
                self.feed_timeout_ns,
                max_skew_ns=self.filter.max_skew_ns,
            )
            if moved is None:
                del self.phases[vid]
                continue
            thetas.append(moved)
        r, psi = order_parameter(thetas)
        return r, wire.wrap_phase(psi), len(thetas)

    def _feed(self, now_ns: int, silence_ns: int) -> _Feed:
        r, psi, n = self.mean_field(now_ns)
        if self.last_valid_ns is None:
            return _Feed(r, psi, n, False, "no phase received yet")
        silent_ns = silence_ns - self.last_valid_ns
        if n == 0 or silent_ns > self.feed_timeout_ns:
            return _Feed(
                r,
                psi,
                n,
                False,
                f"no valid phase for {silent_ns / 1e6:.0f} ms "
                f"(limit {self.feed_timeout_ns / 1e6:.0f} ms)",
            )
        if r < self.timing.min_coherence:
            return _Feed(
                r,
                psi,
                n,
                False,
                f"coherence r={r:.3f} below min_coherence={self.timing.min_coherence} "
                f"over {n} vehicles",
            )
        return _Feed(r, psi, n, True, "")

    # ------------------------------------------------------------------ output
    def tick(self, now_ns: int, *, silence_ns: int | None = None) -> list[SpatWireMsg]:
        """One message per intersection for feed time ``now_ns`` (checked; failsafe if needed).

        ``silence_ns`` as in :meth:`take_phases`."""
        self.counts["ticks"] += 1
        feed = self._feed(now_ns, now_ns if silence_ns is None else silence_ns)
        if feed.ok and self.failsafe:
            self.counts["feed_recovered"] += 1
            LOG.info(
                "phase feed recovered: r=%.3f Psi=%.3f rad over %d vehicles; broadcasting SPaT",
                feed.r,
                feed.psi_rad,
                feed.n,
            )
            self._bump_revisions()
        elif not feed.ok and (not self.failsafe or self.counts["ticks"] == 1):
            if not self.failsafe:
                self.counts["feed_lost"] += 1
                self._bump_revisions()
            LOG.warning("phase feed lost: %s; broadcasting flashing-red failsafe", feed.reason)
        self.failsafe = not feed.ok
        if not feed.ok:
            self.failsafe_reason = feed.reason
        now_s = now_ns * 1e-9
        out = []
        for spec in self.specs:
            iid = spec.intersection_id
            rev = self.revision[iid]
            failsafe = True
            msg = failsafe_spat([spec], now_s, rev)
            if feed.ok:
                try:
                    candidate = build_spat([spec], self.timing, feed.psi_rad, feed.r, now_s, rev)
                    assert_no_conflicting_greens(candidate, [spec])
                except ConflictingGreensError as exc:
                    self.counts["refused"] += 1
                    LOG.error("%s: refusing SPaT with conflicting greens (%s); failsafe", iid, exc)
                except Exception:  # the loop must keep broadcasting (the failsafe)
                    self.counts["errors"] += 1
                    LOG.exception("%s: SPaT derivation failed; failsafe", iid)
                else:
                    msg = candidate
                    failsafe = candidate.intersections[0].status == FAILSAFE_STATUS
            self.counts["failsafe" if failsafe else "normal"] += 1
            out.append(
                SpatWireMsg(
                    sender_id=self.sender_id,
                    seq=self.seq[iid],
                    stamp_ns=now_ns,
                    intersection_id=iid,
                    failsafe=failsafe,
                    coherence_r=feed.r,
                    mean_phase_rad=feed.psi_rad,
                    n_phases=feed.n,
                    spat=msg,
                )
            )
            self.seq[iid] += 1
        return out

    def _bump_revisions(self) -> None:
        for iid in self.revision:
            self.revision[iid] = next_revision(self.revision[iid])

    def report(self) -> dict[str, Any]:
        """Counters for the process report."""
        return {
            "counts": dict(self.counts),
            "phase_rx": self.filter.summary(),
            "failsafe": self.failsafe,
            "failsafe_reason": self.failsafe_reason if self.failsafe else None,
            "vehicles": len(self.phases),
        }


class SpatAudit:
    """Checks every SPaT payload the broadcaster publishes, decoded as a receiver would.

    :meth:`record` decodes the published bytes with ``registry`` (``wire.decode``: the key must
    match the message) and counts, per intersection: ``messages``, ``normal``,
    ``all_red_flash`` (failsafe status bits and every signal group's current event
    flashing red) and ``conflicting_green_messages``: messages in which two groups that conflict
    in ``specs`` (the design's conflict relation, :func:`signal_specs`) are announced in a
    proceed state (:data:`~core.spat.PROCEED_STATES`) over a common interval, now or
    in a future event (:func:`~core.spat.conflicting_green_pairs`). The broadcaster
    refuses such a message before publishing it, so this count must stay 0; the first finding
    is kept for the report. A payload that does not decode is counted in ``undecodable``."""

    def __init__(
        self, specs: Sequence[IntersectionSignalSpec], registry: wire.Registry = wire.REGISTRY
    ) -> None:
        self.specs = tuple(specs)
        self.registry = registry
        self.per_intersection: dict[str, dict[str, int]] = {
            s.intersection_id: dict.fromkeys(
                ("messages", "normal", "all_red_flash", "conflicting_green_messages"), 0
            )
            for s in self.specs
        }
        self.undecodable = 0
        self.first_conflict: str | None = None

    def record(self, key: str, payload: bytes) -> list[ConflictFinding]:
        """Count one published payload; return the conflicts found in it (empty if safe)."""
        try:
            msg = wire.decode(key, payload, registry=self.registry)
        except wire.WireError as exc:
            self.undecodable += 1
            LOG.error("published SPaT on %s does not decode: %s", key, exc)
            return []
        if not isinstance(msg, SpatWireMsg) or msg.intersection_id not in self.per_intersection:
            self.undecodable += 1
            LOG.error("published payload on %s is not the SPaT of a known intersection", key)
            return []
        counts = self.per_intersection[msg.intersection_id]
        counts["messages"] += 1
        found = conflicting_green_pairs(msg.spat, self.specs)
        if found:
            counts["conflicting_green_messages"] += 1
            if self.first_conflict is None:
                f = found[0]
                self.first_conflict = (
                    f"{msg.intersection_id} seq {msg.seq}: groups {f.signal_group_a} "
                    f"({f.state_a}) and {f.signal_group_b} ({f.state_b}) from {f.from_s:+.1f} s "
                    f"to {f.to_s:+.1f} s"
                )
            LOG.error("published SPaT with conflicting greens: %s", found)
        if all(
            ist.status == FAILSAFE_STATUS
            and all(ms.state_time_speed[0].event_state == FLASHING_RED for ms in ist.states)
            for ist in msg.spat.intersections
        ):
            counts["all_red_flash"] += 1
        else:
            counts["normal"] += 1
        return found

    def report(self) -> dict[str, Any]:
        """Totals and per-intersection counts (JSON-ready)."""
        totals = {
            k: sum(c[k] for c in self.per_intersection.values())
            for k in ("messages", "normal", "all_red_flash", "conflicting_green_messages")
        }
        return {
            **totals,
            "undecodable": self.undecodable,
            "first_conflict": self.first_conflict,
            "per_intersection": {k: dict(v) for k, v in self.per_intersection.items()},
        }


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


def run_spat(
    opts: SpatConfig,
    stop: threading.Event,
    *,
    on_ready: Callable[[], None] | None = None,
) -> dict[str, Any]:
    """Run the broadcaster until ``stop`` is set; return its counters.

    Once a plant is alive it fetches the plant's design (served before the plant's token) and
    raises :class:`runtime.design_check.DesignMismatch` unless it has the own scenario's hash
    (the plant waits for the broadcaster before its step 0; without a plant, e.g. a feed of
    phases from elsewhere, there is no design to check)."""
    import zenoh

    from core.scenario import load_scenario
    from runtime.design_check import check_design, fetch_design
    from runtime.session import session_config
    from runtime.zenoh_io import ZenohNode

    register_wire_model()
    scenario = load_scenario(opts.scenario)
    dsg = design(scenario)
    node_cfg = _node_config(opts)
    specs = signal_specs(dsg, region=node_cfg.region)
    timing = timing_params(dsg, scenario, node_cfg)
    checked = False
    bc = SpatBroadcaster(
        specs,
        timing,
        feed_timeout_ns=round(opts.feed_timeout_ms * 1e6),
        max_skew_ns=round(opts.max_skew_ms * 1e6),
        sender_id=opts.node_id,
    )
    audit = SpatAudit(specs)
    clock = FeedClock(opts.clock)
    net = opts.network
    period_s = 1.0 / opts.rate_hz
    store = _LatestStore()
    queries: queue.Queue[Any] = queue.Queue()
    q_counts = {"queries": 0, "replies": 0, "query_errors": 0}
    sent = 0
    late_ticks = 0
    responder = threading.Thread(
        target=_serve_queries, args=(queries, store, q_counts), name="spat-queries", daemon=True
    )
    with ZenohNode(session_config(opts.connect, opts.zenoh_config)) as node:
        inbox = node.inbox(wire.phase_subscription(net))
        plants = node.presence(wire.alive_subscription(net, "plant"))
        pubs = {
            s.intersection_id: node.publisher(
                wire.spat_key(net, s.intersection_id),
                congestion_control=zenoh.CongestionControl.DROP,
                priority=zenoh.Priority.DATA_HIGH,
            )
            for s in specs
        }
        queryable = node.session.declare_queryable(f"kv2x/{net}/spat/*", queries.put, complete=True)
        responder.start()
        try:
            node.token(wire.alive_key(net, "spat", opts.node_id))
            LOG.info(
                "spat broadcaster up: network %s, %d intersections, %.3g Hz, feed timeout %g ms, "
                "clock %s",
                net,
                len(specs),
                opts.rate_hz,
                opts.feed_timeout_ms,
                opts.clock,
            )
            if on_ready is not None:
                on_ready()
            next_tick = time.monotonic()
            while not stop.is_set():
                if not checked and plants.alive_ids("plant"):  # its design is served first
                    check_design(f"spat {opts.node_id}", scenario, opts.scenario,
                                 fetch_design(node.session, net, opts.design_timeout_s, stop),
                                 net)
                    checked = True
                items = [(i.key_expr, i.payload) for i in inbox.drain()]
                if opts.clock == "sim":
                    _observe_stamps(clock, items)
                now_ns = clock.now_ns()
                quiet_ns = clock.silence_ns(now_ns)
                bc.take_phases(items, now_ns, silence_ns=quiet_ns)
                for msg in bc.tick(now_ns, silence_ns=quiet_ns):
                    key = wire.spat_key(net, msg.intersection_id)
                    payload = wire.encode(msg)
                    pubs[msg.intersection_id].put(payload)
                    store.put(key, payload)
                    audit.record(key, payload)
                    sent += 1
                next_tick += period_s
                wait_s = next_tick - time.monotonic()
                if wait_s < 0.0:  # overran: restart the schedule rather than burst
                    late_ticks += 1
                    next_tick = time.monotonic()
                    wait_s = 0.0
                stop.wait(wait_s)
            LOG.info("spat broadcaster stopping after %d messages", sent)
        finally:
            queryable.undeclare()
            queries.put(None)
            responder.join(timeout=5.0)
        rep = bc.report()
        rep["inbox"] = dict(inbox.counts)
        rep["audit"] = audit.report()
    rep.update(
        sent=sent, late_ticks=late_ticks, clock=opts.clock, rate_hz=opts.rate_hz, **q_counts
    )
    return rep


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
    :mod:`runtime.process_config`); ConfigError naming a bad one (the broadcaster's timing
    choices are checked by :func:`_node_config`)."""
    from runtime.design_check import scenario_loads
    from runtime.session import zenoh_config_loads

    return load_config(
        SpatConfig, cli=args, env=env, checks=(_node_config, scenario_loads, zenoh_config_loads)
    )


def _run(args: argparse.Namespace) -> int:
    from core.design import DesignError
    from core.scenario import ScenarioError, load_scenario
    from runtime.session import warn_if_plaintext

    try:
        opts = options(args, os.environ)
    except ConfigError as exc:
        print(f"kv2x spat: error: {exc}", file=sys.stderr)
        return 2
    logging.basicConfig(
        level=opts.log_level, format="%(asctime)s %(name)s %(levelname)s %(message)s"
    )
    try:
        scenario = load_scenario(opts.scenario)
        dsg = design(scenario)
        timing = timing_params(dsg, scenario, _node_config(opts))  # fail early: unusable timing
        for spec in signal_specs(dsg):
            derive_windows(spec, timing)
    except (ValueError, ScenarioError, DesignError) as exc:
        print(f"kv2x spat: error: scenario {opts.scenario!r}: {exc}",
              file=sys.stderr)
        return 2
    warn_if_plaintext("spat", opts.connect, opts.zenoh_config)
    import zenoh

    from runtime.design_check import DesignMismatch

    try:
        with stop_on_signals() as stop:
            rep = run_spat(opts, stop)
    except zenoh.ZError as exc:
        LOG.error("spat broadcaster could not open a session on %s: %s", opts.connect, exc)
        return 1
    except DesignMismatch as exc:
        print(f"kv2x spat: error: {exc}", file=sys.stderr)
        return 2
    if opts.report is not None:
        write_json_atomic(opts.report, rep)
    return 0


COMMAND = Subcommand(
    "spat", "Broadcast SPaT from the mean phase.",
    "broadcast SPaT derived from the vehicles' mean phase",
    _add_arguments, _run,
)
build_parser, register, main = COMMAND.build_parser, COMMAND.register, COMMAND.main


if __name__ == "__main__":
    sys.exit(main())
