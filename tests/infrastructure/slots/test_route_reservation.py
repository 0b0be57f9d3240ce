"""A route across two slot managers (infrastructure/slots/route_reservation.py): the agent
reserves the legs in route order, releases on a refusal and confirms once every leg is
granted; the schedules are the hand-computed ones of test_manager_core.py (where one manager
owned every node), so splitting the nodes between managers changes no grant."""

from __future__ import annotations

import pytest

from agent import wire
from infrastructure.slots.manager_core import SlotManagerCore
from infrastructure.slots.route_reservation import Leg, RouteReservation, RouteState
from tests.infrastructure.slots.slot_helpers import H_ROUTE, V_ROUTE, Agent, manager, send


def _net() -> dict[str, SlotManagerCore]:
    # m1 owns node 0 (the first box of the corridor); m2 the crossing box 1 and nodes 2, 3
    return {"m1": manager((0,), manager_id="m1", ttl_s=5.0),
            "m2": manager((1, 2, 3), manager_id="m2", ttl_s=5.0)}


def _run(cores: dict[str, SlotManagerCore], res: RouteReservation,
         out: list[wire.Message], t_s: float) -> None:
    """Deliver messages until the exchange is quiet (the network, in order)."""
    while out:
        msg = out.pop(0)
        for answer in send(cores[msg.manager_id], msg):  # type: ignore[attr-defined]
            out.extend(res.take(answer, t_s))


def _h_route(min_step: int = 10, max_step: int = 20) -> list[Leg]:
    hop1 = wire.SlotHopWire(node=1, movement=1, lane=1, min_step_slots=min_step,
                            max_step_slots=max_step)
    return [Leg("m1", H_ROUTE[:1]), Leg("m2", (hop1, H_ROUTE[2]))]


def test_two_managers_grant_the_single_manager_schedule() -> None:
    cores = _net()
    a = RouteReservation("a", _h_route())
    _run(cores, a, a.start(4, 34, 0.0, 0.0), 0.0)
    assert a.state is RouteState.HELD
    assert [s for _h, s in a.slots()] == [4, 14, 20]
    b = Agent("b")
    gb = send(cores["m2"], b.request(V_ROUTE, 14, 0.1, manager_id="m2"))[0]
    assert isinstance(gb, wire.SlotGrantMsg) and gb.slots == (15, 21)
    c = RouteReservation("c", _h_route())
    _run(cores, c, c.start(5, 35, 0.2, 0.2), 0.2)
    assert c.state is RouteState.HELD and [s for _h, s in c.slots()] == [5, 16, 22]
    # the lane between the managers (lane 1, ending at node 1) is recorded downstream, keyed by
    # the upstream slot: a before c
    assert [v for v, _k, _b in cores["m2"].scheduler.lane_members(1)] == [1, 3]
    assert all(core.scheduler.counters.as_dict()["expired"] == 0 for core in cores.values())


def test_refusal_downstream_releases_upstream_and_the_retry_succeeds() -> None:
    cores = _net()
    b = Agent("b")
    send(cores["m2"], b.request(V_ROUTE, 14, 0.0, window=0, manager_id="m2"))  # node 1 slot 14
    a = RouteReservation("a", _h_route(10, 10))  # a fixed speed: node 1 exactly 10 slots later
    _run(cores, a, a.start(4, 4, 0.0, 0.0), 0.0)
    assert a.state is RouteState.FAILED
    assert isinstance(a.failure, wire.SlotDenyMsg)
    assert a.failure.reason is wire.SlotDenyReason.NO_SLOTS
    assert cores["m1"].held() == {} and cores["m1"].counts["ended_released"] == 1
    assert cores["m1"].scheduler.holders(0, 4) == []
    assert a.retry_from == 5
    _run(cores, a, a.start(a.retry_from, a.retry_from + 30, 0.0, 0.1), 0.1)
    assert a.state is RouteState.HELD and [s for _h, s in a.slots()] == [5, 15, 21]
    out = a.release(0.5)
    assert [type(m) for m in out] == [wire.SlotReleaseMsg, wire.SlotReleaseMsg]
    _run(cores, a, out, 0.5)
    assert cores["m1"].held() == {} and set(cores["m2"].held()) == {"b"}


def test_a_revoked_leg_ends_the_route_and_frees_the_other_legs() -> None:
    cores = _net()
    a = RouteReservation("a", _h_route())
    _run(cores, a, a.start(4, 34, 0.0, 0.0), 0.0)
    assert a.state is RouteState.HELD
    revoked = cores["m2"].agent_gone("a", stamp_ns=1)
    out = a.take(revoked[0], 1.0)
    assert a.state is RouteState.FAILED and [type(m) for m in out] == [wire.SlotReleaseMsg]
    _run(cores, a, out, 1.0)
    assert cores["m1"].held() == {} and cores["m2"].held() == {}


def test_routes_that_come_back_to_a_manager_are_refused() -> None:
    with pytest.raises(ValueError, match="visit one manager twice"):
        RouteReservation("a", [Leg("m1", H_ROUTE[:1]), Leg("m2", H_ROUTE[1:2]),
                               Leg("m1", H_ROUTE[2:])])
    with pytest.raises(ValueError, match="merge them"):
        RouteReservation("a", [Leg("m1", H_ROUTE[:1]), Leg("m1", H_ROUTE[1:])])
