"""The roadside router killed mid-run and restarted on the same port (by ``kv2x up``'s
supervision): the clients reconnect, the plant pauses the lockstep while the router is away,
the agents log the loss and the reconnection, and the run completes safely with the coherence
back above 0.95."""

from __future__ import annotations

import os
import signal
import threading
from pathlib import Path
from typing import Any

import pytest

from agent import wire
from tests.helpers import follow_steps, pid_alive

NET = "kvrestart"
N_AGENTS = 8
KILL_AT_STEP = 150




@pytest.mark.network
@pytest.mark.slow
def test_router_restart_mid_run_agents_reconnect_and_resynchronise(tmp_path: Path) -> None:
    from kv2x.up import run_up

    pids: dict[str, int] = {}
    killed = threading.Event()
    info: dict[str, Any] = {}

    def watch_and_kill(endpoint: str) -> None:
        # follow the plant's steps through the router, then SIGKILL the router
        step = follow_steps(endpoint, f"kv2x/{NET}/state/*", wire.StateMsg, until=KILL_AT_STEP)
        info["kill_step"] = step
        if step >= KILL_AT_STEP:
            os.kill(pids["router"], signal.SIGKILL)
            killed.set()

    res = run_up(
        N_AGENTS, tmp_path / "run", network=NET, timeout_s=240.0, trajectories=False,
        on_children=pids.update, on_started=watch_and_kill,
    )
    s = res.summary
    assert killed.is_set(), info
    assert s["up"]["router_restarts"] == 1
    routers = [p for p in s["processes"] if p["role"] == "router"]
    assert len(routers) == 2 and routers[0]["returncode"] == -signal.SIGKILL
    assert s["collisions"] == 0 and s["conflicts"] == 0
    assert s["vehicles_finished"] == N_AGENTS
    lock = s["lockstep"]
    assert lock["router_losses"] == 1 and lock["outage_s"] > 0
    assert s["orphans"] == {}  # nobody was given up for the outage
    # the agents running at the kill finished their vehicles, and every one of them saw the
    # outage (the router link's transport events, agent.runtime.zenoh_link: no poll to miss
    # a short one), reconnected and said so
    running = [vid for vid, r in s["agents"].items() if r["last_step"] > info["kill_step"]]
    assert running
    for vid in running:
        rep = s["agents"][vid]
        assert rep["exit_reason"] == "left_network", vid
        assert rep["router_losses"] >= 1 and rep["reconnects"] >= 1, (vid, rep["router_losses"])
        log = (tmp_path / "run" / "logs" / f"agent-{vid}.log").read_text()
        assert "lost the router" in log and "reconnected to the router" in log, vid
    # coherence recovers: the second half of the run (after the outage) is synchronised
    t_kill = info["kill_step"] * 0.1
    after = [r for t, r in s["coherence_over_time"] if t > t_kill + 10.0]
    assert after and min(after[len(after) // 2:]) > 0.95
    assert s["coherence_mean_after_transient"] > 0.95
    assert [p for p in res.pids if pid_alive(p)] == []
