"""Roadside aggregator: the per-step core without zenoh, the CLI checks, and ``kv2x up
--topology aggregate`` (router, plant, aggregator and 12 agent processes on 127.0.0.1, port
picked per test, multicast scouting off) against the in-process all-to-all simulator.
"""

from __future__ import annotations

import json
import math
import os
import threading
from pathlib import Path
from typing import Any

import msgspec
import numpy as np
import pytest

from agent import wire
from agent.coordination.communication import ALL_TO_ALL, local_order_parameter, mean_field_from_sums
from agent.onboard.node import AgentRun
from agent.runtime.process_config import AgentConfig
from infrastructure.roadside.aggregator import AggregatorCore, main
from tests.helpers import GENEROUS_WAITS, assert_up_equals_in_process, follow_steps, pid_alive

NET = "kvagg"
IDS = ("I00", "I01", "exit")
N_AGENTS = 8
RUN_TIMEOUT_S = 300.0


def _phase(vid: str, step: int, inter: str, theta: float) -> wire.PhaseMsg:
    return wire.PhaseMsg(
        sender_id=vid, epoch=1, seq=step, stamp_ns=step * 100_000_000, vehicle_id=vid,
        intersection_id=inter, segment_id="S", phase_rad=theta, omega_rad_s=1.0,
        speed_mps=10.0, s_m=-50.0, step=step,
    )


def _state(step: int, active: tuple[str, ...], vid: str = "a") -> wire.StateMsg:
    return wire.StateMsg(
        sender_id="plant", epoch=1, seq=step, stamp_ns=step * 100_000_000, vehicle_id=vid,
        step=step,
        t_s=step * 0.1, segment_id="S", s_m=-50.0, speed_mps=10.0, accel_mps2=0.0,
        active_ids=active,
    )


def test_core_waits_for_every_active_phase_and_sums_per_intersection() -> None:
    core = AggregatorCore(IDS, "rsu")
    assert core.pending_step() is None
    core.take_phase(_phase("a", 0, "I00", 0.5))  # before the state of its step: buffered
    core.take_state(_state(0, ("a", "b", "c")))
    assert core.pending_step() == 0 and not core.ready(0)
    assert core.missing(0) == ["b", "c"]
    core.take_phase(_phase("b", 0, "I00", 1.0))
    core.take_phase(_phase("c", 0, "exit", 2.0))
    assert core.ready(0)
    msgs = core.publish(0, wall_ns=123)
    assert [m.intersection_id for m in msgs] == list(IDS)
    assert all(m.wall_ns == 123 for m in msgs)
    by = {m.intersection_id: m for m in msgs}
    assert by["I00"].n_vehicles == 2 and by["I01"].n_vehicles == 0 and by["exit"].n_vehicles == 1
    assert by["I00"].sum_cos == pytest.approx(math.cos(0.5) + math.cos(1.0), abs=1e-15)
    assert by["I01"].r == 0.0 and by["I01"].sum_cos == 0.0
    assert all(m.step == 0 and m.complete and m.stamp_ns == 0 for m in msgs)
    r, psi = mean_field_from_sums(
        [m.sum_cos for m in msgs], [m.sum_sin for m in msgs], [m.n_vehicles for m in msgs]
    )
    r_ref, psi_ref = local_order_parameter(np.array([0.5, 1.0, 2.0]), ALL_TO_ALL)
    assert r == pytest.approx(r_ref[0], abs=1e-12) and psi == pytest.approx(psi_ref[0], abs=1e-12)
    # each message round-trips through the wire screening on its own key
    filt = wire.ReceiveFilter(max_age_ns=10**9)
    for m in msgs:
        assert filt.accept(wire.key_for(NET, m), wire.encode(m), 0) == m
    # a phase of a published step is late; the next step starts over
    core.take_phase(_phase("b", 0, "I00", 1.0))
    assert core.counts["late_phases"] == 1 and core.pending_step() is None
    core.take_state(_state(1, ("a",)))
    core.take_phase(_phase("a", 1, "nowhere", 0.0))
    assert core.counts["unknown_intersection"] == 1
    msgs1 = core.publish(1)  # at the deadline, without a's phase
    assert not any(m.complete for m in msgs1) and sum(m.n_vehicles for m in msgs1) == 0
    assert core.counts["steps_incomplete"] == 1 and core.counts["steps_published"] == 2
    assert [m.seq for m in msgs1] == [1, 1, 1]


def _report(sender: str, vid: str, flagged: bool, seq: int) -> tuple[str, bytes]:
    msg = wire.MisbehaviourReport(
        sender_id=sender, epoch=5, seq=seq, stamp_ns=0, vehicle_id=vid, flagged=flagged,
        step=seq, t_s=0.1 * seq, since_step=0, reasons=("position",) if flagged else (),
    )
    return wire.key_for(NET, msg), wire.encode(msg)


def test_reported_vehicle_left_out_of_the_sums_and_not_waited_for() -> None:
    core = AggregatorCore(IDS, "rsu", roadside_id="plant")
    core.take_reports([_report("vehicle-9", "b", True, 0)], 0)  # not the roadside: dropped
    assert core.reports.excluded == {} and core.reports.foreign == 1
    core.take_reports([_report("plant", "b", True, 1)], 1)
    assert core.reports.excluded == {"b": 1}
    core.take_state(_state(0, ("a", "b", "c")))
    core.take_phase(_phase("a", 0, "I00", 0.5))
    assert core.missing(0) == ["c"]  # b's phase is not waited for
    core.take_phase(_phase("b", 0, "I00", 3.0))  # the liar's claim arrives anyway
    core.take_phase(_phase("c", 0, "I00", 1.0))
    assert core.ready(0)
    by = {m.intersection_id: m for m in core.publish(0)}
    assert by["I00"].n_vehicles == 2 and by["I00"].complete
    assert by["I00"].sum_cos == pytest.approx(math.cos(0.5) + math.cos(1.0), abs=1e-15)
    assert core.counts["phases_excluded"] == 1
    core.take_reports([_report("plant", "b", False, 2)], 2)  # cleared: counted again
    core.take_state(_state(1, ("a", "b", "c")))
    assert core.missing(1) == ["a", "b", "c"]
    assert core.reports.report()["excluded_ever"] == {"b": -1}


def test_hostile_aggregates_are_counted_and_dropped() -> None:
    good = AggregatorCore(IDS, "rsu")
    good.take_state(_state(0, ("a",)))
    good.take_phase(_phase("a", 0, "I00", 0.5))
    msg = good.publish(0)[0]
    key = wire.aggregate_key(NET, "I00")
    filt = wire.ReceiveFilter(max_age_ns=10**9)
    payload = wire.encode(msg)
    assert filt.accept(key, payload, 0) is not None
    assert filt.accept(key, payload, 0) is None  # replayed
    assert filt.counts["duplicate"] == 1
    assert filt.accept(wire.aggregate_key(NET, "I01"), payload, 0) is None  # key mismatch
    assert filt.counts["spoofed"] == 1
    # more coherence than vehicles: rejected by the model
    data = msgspec.to_builtins(msg)
    data.update(seq=5, sum_cos=3.0, n_vehicles=1)
    assert filt.accept(key, json.dumps(data).encode(), 0) is None
    assert filt.counts["malformed"] == 1
    data.update(sum_cos=float("nan"))
    assert filt.accept(key, json.dumps(data).encode(), 0) is None
    assert filt.counts["malformed"] + filt.counts["out_of_range"] == 2
    assert filt.accept(key, b"\x00" * 5000, 0) is None
    assert filt.counts["oversized"] == 1


def _agent_with(topology: str) -> AgentRun:
    return AgentRun(AgentConfig(vehicle="0", connect=("tcp/127.0.0.1:7447",), topology=topology))


def test_agent_mean_field_from_aggregates_equals_all_to_all() -> None:
    """The same step computed by an all-to-all agent (peers' phases) and an aggregate agent
    (the aggregator's sums over the same phases, own phase included) gives the same command."""
    from agent.design.network_design import design
    from agent.scenario.model import PAPER

    net = design(PAPER).network
    seg = net.segments[net.entries[0]]
    inter = net.intersections[seg.downstream].id
    st = wire.StateMsg(
        sender_id="plant", epoch=1, seq=0, stamp_ns=0, vehicle_id="0", step=0, t_s=0.0,
        segment_id=seg.id, s_m=-seg.length_m + 5.0, speed_mps=10.0, accel_mps2=0.0,
        entered_network=True, entered_segment=True, active_ids=("0", "1", "2", "3"),
    )
    peers = [_phase("1", 0, inter, 2.0), _phase("2", 0, "I22", 4.0), _phase("3", 0, "exit", 5.5)]
    peers = [msgspec.structs.replace(p, stamp_ns=0, segment_id="elsewhere") for p in peers]
    a_all, a_agg = _agent_with("all"), _agent_with("aggregate")
    items = [(wire.phase_key(NET, p.intersection_id, p.vehicle_id), wire.encode(p)) for p in peers]
    a_all.take_phases(items, 0)
    own_all = a_all.begin_step(st)
    assert a_all.barrier_complete(st)
    own = a_agg.begin_step(st)
    assert own.phase_rad == own_all.phase_rad
    assert not a_agg.barrier_complete(st)
    assert any(m.startswith("aggregate/") for m in a_agg.barrier_missing(st))
    core = AggregatorCore(a_agg.agg_ids, "rsu")
    core.take_state(st)
    for p in [own, *peers]:
        core.take_phase(p)
    assert core.ready(0)
    aggs = core.publish(0)
    # only the vehicle at the own intersection is needed locally; a foreign aggregate is ignored
    foreign = msgspec.structs.replace(aggs[0], sender_id="evil")
    a_agg.take_phases(
        [(wire.aggregate_key(NET, m.intersection_id), wire.encode(m)) for m in aggs]
        + [(wire.aggregate_key(NET, foreign.intersection_id), wire.encode(foreign))], 0
    )
    assert a_agg.agg.foreign == 1
    assert a_agg.barrier_missing(st) == [f"phase/{inter} (1 of 2)"]
    a_agg.take_phases(items[:1], 0)
    assert a_agg.barrier_complete(st)
    cmd_all = a_all.finish_step(st)
    cmd_agg = a_agg.finish_step(st)
    assert a_agg.agg.misses == 0 and a_agg.step_errors == 0
    assert a_agg.r_sum == pytest.approx(a_all.r_sum, abs=1e-12)
    assert cmd_agg.jerk_mps3 == pytest.approx(cmd_all.jerk_mps3, abs=1e-9)
    # no aggregate for the next step: coupling off (open loop), counted
    st1 = msgspec.structs.replace(st, step=1, seq=1, t_s=0.1, stamp_ns=100_000_000,
                                  entered_network=False, entered_segment=False)
    a_agg.begin_step(st1)
    a_agg.finish_step(st1)
    assert a_agg.agg.misses == 1


def test_local_subscriptions_depend_on_the_road_graph_only() -> None:
    agent = _agent_with("aggregate")
    every = set(agent.agg_ids)
    before = agent.local_intersections(None)
    assert before <= every
    for sg in agent.dsg.network.segments:
        here = agent.local_intersections(sg.id)
        assert here <= every and len(here) <= 7
        if sg.downstream < 0:
            assert here == {"exit"}


@pytest.mark.parametrize(
    ("argv", "needle"),
    [
        (["--connect", "tcp/127.0.0.1:1", "--deadline-ms", "0"],
         "'deadline_ms' (flag --deadline-ms"),
        (["--connect", "tcp/127.0.0.1:1", "--deadline-ms", "1e6"], "less than or equal to 60000"),
        (["--connect", "tcp/127.0.0.1:1", "--id", "a/b"], "--id"),
        (["--connect", "udp/127.0.0.1:x"], "udp"),
        ([], "--connect"),
    ],
)
def test_cli_rejects_bad_input(argv: list[str], needle: str, capsys: Any) -> None:
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert "kv2x aggregate: error:" in err and needle in err




@pytest.mark.network
@pytest.mark.slow
def test_up_aggregate_reproduces_all_to_all_in_process(tmp_path: Path) -> None:
    from agent.runtime.zenoh_io import ZenohNode, make_config
    from kv2x.up import run_up

    injected: dict[str, Any] = {}
    done = threading.Event()

    def inject(endpoint: str) -> None:
        # hostile aggregates while the run goes: malformed, spoofed key, foreign sender, replay
        with ZenohNode(make_config("client", connect=[endpoint])) as node:
            presence = node.presence(wire.alive_subscription(NET))
            injected["ready"] = presence.wait_until(
                lambda keys: sum("/alive/agent/" in k for k in keys) >= N_AGENTS
                and any("/alive/plant/" in k for k in keys),
                timeout_s=60.0,
            )
            box = node.inbox(wire.aggregate_key(NET, "I00"))
            assert box.wait_for_arrival(30.0)
            first = box.drain()[0].payload
            keys = ("I00", "I01", "I98", "I97")
            pubs = {k: node.publisher(wire.aggregate_key(NET, k)) for k in keys}
            for pub in pubs.values():
                assert pub.wait_matching(10.0)
            assert box.wait_for_arrival(30.0)
            latest = wire.decode(wire.aggregate_key(NET, "I00"), box.drain()[0].payload)
            pubs["I98"].put(b'{"schema_version": 1, "sender_id": ')
            pubs["I97"].put(first)  # payload says I00: spoofed key
            # a fresh aggregate from another sender (own key, so no real one supersedes it)
            pubs["I01"].publish(msgspec.structs.replace(
                latest, sender_id="evil", seq=0, intersection_id="I01"
            ))
            pubs["I00"].put(first)  # replay of an old aggregate: stale
            done.set()

    # generous waits: lockstep is deterministic whatever the timing, as long as no barrier,
    # aggregator or plant deadline expires (2 cores shared with other test runs here)
    res = run_up(
        N_AGENTS, tmp_path / "run", network=NET, timeout_s=RUN_TIMEOUT_S, topology="aggregate",
        on_started=inject, **GENEROUS_WAITS,
    )
    s = res.summary
    assert injected.get("ready") is True and done.is_set()
    assert s["collisions"] == 0 and s["conflicts"] == 0
    assert s["vehicles_finished"] == N_AGENTS
    assert s["missed_deadlines"] == 0 and s["barrier_misses"] == 0
    assert s["coherence_mean_after_transient"] > 0.95
    roles = sorted(p["role"] for p in s["processes"])
    assert roles == ["agent"] * N_AGENTS + ["plant", "roadside", "router", "spat"]
    agg = s["aggregator"]
    assert agg["steps_published"] > 0 and agg["steps_incomplete"] == 0
    assert agg["phases_used"] == s["vehicle_steps"]
    reps = list(s["agents"].values())
    for rep in reps:
        assert rep["topology"] == "aggregate"
        assert rep["aggregate_misses"] == 0 and rep["step_errors"] == 0
        assert rep["phase_subscriptions"] != ["**"]
        if rep["steps"]:
            assert rep["aggregate_latency_ms"]["n"] > 0
        assert set(rep["phase_subscriptions"]) <= {*agg["intersections"]}
    rx = {k: sum(r["phase_rx"][k] for r in reps) for k in reps[0]["phase_rx"]}
    assert rx["malformed"] >= 1 and rx["spoofed"] >= 1
    assert rx["stale"] + rx["duplicate"] + rx["out_of_order"] >= 1
    assert sum(r["foreign_aggregates"] for r in reps) >= 1
    # the same trajectories as the in-process all-to-all simulator, within
    # conftest.POSITION_ATOL_M; measured 1.5e-11 m over the 12-vehicle run (5601 vehicle-steps):
    # the mean field is summed per intersection and then over intersections, a different order
    # than the simulator's mean
    assert_up_equals_in_process(tmp_path / "run", N_AGENTS)
    assert [p for p in res.pids if pid_alive(p)] == []


@pytest.mark.network
@pytest.mark.slow
def test_up_aggregate_survives_a_killed_aggregator(tmp_path: Path) -> None:
    """SIGKILL the aggregator mid-run: the agents notice its token going, stop waiting for
    aggregates (one barrier timeout, not one per step) and run open loop; the run completes
    without a collision."""
    import signal

    from kv2x.up import run_up

    pids: dict[str, int] = {}
    info: dict[str, Any] = {}

    def watch_and_kill(endpoint: str) -> None:
        info["kill_step"] = follow_steps(
            endpoint, f"kv2x/{NET}/aggregate/*", wire.AggregateMsg, until=150
        )
        os.kill(pids["aggregator"], signal.SIGKILL)

    res = run_up(
        N_AGENTS, tmp_path / "run", network=NET, timeout_s=RUN_TIMEOUT_S, topology="aggregate",
        trajectories=False, on_children=pids.update, on_started=watch_and_kill,
        allow_roadside_failure=True,
    )
    s = res.summary
    assert info["kill_step"] >= 150
    agg = [p for p in s["processes"] if p["role"] == "roadside"]
    assert agg and agg[0]["returncode"] == -signal.SIGKILL
    assert s["collisions"] == 0 and s["conflicts"] == 0
    assert s["vehicles_finished"] == N_AGENTS
    running = [r for r in s["agents"].values() if r["last_step"] > info["kill_step"] + 5]
    assert running
    for rep in running:
        assert rep["aggregator_losses"] == 1, rep["vehicle_id"]
        assert rep["aggregate_misses"] > 0, rep["vehicle_id"]
        assert rep["step_errors"] == 0, rep["vehicle_id"]
        # the barrier gave up on aggregates once the token was gone
        assert rep["barrier_misses"] <= 3, rep["vehicle_id"]
        log = (tmp_path / "run" / "logs" / f"agent-{rep['vehicle_id']}.log").read_text()
        assert "roadside aggregator 'rsu' gone" in log
    assert [p for p in res.pids if pid_alive(p)] == []


@pytest.mark.network
@pytest.mark.slow
def test_up_secure_aggregate_runs_over_mtls_and_acl(tmp_path: Path) -> None:
    """``--secure --topology aggregate``: the aggregator connects with the rsu identity, the
    router's ACL lets it read phases and states and put aggregates, and the run is the same
    lockstep as without TLS (no aggregate missing, no collision)."""
    from kv2x.up import SECURITY_MTLS_ACL, run_up

    n = 6
    res = run_up(
        n, tmp_path / "run", network=NET, timeout_s=RUN_TIMEOUT_S, topology="aggregate",
        secure=True, trajectories=False, **GENEROUS_WAITS,
    )
    s = res.summary
    assert s["up"]["security"] == SECURITY_MTLS_ACL
    assert s["collisions"] == 0 and s["conflicts"] == 0 and s["vehicles_finished"] == n
    agg = s["aggregator"]
    assert agg["steps_published"] > 0 and agg["steps_incomplete"] == 0
    assert agg["phases_used"] == s["vehicle_steps"]
    for rep in s["agents"].values():
        assert rep["aggregate_misses"] == 0 and rep["foreign_aggregates"] == 0
    log = (tmp_path / "run" / "logs" / "aggregator.log").read_text()
    assert "Traceback" not in log
    assert [p for p in res.pids if pid_alive(p)] == []
