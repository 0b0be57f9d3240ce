"""Receive side of the Zenoh adapter: :class:`PeerPhaseInbox`, a bounded store filled from
zenoh's receiving thread and drained by the caller's loop, with an optional seeded
:class:`LinkImpairment` (latency, jitter, loss).

Zenoh's receiving thread runs no Python code per sample (issue 24): its callback
(``indirect=False``) is the C method ``queue.SimpleQueue.put`` of the inbox's queue, so a
sample costs it one GIL hand-over and no Python frame. The caller's thread moves the queued
samples into the bounded per-key store (:meth:`PeerPhaseInbox.absorb`, run by every drain,
wait and count) and does everything else there: key and payload copies, bounds, counters.
Waits block on the queue (``SimpleQueue.get`` with a timeout, the GIL released), so a wait
wakes once per burst of samples, not once per sample. With an impairment the callback is a
Python function that stamps each sample's arrival on receipt (its latency counts from
there). Parsing, filtering and control run in the caller's loop thread (CONVENTIONS.md,
Zenoh).
"""

from __future__ import annotations

import queue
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
    """Latest-value store per key, filled from a zenoh subscriber, emptied by :meth:`drain`.

    Zenoh's thread only queues each sample (``SimpleQueue.put``, no Python frame); the thread
    that drains, waits or reads :attr:`counts` moves the queued samples into the store
    (:meth:`absorb`), copying key and payload, stamping the arrival and applying the bounds.
    Bounded: at most ``max_keys`` keys (new keys beyond are counted as ``overflow`` and
    dropped) and ``max_pending_per_key`` samples per key with ``keep_all`` or an impairment
    (else one; the oldest superseded first). The queue holds what arrived since the last
    absorb; a loop that does not drain for a while calls :meth:`absorb` to keep the bound.
    One thread waits on an inbox at a time (a second waiter may sleep through an arrival the
    first took).

    ``clock_ns`` is the inbox clock (default ``time.time_ns``, the clock of ``stamp_ns``); tests
    may inject another. Counters in :attr:`counts`: ``received``, ``lost`` (injected),
    ``superseded`` (replaced before being drained), ``overflow``, ``callback_errors`` (a
    sample whose key or payload could not be copied).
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
        self._queue: queue.SimpleQueue[Any] = queue.SimpleQueue()
        """What zenoh's thread (or :meth:`offer`) delivered, not yet absorbed: zenoh
        ``Sample`` objects, or ``(key, payload, arrival_ns)`` tuples."""
        self._pending: dict[str, deque[InboxItem]] = {}
        self._stored = 0
        """Items in :attr:`_pending` (released or in flight)."""
        self._counts: dict[str, int] = dict.fromkeys(
            ("received", "lost", "superseded", "overflow", "callback_errors"), 0
        )
        self._subscriber: zenoh.Subscriber[Any] | None = None
        self._extra: dict[str, zenoh.Subscriber[Any]] = {}
        if session is not None:
            self._subscriber = self._declare(session, key_expr)

    def _declare(self, session: zenoh.Session, key_expr: str) -> zenoh.Subscriber[Any]:
        # indirect=False: zenoh's receiving thread calls the handler itself (by default
        # zenoh-python hands every sample to a Python thread of the subscriber's own through a
        # channel). The handler is SimpleQueue.put (C code: no Python frame on zenoh's
        # thread), or with an impairment the Python stamp of the arrival
        handler = self._queue.put if self._impairment is None else self._on_sample
        callback = zenoh.handlers.Callback(handler, indirect=False)
        if self.remote_only:
            return session.declare_subscriber(key_expr, callback,
                                              allowed_origin=zenoh.Locality.REMOTE)
        return session.declare_subscriber(key_expr, callback)

    # -- zenoh thread ------------------------------------------------------------------------
    def _on_sample(self, sample: _SampleLike) -> None:
        """With an impairment: queue the sample with its arrival time (its latency counts
        from its receipt, not from the next absorb)."""
        try:
            self._queue.put((str(sample.key_expr), sample.payload.to_bytes(), self._clock_ns()))
        except Exception:  # never let an exception escape into zenoh's thread
            with self._lock:
                self._counts["callback_errors"] += 1

    def offer(self, key_expr: str, payload: bytes) -> None:
        """Deliver one received payload, arrived now (what zenoh's thread does; usable
        without zenoh, from any thread: a waiter wakes)."""
        self._queue.put((key_expr, payload, self._clock_ns()))

    # -- any thread (the loop's) -------------------------------------------------------------
    def absorb(self) -> None:
        """Move what was delivered since the last call into the bounded store (every drain,
        wait, :meth:`pending` and :attr:`counts` does it first)."""
        with self._lock:
            self._absorb()

    def _absorb(self) -> None:
        q = self._queue
        while not q.empty():  # the lock is held: no other taker
            self._take(q.get_nowait())

    def _take(self, item: Any) -> None:
        """Store one delivered item (lock held)."""
        if item.__class__ is tuple:
            key_expr, payload, arrival = item
        else:  # a zenoh Sample: copied here, not on zenoh's thread
            try:
                key_expr, payload = str(item.key_expr), item.payload.to_bytes()
            except Exception:  # a sample that cannot be copied is counted, never raised
                self._counts["callback_errors"] += 1
                return
            arrival = self._clock_ns()
        self._store(key_expr, payload, arrival)

    def _store(self, key_expr: str, payload: bytes, arrival: int) -> None:
        counts = self._counts
        counts["received"] += 1
        imp = self._impairment
        release = arrival
        if imp is not None:
            if imp.loss_prob > 0.0 and self._rng.random() < imp.loss_prob:
                counts["lost"] += 1
                return
            release += imp.fixed_latency_ns
            if imp.jitter_ns:
                release += self._rng.randint(0, imp.jitter_ns)
        queue_ = self._pending.get(key_expr)
        if queue_ is None:
            if len(self._pending) >= self._max_keys:
                counts["overflow"] += 1
                return
            queue_ = self._pending[key_expr] = deque()
        if len(queue_) >= self._max_pending:
            queue_.popleft()
            self._stored -= 1
            counts["superseded"] += 1
        queue_.append(InboxItem(key_expr, payload, arrival, release))
        self._stored += 1

    @property
    def counts(self) -> dict[str, int]:
        """The counters (after :meth:`absorb`): ``received``, ``lost``, ``superseded``,
        ``overflow``, ``callback_errors``."""
        with self._lock:
            self._absorb()
            return self._counts

    def drain(self, now_ns: int | None = None) -> list[InboxItem]:
        """Pop, per key, the latest payload released by ``now_ns`` (default: the inbox clock);
        with ``keep_all`` every released payload, in release order.

        Items still "in flight" (release time after ``now_ns``) stay for a later drain. Among
        several released items of one key, the one released last wins (the others count as
        ``superseded``), as a receiver's latest-value store would see them.
        """
        if self._impairment is None and now_ns is None:
            return self._drain_all()
        with self._lock:
            self._absorb()
            now = self._clock_ns() if now_ns is None else now_ns
            out: list[InboxItem] = []
            for key in list(self._pending):
                queue_ = self._pending[key]
                released = [item for item in queue_ if item.release_ns <= now]
                if not released:
                    continue
                if len(released) == len(queue_):
                    del self._pending[key]
                else:
                    self._pending[key] = deque(i for i in queue_ if i.release_ns > now)
                self._stored -= len(released)
                if self.keep_all:  # every one, in release order (ties: arrival order)
                    order = sorted(enumerate(released), key=lambda ie: (ie[1].release_ns, ie[0]))
                    out.extend(item for _, item in order)
                    continue
                # last released wins; ties go to the later arrival (queue order)
                latest = max(enumerate(released), key=lambda ie: (ie[1].release_ns, ie[0]))[1]
                self._counts["superseded"] += len(released) - 1
                out.append(latest)
        return out

    def _drain_all(self) -> list[InboxItem]:
        """:meth:`drain` without an impairment: every stored item was released when it was
        stored (release = arrival), so all of them go, per key in the order they were
        stored (their arrival order; with ``keep_all`` every one, else the one a key
        holds, the others superseded on arrival), without the time comparisons and sorts of
        the delayed path (the control loop drains after each wake)."""
        with self._lock:
            self._absorb()
            pending = self._pending
            if not pending:
                return []
            self._pending = {}
            self._stored = 0
        if not self.keep_all:  # one item per key (max_pending 1)
            return [queue_[-1] for queue_ in pending.values()]
        out: list[InboxItem] = []
        for queue_ in pending.values():
            out.extend(queue_)
        return out

    def pending(self) -> int:
        """Number of stored items not drained yet (released or in flight)."""
        with self._lock:
            self._absorb()
            return self._stored

    def _wait(self, ready: Callable[[], bool], timeout_s: float) -> bool:
        """Absorb until ``ready()`` (checked with the lock held); False after ``timeout_s``.
        Blocks on the queue (GIL released), so one wake takes a whole burst."""
        end = time.monotonic() + timeout_s
        with self._lock:
            self._absorb()
            if ready():
                return True
        q = self._queue
        while True:
            left = end - time.monotonic()
            if left <= 0:
                return False
            try:
                item = q.get(timeout=left)
            except queue.Empty:
                return False
            with self._lock:
                self._take(item)
                self._absorb()
                if ready():
                    return True

    def wait_for_arrival(self, timeout_s: float) -> bool:
        """Block until something is stored (or was and is not drained yet); False on timeout.

        For event-driven loops and tests."""
        return self._wait(lambda: bool(self._pending), timeout_s)

    def wait_for_count(self, count: int, timeout_s: float) -> bool:
        """Block until at least ``count`` items are stored (not drained yet); False on timeout.

        For a loop that knows how many messages it still needs (a lower bound: the lockstep
        barrier's missing peers). ``count <= 1`` is :meth:`wait_for_arrival`."""
        want = max(1, int(count))
        return self._wait(lambda: self._stored >= want, timeout_s)

    def wait_received(self, count: int, timeout_s: float) -> bool:
        """Block until ``counts["received"] >= count`` (lost ones included); False on timeout."""
        return self._wait(lambda: self._counts["received"] >= count, timeout_s)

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
