"""The agent loop's idle path (no state within ``idle_timeout_s``) keeps its inboxes bounded:
zenoh's thread only queues samples (:mod:`agent.runtime.zenoh_inbox`), so an agent whose
vehicle is not on the network yet must absorb them itself."""

from __future__ import annotations

from types import SimpleNamespace

from agent.onboard.node import _AgentLoop
from agent.runtime.zenoh_inbox import PeerPhaseInbox


def _loop(grants: bool) -> tuple[_AgentLoop, list[PeerPhaseInbox]]:
    boxes = [PeerPhaseInbox(None, "k/**", keep_all=True, max_pending_per_key=2)
             for _ in range(4 if grants else 3)]
    links = SimpleNamespace(phase_box=boxes[0], report_box=boxes[1], proxy_box=boxes[2],
                            grant_box=boxes[3] if grants else None)
    loop = _AgentLoop.__new__(_AgentLoop)
    loop.links = links  # type: ignore[assignment]
    loop._router_ok = lambda: False  # type: ignore[method-assign]  # router down: no plant look
    return loop, boxes


def test_idle_agent_absorbs_every_inbox() -> None:
    for grants in (False, True):
        loop, boxes = _loop(grants)
        for box in boxes:
            for k in range(5):  # more than the key's bound
                box._queue.put(("k/a", bytes([k]), k))
        assert all(box._queue.qsize() == 5 for box in boxes)
        assert loop._idle() is False
        for box in boxes:  # absorbed: the queue empty, the store at its bound, the rest counted
            assert box._queue.empty()
            assert box._stored == 2 and box._counts["superseded"] == 3
