"""Zenoh adapter tests: real sessions on 127.0.0.1 (``network`` marker) and inbox unit tests.

Every router/child process a test starts is stopped in a ``finally``; waits are on events and
conditions with timeouts, never fixed sleeps.
"""

from __future__ import annotations

import signal
import subprocess
import textwrap
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest
import zenoh

from agent import wire
from agent.runtime.endpoints import validate_endpoint
from agent.runtime.zenoh_config import make_config
from agent.runtime.zenoh_inbox import LinkImpairment, PeerPhaseInbox
from agent.runtime.zenoh_io import ZenohNode
from agent.runtime.zenoh_presence import PresenceTracker
from agent.runtime.zenoh_runtime import MAX_BATCH_BYTES, MIN_BATCH_BYTES
from infrastructure.roadside import router
from tests.helpers import (
    TIMEOUT_S,
    RouterProc,
    client_nodes,
    free_port,
    spawn_module,
    spawn_python,
    stop_process,
)

NET = "net"
MAX_AGE_NS = 2_000_000_000


@pytest.fixture
def router_proc(router: RouterProc) -> RouterProc:
    return router


@pytest.fixture
def make_client(router_proc: RouterProc) -> Iterator[Callable[[], ZenohNode]]:
    with client_nodes(router_proc.endpoint) as factory:
        yield factory


def phase(seq: int, *, stamp_ns: int | None = None, **kw: Any) -> wire.PhaseMsg:
    fields: dict[str, Any] = dict(
        sender_id="v1", epoch=1, seq=seq, stamp_ns=time.time_ns() if stamp_ns is None else stamp_ns,
        vehicle_id="v1", intersection_id="I11", segment_id="S3", phase_rad=1.25,
        omega_rad_s=0.6, speed_mps=11.0, s_m=-35.0,
    )  # fmt: skip
    fields.update(kw)
    return wire.PhaseMsg(**fields)


# ------------------------------------------------------------------------------------------
# Config and endpoints (no network)
# ------------------------------------------------------------------------------------------


def test_make_config_loopback_no_scouting() -> None:
    conf = make_config("client", connect=["tcp/127.0.0.1:7447"], lease_ms=2000)
    assert conf.get_json("mode") == '"client"'
    assert "tcp/127.0.0.1:7447" in conf.get_json("connect/endpoints")
    assert conf.get_json("scouting/multicast/enabled") == "false"
    assert conf.get_json("scouting/gossip/enabled") == "false"
    assert conf.get_json("transport/link/tx/lease") == "2000"


def test_make_config_batch_bytes_sets_the_batch_and_the_receive_buffers() -> None:
    conf = make_config("client", connect=["tcp/127.0.0.1:7447"], batch_bytes=8192)
    assert conf.get_json("transport/link/tx/batch_size") == "8192"
    assert conf.get_json("transport/link/rx/buffer_size") == "8192"
    default = make_config("client", connect=["tcp/127.0.0.1:7447"])
    assert default.get_json("transport/link/tx/batch_size") == "65535"  # zenoh's own
    for bad in (MIN_BATCH_BYTES - 1, MAX_BATCH_BYTES + 1):
        with pytest.raises(ValueError, match="batch_bytes"):
            make_config("client", connect=[], batch_bytes=bad)


@pytest.mark.parametrize(
    "bad", ["foo", "tcp/", "tcp/127.0.0.1", "tcp/127.0.0.1:70000", "xyz/1.2.3.4:1"]
)
def test_bad_endpoints(bad: str) -> None:
    with pytest.raises(ValueError, match="endpoint"):
        validate_endpoint(bad)
    with pytest.raises(ValueError):
        make_config("peer", listen=[bad])


def test_bad_mode() -> None:
    with pytest.raises(ValueError, match="mode"):
        make_config("server", connect=[])  # type: ignore[arg-type]


def test_router_bad_endpoint_exit_2(capsys: pytest.CaptureFixture[str]) -> None:
    assert router.main(["--listen", "tcp/127.0.0.1:99999"]) == 2
    err = capsys.readouterr().err
    assert "--listen" in err and "tcp/127.0.0.1:99999" in err
    assert router.main(["--listen", "tcp/127.0.0.1:1", "--connect", "bogus"]) == 2
    assert "--connect" in capsys.readouterr().err


# ------------------------------------------------------------------------------------------
# Inbox without zenoh
# ------------------------------------------------------------------------------------------


class FakeClock:
    def __init__(self, t: int = 1_000_000_000) -> None:
        self.t = t

    def __call__(self) -> int:
        return self.t


def test_inbox_latest_value_per_key() -> None:
    clock = FakeClock()
    box = PeerPhaseInbox(None, "kv2x/net/phase/**", clock_ns=clock)
    box.offer("k/a", b"1")
    box.offer("k/a", b"2")
    box.offer("k/b", b"3")
    items = {i.key_expr: i.payload for i in box.drain()}
    assert items == {"k/a": b"2", "k/b": b"3"}
    assert box.counts["superseded"] == 1
    assert box.drain() == []


def test_inbox_keep_all_delivers_a_forged_and_the_genuine_message() -> None:
    # latest-value: a second sender's message on the key replaces the genuine one undrained
    # (an aggregate forged on aggregate/I01 cost an agent its step's aggregate: a barrier miss)
    clock = FakeClock()
    latest = PeerPhaseInbox(None, "k/**", clock_ns=clock)
    latest.offer("k/a", b"genuine")
    latest.offer("k/a", b"forged")
    assert [i.payload for i in latest.drain()] == [b"forged"]
    box = PeerPhaseInbox(None, "k/**", clock_ns=clock, keep_all=True, max_pending_per_key=3)
    box.offer("k/a", b"genuine")
    box.offer("k/a", b"forged")
    box.offer("k/b", b"other")
    assert [(i.key_expr, i.payload) for i in box.drain()] == [
        ("k/a", b"genuine"), ("k/a", b"forged"), ("k/b", b"other"),
    ]
    assert box.counts["superseded"] == 0 and box.drain() == []
    for k in range(5):  # still bounded: the oldest beyond max_pending_per_key is dropped
        box.offer("k/a", bytes([k]))
    assert [i.payload for i in box.drain()] == [b"\x02", b"\x03", b"\x04"]
    assert box.counts["superseded"] == 2


def test_inbox_drain_fast_path_equals_the_timed_path() -> None:
    """Without an impairment :meth:`drain` takes every item at once (no time comparisons or
    sorts); it must hand out what the timed path (``drain(now_ns)``) does, in the same order,
    with the same counters, for latest-value and keep-all inboxes."""
    import random

    rng = random.Random(7)
    for keep_all in (False, True):
        clock = FakeClock()
        fast = PeerPhaseInbox(None, "k/**", clock_ns=clock, keep_all=keep_all,
                              max_pending_per_key=4)
        timed = PeerPhaseInbox(None, "k/**", clock_ns=clock, keep_all=keep_all,
                               max_pending_per_key=4)
        for _round in range(50):
            for _ in range(rng.randrange(0, 12)):
                key, payload = f"k/{rng.randrange(5)}", bytes([rng.randrange(256)])
                clock.t += rng.randrange(0, 3)
                fast.offer(key, payload)
                timed.offer(key, payload)
            assert fast.drain() == timed.drain(now_ns=clock.t)
            assert fast.counts == timed.counts
            assert fast.pending() == timed.pending() == 0


def test_inbox_latency_release_and_jitter() -> None:
    clock = FakeClock()
    imp = LinkImpairment(fixed_latency_ns=100, jitter_ns=50, seed=3)
    box = PeerPhaseInbox(None, "k/**", impairment=imp, clock_ns=clock)
    box.offer("k/a", b"x")
    assert box.drain(clock.t + 99) == []
    assert box.pending() == 1
    (item,) = box.drain(clock.t + 150)
    assert 100 <= item.release_ns - item.arrival_ns <= 150
    assert box.pending() == 0


def test_inbox_in_flight_items_stay() -> None:
    clock = FakeClock()
    box = PeerPhaseInbox(
        None, "k/**", impairment=LinkImpairment(fixed_latency_ns=10), clock_ns=clock
    )
    box.offer("k/a", b"old")
    clock.t += 10
    box.offer("k/a", b"new")
    (item,) = box.drain(clock.t)  # old released, new still in flight
    assert item.payload == b"old"
    (item,) = box.drain(clock.t + 10)
    assert item.payload == b"new"


def test_inbox_seeded_loss_is_reproducible() -> None:
    def run() -> tuple[int, list[bytes]]:
        box = PeerPhaseInbox(None, "k/**", impairment=LinkImpairment(loss_prob=0.3, seed=42))
        for i in range(200):
            box.offer(f"k/{i}", str(i).encode())
        return box.counts["lost"], sorted(item.payload for item in box.drain())

    (lost1, kept1), (lost2, kept2) = run(), run()
    assert (lost1, kept1) == (lost2, kept2)
    assert lost1 + len(kept1) == 200
    assert 30 < lost1 < 90


def test_inbox_bounded_keys() -> None:
    box = PeerPhaseInbox(None, "k/**", max_keys=2)
    for i in range(5):
        box.offer(f"k/{i}", b"x")
    assert box.counts["overflow"] == 3
    assert len(box.drain()) == 2


def test_inbox_callback_errors_are_counted() -> None:
    box = PeerPhaseInbox(None, "k/**")
    box._on_sample(object())  # type: ignore[arg-type]
    assert box.counts["callback_errors"] == 1


class _FakeSample:
    """What zenoh hands its callback: a key expression and a payload with ``to_bytes``."""

    def __init__(self, key: str, payload: bytes) -> None:
        self.key_expr = key
        self.payload = self
        self._bytes = payload

    def to_bytes(self) -> bytes:
        return self._bytes


class _FakeSession:
    """Records the handlers an inbox declares (no zenoh session)."""

    def __init__(self) -> None:
        self.handlers: list[Any] = []

    def declare_subscriber(self, key_expr: str, handler: Any, **kwargs: Any) -> Any:
        self.handlers.append(handler)
        return self


def test_inbox_zenoh_thread_runs_no_python_per_sample() -> None:
    """Without an impairment the subscriber's callback is the queue's C ``put`` run on
    zenoh's thread itself (no Python frame per sample); the samples are copied, bounded and
    counted when the loop absorbs them, as the Python callback did."""
    import queue

    session = _FakeSession()
    box = PeerPhaseInbox(session, "k/**", keep_all=True, max_pending_per_key=2)  # type: ignore[arg-type]
    (handler,) = session.handlers
    assert isinstance(handler, zenoh.handlers.Callback) and handler.indirect is False
    put = handler.callback
    assert put == box._queue.put and isinstance(put, type(queue.SimpleQueue().put))
    for k in range(3):
        put(_FakeSample("k/a", bytes([k])))
    put(_FakeSample("k/b", b"b"))
    put(object())  # no key or payload: counted, never raised
    assert box.pending() == 3  # k/a bounded to its last two, k/b
    assert box.counts == {"received": 4, "lost": 0, "superseded": 1, "overflow": 0,
                          "callback_errors": 1}
    assert [(i.key_expr, i.payload) for i in box.drain()] == [
        ("k/a", b"\x01"), ("k/a", b"\x02"), ("k/b", b"b")]
    impaired = PeerPhaseInbox(session, "k/**",  # type: ignore[arg-type]
                              impairment=LinkImpairment(fixed_latency_ns=5))
    assert session.handlers[-1].callback == impaired._on_sample  # stamps arrival on receipt


def test_inbox_wait_wakes_on_a_delivery_from_another_thread() -> None:
    """A waiter blocks on the queue: a sample put by another thread (zenoh's) wakes it, a
    count it does not reach yet lets it sleep on to its timeout."""
    box = PeerPhaseInbox(None, "k/**", keep_all=True)
    t0 = time.monotonic()
    assert not box.wait_for_count(1, 0.05)
    assert time.monotonic() - t0 >= 0.05
    timer = threading.Timer(0.05, lambda: [box.offer("k/a", b"1"), box.offer("k/b", b"2")])
    timer.start()
    try:
        assert box.wait_for_count(2, TIMEOUT_S)
    finally:
        timer.cancel()
    assert box.pending() == 2
    assert not box.wait_for_count(3, 0.05)  # two stored, a third never comes
    assert box.wait_for_arrival(0.0) and box.wait_received(2, 0.0)
    assert len(box.drain()) == 2 and not box.wait_for_arrival(0.0)


def test_presence_tracker_offline() -> None:
    tr = PresenceTracker(None, "kv2x/net/alive/**")
    tr.update("kv2x/net/alive/agent/v1", alive=True)
    tr.update("kv2x/net/alive/plant/p0", alive=True)
    assert tr.alive_ids("agent") == {"v1"}
    assert tr.alive_ids() == {"v1", "p0"}
    tr.update("kv2x/net/alive/agent/v1", alive=False)
    assert tr.wait_until(lambda keys: "kv2x/net/alive/agent/v1" not in keys, 0.0)


# ------------------------------------------------------------------------------------------
# Real sessions on loopback
# ------------------------------------------------------------------------------------------


@pytest.mark.network
def test_phase_message_arrives_and_decodes(make_client: Callable[[], ZenohNode]) -> None:
    rx_node, tx_node = make_client(), make_client()
    inbox = rx_node.inbox(wire.phase_subscription(NET, "I11"))
    pub = tx_node.phase_publisher(wire.phase_key(NET, "I11", "v1"))
    assert pub.wait_matching(TIMEOUT_S)
    msg = phase(0)
    pub.publish(msg)
    assert inbox.wait_for_arrival(TIMEOUT_S)
    (item,) = inbox.drain()
    assert item.key_expr == "kv2x/net/phase/I11/v1"
    rx = wire.ReceiveFilter(max_age_ns=MAX_AGE_NS)
    assert rx.accept(item.key_expr, item.payload, time.time_ns()) == msg


@pytest.mark.network
def test_small_batch_client_takes_small_and_fragmented_messages(
    router_proc: RouterProc, make_client: Callable[[], ZenohNode],
) -> None:
    """An agent-sized session (2 KB batches: :data:`MIN_BATCH_BYTES`) on a router and a
    publisher with zenoh's 64 KB batches: a burst of small messages and one larger than its
    batch (fragmented by the router) arrive whole, in order, both ways."""
    with ZenohNode(make_config("client", connect=[router_proc.endpoint],
                               batch_bytes=MIN_BATCH_BYTES)) as small:
        big_node = make_client()
        for rx_node, tx_node in ((small, big_node), (big_node, small)):
            inbox = rx_node.inbox("kv2x/net/blob/*", keep_all=True)
            pub = tx_node.publisher(
                "kv2x/net/blob/a", congestion_control=zenoh.CongestionControl.BLOCK)
            assert pub.wait_matching(TIMEOUT_S)
            sent = [bytes([k]) * 700 for k in range(20)] + [bytes(range(256)) * 40]
            for payload in sent:  # 20 x 700 B in a burst, then 10 KB
                pub.put(payload)
            assert inbox.wait_for_count(len(sent), TIMEOUT_S)
            assert [i.payload for i in inbox.drain()] == sent
            inbox.close()


@pytest.mark.network
def test_bad_messages_counted_and_dropped(make_client: Callable[[], ZenohNode]) -> None:
    rx_node, tx_node = make_client(), make_client()
    inbox = rx_node.inbox(wire.phase_subscription(NET))
    pub = tx_node.phase_publisher(wire.phase_key(NET, "I11", "v1"))
    assert pub.wait_matching(TIMEOUT_S)
    rx = wire.ReceiveFilter(max_age_ns=MAX_AGE_NS)
    good = wire.encode(phase(0))
    sends = [
        good,
        b"{not json",
        b" " * (wire.MAX_PAYLOAD_BYTES + 1),
        wire.encode(phase(1, sender_id="intruder")),
        good,  # replay
        wire.encode(phase(2)),
    ]
    results = []
    for payload in sends:
        pub.put(payload)
        assert inbox.wait_for_arrival(TIMEOUT_S)
        (item,) = inbox.drain()
        results.append(rx.accept(item.key_expr, item.payload, time.time_ns()))
    assert [r is not None for r in results] == [True, False, False, False, False, True]
    summary = rx.summary()
    assert summary["accepted"] == 2
    assert summary["malformed"] == 1
    assert summary["oversized"] == 1
    assert summary["spoofed"] == 1
    assert summary["duplicate"] == 1
    assert rx.total == len(sends)


@pytest.mark.network
def test_injected_loss_and_latency(make_client: Callable[[], ZenohNode]) -> None:
    rx_node, tx_node = make_client(), make_client()
    clock = FakeClock(time.time_ns())
    lossy = rx_node.inbox(
        wire.phase_subscription(NET), impairment=LinkImpairment(loss_prob=1.0, seed=1)
    )
    slow = rx_node.inbox(
        wire.phase_subscription(NET),
        impairment=LinkImpairment(fixed_latency_ns=200_000_000, seed=1),
        clock_ns=clock,
    )
    pub = tx_node.phase_publisher(wire.phase_key(NET, "I11", "v1"))
    assert pub.wait_matching(TIMEOUT_S)
    for seq in range(5):
        pub.publish(phase(seq))
    assert lossy.wait_received(5, TIMEOUT_S)
    assert slow.wait_received(5, TIMEOUT_S)
    assert lossy.counts["lost"] == 5
    assert lossy.drain() == []
    assert slow.drain(clock.t + 199_999_999) == []
    (item,) = slow.drain(clock.t + 200_000_000)
    assert wire.decode(item.key_expr, item.payload).seq == 4


@pytest.mark.network
def test_liveliness_token_vanishes_when_process_killed(
    router_proc: RouterProc, make_client: Callable[[], ZenohNode]
) -> None:
    key = wire.alive_key(NET, "agent", "v9")
    watcher = make_client()
    tracker = watcher.presence(wire.alive_subscription(NET))
    child_code = textwrap.dedent(
        f"""
        import sys
        from agent.runtime.zenoh_io import ZenohNode, make_config
        with ZenohNode(make_config("client", connect=[{router_proc.endpoint!r}])) as node:
            node.token({key!r})
            print("token declared", flush=True)
            sys.stdin.read()  # block until killed or stdin closed
        """
    )
    child, out = spawn_python(["-c", child_code], stdin=subprocess.PIPE, merge_stdout=True)
    try:
        assert out.wait_for("token declared"), "".join(out.lines)
        assert tracker.wait_until(lambda keys: key in keys, TIMEOUT_S)
        assert tracker.alive_ids("agent") == {"v9"}
        child.kill()
        child.wait(timeout=TIMEOUT_S)
        assert tracker.wait_until(lambda keys: key not in keys, TIMEOUT_S)
    finally:
        if child.stdin is not None:
            child.stdin.close()
        stop_process(child, signal.SIGKILL)
        out.join()


@pytest.mark.network
def test_presence_history_and_clean_undeclare(make_client: Callable[[], ZenohNode]) -> None:
    a, b = make_client(), make_client()
    key = wire.alive_key(NET, "plant", "p0")
    token = a.token(key)
    tracker = b.presence(wire.alive_subscription(NET, "plant"))  # declared after the token
    assert tracker.wait_until(lambda keys: key in keys, TIMEOUT_S)
    token.undeclare()
    assert tracker.wait_until(lambda keys: key not in keys, TIMEOUT_S)


@pytest.mark.network
def test_zenoh_node_close_is_clean_and_idempotent(router_proc: RouterProc) -> None:
    node = ZenohNode(make_config("client", connect=[router_proc.endpoint]))
    with node:
        node.inbox("kv2x/net/phase/**")
        node.phase_publisher(wire.phase_key(NET, "I1", "v1"))
        node.token(wire.alive_key(NET, "agent", "v1"))
        node.presence(wire.alive_subscription(NET))
    assert node.session.is_closed()
    node.close()
    with pytest.raises(RuntimeError):
        node.inbox("kv2x/net/phase/**")


@pytest.mark.network
def test_router_process_exits_0_on_sigterm(router_proc: RouterProc) -> None:
    assert stop_process(router_proc.proc, signal.SIGTERM) == 0
    router_proc.log.join()
    assert any("router stopping" in ln for ln in router_proc.log.lines)


@pytest.mark.network
def test_router_process_exits_0_on_sigint(router_proc: RouterProc) -> None:
    assert stop_process(router_proc.proc, signal.SIGINT) == 0


@pytest.mark.network
def test_in_process_router_with_peer_clients() -> None:
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    stop, ready = threading.Event(), threading.Event()
    codes: list[int] = []
    thread = threading.Thread(
        target=lambda: codes.append(
            router.run_router(
                make_config("router", listen=[endpoint]),
                stop,
                listen=[endpoint],
                on_ready=lambda _s: ready.set(),
            )
        )
    )
    thread.start()
    try:
        assert ready.wait(TIMEOUT_S)
        with ZenohNode(make_config("peer", connect=[endpoint])) as a:
            with ZenohNode(make_config("client", connect=[endpoint])) as b:
                inbox = b.inbox(wire.state_key(NET, "v1"))
                pub = a.publisher(wire.state_key(NET, "v1"))
                assert pub.wait_matching(TIMEOUT_S)
                pub.put(b"hello")
                assert inbox.wait_for_arrival(TIMEOUT_S)
                assert [i.payload for i in inbox.drain()] == [b"hello"]
    finally:
        stop.set()
        thread.join(TIMEOUT_S)
    assert codes == [0]


@pytest.mark.network
def test_router_port_in_use_exits_1(router_proc: RouterProc) -> None:
    stop = threading.Event()
    stop.set()
    conf = make_config("router", listen=[router_proc.endpoint])
    assert router.run_router(conf, stop, listen=[router_proc.endpoint]) == 1


@pytest.mark.network
def test_router_process_with_config_file(tmp_path: Path) -> None:
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    conf_file = tmp_path / "router.json5"
    conf_file.write_text(f'{{ mode: "router", listen: {{ endpoints: ["{endpoint}"] }} }}\n')
    proc, log = spawn_module(
        ["infrastructure.roadside.router", "--config", str(conf_file), "--insecure"]
    )
    try:
        assert log.wait_for(f"router listening on {endpoint}"), "".join(log.lines)
        with ZenohNode(make_config("client", connect=[endpoint])) as node:
            assert not node.session.is_closed()
    finally:
        code = stop_process(proc)
        log.join()
    assert code == 0


def test_router_bad_config_file_exit_2(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    missing = tmp_path / "missing.json5"
    assert router.main(["--config", str(missing)]) == 2
    assert "--config" in capsys.readouterr().err


def test_inbox_wait_for_count_wakes_once_the_count_is_stored() -> None:
    box = PeerPhaseInbox(None, "k/**", keep_all=True)
    assert not box.wait_for_count(1, 0.01)  # nothing stored: times out
    box.offer("k/a", b"1")
    assert box.wait_for_count(1, 0.01) and not box.wait_for_count(2, 0.01)
    woke = threading.Event()

    def waiter() -> None:
        if box.wait_for_count(3, 10.0):
            woke.set()

    t = threading.Thread(target=waiter)
    t.start()
    box.offer("k/b", b"2")  # 2 of 3 stored: the waiter sleeps on
    assert not woke.wait(0.2)
    box.offer("k/a", b"3")  # keep_all: a second item of a key counts too
    assert woke.wait(5.0)
    t.join(5.0)
    assert len(box.drain()) == 3
    box.offer("k/c", b"4")  # the threshold is gone after the wait: any arrival counts
    assert box.wait_for_count(1, 0.01) and box.pending() == 1
    latest = PeerPhaseInbox(None, "k/**")  # latest value: a superseded item is not counted
    latest.offer("k/a", b"1")
    latest.offer("k/a", b"2")
    assert not latest.wait_for_count(2, 0.01) and latest.pending() == 1


@pytest.mark.network
def test_remote_only_inbox_skips_the_own_session(make_client: Callable[[], ZenohNode]) -> None:
    """An agent's phase inbox (``remote_only``) gets a peer's phases but not the ones its own
    session publishes; a plain inbox on the same session gets both."""
    me, peer = make_client(), make_client()
    remote = me.inbox(wire.phase_subscription(NET), keep_all=True, remote_only=True)
    every = me.inbox(wire.phase_subscription(NET), keep_all=True)
    own_pub = me.phase_publisher(wire.phase_key(NET, "I11", "v1"))
    peer_pub = peer.phase_publisher(wire.phase_key(NET, "I11", "v2"))
    assert peer_pub.wait_matching(TIMEOUT_S)
    own_pub.publish(phase(0))
    peer_pub.publish(phase(0, sender_id="v2", vehicle_id="v2"))
    assert every.wait_received(2, TIMEOUT_S)
    assert remote.wait_received(1, TIMEOUT_S)
    assert sorted(i.key_expr for i in every.drain()) == [
        "kv2x/net/phase/I11/v1", "kv2x/net/phase/I11/v2"]
    # the own sample reached the plain inbox of the same session first: none is on its way
    assert [i.key_expr for i in remote.drain()] == ["kv2x/net/phase/I11/v2"]
    assert remote.counts["received"] == 1
    extra = "kv2x/net/phase/I12/*"
    remote.subscribe(me.session, extra)
    every.subscribe(me.session, extra)
    own12 = me.phase_publisher(wire.phase_key(NET, "I12", "v1"))
    own12.publish(phase(1, intersection_id="I12"))
    assert every.wait_received(3 + 1, TIMEOUT_S)  # on "**" and on the extra subscription
    assert remote.counts["received"] == 1
