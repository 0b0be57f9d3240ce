"""Agent process tests: the control step without zenoh, and the whole system over Zenoh.

The integration test runs ``kv2x up`` (router, plant node, 12 agent OS processes) on
127.0.0.1 with a port picked by binding port 0 and multicast scouting off, injects a malformed
and a spoofed message while it runs, and checks safety, completion, the drop counters and that
no child process survives.
"""

from __future__ import annotations

import math
import time
from pathlib import Path
from typing import Any

import pytest

import wire
from agent.node import AgentRun
from core.design import design
from core.scenario import PAPER
from runtime.process_config import AgentConfig
from tests.conftest import GENEROUS_WAITS, assert_up_equals_in_process, free_port_in, pid_alive

NET = "kvtest"
N_AGENTS = 12
RUN_TIMEOUT_S = 120.0


def _state(step: int, **kw: Any) -> wire.StateMsg:
    net = design(PAPER).network
    seg = net.segments[net.entries[0]]
    base: dict[str, Any] = {
        "sender_id": "plant", "epoch": 1, "seq": step, "stamp_ns": round(step * 0.1 * 1e9),
        "vehicle_id": "0", "step": step, "t_s": step * 0.1, "segment_id": seg.id,
        "s_m": -seg.length_m + 10.0 * step * 0.1, "speed_mps": 10.0, "accel_mps2": 0.0,
        "entered_network": step == 0, "entered_segment": step == 0,
    }
    base.update(kw)
    return wire.StateMsg(**base)


def test_agent_step_without_network() -> None:
    agent = AgentRun(AgentConfig(vehicle="0", connect=("tcp/127.0.0.1:7447",)))
    st = _state(0)
    assert agent.take_state(wire.state_key(NET, "0"), b"{not json", 0) is None
    assert agent.state_filter.counts["malformed"] == 1
    got = agent.take_state(wire.state_key(NET, "0"), wire.encode(st), 0)
    assert got == st
    # a peer phase, a malformed one and a spoofed one
    peer = wire.PhaseMsg(
        sender_id="1", epoch=1, seq=0, stamp_ns=st.stamp_ns, vehicle_id="1", intersection_id="x",
        segment_id=st.segment_id, phase_rad=1.0, omega_rad_s=3.14, speed_mps=10.0, s_m=-150.0,
    )
    spoof = peer.model_copy(update={"vehicle_id": "2"})
    agent.take_phases(
        [
            (wire.phase_key(NET, "x", "1"), wire.encode(peer)),
            (wire.phase_key(NET, "x", "3"), b"\xff\x00"),
            (wire.phase_key(NET, "x", "1"), wire.encode(spoof)),
        ],
        st.stamp_ns,
    )
    assert set(agent.peers) == {"1"}
    assert agent.phase_filter.counts["malformed"] == 1
    assert agent.phase_filter.counts["spoofed"] == 1
    phase_msg, cmd = agent.on_state(st)
    assert phase_msg is not None and phase_msg.vehicle_id == "0"
    # the phase *at* this step (lockstep barrier), not the one after the update
    assert phase_msg.stamp_ns == st.stamp_ns and phase_msg.step == st.step
    assert cmd.step == 0 and math.isfinite(cmd.jerk_mps3)
    assert cmd.tracker is not wire.TrackerPath.HOLD
    # a leader ahead on the same segment (its phase is known) exercises the two-row batch
    st1 = _state(1, leader_id="1", leader_gap_m=20.0, leader_speed_mps=9.0)
    _, cmd1 = agent.on_state(st1)
    assert cmd1.step == 1 and agent.step_errors == 0




@pytest.mark.network
@pytest.mark.slow
def test_up_twelve_agents_lockstep_with_faults(tmp_path: Path) -> None:
    from kv2x.up import run_up
    from runtime.zenoh_io import ZenohNode, make_config

    injected: dict[str, Any] = {}

    def inject(endpoint: str) -> None:
        # Runs in the test process while the system starts: wait until every agent and the
        # plant are alive (their subscriptions are declared before their tokens), then publish.
        with ZenohNode(make_config("client", connect=[endpoint])) as node:
            presence = node.presence(wire.alive_subscription(NET))
            ok = presence.wait_until(
                lambda keys: sum("/alive/agent/" in k for k in keys) >= N_AGENTS
                and any("/alive/plant/" in k for k in keys),
                timeout_s=60.0,
            )
            injected["ready"] = ok
            malformed = node.publisher(wire.phase_key(NET, "I99", "intruder"))
            spoofed = node.publisher(wire.phase_key(NET, "I99", "3"))
            bad_cmd = node.publisher(wire.cmd_key(NET, "intruder"))
            for pub in (malformed, spoofed, bad_cmd):
                assert pub.wait_matching(10.0)
            malformed.put(b'{"schema_version": 1, "sender_id": ')
            spoofed.publish(wire.PhaseMsg(
                sender_id="3", epoch=1, seq=0, stamp_ns=0, vehicle_id="4", intersection_id="I99",
                segment_id="S", phase_rad=0.0, omega_rad_s=0.0, speed_mps=0.0, s_m=0.0,
            ))
            bad_cmd.put(b"not json at all")
            # Forgeries with the genuine epoch and a seq far ahead (issue 13): copy the next
            # genuine state of vehicle 3 and phase of vehicle 5, publish them at seq + 10^12.
            for key, vid in ((wire.state_key(NET, "3"), "3"),
                             (f"kv2x/{NET}/phase/*/5", "5")):
                box = node.inbox(key)
                deadline = time.monotonic() + 30.0
                genuine = []
                while not genuine and time.monotonic() < deadline:
                    if box.wait_for_arrival(1.0):
                        genuine = box.drain()
                assert genuine, f"no genuine message on {key}"
                item = genuine[-1]
                msg = wire.decode(item.key_expr, item.payload)
                forged = msg.model_copy(update={"seq": msg.seq + 10**12})
                pub = node.publisher(item.key_expr)
                assert pub.wait_matching(10.0)
                pub.publish(forged)
                injected[vid] = msg.seq

    res = run_up(
        N_AGENTS, tmp_path / "run", network=NET, timeout_s=RUN_TIMEOUT_S, on_started=inject,
        port=free_port_in(27000, 27999, start=27511),
    )
    s = res.summary
    assert injected.get("ready") is True
    assert (tmp_path / "run" / "summary.json").is_file()
    assert s["collisions"] == 0 and s["conflicts"] == 0
    assert s["vehicles_total"] == N_AGENTS
    assert s["vehicles_finished"] == N_AGENTS
    assert s["up"]["agent_reports"] == N_AGENTS
    roles = sorted(p["role"] for p in s["processes"])
    assert roles == ["agent"] * N_AGENTS + ["plant", "router", "spat"]
    assert all(p["returncode"] == 0 for p in s["processes"] if p["role"] != "router")
    for vid, rep in s["agents"].items():
        assert rep["exit_reason"] == "left_network", vid
        assert rep["step_errors"] == 0, vid
        assert rep["phase_rx"]["malformed"] >= 1, vid
        assert rep["phase_rx"]["spoofed"] >= 1, vid
        assert rep["phase_rx"]["accepted"] > 0, vid
    # the forged far-ahead state of vehicle 3 and phase of vehicle 5 were dropped, never
    # adopted: vehicle 3 kept its state stream, the peers kept vehicle 5's phase stream
    assert "3" in injected and "5" in injected
    rep3 = s["agents"]["3"]
    assert rep3["state_rx"]["far_ahead"] == 1 and rep3["state_rx"]["out_of_order"] == 0
    assert rep3["rx_drops_by_stream"]["state"]["state/3"]["far_ahead"] == 1
    drops = s["rx_drops_by_stream"]  # every process's drops, per stream and cause
    assert drops["agent-3"]["state"]["state/3"] == {"far_ahead": 1}
    assert drops["plant"]["cmd"]["cmd/intruder"] == {"malformed": 1}
    assert rep3["step_errors"] == 0 and rep3["steps"] > 0
    peers_dropped = sum(
        rep["rx_drops_by_stream"]["phase"].get("phase/5", {}).get("far_ahead", 0)
        for vid, rep in s["agents"].items() if vid != "5"
    )
    assert peers_dropped >= 1
    assert all(rep["phase_rx"]["out_of_order"] == 0 for rep in s["agents"].values())
    assert s["lockstep"]["cmd_rx"]["malformed"] >= 1
    assert s["lockstep"]["cmd_rx"]["accepted"] >= s["vehicle_steps"] - s["missed_deadlines"]
    survivors = [pid for pid in res.pids if pid_alive(pid)]
    assert survivors == []


@pytest.mark.network
@pytest.mark.slow
def test_up_reproduces_in_process_simulator(tmp_path: Path) -> None:
    from kv2x.up import run_up

    res = run_up(
        N_AGENTS, tmp_path / "run", network=NET, timeout_s=RUN_TIMEOUT_S, **GENEROUS_WAITS
    )
    s = res.summary
    assert s["barrier_misses"] == 0 and s["missed_deadlines"] == 0
    assert_up_equals_in_process(tmp_path / "run", N_AGENTS)
    assert [p for p in res.pids if pid_alive(p)] == []


@pytest.mark.network
@pytest.mark.slow
@pytest.mark.parametrize("topology", ["radius:150", "knn:3"])
def test_up_local_topologies_collision_free(tmp_path: Path, topology: str) -> None:
    from kv2x.up import run_up

    res = run_up(
        N_AGENTS, tmp_path / "run", network=NET, timeout_s=RUN_TIMEOUT_S, topology=topology,
        trajectories=False,
    )
    s = res.summary
    assert s["topology"] == topology
    assert s["collisions"] == 0 and s["conflicts"] == 0
    assert s["vehicles_finished"] == N_AGENTS
    assert s["coherence_mean_after_transient"] is not None
    assert s["delay_s_per_km_mean"] is not None
    for vid, rep in s["agents"].items():
        assert rep["topology"] == topology, vid
        assert rep["step_errors"] == 0, vid
    # a local topology hears fewer peers than all-to-all would (N - 1 at full occupancy)
    used = [rep["peers_used_mean"] for rep in s["agents"].values()]
    assert max(used) < N_AGENTS - 1
    assert [p for p in res.pids if pid_alive(p)] == []
