"""Liveliness for the Zenoh adapter: presence tokens (:class:`PresenceToken`) and the set of
peers present (:class:`PresenceTracker`, filled by a liveliness callback).
"""

from __future__ import annotations

import threading
from collections.abc import Callable
from typing import Any

import zenoh

from agent import wire

__all__ = ["PresenceToken", "PresenceTracker", "declare_presence"]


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
