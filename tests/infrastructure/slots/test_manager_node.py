"""The slot manager process over Zenoh (infrastructure/slots/manager_node.py): a router on
127.0.0.1 (port picked per test, multicast scouting off), the manager in a thread of this
process, two clients with their own sessions. Client a requests, gets a grant, confirms and
releases it; client b then gets the freed slot. Every wait is on an event with a timeout;
everything started is stopped."""

from __future__ import annotations

import contextlib
import json
import threading
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from agent import wire
from agent.runtime.zenoh_io import ZenohNode, make_config
from infrastructure.slots.manager_config import SlotsConfig
from infrastructure.slots.manager_core import SlotManagerCore
from infrastructure.slots.manager_node import run_slot_manager
from tests.helpers import RouterProc, spawn_module, stop_process
from tests.infrastructure.slots.slot_helpers import MANAGER, V_ROUTE, Agent

NET = "kvslots"
WAIT_S = 10.0

pytestmark = pytest.mark.network


class Client:
    """One vehicle's session: publishers to the manager, an inbox of its answers."""

    def __init__(self, endpoint: str, vehicle_id: str) -> None:
        self.node = ZenohNode(make_config("client", connect=[endpoint]))
        self.agent = Agent(vehicle_id)
        self.box = self.node.inbox(
            wire.slot_vehicle_subscription(NET, wire.KeyKind.SLOT_GRANT, vehicle_id),
            keep_all=True)
        for kind in (wire.KeyKind.SLOT_DENY, wire.KeyKind.SLOT_REVOKE):
            self.box.subscribe(self.node.session,
                               wire.slot_vehicle_subscription(NET, kind, vehicle_id))
        self.pubs = {
            kind: self.node.publisher(wire.slot_key(NET, kind, MANAGER, vehicle_id))
            for kind in wire.SLOT_TO_MANAGER
        }
        self.filter = wire.ReceiveFilter(max_age_ns=None, stream_ttl_ns=60 * 10**9)
        self.got: list[wire.Message] = []

    def send(self, msg: wire.Message) -> None:
        kind = wire.parse_key(wire.key_for(NET, msg)).kind
        pub = self.pubs[kind]
        assert pub.wait_matching(WAIT_S), f"no manager subscribed to {pub.key_expr}"
        pub.publish(msg)

    def answer(self, model: type[Any]) -> Any:
        """The next answer of type ``model`` (earlier ones of other types are kept)."""
        deadline = time.monotonic() + WAIT_S
        while True:
            for i, m in enumerate(self.got):
                if isinstance(m, model):
                    return self.got.pop(i)
            left = deadline - time.monotonic()
            assert left > 0, f"no {model.__name__} within {WAIT_S} s (got {self.got})"
            if self.box.wait_for_arrival(left):
                for item in self.box.drain():
                    msg = self.filter.accept(item.key_expr, item.payload, time.time_ns())
                    assert msg is not None, self.filter.last_drop
                    self.got.append(msg)

    def close(self) -> None:
        self.node.close()


@contextlib.contextmanager
def _manager(endpoint: str, **settings: Any) -> Iterator[tuple[SlotManagerCore, dict[str, Any]]]:
    """A slot manager owning nodes 1 and 3 in a thread of this process, stopped on exit."""
    base: dict[str, Any] = dict(connect=(endpoint,), network=NET, node_id=MANAGER,
                                nodes=("1", "3"), conflicts=("1:2",), grant_ttl_s=30.0,
                                idle_timeout_s=0.02, revoke_on_agent_loss=False)
    opts = SlotsConfig(**{**base, **settings})
    stop, ready = threading.Event(), threading.Event()
    result: dict[str, Any] = {}
    cores: list[SlotManagerCore] = []

    def on_ready(core: SlotManagerCore) -> None:
        cores.append(core)
        ready.set()

    def body() -> None:
        result.update(run_slot_manager(opts, stop, on_ready=on_ready))

    thread = threading.Thread(target=body, name="slot-manager", daemon=True)
    thread.start()
    try:
        assert ready.wait(WAIT_S), "slot manager did not start"
        yield cores[0], result
    finally:
        stop.set()
        thread.join(WAIT_S)
        assert not thread.is_alive(), "slot manager did not stop"


@pytest.fixture
def manager_proc() -> Iterator[tuple[str, SlotManagerCore, dict[str, Any]]]:
    """A router and a slot manager (a thread of this process) owning nodes 1 and 3."""
    with RouterProc() as router, _manager(router.endpoint) as (core, result):
        yield router.endpoint, core, result


def test_request_grant_release_then_a_second_client_gets_the_freed_slot(
    manager_proc: tuple[str, SlotManagerCore, dict[str, Any]],
) -> None:
    endpoint, core, _ = manager_proc
    a, b = Client(endpoint, "a"), Client(endpoint, "b")
    try:
        now = time.time()
        a.send(a.agent.request(V_ROUTE, 14, now, window=0))
        ga = a.answer(wire.SlotGrantMsg)
        assert ga.slots == (14, 20) and not ga.confirmed and ga.sender_id == MANAGER
        a.send(a.agent.confirm(ga.grant_id, time.time()))
        assert a.answer(wire.SlotGrantMsg).confirmed
        # b asks for the same single slot while a holds it: refused, named
        b.send(b.agent.request(V_ROUTE, 14, time.time(), window=0, key=-1.0))
        deny = b.answer(wire.SlotDenyMsg)
        assert deny.reason is wire.SlotDenyReason.NO_SLOTS
        # a hostile payload on b's request key: counted by the manager, which keeps serving
        b.pubs[wire.KeyKind.SLOT_REQUEST].put(b'{"schema_version":2,"hops":[]}')
        a.send(a.agent.release(ga.grant_id, time.time()))
        ack = a.answer(wire.SlotRevokeMsg)
        assert ack.reason is wire.SlotRevokeReason.RELEASED and ack.grant_id == ga.grant_id
        b.send(b.agent.request(V_ROUTE, 14, time.time(), window=0, key=-1.0))
        gb = b.answer(wire.SlotGrantMsg)
        assert gb.slots == (14, 20) and gb.grant_id != ga.grant_id
        assert core.filter.counts["out_of_range"] == 1, core.filter.summary()
        assert core.filter.last_drop is not None and "field hops=[]" in core.filter.last_drop.detail
        assert core.grant_of("b") is not None and core.grant_of("a") is None
    finally:
        a.close()
        b.close()


def test_sim_clock_follows_the_plant_and_a_lost_agent_loses_its_grant(router: RouterProc) -> None:
    with _manager(router.endpoint, clock="sim", revoke_on_agent_loss=True,
                  grant_ttl_s=2.0) as (core, result):
        plant = ZenohNode(make_config("client", connect=[router.endpoint]))
        a = Client(router.endpoint, "a")
        try:
            token = a.node.token(wire.alive_key(NET, "agent", "a"))
            state_pub = plant.publisher(wire.state_key(NET, "a"))
            assert state_pub.wait_matching(WAIT_S)
            state_pub.publish(wire.StateMsg(
                sender_id="plant", epoch=1, seq=0, stamp_ns=0, vehicle_id="a", step=123,
                t_s=12.3, segment_id="S", s_m=-50.0, speed_mps=10.0, accel_mps2=0.0))
            # the request is stamped on the plant's clock: it waits until the manager has it
            deadline = time.monotonic() + WAIT_S
            while core.now_s != 12.3:
                assert time.monotonic() < deadline, "manager never took the plant's clock"
                time.sleep(0.01)
            a.send(a.agent.request(V_ROUTE, 14, 12.3, window=0))
            ga = a.answer(wire.SlotGrantMsg)
            assert (ga.issued_s, ga.expires_s) == (12.3, 14.3)
            a.send(a.agent.confirm(ga.grant_id, 12.4))
            assert a.answer(wire.SlotGrantMsg).confirmed
            token.undeclare()  # the agent process is gone: its grant goes with it
            rev = a.answer(wire.SlotRevokeMsg)
            assert rev.reason is wire.SlotRevokeReason.AGENT_GONE and rev.grant_id == ga.grant_id
            assert core.held() == {}
        finally:
            a.close()
            plant.close()
    assert result["ended_agent_gone"] == 1 and result["state_rx"]["accepted"] == 1


def test_kv2x_slots_process_serves_and_writes_its_report(router: RouterProc,
                                                          tmp_path: Path) -> None:
    report = tmp_path / "slots.json"
    proc, log = spawn_module([
        "kv2x.cli", "slots", "--connect", router.endpoint, "--network", NET, "--id", MANAGER,
        "--nodes", "1", "--nodes", "3", "--conflicts", "1:2", "--report", str(report),
    ])
    a = None
    try:
        assert log.wait_for(f"slot manager {MANAGER}: nodes [1, 3]", WAIT_S), log.text()
        a = Client(router.endpoint, "a")
        a.send(a.agent.request(V_ROUTE, 14, time.time(), window=0))
        assert a.answer(wire.SlotGrantMsg).slots == (14, 20)
    finally:
        if a is not None:
            a.close()
        rc = stop_process(proc)
        log.join()
    assert rc == 0, log.text()
    rep = json.loads(report.read_text())
    assert rep["manager_id"] == MANAGER and rep["granted"] == 1 and rep["held"] == 1
    assert rep["scheduler"]["granted"] == 1 and rep["answers"] == 1
