"""Send side of the Zenoh adapter: phase publishers (drop under congestion, express,
REAL_TIME), :class:`MessagePublisher` (sends :func:`wire.encode` of messages) and
:func:`wait_matching`.
"""

from __future__ import annotations

import threading
from typing import Any

import zenoh

from agent import wire

__all__ = ["MessagePublisher", "declare_phase_publisher", "wait_matching"]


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
