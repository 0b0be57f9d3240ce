"""Thin Eclipse Zenoh adapter: config, inboxes, publishers, liveliness, clean shutdown.

The only module of ``agent`` that imports zenoh. Rules it follows (CONVENTIONS.md, Zenoh):

* Callbacks only store bytes under a lock (:class:`PeerPhaseInbox`) or update a set
  (:class:`PresenceTracker`); parsing, filtering and control run in the caller's loop thread.
* Phase publishers drop under congestion, are express and REAL_TIME
  (:func:`declare_phase_publisher`).
* Everything declared is undeclared before the session closes (:class:`ZenohNode`).

Typical agent use::

    conf = make_config("client", connect=["tcp/127.0.0.1:7447"])
    with ZenohNode(conf) as node:
        inbox = node.inbox(wire.phase_subscription("net", "I11"))
        pub = node.phase_publisher(wire.phase_key("net", "I11", "v7"))
        node.token(wire.alive_key("net", "agent", "v7"))
        while running:
            for item in inbox.drain():
                msg = rx_filter.accept(item.key_expr, item.payload, time.time_ns())
            ...
            pub.publish(phase_msg)
"""

from __future__ import annotations

import json
import random
import re
import threading
import time
from collections import deque
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from types import TracebackType
from typing import Any, Final, Literal, NamedTuple, Protocol

import zenoh

import wire
from runtime.endpoints import validate_endpoint
from runtime.process import SessionOpenError

__all__ = [
    "InboxItem",
    "LatestValueInbox",
    "LinkImpairment",
    "MessagePublisher",
    "PeerPhaseInbox",
    "PresenceToken",
    "PresenceTracker",
    "ZenohNode",
    "declare_phase_publisher",
    "declare_presence",
    "make_config",
    "validate_endpoint",
    "wait_matching",
]

Mode = Literal["peer", "client", "router"]
_MODES: frozenset[str] = frozenset({"peer", "client", "router"})

RECONNECT_RETRY: Final = {
    "period_init_ms": 250, "period_max_ms": 1000, "period_increase_factor": 2,
}
"""``connect/retry`` of client sessions (unless their config file sets one)."""


def make_config(
    mode: Mode,
    connect: Sequence[str] = (),
    listen: Sequence[str] = (),
    *,
    multicast_scouting: bool = False,
    gossip: bool = False,
    lease_ms: int | None = None,
    base: zenoh.Config | None = None,
) -> zenoh.Config:
    """A zenoh config built with ``insert_json5`` (start from ``base`` if given, e.g. a file).

    Scouting (multicast and gossip) is off unless asked for, so tests stay on loopback and
    sessions meet only through explicit ``connect``/``listen`` endpoints. ``lease_ms`` sets
    ``transport/link/tx/lease`` (how fast a silent peer, and its liveliness tokens, expire).
    """
    if mode not in _MODES:
        raise ValueError(f"mode {mode!r} is not one of {sorted(_MODES)}")
    for endpoint in (*connect, *listen):
        validate_endpoint(endpoint)
    if lease_ms is not None and lease_ms <= 0:
        raise ValueError(f"lease_ms={lease_ms} must be > 0")
    conf = base if base is not None else zenoh.Config()
    conf.insert_json5("mode", json.dumps(mode))
    if connect or base is None:
        conf.insert_json5("connect/endpoints", json.dumps(list(connect)))
    if listen or base is None:
        conf.insert_json5("listen/endpoints", json.dumps(list(listen)))
    conf.insert_json5("scouting/multicast/enabled", json.dumps(bool(multicast_scouting)))
    conf.insert_json5("scouting/gossip/enabled", json.dumps(bool(gossip)))
    if lease_ms is not None:
        conf.insert_json5("transport/link/tx/lease", json.dumps(int(lease_ms)))
    if mode == "client" and json.loads(conf.get_json("connect/retry")) is None:
        # a lost router is retried every 0.25 s, backing off to 1 s (zenoh's default backs off
        # to 4 s): a restarted roadside router is found again within about a second
        conf.insert_json5("connect/retry", json.dumps(RECONNECT_RETRY))
    return conf


# --------------------------------------------------------------------------------------------
# Inbox
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class LinkImpairment:
    """Latency and loss injected on receive (seeded, reproducible).

    Each received sample is lost with probability ``loss_prob``; otherwise it becomes visible to
    :meth:`PeerPhaseInbox.drain` at ``arrival + fixed_latency_ns + U(0, jitter_ns)``.
    """

    fixed_latency_ns: int = 0
    jitter_ns: int = 0
    loss_prob: float = 0.0
    seed: int = 0

    def __post_init__(self) -> None:
        if self.fixed_latency_ns < 0 or self.jitter_ns < 0:
            raise ValueError(
                f"fixed_latency_ns={self.fixed_latency_ns} and jitter_ns={self.jitter_ns} "
                "must be >= 0"
            )
        if not 0.0 <= self.loss_prob <= 1.0:
            raise ValueError(f"loss_prob={self.loss_prob} must be in [0, 1]")


class InboxItem(NamedTuple):
    """The latest payload of one key, as :meth:`PeerPhaseInbox.drain` returns it."""

    key_expr: str
    payload: bytes
    arrival_ns: int
    """When the callback stored it (inbox clock) [ns]."""
    release_ns: int
    """When it became visible (arrival plus injected latency) [ns]."""


class _SampleLike(Protocol):
    @property
    def key_expr(self) -> Any: ...

    @property
    def payload(self) -> Any: ...


class PeerPhaseInbox:
    """Latest-value store per key, filled by a zenoh callback, emptied by :meth:`drain`.

    The callback only copies the payload bytes and the arrival time under a lock; it never
    parses, publishes or blocks. Bounded: at most ``max_keys`` keys (new keys beyond are counted
    as ``overflow`` and dropped) and, with an impairment, ``max_pending_per_key`` samples in
    flight per key (oldest superseded first).

    ``clock_ns`` is the inbox clock (default ``time.time_ns``, the clock of ``stamp_ns``); tests
    may inject another. Counters in :attr:`counts`: ``received``, ``lost`` (injected),
    ``superseded`` (replaced before being drained), ``overflow``, ``callback_errors``.
    """

    def __init__(
        self,
        session: zenoh.Session | None,
        key_expr: str,
        *,
        impairment: LinkImpairment | None = None,
        clock_ns: Callable[[], int] = time.time_ns,
        max_keys: int = 4096,
        max_pending_per_key: int = 64,
        keep_all: bool = False,
    ) -> None:
        if max_keys <= 0 or max_pending_per_key <= 0:
            raise ValueError(
                f"max_keys={max_keys} and max_pending_per_key={max_pending_per_key} must be > 0"
            )
        self.key_expr = key_expr
        self._impairment = impairment
        self._rng = random.Random(impairment.seed if impairment else 0)
        self._clock_ns = clock_ns
        self._max_keys = max_keys
        #: Deliver every payload of a key (up to ``max_pending_per_key`` in flight), not only
        #: the latest: for keys on which another sender could publish, so that a forged
        #: message cannot replace the genuine one before the receiver has screened both.
        self.keep_all = keep_all
        self._max_pending = max_pending_per_key if (impairment or keep_all) else 1
        self._lock = threading.Lock()
        self._arrived = threading.Condition(self._lock)
        self._pending: dict[str, deque[InboxItem]] = {}
        self.counts: dict[str, int] = dict.fromkeys(
            ("received", "lost", "superseded", "overflow", "callback_errors"), 0
        )
        self._subscriber: zenoh.Subscriber[Any] | None = None
        self._extra: dict[str, zenoh.Subscriber[Any]] = {}
        if session is not None:
            self._subscriber = session.declare_subscriber(key_expr, self._on_sample)

    # -- zenoh thread ------------------------------------------------------------------------
    def _on_sample(self, sample: _SampleLike) -> None:
        try:
            self.offer(str(sample.key_expr), sample.payload.to_bytes())
        except Exception:  # never let an exception escape into zenoh's thread
            with self._lock:
                self.counts["callback_errors"] += 1

    def offer(self, key_expr: str, payload: bytes) -> None:
        """Store one received payload (what the callback does; usable without zenoh)."""
        arrival = self._clock_ns()
        with self._lock:
            self.counts["received"] += 1
            imp = self._impairment
            release = arrival
            if imp is not None:
                if imp.loss_prob > 0.0 and self._rng.random() < imp.loss_prob:
                    self.counts["lost"] += 1
                    self._arrived.notify_all()
                    return
                release += imp.fixed_latency_ns
                if imp.jitter_ns:
                    release += self._rng.randint(0, imp.jitter_ns)
            queue = self._pending.get(key_expr)
            if queue is None:
                if len(self._pending) >= self._max_keys:
                    self.counts["overflow"] += 1
                    self._arrived.notify_all()
                    return
                queue = self._pending[key_expr] = deque()
            if len(queue) >= self._max_pending:
                queue.popleft()
                self.counts["superseded"] += 1
            queue.append(InboxItem(key_expr, payload, arrival, release))
            self._arrived.notify_all()

    # -- control-loop thread -----------------------------------------------------------------
    def drain(self, now_ns: int | None = None) -> list[InboxItem]:
        """Pop, per key, the latest payload released by ``now_ns`` (default: the inbox clock);
        with ``keep_all`` every released payload, in release order.

        Items still "in flight" (release time after ``now_ns``) stay for a later drain. Among
        several released items of one key, the one released last wins (the others count as
        ``superseded``), as a receiver's latest-value store would see them.
        """
        now = self._clock_ns() if now_ns is None else now_ns
        out: list[InboxItem] = []
        with self._lock:
            for key in list(self._pending):
                queue = self._pending[key]
                released = [item for item in queue if item.release_ns <= now]
                if not released:
                    continue
                if len(released) == len(queue):
                    del self._pending[key]
                else:
                    self._pending[key] = deque(i for i in queue if i.release_ns > now)
                if self.keep_all:  # every one, in release order (ties: arrival order)
                    order = sorted(enumerate(released), key=lambda ie: (ie[1].release_ns, ie[0]))
                    out.extend(item for _, item in order)
                    continue
                # last released wins; ties go to the later arrival (queue order)
                latest = max(enumerate(released), key=lambda ie: (ie[1].release_ns, ie[0]))[1]
                self.counts["superseded"] += len(released) - 1
                out.append(latest)
        return out

    def pending(self) -> int:
        """Number of stored items not drained yet (released or in flight)."""
        with self._lock:
            return sum(len(q) for q in self._pending.values())

    def wait_for_arrival(self, timeout_s: float) -> bool:
        """Block until something is stored (or was and is not drained yet); False on timeout.

        For event-driven loops and tests; not for the callback.
        """
        with self._arrived:
            return self._arrived.wait_for(lambda: bool(self._pending), timeout=timeout_s)

    def wait_received(self, count: int, timeout_s: float) -> bool:
        """Block until ``counts["received"] >= count`` (lost ones included); False on timeout."""
        with self._arrived:
            return self._arrived.wait_for(
                lambda: self.counts["received"] >= count, timeout=timeout_s
            )

    def subscribe(self, session: zenoh.Session, key_expr: str) -> None:
        """Feed one more key expression into this inbox (one callback subscriber per key
        expression; a key expression already subscribed is left alone). Control-loop thread
        only; undeclared by :meth:`unsubscribe` or :meth:`close`."""
        if key_expr in self._extra:
            return
        self._extra[key_expr] = session.declare_subscriber(key_expr, self._on_sample)

    def unsubscribe(self, key_expr: str) -> None:
        """Undeclare a subscriber added by :meth:`subscribe` (no-op if absent); items already
        stored stay."""
        sub = self._extra.pop(key_expr, None)
        if sub is not None:
            sub.undeclare()

    @property
    def subscriptions(self) -> frozenset[str]:
        """Key expressions added by :meth:`subscribe`."""
        return frozenset(self._extra)

    def close(self) -> None:
        """Undeclare the subscribers (idempotent)."""
        sub, self._subscriber = self._subscriber, None
        if sub is not None:
            sub.undeclare()
        for key in list(self._extra):
            self.unsubscribe(key)


LatestValueInbox = PeerPhaseInbox
"""The inbox is not phase-specific (agents also use it for their ``state`` key)."""


# --------------------------------------------------------------------------------------------
# Publishers
# --------------------------------------------------------------------------------------------


def declare_phase_publisher(session: zenoh.Session, key_expr: str) -> zenoh.Publisher:
    """Publisher for phase beacons: drop under congestion (a newer phase is coming), express
    (no batching delay), REAL_TIME priority."""
    return session.declare_publisher(
        key_expr,
        congestion_control=zenoh.CongestionControl.DROP,
        express=True,
        priority=zenoh.Priority.REAL_TIME,
    )


class MessagePublisher:
    """A publisher that sends :func:`wire.encode` of messages."""

    def __init__(self, publisher: zenoh.Publisher, key_expr: str) -> None:
        self.key_expr = key_expr
        self._publisher: zenoh.Publisher | None = publisher
        self.sent = 0

    @property
    def publisher(self) -> zenoh.Publisher:
        if self._publisher is None:
            raise RuntimeError(f"publisher on {self.key_expr!r} is closed")
        return self._publisher

    def publish(self, msg: wire.Message) -> None:
        """Encode and put ``msg`` (non-blocking for DROP publishers)."""
        self.put(wire.encode(msg))

    def put(self, payload: bytes) -> None:
        """Put raw bytes (tests use this to send malformed payloads)."""
        self.publisher.put(payload)
        self.sent += 1

    def wait_matching(self, timeout_s: float) -> bool:
        """See :func:`wait_matching`."""
        return wait_matching(self.publisher, timeout_s)

    def close(self) -> None:
        """Undeclare (idempotent)."""
        pub, self._publisher = self._publisher, None
        if pub is not None:
            pub.undeclare()


def wait_matching(publisher: zenoh.Publisher, timeout_s: float) -> bool:
    """Wait until at least one subscriber matches ``publisher``; False on timeout.

    Subscriptions take a moment to propagate through a router; a publisher that must not lose
    its first messages (tests, one-shot announcements) waits here instead of sleeping.
    """
    matched = threading.Event()

    def on_status(status: zenoh.MatchingStatus) -> None:
        if status.matching:
            matched.set()

    listener = publisher.declare_matching_listener(on_status)
    try:
        if _matching_now(publisher):
            return True
        return matched.wait(timeout_s)
    finally:
        listener.undeclare()


def _matching_now(publisher: zenoh.Publisher) -> bool:
    status: Any = publisher.matching_status
    return bool(getattr(status, "matching", status))


# --------------------------------------------------------------------------------------------
# Liveliness
# --------------------------------------------------------------------------------------------


def declare_presence(session: zenoh.Session, key_expr: str) -> zenoh.LivelinessToken:
    """Liveliness token (e.g. :func:`wire.alive_key`); it vanishes with the session."""
    return session.liveliness().declare_token(key_expr)


class PresenceToken:
    """A liveliness token whose :meth:`undeclare` is idempotent (the owner may undeclare early)."""

    def __init__(self, token: zenoh.LivelinessToken, key_expr: str) -> None:
        self.key_expr = key_expr
        self._token: zenoh.LivelinessToken | None = token

    @property
    def declared(self) -> bool:
        return self._token is not None

    def undeclare(self) -> None:
        """Withdraw the token (peers see a DELETE); idempotent."""
        tok, self._token = self._token, None
        if tok is not None:
            tok.undeclare()

    close = undeclare


class PresenceTracker:
    """Set of alive liveliness keys under a pattern (history: tokens declared earlier count).

    The callback only adds/removes the key under a lock and notifies waiters.
    """

    def __init__(self, session: zenoh.Session | None, key_expr: str) -> None:
        self.key_expr = key_expr
        self._lock = threading.Lock()
        self._changed = threading.Condition(self._lock)
        self._alive: set[str] = set()
        self.events = 0
        self._subscriber: zenoh.Subscriber[Any] | None = None
        self._extra: dict[str, zenoh.Subscriber[Any]] = {}
        if session is not None:
            self._subscriber = session.liveliness().declare_subscriber(
                key_expr, self._on_sample, history=True
            )

    def _on_sample(self, sample: zenoh.Sample) -> None:
        self.update(str(sample.key_expr), alive=sample.kind == zenoh.SampleKind.PUT)

    def update(self, key_expr: str, *, alive: bool) -> None:
        """Record a token appearing or disappearing (what the callback does)."""
        with self._changed:
            if alive:
                self._alive.add(key_expr)
            else:
                self._alive.discard(key_expr)
            self.events += 1
            self._changed.notify_all()

    def alive(self) -> frozenset[str]:
        """Alive key expressions now."""
        with self._lock:
            return frozenset(self._alive)

    def alive_ids(self, role: str | None = None) -> frozenset[str]:
        """Ids of alive ``kv2x/<net>/alive/<role>/<id>`` tokens (of one role if given)."""
        out = set()
        for key in self.alive():
            try:
                parsed = wire.parse_key(key)
            except wire.WireError:
                continue
            if parsed.kind is wire.KeyKind.ALIVE and role in (None, parsed.ids["role"]):
                out.add(parsed.ids["id"])
        return frozenset(out)

    def wait_until(self, predicate: Callable[[frozenset[str]], bool], timeout_s: float) -> bool:
        """Block until ``predicate(alive keys)`` holds; False on timeout."""
        with self._changed:
            return self._changed.wait_for(
                lambda: predicate(frozenset(self._alive)), timeout=timeout_s
            )

    def close(self) -> None:
        """Undeclare the liveliness subscriber (idempotent)."""
        sub, self._subscriber = self._subscriber, None
        if sub is not None:
            sub.undeclare()


# --------------------------------------------------------------------------------------------
# Session owner
# --------------------------------------------------------------------------------------------


_RUST_LOCATION = re.compile(r"\s+at \S+\.rs:\d+\.?\s*$")


def _session_error(conf: zenoh.Config, exc: Exception) -> str:
    """One line for a failed ``zenoh.open``: the endpoints tried and zenoh's reason (without
    its source location)."""
    try:
        endpoints = ", ".join(json.loads(conf.get_json("connect/endpoints"))) or "none"
    except Exception:  # the message must not fail over an odd config
        endpoints = "?"
    reason = _RUST_LOCATION.sub("", str(exc)).strip()
    return f"setting 'connect' (--connect {endpoints}): cannot open a Zenoh session: {reason}"


class ZenohNode:
    """Owns a session and everything declared through it; closes all in reverse order.

    Use as a context manager, or call :meth:`close` (idempotent) in a ``finally``.
    """

    def __init__(self, conf: zenoh.Config) -> None:
        try:
            self.session: zenoh.Session = zenoh.open(conf)
        except zenoh.ZError as exc:
            raise SessionOpenError("connect", _session_error(conf, exc)) from None
        self._owned: list[Any] = []
        self._closed = False

    def __enter__(self) -> ZenohNode:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()

    def _check_open(self) -> None:
        if self._closed:
            raise RuntimeError("ZenohNode is closed")

    def _own(self, obj: Any) -> Any:
        self._owned.append(obj)
        return obj

    def phase_publisher(self, key_expr: str) -> MessagePublisher:
        """Phase beacon publisher (DROP, express, REAL_TIME)."""
        self._check_open()
        pub = MessagePublisher(declare_phase_publisher(self.session, key_expr), key_expr)
        self._own(pub)
        return pub

    def publisher(
        self,
        key_expr: str,
        *,
        congestion_control: zenoh.CongestionControl = zenoh.CongestionControl.DROP,
        priority: zenoh.Priority = zenoh.Priority.DATA,
        express: bool = False,
    ) -> MessagePublisher:
        """Message publisher with explicit QoS (e.g. commands: ``priority=INTERACTIVE_HIGH``,
        ``express=True``)."""
        self._check_open()
        raw = self.session.declare_publisher(
            key_expr, congestion_control=congestion_control, priority=priority, express=express
        )
        pub = MessagePublisher(raw, key_expr)
        self._own(pub)
        return pub

    def inbox(self, key_expr: str, **kwargs: Any) -> PeerPhaseInbox:
        """A :class:`PeerPhaseInbox` on ``key_expr`` (kwargs as its constructor)."""
        self._check_open()
        box = PeerPhaseInbox(self.session, key_expr, **kwargs)
        self._own(box)
        return box

    def connected(self) -> bool:
        """The session is connected to at least one router (a client's link to the roadside
        router); False while a lost router is being retried."""
        self._check_open()
        return bool(self.session.info.routers_zid())

    def token(self, key_expr: str) -> PresenceToken:
        """Declare a liveliness token, undeclared on close (or earlier by the caller)."""
        self._check_open()
        tok = PresenceToken(declare_presence(self.session, key_expr), key_expr)
        self._own(tok)
        return tok

    def presence(self, key_expr: str) -> PresenceTracker:
        """A :class:`PresenceTracker` on ``key_expr``."""
        self._check_open()
        tracker = PresenceTracker(self.session, key_expr)
        self._own(tracker)
        return tracker

    def close(self) -> None:
        """Undeclare everything (reverse order), then close the session. Idempotent."""
        if self._closed:
            return
        self._closed = True
        errors: list[BaseException] = []
        for obj in reversed(self._owned):
            try:
                if hasattr(obj, "close"):
                    obj.close()
                else:
                    obj.undeclare()
            except Exception as exc:  # keep closing the rest
                errors.append(exc)
        self._owned.clear()
        self.session.close()
        if errors:
            raise errors[0]
