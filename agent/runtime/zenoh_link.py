"""The session's link to its routers as events: :class:`RouterLink`, fed by zenoh's transport
events (``SessionInfo.declare_transport_events_listener``), so that a loss of the router link
is counted when zenoh closes the transport, however short the outage, instead of being seen
only if a poll of ``routers_zid()`` happens to fall inside it.

An *outage* starts when the last router transport closes (the set of connected routers becomes
empty) and ends when a router transport opens again (a *recovery*). The callback only updates
counters under a lock (CONVENTIONS.md, Zenoh); the control loop reads :meth:`RouterLink.state`.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from typing import Any, NamedTuple

import zenoh

__all__ = ["LinkState", "RouterLink"]


class LinkState(NamedTuple):
    """A snapshot of :class:`RouterLink`."""

    up: bool
    """At least one router transport is open."""
    outages: int
    """Outages started so far (the last router transport closed)."""
    recoveries: int
    """Outages ended so far (a router transport opened after an outage)."""
    outage_s: float
    """Total length of the ended outages [s, monotonic clock]."""
    last_outage_s: float
    """Length of the last ended outage [s] (0 before any)."""


class RouterLink:
    """Counts outages of the link to the routers from zenoh's transport events.

    ``history=True``: the transports open at declaration are reported first, so a session
    that is connected when the link is declared starts ``up`` without a recovery. ``clock``
    (monotonic seconds) may be injected by tests that call :meth:`on_event` directly.
    """

    def __init__(
        self, session: zenoh.Session | None, *, clock: Callable[[], float] = time.monotonic
    ) -> None:
        self._lock = threading.Lock()
        self._clock = clock
        self._routers: set[str] = set()
        self._outages = 0
        self._recoveries = 0
        self._outage_s = 0.0
        self._last_outage_s = 0.0
        self._lost_at: float | None = None
        self.changed = threading.Event()
        """Set on every change of :attr:`up` (cleared by the reader that waits on it)."""
        self.callback_errors = 0
        self._listener: Any = None
        if session is not None:
            self._listener = session.info.declare_transport_events_listener(
                self._on_event, history=True
            )

    def _on_event(self, event: Any) -> None:
        try:
            transport = event.transport
            if transport.whatami != zenoh.WhatAmI.ROUTER:
                return
            self.on_event(str(transport.zid), event.kind == zenoh.SampleKind.PUT)
        except Exception:  # never let an exception escape into zenoh's thread
            with self._lock:
                self.callback_errors += 1

    def on_event(self, router_zid: str, opened: bool) -> None:
        """One router transport opened (``opened``) or closed (what the callback does)."""
        now = self._clock()
        with self._lock:
            was_up = bool(self._routers)
            if opened:
                self._routers.add(router_zid)
            else:
                self._routers.discard(router_zid)
            up = bool(self._routers)
            if was_up and not up:
                self._outages += 1
                self._lost_at = now
            elif up and not was_up and self._lost_at is not None:
                self._recoveries += 1
                self._last_outage_s = now - self._lost_at
                self._outage_s += self._last_outage_s
                self._lost_at = None
            if up != was_up:
                self.changed.set()

    def state(self) -> LinkState:
        """The counters now."""
        with self._lock:
            return LinkState(bool(self._routers), self._outages, self._recoveries,
                             self._outage_s, self._last_outage_s)

    def close(self) -> None:
        """Undeclare the listener (idempotent)."""
        listener, self._listener = self._listener, None
        if listener is not None:
            listener.undeclare()
