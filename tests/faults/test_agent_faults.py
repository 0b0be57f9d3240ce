"""Fault tests of the lockstep runtime (``kv2x up``): a killed agent (never restarted: its
roadside proxy; restarted: its vehicle rejoins), a lossy and slow link.

Every test runs router, plant and 4-8 agent OS processes on 127.0.0.1 (port from binding port
0, multicast scouting off); ``run_up`` stops every child in its ``finally`` and the tests check
that none survives.
"""

from __future__ import annotations

import os
import signal
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest

from agent import wire
from tests.helpers import free_port_in, pid_alive, point_queue_scenario

NET = "kvfault"
N_AGENTS = 8
RUN_TIMEOUT_S = 120.0
VICTIM = "0"
"""Vehicle whose agent is killed: the first to enter, so it is mid-route at the kill step."""
KILL_AT_STEP = 60
LIVELINESS_BOUND_STEPS = 3
"""The plant must orphan the vehicle within this many steps of the kill."""

pytestmark = [pytest.mark.network, pytest.mark.slow]




def test_killed_agent_never_restarted_gets_a_roadside_proxy(tmp_path: Path) -> None:
    """Policy (simulator_bridge.plant_process.orphans.OrphanPolicy): the victim's liveliness token
    goes,
    the plant removes it from the barrier list at once (so every peer drops it from its mean
    field in that step), holds its last command for 3 steps, then brakes it to a stop before its
    next stop line (leader rule on top) and tows it once stopped. Until it is towed the plant
    publishes its proxy every step (``proxy/<victim>``), and every other agent then on the
    network plans around it as a non-cooperating vehicle (no phase of it used; yields at the
    boxes); the others finish without a collision or a conflict."""
    from kv2x.up import run_up

    pids: dict[str, int] = {}
    killed: dict[str, Any] = {}
    res = run_up(
        N_AGENTS, tmp_path / "run", network=NET, timeout_s=RUN_TIMEOUT_S, trajectories=False,
        on_children=pids.update, restart_agents=False,
        on_started=lambda ep: _kill_at(NET, VICTIM, KILL_AT_STEP, pids, killed, ep),
        scenario=point_queue_scenario(tmp_path),  # others on the network from the start
    )
    s = res.summary
    orphan = s["orphans"][VICTIM]
    assert orphan["reason"] == "liveliness"
    assert 0 <= orphan["orphaned_step"] - killed["step"] <= LIVELINESS_BOUND_STEPS
    assert orphan["towed_step"] is not None and orphan["towed_step"] > orphan["orphaned_step"]
    assert s["collisions"] == 0 and s["conflicts"] == 0
    assert s["vehicles_finished"] == N_AGENTS - 1
    assert s["agents"][VICTIM] is None  # killed: no report
    # one proxy per step from the orphaning to the tow
    assert s["proxy"]["enabled"] is True
    assert s["proxy"]["steps_per_vehicle"] == {
        VICTIM: orphan["towed_step"] - orphan["orphaned_step"]
    }
    whole_time: list[str] = []
    for vid, rep in s["agents"].items():
        if vid == VICTIM:
            continue
        assert rep["exit_reason"] == "left_network", vid
        assert rep["step_errors"] == 0, vid
        # liveliness: nobody used the victim's phase from the step it was orphaned on
        assert rep["peer_last_step"].get(VICTIM, -1) < orphan["orphaned_step"], vid
        assert rep["proxy"]["ignored"]["active"] == 0, vid
        assert rep["proxy"]["ignored"]["foreign_sender"] == 0, vid
        assert rep["rx_drops_by_stream"]["proxy"] == {}, vid
        first_step = rep["last_step"] - rep["steps"] + 1  # one step per state answered
        if first_step <= orphan["orphaned_step"] and rep["last_step"] >= orphan["towed_step"]:
            # on the network the whole time (with the slot reservation a vehicle may enter late)
            whole_time.append(vid)
            assert rep["proxy"]["vehicles"] == [VICTIM], vid
            assert rep["proxy"]["vehicle_steps"] >= orphan["towed_step"] - orphan[
                "orphaned_step"] - 1, vid
    assert whole_time, "no agent was on the network for the victim's whole orphan time"
    assert s["proxy"]["agents"]["vehicle_steps"] > 0
    victim = next(p for p in s["processes"] if p["name"] == f"agent-{VICTIM}")
    assert victim["returncode"] == -signal.SIGKILL
    assert s["complete"] is True and s["up"]["agent_restarts"] == {}
    assert [p for p in res.pids if pid_alive(p)] == []


def _kill_at(net: str, vid: str, step: int, pids: dict[str, int], killed: dict[str, Any],
             endpoint: str, when: Callable[[wire.StateMsg], bool] | None = None) -> None:
    """SIGKILL vehicle ``vid``'s agent once the plant sent its state of ``step`` (and, with
    ``when``, a state for which ``when`` holds)."""
    from agent.runtime.zenoh_io import ZenohNode, make_config

    with ZenohNode(make_config("client", connect=[endpoint])) as node:
        states = node.inbox(wire.state_key(net, vid))
        seen = -1
        while seen < step:
            assert states.wait_for_arrival(60.0), "no state for the victim"
            for item in states.drain():
                msg = wire.decode(item.key_expr, item.payload)
                if isinstance(msg, wire.StateMsg) and (when is None or when(msg)):
                    seen = max(seen, msg.step)
        os.kill(pids[f"agent-{vid}"], signal.SIGKILL)
        killed["step"] = seen


def _committed(msg: wire.StateMsg) -> bool:
    """12-25 m before a stop line at more than 4 m/s: the plant's fallback driver cannot stop
    it before the box any more (it crosses at held speed, then stops on the next link)."""
    return -25.0 < msg.s_m < -12.0 and msg.speed_mps > 4.0


def test_orphan_committed_to_its_box_disturbs_nobody_into_a_conflict(tmp_path: Path) -> None:
    """Development seed 12, 8 agents: vehicle 0's agent killed as it commits to its first box.
    The orphan crosses, stops on the next link (its follower, vehicle 1, stops behind it) and is
    towed. Measured without proxies (``proxies=False``, 2 of 2 runs): vehicle 1, racing back
    to its slot, crossed the next box 0.5 s into vehicle 5's passage (1 conflict, minimum
    conflict gap -0.5 s). With the proxy, vehicle 1 knows it was held up by a non-cooperating
    vehicle and yields to the crossing peers at that box."""
    from kv2x.up import run_up

    scenario = tmp_path / "seed12.toml"
    scenario.write_text('name = "paper-seed12"\n\n[demand]\nseed = 12\n', encoding="utf-8")
    pids: dict[str, int] = {}
    killed: dict[str, Any] = {}
    res = run_up(
        N_AGENTS, tmp_path / "run", network=NET, timeout_s=RUN_TIMEOUT_S, trajectories=False,
        scenario=str(scenario), on_children=pids.update, restart_agents=False,
        on_started=lambda ep: _kill_at(NET, VICTIM, 0, pids, killed, ep, when=_committed),
    )
    s = res.summary
    assert s["complete"] is True and s["orphans"][VICTIM]["towed_step"] is not None
    assert s["collisions"] == 0 and s["conflicts"] == 0, s["first_events"]
    assert s["vehicles_finished"] == N_AGENTS - 1
    agents = s["proxy"]["agents"]
    assert agents["disrupted_segments"] >= 1 and agents["yields"] >= 1, agents
    assert [p for p in res.pids if pid_alive(p)] == []


def test_killed_agent_is_restarted_and_its_vehicle_rejoins(tmp_path: Path) -> None:
    """Issue 13: SIGKILL of one agent mid-run; kv2x up starts it again, the plant gives the
    vehicle back to it (it was orphaned, not towed), and the run completes with every vehicle
    finished, no collision and no conflict."""
    from kv2x.up import run_up

    n, net = 4, "kvrejoin"
    pids: dict[str, int] = {}
    killed: dict[str, Any] = {}
    res = run_up(
        n, tmp_path / "run", network=net, timeout_s=RUN_TIMEOUT_S, trajectories=False,
        port=free_port_in(27000, 27999, start=27411), orphan_tow_after_s=60.0,
        on_children=pids.update,
        on_started=lambda ep: _kill_at(net, VICTIM, 40, pids, killed, ep),
    )
    s = res.summary
    assert s["complete"] is True and s["stop_reason"] is None
    assert s["up"]["agent_restarts"] == {f"agent-{VICTIM}": 1}
    orphan = s["orphans"][VICTIM]
    assert orphan["reason"] == "liveliness" and orphan["orphaned_step"] >= killed["step"]
    assert len(orphan["rejoined_steps"]) == 1 and orphan["towed_step"] is None
    assert orphan["rejoined_steps"][0] > orphan["orphaned_step"]
    assert s["collisions"] == 0 and s["conflicts"] == 0
    assert s["vehicles_finished"] == n
    # a proxy for every step without its agent, none once it rejoined
    assert s["proxy"]["steps_per_vehicle"] == {
        VICTIM: orphan["rejoined_steps"][0] - orphan["orphaned_step"]
    }
    by_name = {p["name"]: p["returncode"] for p in s["processes"]}
    assert by_name[f"agent-{VICTIM}"] == -signal.SIGKILL
    assert by_name[f"agent-{VICTIM}-r1"] == 0
    rep = s["agents"][VICTIM]  # the restarted agent's report
    assert rep["exit_reason"] == "left_network" and rep["step_errors"] == 0
    assert rep["steps"] > 0
    assert [p for p in res.pids if pid_alive(p)] == []


def test_latency_50ms_and_10pct_loss_collision_free(tmp_path: Path) -> None:
    """50 ms receive latency and 10 % loss on every agent's peer phases. The barrier is off
    (``barrier_ms=0``): with 10 % loss most steps would lose one of the peer phases and wait out
    the barrier; the agents use the latest phases, moved over their age by their rate.

    KNOWN LIMIT (issue 13, open): at 100 ms with 10 % loss the same run had a crossing conflict
    or a merge collision in 6 of 9 runs while the agents ran the tracker alone; with the
    supervisor's car-following rule in every agent 0 of 6 on `paper`, but 1 of 3 on
    `paper-safe` (a right-turn merge; measured 2026-12-18, 8 agents). This test runs what held
    in every run measured."""
    from kv2x.up import run_up

    res = run_up(
        N_AGENTS, tmp_path / "run", network=NET, timeout_s=RUN_TIMEOUT_S, trajectories=False,
        latency_ms=50.0, loss=0.1, barrier_ms=0.0,
    )
    s = res.summary
    assert s["collisions"] == 0 and s["conflicts"] == 0
    assert s["vehicles_finished"] == N_AGENTS
    lost = sum(int(rep["phase_inbox"]["lost"]) for rep in s["agents"].values())
    received = sum(int(rep["phase_inbox"]["received"]) for rep in s["agents"].values())
    assert 0.05 < lost / received < 0.15  # the impairment was really on
    ages: dict[int, int] = {}
    for rep in s["agents"].values():
        assert rep["step_errors"] == 0
        for age, count in rep["peer_phase_age_steps"].items():
            ages[int(age)] = ages.get(int(age), 0) + count
    assert max(ages) >= 1  # phases were used late (latency), yet no collision
    assert [p for p in res.pids if pid_alive(p)] == []


def test_commands_dropped_at_random_never_cost_a_collision(tmp_path: Path) -> None:
    """A third of the agents' commands dropped at random on arrival (``drop_command_share``,
    seeded): the vehicles' fallback law drives each step without a command (the last command
    for up to two steps, then braking towards the stop line unless committed, always within
    the car-following law). No collision, conflict or headway violation; every vehicle gets
    through; the fallback ran, and its counts agree with the missed deadlines."""
    from kv2x.up import run_up

    res = run_up(
        N_AGENTS, tmp_path / "run", network=NET + "drop", timeout_s=RUN_TIMEOUT_S,
        trajectories=False, drop_command_share=0.35, drop_command_seed=3,
    )
    s = res.summary
    assert s["collisions"] == 0 and s["conflicts"] == 0 and s["headway_violations"] == 0
    assert s["vehicles_finished"] == N_AGENTS
    fb, lock = s["fallback"], s["lockstep"]
    assert fb["dropped_cmds"] == lock["dropped_cmds"] > 0
    assert 0.25 < fb["dropped_cmds"] / lock["cmds_expected"] < 0.45  # the fault was really on
    # the law drove every missing command of a vehicle in the barrier, and only those, plus
    # every step of a vehicle orphaned for its missed deadlines (probe answered or not)
    assert fb["steps"] - fb["orphan_steps"] == (  # the barrier's missing commands
        lock["missed_deadlines"] - lock["orphan_probes"] + lock["orphan_answers"])
    assert lock["missed_deadlines"] > 0
    assert fb["steps"] == sum(fb["per_vehicle"].values())
    assert fb["braking_steps"] + fb["committed_steps"] > 0  # plans expired, the law drove on
    assert fb["max_misses_in_row"] > fb["plan_valid_steps"]
    assert [p for p in res.pids if pid_alive(p)] == []


def test_agents_starved_by_a_fast_realtime_clock_never_collide(tmp_path: Path) -> None:
    """The plant steps on the wall clock at 100 Hz (10x real time, a 10 ms period) while each
    agent needs milliseconds of CPU per step on two shared cores, and a seeded fifth of the
    commands that do arrive is dropped as well (so deadlines are missed however fast this
    machine is): commands come late or never and vehicles are orphaned. The fallback law
    keeps every vehicle apart and out of conflicting boxes, and no orphan is towed (its agent
    is alive: it is held until the agent answers in time)."""
    from kv2x.up import run_up

    res = run_up(
        N_AGENTS, tmp_path / "run", network=NET + "fast", timeout_s=RUN_TIMEOUT_S,
        trajectories=False, clock="realtime", rate_hz=100.0, max_steps=600,
        scenario=point_queue_scenario(tmp_path),
        drop_command_share=0.2, drop_command_seed=7,
    )
    s = res.summary
    assert s["collisions"] == 0 and s["conflicts"] == 0 and s["headway_violations"] == 0
    lock, fb = s["lockstep"], s["fallback"]
    assert lock["missed_deadlines"] > 0
    assert fb["steps"] - fb["orphan_steps"] == (  # the barrier's missing commands
        lock["missed_deadlines"] - lock["orphan_probes"] + lock["orphan_answers"])
    assert fb["vehicles"] >= 1
    # every agent lived: a vehicle orphaned for its missed deadlines is held, never towed
    assert all(o["reason"] == "missed_deadlines" and o["towed_step"] is None
               for o in s["orphans"].values()), s["orphans"]
    assert [p for p in res.pids if pid_alive(p)] == []


def _stop_until_orphaned(net: str, vid: str, pids: dict[str, int], seen: dict[str, Any],
                         endpoint: str, outside_steps: int) -> None:
    """SIGSTOP vehicle ``vid``'s agent once its vehicle drives on its entry segment well
    before the stop line; SIGCONT once the plant has sent it ``outside_steps`` states outside
    the barrier list (orphaned for its missed deadlines: it still gets its states)."""
    from agent.runtime.zenoh_io import ZenohNode, make_config

    pid = pids[f"agent-{vid}"]
    with ZenohNode(make_config("client", connect=[endpoint])) as node:
        states = node.inbox(wire.state_key(net, vid))
        outside = 0
        try:
            while outside < outside_steps:
                # none for 10 s: the agent lost its token (a stopped process's link is closed
                # once the router's queue to it stays full), so the plant sent no more states
                wait_s = 10.0 if "stopped" in seen else 60.0
                assert states.wait_for_arrival(wait_s), f"no state for {vid} ({seen})"
                for item in states.drain():
                    msg = wire.decode(item.key_expr, item.payload)
                    if not isinstance(msg, wire.StateMsg) or msg.active_ids is None:
                        continue
                    if "stopped" not in seen and msg.speed_mps > 5.0 and msg.s_m < -60.0:
                        os.kill(pid, signal.SIGSTOP)
                        seen["stopped"] = msg.step
                    elif "stopped" in seen and vid not in msg.active_ids:
                        outside += 1
                        seen.setdefault("outside_from", msg.step)
        finally:
            if "stopped" in seen:
                os.kill(pid, signal.SIGCONT)
                seen["continued_after"] = outside


OUTSIDE = 3
"""States (probes, one every ``OrphanPolicy.probe_every`` steps) the stopped agent is sent
outside the barrier before it runs again."""


def test_an_agent_that_stops_answering_gets_its_vehicle_back_when_it_answers_again(
    tmp_path: Path,
) -> None:
    """Issue 24: one agent stops (SIGSTOP) while its vehicle drives towards its first box and
    misses 10 deadlines (100 ms each) in a row: the plant orphans the vehicle
    (``missed_deadlines``), the vehicles' fallback law brakes it (not towed: its agent is
    alive), and its agent still gets a state every 5 steps, outside the barrier. After 3 such
    states the
    agent runs again (SIGCONT; stopped much longer, its link would be closed and its token
    gone), answers in time, and the vehicle rejoins the barrier and finishes its route with
    the others: no collision, conflict or headway violation. (Before: the orphan got no more
    states, was towed once it stood and never finished.)"""
    from kv2x.up import run_up
    from simulator_bridge.plant_process.orphans import OrphanPolicy

    net = NET + "slow"
    pids: dict[str, int] = {}
    seen: dict[str, Any] = {}
    res = run_up(
        N_AGENTS, tmp_path / "run", network=net, timeout_s=RUN_TIMEOUT_S, trajectories=False,
        deadline_ms=100.0, on_children=pids.update, scenario=point_queue_scenario(tmp_path),
        on_started=lambda ep: _stop_until_orphaned(net, VICTIM, pids, seen, ep, OUTSIDE),
    )
    s = res.summary
    assert s["complete"] is True and seen["continued_after"] == OUTSIDE, seen
    assert s["collisions"] == 0 and s["conflicts"] == 0 and s["headway_violations"] == 0
    assert s["vehicles_finished"] == N_AGENTS
    orphan = s["orphans"][VICTIM]
    assert orphan["reason"] == "missed_deadlines" and orphan["towed_step"] is None
    if orphan["orphanings"] == 1:  # (a loaded machine may orphan it once more later)
        assert seen["stopped"] < orphan["orphaned_step"] == seen["outside_from"]
    held = (OUTSIDE - 1) * OrphanPolicy().probe_every + 1  # orphan steps before SIGCONT
    back = orphan["rejoined_steps"]
    assert back and back[0] >= seen["outside_from"] + held
    lock, fb = s["lockstep"], s["fallback"]
    assert fb["orphan_steps"] >= held and fb["per_vehicle"][VICTIM] >= 10 + held
    assert lock["orphan_probes"] >= 1
    if orphan["orphanings"] == 1:
        # it came back by answering a probe: in time (``orphan_answers``) or, on a loaded
        # machine, after the probe's deadline but before the next step's states went out
        # (``orphan_late_answers``, a missed deadline in the counts; seen twice in CI)
        assert lock["orphan_answers"] + lock["orphan_late_answers"] >= 1, lock
        assert fb["steps"] - fb["orphan_steps"] == (  # the barrier's missing commands
            lock["missed_deadlines"] - lock["orphan_probes"] + lock["orphan_answers"]), lock
    # announced as non-cooperating for every step it was out of the barrier
    assert s["proxy"]["steps_per_vehicle"][VICTIM] >= held
    rep = s["agents"][VICTIM]
    assert rep["exit_reason"] == "left_network" and rep["step_errors"] == 0
    assert rep["plant_driven"]["rejoins"] >= 1 and rep["plant_driven"]["steps"] >= 1
    assert s["up"]["agent_restarts"] == {}
    assert [p for p in res.pids if pid_alive(p)] == []
