"""Agent process tests: the control step without zenoh, and the whole system over Zenoh.

The integration tests run ``kv2x up`` (router, plant node, 12 agent OS processes) on
127.0.0.1 with a port picked by binding port 0 and multicast scouting off, and check safety,
completion and that no child process survives (forged and malformed messages: tests/faults/).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import msgspec
import pytest

from agent import wire
from agent.design.network_design import design
from agent.onboard.node import AgentRun
from agent.runtime.process_config import AgentConfig
from agent.scenario.model import PAPER
from tests.helpers import GENEROUS_WAITS, assert_up_equals_in_process, pid_alive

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
    spoof = msgspec.structs.replace(peer, vehicle_id="2")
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
@pytest.mark.parametrize("preset", ["paper", "paper-safe"])
def test_up_reproduces_in_process_simulator(tmp_path: Path, preset: str) -> None:
    """Step for step the in-process run; on ``paper-safe`` with its route slot reservation
    (the plant gates the entries from the mean phase the agents' commands carry)."""
    from agent.scenario.model import PRESETS
    from kv2x.up import run_up

    res = run_up(
        N_AGENTS, tmp_path / "run", network=NET, timeout_s=RUN_TIMEOUT_S, scenario=preset,
        **GENEROUS_WAITS,
    )
    s = res.summary
    assert s["barrier_misses"] == 0 and s["missed_deadlines"] == 0
    resv = s["slot_reservation"]  # both presets run it
    assert resv["admitted"] == N_AGENTS and resv["refused_no_crest"] > 0, resv
    assert_up_equals_in_process(tmp_path / "run", N_AGENTS, PRESETS[preset])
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
