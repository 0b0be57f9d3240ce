"""While the plant drives its vehicle (out of the barrier list), an agent receives and decodes no
peer phases; it takes them up again on a probe, in time for its first barrier step back
(agent/onboard/listening.py, PeerPhaseInbox.pause/resume)."""

from __future__ import annotations

import threading
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

import msgspec
import pytest
import zenoh

from agent import wire
from agent.onboard.listening import PhaseListening
from agent.runtime.zenoh_inbox import PeerPhaseInbox
from agent.scenario.model import PAPER
from tests.helpers import TIMEOUT_S, RouterProc

NET = "kvlisten"
DT_NS = round(PAPER.sim.dt_s * 1e9)
IN_BARRIER = 8
"""Steps in the barrier before the orphaning and after the rejoin."""
PROBES = 3
PROBE_EVERY = 5
"""The plant's probe cadence (OrphanPolicy.probe_every)."""
UNMATCHED_WAIT_S = 5.0
"""How long the stand-in plant waits for the agent to undeclare its phase subscription."""


class _Session:
    """Records the subscribers an inbox declares and undeclares (no zenoh)."""

    def __init__(self) -> None:
        self.live: list[str] = []

    def declare_subscriber(self, key_expr: str, handler: Any, **kwargs: Any) -> Any:
        self.live.append(key_expr)
        session = self

        class _Sub:
            def undeclare(self) -> None:
                session.live.remove(key_expr)

        return _Sub()


def test_a_paused_inbox_holds_no_subscriber_and_drops_what_it_had() -> None:
    session = _Session()
    box = PeerPhaseInbox(session, "k/a/**", keep_all=True)  # type: ignore[arg-type]
    box.subscribe(session, "k/b/*")  # type: ignore[arg-type]
    box.offer("k/a/1", b"x")
    box.absorb()
    box.offer("k/a/2", b"y")  # queued, not absorbed: dropped uncopied
    box.pause()
    assert session.live == [] and box.paused and box.pending() == 0
    assert box.paused_drops == 2 and box.counts["received"] == 1
    box.subscribe(session, "k/c/*")  # type: ignore[arg-type]  # recorded, declared on resume
    box.unsubscribe("k/b/*")
    assert session.live == [] and box.subscriptions == {"k/c/*"}
    box.pause()  # idempotent
    assert box.pauses == 1
    box.resume()
    assert sorted(session.live) == ["k/a/**", "k/c/*"] and not box.paused
    box.resume()
    assert box.resumes == 1 and len(session.live) == 2
    box.close()
    assert session.live == []


def _state(k: int, active: tuple[str, ...]) -> wire.StateMsg:
    return wire.StateMsg(
        sender_id="plant", epoch=1, seq=k, stamp_ns=k * DT_NS, vehicle_id="0", step=k,
        t_s=k * DT_NS / 1e9, segment_id="H0-0", s_m=-180.0 + k, speed_mps=10.0,
        accel_mps2=0.0, entered_network=k == 0, entered_segment=k == 0, active_ids=active,
    )


def _proxy(k: int, orphaned: int, seq: int) -> wire.ProxyMsg:
    return wire.ProxyMsg(
        sender_id="plant", epoch=1, seq=seq, stamp_ns=k * DT_NS, vehicle_id="0", step=k,
        t_s=k * DT_NS / 1e9, segment_id="H0-0", s_m=-180.0, speed_mps=0.0, accel_mps2=0.0,
        reason=wire.ProxyReason.MISSED_DEADLINES, orphaned_step=orphaned,
    )


def _peer_phase(k: int) -> wire.PhaseMsg:
    return wire.PhaseMsg(
        sender_id="1", epoch=1, seq=k, stamp_ns=k * DT_NS, vehicle_id="1",
        intersection_id="I10", segment_id="H1-0", phase_rad=1.0, phase_unwrapped_rad=1.0,
        omega_rad_s=0.5, speed_mps=10.0, s_m=-150.0, step=k,
    )


def test_listening_pauses_on_the_own_proxy_after_a_probe_and_resumes_on_a_state() -> None:
    box = PeerPhaseInbox(_Session(), "p/**")  # type: ignore[arg-type]
    key = wire.proxy_key(NET, "0")
    ls = PhaseListening("0", key, box, 10**9)

    def proxy_item(msg: wire.ProxyMsg) -> Any:
        return type("I", (), {"key_expr": key, "payload": wire.encode(msg)})()

    assert ls.on_state(_state(9, ("0", "1"))) and ls.probe_step is None
    assert not ls.on_state(_state(10, ("1",)))  # a probe: no phases this step
    ls.split([proxy_item(_proxy(10, 10, 0))])  # the probe's own step: no verdict
    ls.settle()
    assert not box.paused
    ls.split([proxy_item(msgspec.structs.replace(_proxy(11, 10, 0), sender_id="other"))])
    ls.settle()
    assert not box.paused  # another sender's proxy is no verdict
    rest = ls.split([proxy_item(_proxy(11, 10, 2)), type("I", (), {"key_expr": "s"})()])
    assert [i.key_expr for i in rest] == ["s"]
    ls.settle()
    assert box.paused and ls.verdicts == 1 and ls.probe_step is None
    assert not ls.on_state(_state(15, ("1",))) and not box.paused  # the next probe
    assert ls.on_state(_state(16, ("0", "1"))) and not box.paused  # back in the barrier
    assert ls.report() == {"deaf_steps": 2, "verdicts": 1, "pauses": 1, "resumes": 1,
                           "paused_drops": 0}


def _wait_matching_is(pub: Any, want: bool, timeout_s: float) -> bool:
    """Wait until ``pub`` has (``want``) or has not a matching subscriber; False on timeout."""
    raw = pub.publisher
    hit = threading.Event()

    def on_status(status: zenoh.MatchingStatus) -> None:
        if status.matching == want:
            hit.set()

    listener = raw.declare_matching_listener(on_status)
    try:
        return raw.matching_status.matching == want or hit.wait(timeout_s)
    finally:
        listener.undeclare()


@contextmanager
def _agent(endpoint: str) -> Iterator[dict[str, Any]]:
    """Agent 0 (``run_agent``) in a thread of this process; stopped and joined on exit, its
    report in the yielded dict."""
    from agent.onboard.node import run_agent
    from agent.runtime.process_config import AgentConfig

    cfg = AgentConfig(vehicle="0", connect=(endpoint,), network=NET, barrier_ms=5000.0)
    stop, out = threading.Event(), {}

    def run() -> None:
        try:
            out.update(run_agent(cfg, stop, PAPER))
        except BaseException as exc:  # shown by the test, not lost in the thread
            out["error"] = exc

    thread = threading.Thread(target=run, name="agent-0", daemon=True)
    thread.start()
    try:
        yield out
    finally:
        stop.set()
        thread.join(TIMEOUT_S)
        assert not thread.is_alive(), "agent did not stop"


class _Plant:
    """The plant and peer 1 on one session (a peer's phase of a step after the plant had the
    agent's command of the step before, as in a run); states, proxies and phases REAL_TIME."""

    def __init__(self, node: Any) -> None:
        from agent.runtime.design_check import design_msg, serve_design

        def pub(key: str) -> Any:
            return node.publisher(key, congestion_control=zenoh.CongestionControl.BLOCK,
                                  priority=zenoh.Priority.REAL_TIME, express=True)

        serve_design(node.session, NET, design_msg(PAPER, vehicles=2, drain_s=60.0))
        self.cmds = node.inbox(wire.cmd_key(NET, "0"), keep_all=True)
        self.state, self.proxy = pub(wire.state_key(NET, "0")), pub(wire.proxy_key(NET, "0"))
        self.phase = pub(wire.key_for(NET, _peer_phase(0)))
        node.token(wire.alive_key(NET, "plant", "plant"))
        self.proxies = 0

    def announce(self, k: int, orphaned: int) -> None:
        self.proxy.publish(_proxy(k, orphaned, self.proxies))
        self.proxies += 1

    def command(self, k: int) -> None:
        """Wait for the agent's command of step ``k``."""
        while True:
            assert self.cmds.wait_for_arrival(TIMEOUT_S), f"no command of step {k}"
            for item in self.cmds.drain():
                msg = wire.decode(item.key_expr, item.payload)
                if isinstance(msg, wire.CmdMsg) and msg.step == k:
                    return


@pytest.mark.network
def test_an_orphaned_agent_decodes_no_peer_phase_and_has_them_for_its_first_step_back(
) -> None:
    """The stand-in plant runs agent 0 in its barrier with peer 1, orphans it (its own proxy
    every step, a state outside the barrier every 5th: a probe) for three probes while peer 1
    publishes every step, then takes it back on the step after the last probe. The agent
    decodes no peer phase while its vehicle is plant-driven (its phase subscription is
    undeclared: peer 1's publisher matches nobody); on the step back, peer 1's phase, sent
    only after the plant had the probe's command, is in its barrier without a miss."""
    from agent.runtime.zenoh_config import make_config
    from agent.runtime.zenoh_io import ZenohNode

    both, alone = ("0", "1"), ("1",)
    unmatched: list[bool] = []
    with RouterProc() as router, \
            ZenohNode(make_config("client", connect=[router.endpoint])) as node:
        plant = _Plant(node)
        with _agent(router.endpoint) as report:
            assert plant.phase.wait_matching(TIMEOUT_S)
            for k in range(IN_BARRIER):
                plant.state.publish(_state(k, both))
                plant.phase.publish(_peer_phase(k))
                plant.command(k)
            first = IN_BARRIER
            last = first + (PROBES - 1) * PROBE_EVERY
            for k in range(first, last + 1):
                plant.announce(k, first)  # the orphans' proxies first, then the states
                if (k - first) % PROBE_EVERY == 0:  # a probe: the agent listens again
                    plant.state.publish(_state(k, alone))
                    plant.command(k)
                elif (k - first) % PROBE_EVERY == 1:  # the plant still drives it
                    unmatched.append(_wait_matching_is(plant.phase, False, UNMATCHED_WAIT_S))
                plant.phase.publish(_peer_phase(k))
            for k in range(last + 1, last + 1 + IN_BARRIER):  # back in the barrier
                plant.state.publish(_state(k, both))
                plant.phase.publish(_peer_phase(k))
                plant.command(k)
    rep = report
    assert "error" not in rep, rep.get("error")
    assert rep["plant_driven"] == {"steps": PROBES, "rejoins": 1}
    decoded = sum(rep["phase_rx"].values())
    # the phases of the barrier steps, and the last probe's (in the inbox on the step back)
    assert decoded <= 2 * IN_BARRIER + 1, rep["phase_rx"]
    assert unmatched == [True] * (PROBES - 1)
    assert rep["barrier_misses"] == 0 and rep["step_errors"] == 0
    assert rep["peer_last_step"] == {"1": last + IN_BARRIER}
    assert rep["phase_listening"]["verdicts"] == PROBES - 1
