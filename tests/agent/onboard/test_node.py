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
        N_AGENTS, tmp_path / "run", network=NET, timeout_s=5 * RUN_TIMEOUT_S, scenario=preset,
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
        N_AGENTS, tmp_path / "run", network=NET, timeout_s=5 * RUN_TIMEOUT_S, topology=topology,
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


SLOTS_AGENTS = 8
"""Vehicles of the kuramoto-slots run: the first 8 arrivals of paper-safe include a vehicle
granted a later entry crest (``deferred``), whose phase only the grant sets."""


@pytest.mark.network
@pytest.mark.slow
def test_up_kuramoto_slots_reproduces_in_process(tmp_path: Path) -> None:
    """``kv2x up --scenario paper-safe --controller kuramoto-slots``: the plant node's half-wave
    scheduler grants the crests, each agent takes its own (SlotGrantMsg); the run is the
    in-process ``kuramoto-slots`` run step for step (so its delay too), safe."""
    from agent.scenario.model import PAPER_SAFE
    from kv2x.up import run_up
    from simulator_bridge.plant_process.plant_run import small_scenario
    from simulator_bridge.runs.simulate import run, summarize
    from tests.helpers import assert_same_trajectories

    res = run_up(
        SLOTS_AGENTS, tmp_path / "run", network=NET, timeout_s=5 * RUN_TIMEOUT_S,
        scenario="paper-safe", controller="kuramoto-slots", spat=False, **GENEROUS_WAITS,
    )
    s = res.summary
    assert [p for p in res.pids if pid_alive(p)] == []
    assert s["barrier_misses"] == 0 and s["missed_deadlines"] == 0
    assert s["collisions"] == 0 and s["conflicts"] == 0 and s["headway_violations"] == 0
    assert s["vehicles_finished"] == SLOTS_AGENTS
    wave = s["slot_reservation"]
    assert wave["admitted"] == SLOTS_AGENTS and wave["deferred"] >= 1, wave
    assert wave["wire"]["grants_sent"] > SLOTS_AGENTS and wave["wire"]["grants_unsendable"] == 0
    # honest agents riding crests granted behind their positions: the roadside reports none
    assert s["misbehaviour"]["detected"] == {}, s["misbehaviour"]["detected"]
    for vid, rep in s["agents"].items():
        grants = rep["crest_grants"]
        assert rep["controller"] == "kuramoto-slots" and rep["step_errors"] == 0, vid
        assert grants["taken"] == grants["grants"] > 0, (vid, grants)
        assert grants["hold_steps"] == 0 and grants["missing"] == 0, (vid, grants)
    scenario, dem = small_scenario(SLOTS_AGENTS, scenario=PAPER_SAFE)
    ref = run(scenario, "kuramoto-slots", demand=dem)
    want = summarize(ref)
    assert s["delay_s_per_km_mean"] == pytest.approx(want["delay_s_per_km_mean"], rel=0.02)
    # the plant counts stops and hop times as simulate.run does: the same entry delay
    for key in ("entry_delay_s_mean", "stops_mean", "travel_time_s_mean", "fuel_g_mean"):
        assert s[key] is not None and s[key] == pytest.approx(want[key], rel=1e-6), key
    assert wave["admitted"] == ref.extra["slot_reservation"]["admitted"]  # type: ignore[index]
    assert wave["deferred"] == ref.extra["slot_reservation"]["deferred"]  # type: ignore[index]
    assert_same_trajectories(tmp_path / "run" / "trajectories.npz", ref.trajectories)


class _RecordingNode:
    """A stand-in for :class:`agent.runtime.zenoh_io.ZenohNode` that records the inboxes'
    options (no Zenoh)."""

    def __init__(self) -> None:
        self.inboxes: dict[str, dict[str, Any]] = {}
        self.session = None

    def inbox(self, key_expr: str, **kwargs: Any) -> Any:
        from unittest import mock

        self.inboxes[key_expr] = kwargs
        return mock.MagicMock()

    def __getattr__(self, name: str) -> Any:  # presence, publisher, phase_publisher, token
        from unittest import mock

        return mock.MagicMock()


def test_the_agents_phase_inbox_takes_only_other_sessions_samples() -> None:
    """The agent publishes its phases on the session it subscribes with: its phase inbox is
    ``remote_only`` (it does not get, decode and discard its own phase every step); the state,
    report and proxy inboxes are not."""
    from agent.onboard.node import _AgentLinks
    from agent.scenario.model import PAPER

    cfg = AgentConfig.model_validate({"vehicle": "3", "connect": ("tcp/127.0.0.1:1",),
                                      "network": NET})
    node = _RecordingNode()
    _AgentLinks(cfg, AgentRun(cfg, PAPER), node, None)  # type: ignore[arg-type]
    assert node.inboxes[wire.phase_subscription(NET)].get("remote_only") is True
    assert not node.inboxes[wire.state_key(NET, "3")].get("remote_only")
