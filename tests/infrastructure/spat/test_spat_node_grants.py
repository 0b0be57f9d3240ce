"""``kv2x spat --controller kuramoto-slots``: the broadcaster process's lights follow the plant's
slot grants (infrastructure/spat/grant_feed.py in infrastructure/spat/node.py).

Without processes: the grant feed screens what it hears (malformed, duplicated, stale grants
and grants of another manager counted and dropped), shows the failsafe before a clock and while
the phase feed is silent, and the green of a granted approach around its box instant while the
crossing approach stays red; the config refuses kuramoto-slots off the sim clock, naming the
field. Over Zenoh: ``kv2x up --controller kuramoto-slots`` (127.0.0.1, port per run, scouting
off) with the broadcaster on; a test subscriber checks every SPaT message it receives: greens
only on approaches the vehicles' routes cross, never two conflicting ones, and an approach no
route crosses never green (under the phase windows every approach turns green each wave).
"""

from __future__ import annotations

import functools
from pathlib import Path
from typing import Any

import pytest

from agent import wire
from agent.design.network_design import Design, design
from agent.runtime.process_config import SpatConfig
from agent.safety.wave_clock import slot_clock
from agent.scenario.model import PAPER_SAFE
from agent.wire.slot_msgs import SlotGrantMsg, SlotHopWire
from agent.wire.spat_model import MovementPhaseState
from infrastructure.spat import node as sn
from infrastructure.spat.grant_feed import GrantFeed, grant_subscriptions
from infrastructure.spat.plan import GROUP_H, GROUP_V, SpatNodeConfig, signal_specs
from tests.helpers import close_zenoh_objects, pid_alive
from tests.kv2x.test_up import SPAT_REGISTRY, _check_message, _Recorder

NET = "kvspatgrants"
N_AGENTS = 4
GREEN_STATES = frozenset({MovementPhaseState.PERMISSIVE_MOVEMENT_ALLOWED,
                          MovementPhaseState.PROTECTED_MOVEMENT_ALLOWED})


@functools.cache
def _designs() -> tuple[Design, Design]:
    d = design(PAPER_SAFE)
    return d, slot_clock(PAPER_SAFE, d)


def _feed() -> GrantFeed:
    d, _h = _designs()
    return GrantFeed(PAPER_SAFE, d, signal_specs(d), SpatNodeConfig(), network=NET)


def _grant(vid: str, grant_id: int, seq: int, segs: list[int], slots: list[int], t_s: float,
           psi: float, manager: str = "plant") -> tuple[str, bytes]:
    hops = tuple(SlotHopWire(node=s, movement=-1 if h == 0 else 0, lane=s,
                             min_step_slots=0 if h == 0 else 1,
                             max_step_slots=0 if h == 0 else 99)
                 for h, s in enumerate(segs))
    msg = SlotGrantMsg(
        sender_id=manager, epoch=7, seq=seq, stamp_ns=round(t_s * 1e9), vehicle_id=vid,
        manager_id=manager, request_id=0, grant_id=grant_id, hops=hops, slots=tuple(slots),
        issued_s=t_s, expires_s=t_s, confirmed=True, take_hop=0, clock_t_s=t_s,
        clock_psi_rad=psi,
    )
    return wire.slot_key(NET, wire.KeyKind.SLOT_GRANT, manager, vid), wire.encode(msg)


def _state_now(msg: wire.SpatWireMsg, approach: str) -> MovementPhaseState:
    (ist,) = msg.spat.intersections
    (ms,) = [m for m in ist.states if m.movement_name == approach]
    return ms.state_time_speed[0].event_state


def test_grant_feed_counts_and_drops_bad_grants_and_shows_the_granted_green() -> None:
    """One H0 vehicle granted the box instant 12 of intersection 0 (its approach segment 0,
    clock psi = 0 at t = 0): the feed shows the failsafe before that grant and while the phase
    feed is silent; with it, H0's approach is green around the instant's stop-line time and the
    crossing V approach red, the broadcaster's audit clean. Malformed, duplicated and stale
    payloads and another manager's grant are counted and dropped."""
    _d, h = _designs()
    net = h.network
    inter = net.intersections[0]
    feed = _feed()
    iid = inter.id
    assert all(m.failsafe for m in feed.tick(0.0, feed_ok=True))  # no clock yet
    seg_h = inter.approach_h
    good = _grant("0", 1, 5, [seg_h], [12], 0.0, 0.0)
    key, payload = good
    bad = [
        (key, b"{not json"),                                        # malformed
        good,                                                       # (taken)
        good,                                                       # duplicate seq
        _grant("0", 1, 6, [seg_h], [12], 0.0, 0.0),                 # stale grant id
        _grant("0", 9, 7, [seg_h], [12], 0.0, 0.0, manager="rsu"),  # another manager
        (key.replace("/0", "/1"), payload),                         # key != vehicle: spoofed
    ]
    assert feed.take(bad, 0) == 1
    rep = feed.report()
    assert rep["rx"]["malformed"] == 1 and rep["rx"]["duplicate"] == 1
    assert rep["rx"]["spoofed"] == 1 and rep["other_manager"] == 1
    assert rep["ledger"]["grants"] == 1 and rep["ledger"]["stale"] == 1
    # the stop-line time of the box instant slot 12 holds (the ledger's clock)
    n = feed.ledger.instant(seg_h, 12)
    t_inst = feed.ledger.clocks(0.0)[iid].stop_line_time_s(n, GROUP_H)
    assert t_inst > 0.0
    (at,) = [m for m in feed.tick(t_inst, feed_ok=True) if m.intersection_id == iid]
    assert not at.failsafe
    names = {GROUP_H: net.segments[inter.approach_h].id, GROUP_V: net.segments[inter.approach_v].id}
    assert _state_now(at, names[GROUP_H]) in GREEN_STATES
    assert _state_now(at, names[GROUP_V]) not in GREEN_STATES
    # long after the instant, both red; the phase feed silent: the failsafe
    (late,) = [m for m in feed.tick(t_inst + 30.0, feed_ok=True) if m.intersection_id == iid]
    assert not late.failsafe and all(
        _state_now(late, n) not in GREEN_STATES for n in names.values())
    assert all(m.failsafe for m in feed.tick(t_inst + 31.0, feed_ok=False))
    b = feed.report()["broadcaster"]
    assert b["audit"]["conflicting_green_messages"] == 0 and b["counts"]["refused"] == 0
    assert b["counts"]["errors"] == 0 and feed.report()["feed_failsafe_ticks"] == 1


def test_grant_feed_a_box_instant_held_twice_is_the_failsafe_not_a_crash() -> None:
    """Intersection 0's two approaches both have half-wave offset 0 on paper-safe, so slot 12
    of each is box instant 12: two vehicles granted it (the scheduler never does; e.g. two
    re-grants heard out of order) make that tick the failsafe, counted, and the loop goes on."""
    _d, h = _designs()
    inter = h.network.intersections[0]
    feed = _feed()
    assert feed.ledger.instant(inter.approach_h, 12) == feed.ledger.instant(inter.approach_v, 12)
    feed.take([_grant("0", 1, 1, [inter.approach_h], [12], 0.0, 0.0),
               _grant("1", 2, 2, [inter.approach_v], [12], 0.0, 0.0)], 0)
    assert all(m.failsafe for m in feed.tick(1.0, feed_ok=True))
    assert feed.report()["held_errors"] == 1
    assert "held by vehicles" in (feed.report()["first_held_error"] or "")
    feed.take([_grant("1", 3, 3, [inter.approach_v], [13], 0.5, 0.0)], 0)  # re-granted
    assert not any(m.failsafe for m in feed.tick(1.5, feed_ok=True))
    assert feed.report()["held_errors"] == 1


def test_spat_config_controller_names_its_values_and_needs_the_sim_clock() -> None:
    from pydantic import ValidationError

    base = {"connect": ("tcp/127.0.0.1:7447",)}
    cfg = SpatConfig.model_validate({**base, "clock": "sim", "controller": "kuramoto-slots"})
    assert cfg.controller == "kuramoto-slots" and cfg.plant_id == "plant"
    assert SpatConfig.model_validate(base).controller == "kuramoto"
    with pytest.raises(ValidationError, match="'kuramoto' or 'kuramoto-slots'"):
        SpatConfig.model_validate({**base, "controller": "slots"})
    with pytest.raises(ValidationError, match="needs clock 'sim'.*got clock 'wall'"):
        SpatConfig.model_validate({**base, "controller": "kuramoto-slots"})
    with pytest.raises(ValidationError, match="plant id"):
        SpatConfig.model_validate({**base, "plant_id": "a/b"})
    with pytest.raises(ValidationError, match="Extra inputs are not permitted"):
        SpatConfig.model_validate({**base, "grants": True})
    args = sn.build_parser().parse_args(
        ["--connect", "tcp/127.0.0.1:7447", "--clock", "sim", "--controller", "kuramoto-slots",
         "--plant-id", "p1"])
    opts = sn.options(args, {})
    assert (opts.controller, opts.plant_id) == ("kuramoto-slots", "p1")
    assert grant_subscriptions(NET, "p1") == (
        f"kv2x/{NET}/slot_grant/p1/*", f"kv2x/{NET}/slot_revoke/p1/*")


def test_up_passes_its_controller_and_plant_id_to_the_spat_child(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    from tests.helpers import capture_up_children

    argv = capture_up_children(monkeypatch, 2, tmp_path / "up", network=NET,
                               controller="kuramoto-slots")[2]
    (spat,) = [a for a in argv if a[2] == "infrastructure.spat.node"]
    args = sn.build_parser().parse_args(spat[3:])
    opts = sn.options(args, {})
    assert (opts.controller, opts.plant_id, opts.clock) == ("kuramoto-slots", "plant", "sim")
    argv = capture_up_children(monkeypatch, 2, tmp_path / "up2", network=NET)[2]
    (spat,) = [a for a in argv if a[2] == "infrastructure.spat.node"]
    assert sn.options(sn.build_parser().parse_args(spat[3:]), {}).controller == "kuramoto"


def _route_approaches(n: int) -> set[str]:
    """The approach segment ids (SPaT movement names) the first ``n`` vehicles' routes cross
    into a box (what ``kv2x plant --vehicles n --scenario paper-safe`` runs)."""
    from simulator_bridge.plant_process.plant_run import small_scenario

    _scenario, dem = small_scenario(n, scenario=PAPER_SAFE)
    net = _designs()[0].network
    return {net.segments[int(s)].id for route in dem.routes for s in route
            if int(s) >= 0 and net.segments[int(s)].downstream >= 0}


@pytest.mark.network
@pytest.mark.slow
@pytest.mark.parametrize("secure", [False, True], ids=["insecure", "secure"])
def test_up_kuramoto_slots_spat_follows_the_grants(tmp_path: Path, secure: bool) -> None:
    """With ``secure`` the run is under mTLS and the fleet's ACL: the broadcaster's grant
    subscriptions pass it (the router denies nothing) and the test listens as ``vehicle-0``."""
    from agent.runtime.zenoh_io import ZenohNode, make_config
    from kv2x.up import run_up, spat_problem
    from tests.helpers import GENEROUS_WAITS

    rec = _Recorder()
    nodes: list[Any] = []
    listening: dict[str, bool] = {}

    def listen(endpoint: str) -> None:
        conf = make_config("client", connect=[endpoint])
        if secure:  # a vehicle identity may subscribe to the SPaT
            from agent.runtime.session import session_config

            conf = session_config((endpoint,), tmp_path / "run" / "pki" / "vehicle-0.json5")
        node = ZenohNode(conf)
        nodes.append(node)
        nodes.append(node.session.declare_subscriber(f"kv2x/{NET}/spat/*", rec))
        presence = node.presence(wire.alive_subscription(NET, "spat"))
        listening["spat_alive"] = presence.wait_until(lambda keys: len(keys) >= 1, timeout_s=60)

    try:
        res = run_up(N_AGENTS, tmp_path / "run", network=NET, timeout_s=300.0,
                     scenario="paper-safe", controller="kuramoto-slots", on_started=listen,
                     trajectories=False, secure=secure, barrier_ms=GENEROUS_WAITS["barrier_ms"],
                     deadline_ms=GENEROUS_WAITS["deadline_ms"])
    finally:
        close_zenoh_objects(nodes)
    s = res.summary
    assert listening == {"spat_alive": True}
    assert [p for p in res.pids if pid_alive(p)] == []
    assert s["collisions"] == 0 and s["conflicts"] == 0 and s["headway_violations"] == 0
    assert s["vehicles_finished"] == N_AGENTS
    if secure:
        assert s["up"]["security"] == "mTLS + ACL"
        assert s["router"]["acl"]["denied"] == 0, s["router"]["acl"]
    assert [p["returncode"] for p in s["processes"] if p["role"] == "spat"] == [0]
    rep = s["spat"]
    assert spat_problem(rep) is None and rep["source"] == "grants"
    g = rep["grants"]
    assert g["ledger"]["grants"] >= N_AGENTS and g["ledger"]["refused"] == 0
    assert g["rx"]["malformed"] == 0 and g["rx"]["spoofed"] == 0 and g["other_manager"] == 0
    assert g["broadcaster"]["counts"]["refused"] == 0
    assert g["broadcaster"]["counts"]["errors"] == 0
    audit = rep["audit"]  # the node's own audit of what it published
    assert audit["conflicting_green_messages"] == 0 and audit["undecodable"] == 0
    assert audit["messages"] == rep["sent"] and audit["normal"] > 0

    crossed = _route_approaches(N_AGENTS)
    conflicts: dict[str, set[frozenset[str]]] = {}
    dsg = _designs()[0]
    for inter in dsg.network.intersections:
        pair = frozenset({dsg.network.segments[inter.approach_h].id,
                          dsg.network.segments[inter.approach_v].id})
        conflicts[inter.id] = {pair}
    with rec.lock:
        samples = list(rec.samples)
    green_seen: set[str] = set()
    for key, payload in samples:
        msg = wire.decode(key, payload, registry=SPAT_REGISTRY)
        assert isinstance(msg, wire.SpatWireMsg)
        _check_message(msg, conflicts)  # never two conflicting greens, now or announced
        (ist,) = msg.spat.intersections
        green_seen |= {str(ms.movement_name) for ms in ist.states
                       if ms.state_time_speed[0].event_state in GREEN_STATES}
    all_approaches = set().union(*(p for ps in conflicts.values() for p in ps))
    print(f"kv2x up --controller kuramoto-slots {N_AGENTS} vehicles: SPaT {len(samples)} "
          f"received, green on {sorted(green_seen)}, routes cross {sorted(crossed)}")
    assert green_seen and green_seen <= crossed  # greens follow the grants
    assert all_approaches - crossed  # idle approaches exist ...
    assert not green_seen & (all_approaches - crossed)  # ... and never turned green
    assert len(samples) >= 0.8 * audit["messages"]
