"""The router link as events (:class:`agent.runtime.zenoh_link.RouterLink`): outages counted
from zenoh's transport events, so that an outage shorter than any poll is still seen.

Network tests: a router session in this process on a free loopback port, scouting off; waits
on the link's ``changed`` event with timeouts, never fixed sleeps."""

from __future__ import annotations

import time
from typing import Any

import pytest
import zenoh

from agent.onboard.node import _AgentLoop
from agent.runtime.zenoh_config import make_config
from agent.runtime.zenoh_io import ZenohNode
from agent.runtime.zenoh_link import RouterLink
from tests.helpers import TIMEOUT_S, free_port


class Clock:
    def __init__(self) -> None:
        self.t = 100.0

    def __call__(self) -> float:
        return self.t


def test_outages_and_recoveries_from_events() -> None:
    clock = Clock()
    link = RouterLink(None, clock=clock)
    assert link.state().up is False
    link.on_event("r1", True)  # connected at start: up, but not a recovery
    st = link.state()
    assert st.up and st.outages == 0 and st.recoveries == 0
    clock.t = 101.0
    link.on_event("r1", False)
    clock.t = 101.25
    link.on_event("r2", True)  # back through another router after 0.25 s
    st = link.state()
    assert (st.up, st.outages, st.recoveries) == (True, 1, 1)
    assert st.last_outage_s == pytest.approx(0.25) and st.outage_s == pytest.approx(0.25)
    link.on_event("r3", True)
    link.on_event("r2", False)  # one of two routers gone: still linked, no outage
    assert link.state().outages == 1 and link.state().up
    clock.t = 110.0
    link.on_event("r3", False)
    assert link.state() == (False, 2, 1, pytest.approx(0.25), pytest.approx(0.25))


def _router(port: int) -> zenoh.Session:
    return zenoh.open(make_config("router", listen=[f"tcp/127.0.0.1:{port}"]))


def _wait(link: RouterLink, pred: Any) -> bool:
    end = time.monotonic() + TIMEOUT_S
    while not pred(link.state()):
        left = end - time.monotonic()
        if left <= 0:
            return False
        link.changed.wait(min(left, 0.5))
        link.changed.clear()
    return True


@pytest.mark.network
def test_a_short_router_outage_is_counted() -> None:
    """The router closes and is back on the same port at once: the client's link counts one
    outage and one recovery although it never polled during the outage."""
    port = free_port()
    rtr = _router(port)
    try:
        with ZenohNode(make_config("client", connect=[f"tcp/127.0.0.1:{port}"])) as node:
            link = node.router_link()
            assert node.router_link() is link  # declared once
            assert _wait(link, lambda s: s.up)
            rtr.close()
            rtr = _router(port)  # no wait between: the outage lasts until zenoh retries
            assert _wait(link, lambda s: s.recoveries == 1 and s.up)
            st = link.state()
            assert st.outages == 1 and 0.0 < st.last_outage_s < TIMEOUT_S
            assert link.callback_errors == 0
    finally:
        rtr.close()


class _Loop:
    """What :meth:`_AgentLoop._router_ok` reads and writes, without a session."""

    def __init__(self, link: RouterLink) -> None:
        from agent.onboard.metrics import LoopCounters
        from agent.runtime.process import Absence

        self.agent = type("A", (), {"vid": "7", "last_step": 12, "loop": LoopCounters()})()
        self.router = link
        self.link_seen = link.state()
        self.plant_presence = Absence(3.0)


def test_agent_counts_an_outage_that_ended_between_two_looks(
    caplog: pytest.LogCaptureFixture,
) -> None:
    clock = Clock()
    link = RouterLink(None, clock=clock)
    link.on_event("r1", True)
    loop = _Loop(link)
    assert _AgentLoop._router_ok(loop) is True  # type: ignore[arg-type]
    link.on_event("r1", False)
    clock.t += 0.4
    link.on_event("r1", True)  # over before the loop looks again
    with caplog.at_level("WARNING", logger="kv2x.agent"):
        assert _AgentLoop._router_ok(loop) is True  # type: ignore[arg-type]
    counters = loop.agent.loop
    assert (counters.router_losses, counters.reconnects) == (1, 1)
    assert counters.outage_s == pytest.approx(0.4)
    text = caplog.text
    assert "lost the router at step 12" in text and "reconnected to the router after 0.40 s" in text
    assert _AgentLoop._router_ok(loop) is True  # type: ignore[arg-type]
    assert (counters.router_losses, counters.reconnects) == (1, 1)  # counted once
    link.on_event("r1", False)
    assert _AgentLoop._router_ok(loop) is False  # type: ignore[arg-type]
    assert counters.router_losses == 2 and counters.reconnects == 1


