"""``kv2x up --agents on-admission``: the plant asks for a vehicle's agent a few vehicles ahead
of its admission and waits for it before the step that may admit it
(:mod:`simulator_bridge.plant_process.agent_lifecycle`); the launcher starts it under
``--max-agents`` and a memory check (:mod:`kv2x.up_agents`); the agent stops when its vehicle
has left. The run equals the in-process one (and so the one with every agent started first);
a bound too small or a host too small is a clear error; a killed agent is still restarted.

The process tests run router, plant, wave-slot manager and agents on 127.0.0.1 (free ports,
scouting off) and check that no child survives.
"""

from __future__ import annotations

import os
import signal
import threading
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from agent.runtime.process_config import PlantConfig
from agent.scenario.model import PAPER_SAFE, Scenario
from kv2x.up_agents import (
    AGENT_RSS_MB,
    HOST_RESERVE_MB,
    RequestReader,
    agents_problem,
    available_memory_mb,
    spawn_problem,
)
from kv2x.up_config import UpConfig
from simulator_bridge.evaluation.episode import Command
from simulator_bridge.plant_process.agent_lifecycle import AHEAD, LEAD_S, AgentRequests
from simulator_bridge.plant_process.plant_run import plant_run
from tests.helpers import GENEROUS_WAITS, assert_same_trajectories, pid_alive

SEED = 3
"""A development seed (agent/scenario/seed_sets.py)."""
CONNECT = ("tcp/127.0.0.1:7447",)  # never dialled: no session is opened in the unit tests


def _seeded(sc: Scenario, seed: int = SEED, duration_s: float | None = None) -> Scenario:
    dem = {"seed": seed} | ({} if duration_s is None else {"duration_s": duration_s})
    return sc.model_copy(update={"demand": sc.demand.model_copy(update=dem)})


# ------------------------------------------------------------------ the launcher's checks


def test_request_reader_reads_each_whole_line_once(tmp_path: Path) -> None:
    path = tmp_path / "req.txt"
    rd = RequestReader(path)
    assert rd.new() == []  # no file yet
    path.write_bytes(b"3\n14\n1")
    assert rd.new() == ["3", "14"]  # "1" is still being written
    with open(path, "ab") as f:
        f.write(b"5\n")
    assert rd.new() == ["15"]
    assert rd.new() == []


def test_bound_and_memory_problems_name_the_flag_and_the_numbers() -> None:
    cfg = UpConfig.from_flat(vehicles=200, max_agents=160)
    msg = agents_problem(cfg, 1e9)
    assert msg is not None and "--vehicles=200" in msg and "--max-agents=160" in msg
    assert "--agents on-admission" in msg
    on = UpConfig.from_flat(vehicles=750, agents="on-admission", max_agents=160)
    assert agents_problem(on, 1e9) is None
    assert agents_problem(on, None) is None  # the kernel does not say: not refused
    small = HOST_RESERVE_MB + 100 * AGENT_RSS_MB  # room for 100 agents
    msg = agents_problem(on, small)
    assert msg is not None and "--max-agents=160" in msg and "at most 100 agents fit" in msg
    assert agents_problem(on.model_copy(update={"max_agents": 100}), small) is None
    # during the run: the bound, then the host's room
    msg = spawn_problem(8, 8, "17", 1e9)
    assert msg is not None and "vehicle 17" in msg and "--max-agents=8" in msg
    assert spawn_problem(7, 8, "17", 1e9) is None
    msg = spawn_problem(7, 8, "17", AGENT_RSS_MB)
    assert msg is not None and "too little" in msg
    avail = available_memory_mb()
    assert avail is None or avail > 0


def test_check_up_refuses_too_many_agents_before_anything_starts(tmp_path: Path) -> None:
    from agent.runtime.process_config import ConfigError
    from kv2x.up import check_up

    cfg = UpConfig.from_flat(vehicles=40, max_agents=20, out=tmp_path / "run")
    with pytest.raises(ConfigError, match="--max-agents=20"):
        check_up(cfg)
    assert not (tmp_path / "run" / "logs").exists() or not list(
        (tmp_path / "run" / "logs").iterdir())


# ------------------------------------------------------------------ the plant's requests


class _Presence:
    """A liveliness tracker whose agents are the ``alive`` set."""

    def __init__(self, alive: set[str]) -> None:
        self.alive = alive

    def alive_ids(self, kind: str) -> frozenset[str]:
        return frozenset(self.alive)

    def wait_until(self, pred: Any, timeout_s: float) -> bool:
        return bool(pred(frozenset(f"kv2x/n/alive/agent/{v}" for v in self.alive)))


def _lifecycle_run(tmp_path: Path, duration_s: float, entry_links: bool) -> dict[str, Any]:
    """The plant of ``kv2x plant --controller kuramoto-slots`` on paper-safe (demand over
    ``duration_s``), its heads admitted as they reach the admission point (no wave link),
    admitted vehicles holding their speed; before each step the requests are taken and every
    needed agent is 'up' at once. Per vehicle: the step of its request, of its need, of its
    admission; the agents asked for and not admitted yet at most (``pending_max``) and the
    bound on them: :data:`AHEAD` per entry plus the most arrivals in any ``LEAD_S`` window."""
    base = _seeded(PAPER_SAFE, duration_s=duration_s)
    if not entry_links:
        base = base.model_copy(update={"demand": base.demand.model_copy(
            update={"entry_link_length_m": 0.0})})
    from agent.design.network_design import design
    from simulator_bridge.plant.demand import generate_demand

    n = generate_demand(design(base).network, base.demand).n
    opts = PlantConfig.model_validate({"vehicles": n, "connect": CONNECT,
                                       "controller": "kuramoto-slots", "drain_s": 60.0})
    run = plant_run(opts, scenario=base)
    plant = run.plant
    path = tmp_path / "req.txt"
    req = AgentRequests(plant, run.vids, path)
    up: set[str] = set()
    steps: dict[str, dict[int, int]] = {"asked": {}, "needed": {}, "admitted": {}}
    pending_max = [0]
    admitted_before = np.zeros(n, dtype=bool)

    def before(step: int) -> bool:
        asked_before = set(req.requested)
        need = req.update(plant.t_s)
        for v in req.requested - asked_before:
            steps["asked"][v] = step
        for v in need:
            steps["needed"].setdefault(v, step)
        up.update(run.vids[v] for v in req.requested)
        req.wait(need, _Presence(up), lambda vid, t: True, 1.0, lambda: False)
        pending_max[0] = max(pending_max[0],
                             sum(1 for v in req.requested if not admitted_before[v]))
        return True

    def after(step: int) -> None:
        now = plant.status == 1
        for v in np.flatnonzero(now & ~admitted_before).tolist():
            steps["admitted"][v] = step
        admitted_before[:] |= now

    run.episode.run(lambda obs, k: Command(jerk_mps3=np.zeros(obs.ids.size)),
                    before_step=before, after_step=after)
    lines = path.read_text().split()
    arr = run.demand.arrival_s
    in_lead = int(np.max(np.searchsorted(arr, arr + LEAD_S + 1e-6) - np.arange(arr.size)))
    entries = len(run.design.network.entries)
    return {"n": n, "steps": steps, "lines": lines, "req": req, "pending_max": pending_max[0],
            "bound": AHEAD * entries + in_lead, "entries": entries}


@pytest.mark.parametrize("entry_links", [True, False])
def test_every_agent_is_asked_for_once_and_up_before_its_vehicle_is_admitted(
    tmp_path: Path, entry_links: bool
) -> None:
    """Each admitted vehicle's agent was asked for (one line, once) and needed (the plant
    waited for it) at or before the step whose plant update admitted it; the agents asked for
    ahead of their admission stay within AHEAD per entry plus the arrivals of the lead."""
    got = _lifecycle_run(tmp_path, 60.0, entry_links)
    st, n = got["steps"], got["n"]
    assert len(got["lines"]) == len(set(got["lines"])) == len(got["req"].requested)
    assert st["admitted"], "nobody was admitted"
    for v, k in st["admitted"].items():
        assert v in st["asked"] and st["asked"][v] <= k, (v, st["asked"].get(v), k)
        assert v in st["needed"] and st["needed"][v] <= k, (v, st["needed"].get(v), k)
        assert v in got["req"].ready
    assert got["pending_max"] <= got["bound"] < n, (got["pending_max"], got["bound"], n)
    if entry_links:  # before the first admission: AHEAD per entry queue at most
        first = min(st["admitted"].values())
        early = [v for v, k in st["asked"].items() if k < first]
        assert len(early) <= AHEAD * got["entries"], early


def test_a_needed_agent_that_never_comes_up_is_a_timeout_naming_it(tmp_path: Path) -> None:
    base = _seeded(PAPER_SAFE)
    opts = PlantConfig.model_validate({"vehicles": 6, "connect": CONNECT,
                                       "controller": "kuramoto-slots"})
    run = plant_run(opts, scenario=base)
    req = AgentRequests(run.plant, run.vids, tmp_path / "req.txt")
    with pytest.raises(TimeoutError, match=r"vehicles \['4'\]"):
        req.wait([4], _Presence(set()), lambda vid, t: True, 0.01, lambda: False)
    with pytest.raises(TimeoutError, match="state key of vehicle 4"):
        req.wait([4], _Presence({"4"}), lambda vid, t: False, 0.01, lambda: False)
    req.wait([4], _Presence({"4"}), lambda vid, t: True, 0.01, lambda: False)
    assert 4 in req.ready and req.report["waits"] == 1


# ------------------------------------------------------------------ over Zenoh

UP_VEHICLES = 8


@pytest.mark.network
@pytest.mark.slow
def test_up_on_admission_equals_simulate_and_stops_every_agent(tmp_path: Path) -> None:
    """``kv2x up --agents on-admission --max-agents 8`` on paper-safe (``kuramoto-slots``,
    lockstep, the 1 km entry links): the agents start as the plant asks for them, the run is
    ``simulate.run``'s on the same vehicles (trajectories, delay, fuel; the run with every agent
    started first is tested equal to it in test_up_entry_link.py), and every agent process has
    exited (its vehicle left) with no child left alive."""
    from kv2x.up import run_up
    from simulator_bridge.plant_process.plant_run import small_scenario
    from simulator_bridge.runs.simulate import run, summarize

    res = run_up(
        UP_VEHICLES, tmp_path / "run", network="kvupagents", timeout_s=900.0,
        scenario="paper-safe", controller="kuramoto-slots", demand_seed=SEED, spat=False,
        clock="lockstep", drain_s=150.0, barrier_ms=GENEROUS_WAITS["barrier_ms"],
        deadline_ms=GENEROUS_WAITS["deadline_ms"], agents="on-admission", max_agents=8,
    )
    s = res.summary
    assert [p for p in res.pids if pid_alive(p)] == []
    life = s["up"]["agent_lifecycle"]
    assert life["mode"] == "on-admission" and life["alive_max"] <= 8
    assert life["vehicles_with_agent"] == UP_VEHICLES == s["agent_lifecycle"]["requested"]
    agents = [p for p in s["processes"] if p["role"] == "agent"]
    assert len(agents) == UP_VEHICLES and all(p["returncode"] == 0 for p in agents)
    assert all(s["agents"][str(v)]["exit_reason"] == "left_network"
               for v in range(UP_VEHICLES))
    assert s["missed_deadlines"] == 0 and s["orphans"] == {}
    assert s["collisions"] == 0 and s["conflicts"] == 0 and s["headway_violations"] == 0
    sc, dem = small_scenario(UP_VEHICLES, 150.0, _seeded(PAPER_SAFE))
    ref = run(sc, "kuramoto-slots", demand=dem)
    want = summarize(ref)
    for key in ("delay_s_per_km_mean", "entry_delay_s_mean", "fuel_g_mean", "steps",
                "vehicles_finished"):
        assert s[key] == pytest.approx(want[key], rel=1e-6), key
    assert_same_trajectories(tmp_path / "run" / "trajectories.npz", ref.trajectories)


@pytest.mark.network
def test_up_fails_naming_max_agents_when_the_plant_asks_for_more(tmp_path: Path) -> None:
    """More agents asked for at once than ``--max-agents``: the run fails with the bound in
    its error, a partial summary, and no child left alive."""
    from kv2x.up import run_up
    from kv2x.up_processes import UpError

    with pytest.raises(UpError, match="--max-agents=3") as err:
        run_up(8, tmp_path / "run", network="kvupbound", timeout_s=300.0,
               scenario="paper-safe", controller="kuramoto-slots", demand_seed=SEED,
               spat=False, clock="lockstep", drain_s=60.0, agents="on-admission",
               max_agents=3)
    res = err.value.result
    assert res is not None and res.summary["complete"] is False
    assert res.summary["up"]["agent_lifecycle"]["alive_max"] == 3
    assert [p for p in res.pids if pid_alive(p)] == []


def _child_pid_with_log(log: Path, timeout_s: float) -> int:
    """The pid of this process's child whose stdout is ``log`` (a ``kv2x up`` child)."""
    end = threading.Event()
    waited = 0.0
    while waited < timeout_s:
        for d in Path("/proc").iterdir():
            if not d.name.isdigit():
                continue
            try:
                if os.readlink(d / "fd" / "1") == str(log):
                    return int(d.name)
            except OSError:
                continue
        end.wait(0.1)
        waited += 0.1
    raise AssertionError(f"no process writing {log} after {timeout_s} s")


@pytest.mark.network
@pytest.mark.slow
def test_up_on_admission_restarts_a_killed_agent(tmp_path: Path) -> None:
    """SIGKILL of an agent started on admission: kv2x up starts it again and the run
    completes with every vehicle finished, no collision and no conflict."""
    from kv2x.up import run_up

    out = tmp_path / "run"
    killed: dict[str, int] = {}

    def kill_first_agent(endpoint: str) -> None:
        def go() -> None:
            pid = _child_pid_with_log((out / "logs" / "agent-0.log").resolve(), 120.0)
            killed["pid"] = pid
            os.kill(pid, signal.SIGKILL)

        threading.Thread(target=go, daemon=True).start()

    res = run_up(
        4, out, network="kvupagentkill", timeout_s=600.0, trajectories=False,
        scenario="paper-safe", controller="kuramoto-slots", demand_seed=SEED, spat=False,
        clock="lockstep", drain_s=100.0, orphan_tow_after_s=60.0, agents="on-admission",
        max_agents=4, on_started=kill_first_agent, barrier_ms=GENEROUS_WAITS["barrier_ms"],
        deadline_ms=GENEROUS_WAITS["deadline_ms"],
    )
    s = res.summary
    assert "pid" in killed
    assert s["complete"] is True and s["up"]["agent_restarts"] == {"agent-0": 1}
    by_name = {p["name"]: p["returncode"] for p in s["processes"]}
    assert by_name["agent-0"] == -signal.SIGKILL and by_name["agent-0-r1"] == 0
    assert s["collisions"] == 0 and s["conflicts"] == 0
    assert s["vehicles_finished"] == 4
    assert [p for p in res.pids if pid_alive(p)] == []
