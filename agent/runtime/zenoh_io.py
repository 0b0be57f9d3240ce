"""Thin Eclipse Zenoh adapter: :class:`ZenohNode` owns a session and everything declared through
it, and closes all before the session (clean shutdown).

The other pieces live in one module each and are re-exported here: configs
(:mod:`agent.runtime.zenoh_config`), inboxes (:mod:`agent.runtime.zenoh_inbox`), publishers
(:mod:`agent.runtime.zenoh_publish`), liveliness (:mod:`agent.runtime.zenoh_presence`) and the
router link's events (:mod:`agent.runtime.zenoh_link`). Together with
:mod:`agent.runtime.session` they are the only runtime modules that import zenoh. Rules they follow
(CONVENTIONS.md, Zenoh):

* An inbox's callback is a queue's C ``put`` (:class:`PeerPhaseInbox`: no Python frame on
  zenoh's thread per sample; the loop copies, bounds and counts), a presence callback updates
  a set (:class:`PresenceTracker`); parsing, filtering and control run in the caller's loop
  thread.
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
import re
from types import TracebackType
from typing import Any

import zenoh

from agent.runtime.endpoints import validate_endpoint
from agent.runtime.process import SessionOpenError
from agent.runtime.zenoh_config import make_config
from agent.runtime.zenoh_inbox import InboxItem, LinkImpairment, PeerPhaseInbox
from agent.runtime.zenoh_link import LinkState, RouterLink
from agent.runtime.zenoh_presence import PresenceToken, PresenceTracker, declare_presence
from agent.runtime.zenoh_publish import MessagePublisher, declare_phase_publisher, wait_matching

__all__ = [  # with the re-exported names of the modules above
    "InboxItem",
    "LinkImpairment",
    "LinkState",
    "MessagePublisher",
    "PeerPhaseInbox",
    "PresenceToken",
    "PresenceTracker",
    "RouterLink",
    "ZenohNode",
    "declare_phase_publisher",
    "declare_presence",
    "make_config",
    "validate_endpoint",
    "wait_matching",
]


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
        self._router_link: RouterLink | None = None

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

    def router_link(self) -> RouterLink:
        """The link to the routers as events (:class:`RouterLink`: outages counted when zenoh
        closes the transport, however short); declared once, owned by this node."""
        self._check_open()
        if self._router_link is None:
            self._router_link = self._own(RouterLink(self.session))
        return self._router_link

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
