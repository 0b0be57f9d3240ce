"""Receive side of the Zenoh adapter: :class:`PeerPhaseInbox`, a bounded store filled by a
zenoh callback and drained by the caller's loop, with an optional seeded
:class:`LinkImpairment` (latency, jitter, loss).

The callback only stores bytes and the arrival time under a lock; parsing, filtering and
control run in the caller's loop thread (CONVENTIONS.md, Zenoh). zenoh's receiving thread runs
it itself (``indirect=False``), not a Python thread of the subscriber's own fed through a
channel (zenoh-python's default): one thread wake-up less per sample, and no unbounded
channel filling up while the loop thread holds the GIL.
"""

from __future__ import annotations

import random
import threading
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, NamedTuple, Protocol

import zenoh

__all__ = ["InboxItem", "LinkImpairment", "PeerPhaseInbox"]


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
        remote_only: bool = False,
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
        #: Only samples from other sessions (zenoh's ``allowed_origin=Locality.REMOTE``): an
        #: agent's phase subscription then does not hand it back its own phase every step
        #: (one callback, decode and screening per step that it would only discard).
        self.remote_only = remote_only
        self._max_pending = max_pending_per_key if (impairment or keep_all) else 1
        self._lock = threading.Lock()
        self._arrived = threading.Condition(self._lock)
        self._pending: dict[str, deque[InboxItem]] = {}
        self._stored = 0
        """Items in :attr:`_pending` (released or in flight)."""
        self._wake_at = 1
        """Stored items at which an arrival wakes the waiter (:meth:`wait_for_count`)."""
        self.counts: dict[str, int] = dict.fromkeys(
            ("received", "lost", "superseded", "overflow", "callback_errors"), 0
        )
        self._subscriber: zenoh.Subscriber[Any] | None = None
        self._extra: dict[str, zenoh.Subscriber[Any]] = {}
        if session is not None:
            self._subscriber = self._declare(session, key_expr)

    def _declare(self, session: zenoh.Session, key_expr: str) -> zenoh.Subscriber[Any]:
        # indirect=False: zenoh's receiving thread runs the callback itself (under the GIL);
        # by default zenoh-python hands every sample to a Python thread of the subscriber's
        # own through a channel, one thread wake-up more per sample
        callback = zenoh.handlers.Callback(self._on_sample, indirect=False)
        if self.remote_only:
            return session.declare_subscriber(key_expr, callback,
                                              allowed_origin=zenoh.Locality.REMOTE)
        return session.declare_subscriber(key_expr, callback)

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
                self._stored -= 1
                self.counts["superseded"] += 1
            queue.append(InboxItem(key_expr, payload, arrival, release))
            self._stored += 1
            if self._stored >= self._wake_at:  # else the waiter wants more: let it sleep
                self._arrived.notify_all()

    # -- control-loop thread -----------------------------------------------------------------
    def drain(self, now_ns: int | None = None) -> list[InboxItem]:
        """Pop, per key, the latest payload released by ``now_ns`` (default: the inbox clock);
        with ``keep_all`` every released payload, in release order.

        Items still "in flight" (release time after ``now_ns``) stay for a later drain. Among
        several released items of one key, the one released last wins (the others count as
        ``superseded``), as a receiver's latest-value store would see them.
        """
        if self._impairment is None and now_ns is None:
            return self._drain_all()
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
                self._stored -= len(released)
                if self.keep_all:  # every one, in release order (ties: arrival order)
                    order = sorted(enumerate(released), key=lambda ie: (ie[1].release_ns, ie[0]))
                    out.extend(item for _, item in order)
                    continue
                # last released wins; ties go to the later arrival (queue order)
                latest = max(enumerate(released), key=lambda ie: (ie[1].release_ns, ie[0]))[1]
                self.counts["superseded"] += len(released) - 1
                out.append(latest)
        return out

    def _drain_all(self) -> list[InboxItem]:
        """:meth:`drain` without an impairment: every stored item was released when it was
        stored (release = arrival), so all of them go, per key in the order the callback
        stored them (its arrival order; with ``keep_all`` every one, else the one a key
        holds, the others superseded on arrival), without the time comparisons and sorts of
        the delayed path (the control loop drains after each wake)."""
        with self._lock:
            pending = self._pending
            if not pending:
                return []
            self._pending = {}
            self._stored = 0
        if not self.keep_all:  # one item per key (max_pending 1)
            return [queue[-1] for queue in pending.values()]
        out: list[InboxItem] = []
        for queue in pending.values():
            out.extend(queue)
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

    def wait_for_count(self, count: int, timeout_s: float) -> bool:
        """Block until at least ``count`` items are stored (not drained yet); False on timeout.

        Arrivals before the ``count``-th do not wake the waiter, so a loop that knows how many
        messages it still needs (a lower bound: the lockstep barrier's missing peers) wakes
        once for them, not once per message. ``count <= 1`` is :meth:`wait_for_arrival`."""
        with self._arrived:
            self._wake_at = max(1, int(count))
            try:
                return self._arrived.wait_for(lambda: self._stored >= self._wake_at,
                                              timeout=timeout_s)
            finally:
                self._wake_at = 1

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
        self._extra[key_expr] = self._declare(session, key_expr)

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
