"""The scenario reaches every process: ``kv2x up --scenario FILE`` on a non-paper grid equals
the in-process run of the same scenario and vehicle cap, every child gets the scenario from
its own model, and a process whose scenario is not the plant's refuses to run.

The network tests run on 127.0.0.1 with ports picked by binding port 0, multicast scouting
off; every process they start is stopped.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from agent import wire
from agent.runtime.design_check import DesignMismatch, check_design, design_msg
from agent.scenario.model import PAPER, load_scenario, scenario_from_mapping, scenario_json
from agent.scenario.model import scenario_sha256 as sha
from tests.helpers import (
    GENEROUS_WAITS,
    assert_same_trajectories,
    capture_up_children,
    pid_alive,
)

NET = "kvupscen"
N_AGENTS = 8
RUN_TIMEOUT_S = 600.0
"""A guard against a hung run (the 1 km entry links lengthen every run: at 150 s the 2x3 grid
run timed out on the shared machine at a load average of 40)."""
GRID = {
    "name": "grid-2x3-k0.6",
    "grid": {"rows": 2, "cols": 3},
    "design": {"coupling_rad_s": 0.6},
    "demand": {"rate_veh_h": 900.0, "right_turn_share": 0.3, "seed": 7},
}
"""Not the paper: a 2x3 grid, another demand (rate, turn share, seed) and coupling K."""


@pytest.fixture
def grid_file(tmp_path: Path) -> Path:
    path = tmp_path / "grid.json"
    path.write_text(json.dumps(GRID), encoding="utf-8")
    return path


# --------------------------------------------------------------------------------------------
# hash and check (no network)
# --------------------------------------------------------------------------------------------


def test_scenario_hash_is_of_the_content() -> None:
    same = scenario_from_mapping(json.loads(scenario_json(PAPER)))
    assert same == PAPER and sha(same) == sha(PAPER)
    assert len(sha(PAPER)) == 64 and int(sha(PAPER), 16) >= 0
    other_k = PAPER.model_copy(update={"design": PAPER.design.model_copy(
        update={"coupling_rad_s": 0.6})})
    assert sha(other_k) != sha(PAPER)
    assert sha(scenario_from_mapping(GRID)) not in (sha(PAPER), sha(other_k))


def test_design_message_round_trip_and_check() -> None:
    grid = scenario_from_mapping(GRID)
    msg = design_msg(grid, vehicles=5, drain_s=50.0, stamp_ns=1)
    key = wire.design_key(NET)
    back = wire.decode(key, wire.encode(msg), max_bytes=wire.MAX_DESIGN_BYTES)
    assert back == msg and scenario_from_mapping(json.loads(back.scenario_json)) == grid
    check_design("agent 0", grid, "grid.json", back, NET)  # same scenario: no error
    with pytest.raises(DesignMismatch) as info:
        check_design("agent 0", PAPER, "paper", back, NET)
    text = str(info.value)
    assert "\n" not in text and "'paper'" in text and "'grid-2x3-k0.6'" in text
    assert sha(PAPER)[:12] in text and msg.scenario_sha256[:12] in text
    with pytest.raises(DesignMismatch, match="no design on kv2x/kvupscen/design"):
        check_design("agent 0", grid, "grid.json", None, NET)


def test_up_passes_the_scenario_to_every_child(
    grid_file: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    from agent.onboard.node import build_parser as agent_parser
    from agent.runtime import process_config as pc
    from infrastructure.roadside.aggregator import build_parser as agg_parser
    from infrastructure.spat.node import build_parser as spat_parser
    from simulator_bridge.plant_process.node import build_parser as plant_parser

    parsers = {"agent.onboard.node": (agent_parser, pc.AgentConfig),
               "simulator_bridge.plant_process.node": (plant_parser, pc.PlantConfig),
               "infrastructure.spat.node": (spat_parser, pc.SpatConfig),
               "infrastructure.roadside.aggregator": (agg_parser, pc.AggregatorConfig)}
    _, _, spawned = capture_up_children(
        monkeypatch, 3, tmp_path / "up", network=NET, scenario=str(grid_file),
        topology="aggregate", drain_s=50.0, latency_ms=1.5, spat_rate_hz=5.0,
    )
    seen = set()
    for argv in spawned[1:]:
        parser, model = parsers[argv[2]]
        cfg = pc.load_config(model, cli=parser().parse_args(argv[3:]))
        assert cfg.scenario == str(grid_file), argv
        seen.add(argv[2])
        if isinstance(cfg, pc.AgentConfig):
            assert cfg.latency_ms == 1.5 and cfg.topology == "aggregate"
        if isinstance(cfg, pc.PlantConfig):
            assert cfg.drain_s == 50.0 and cfg.vehicles == 3
        if isinstance(cfg, pc.SpatConfig):
            assert cfg.rate_hz == 5.0
    assert seen == set(parsers)


def test_up_demand_seed_hands_every_child_the_seeded_scenario(
    grid_file: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """``--demand-seed N`` writes OUT/scenario.json, the scenario with only ``demand.seed`` changed,
    and every child is given that file (as ``kv2x simulate --seed`` changes the demand)."""
    from agent.runtime import process_config as pc
    from simulator_bridge.plant_process.node import build_parser as plant_parser

    out = tmp_path / "up"
    _, _, spawned = capture_up_children(
        monkeypatch, 3, out, network=NET, scenario=str(grid_file), demand_seed=41,
    )
    seeded = out / "scenario.json"
    got = load_scenario(str(seeded))
    want = scenario_from_mapping(GRID)
    assert got.demand.seed == 41 and want.demand.seed == 7
    assert got.model_copy(update={"demand": want.demand}) == want
    children = [argv for argv in spawned[1:]]
    assert children and all(str(seeded) in argv for argv in children)
    plant = next(a for a in children if a[2] == "simulator_bridge.plant_process.node")
    cfg = pc.load_config(pc.PlantConfig, cli=plant_parser().parse_args(plant[3:]))
    assert cfg.scenario == str(seeded)


def test_up_without_demand_seed_passes_the_scenario_as_given(
    grid_file: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    out = tmp_path / "up"
    _, _, spawned = capture_up_children(monkeypatch, 2, out, network=NET,
                                        scenario=str(grid_file))
    assert not (out / "scenario.json").exists()
    assert all(str(grid_file) in argv for argv in spawned[1:])


def test_up_refuses_a_negative_demand_seed_naming_the_flag(tmp_path: Path) -> None:
    proc = subprocess.run(
        [sys.executable, "-m", "kv2x.cli", "up", "--demand-seed", "-1",
         "--out", str(tmp_path / "o")],
        capture_output=True, text=True, timeout=120,
    )
    assert proc.returncode == 2, proc.stderr
    assert "demand-seed" in proc.stderr or "demand_seed" in proc.stderr and "-1" in proc.stderr
    assert "Traceback" not in proc.stderr


# --------------------------------------------------------------------------------------------
# over Zenoh
# --------------------------------------------------------------------------------------------


@pytest.mark.network
@pytest.mark.slow
def test_up_on_a_non_paper_grid_equals_the_in_process_run(grid_file: Path, tmp_path: Path) -> None:
    from kv2x.up import run_up
    from simulator_bridge.plant_process.node import small_scenario
    from simulator_bridge.runs.simulate import run

    res = run_up(N_AGENTS, tmp_path / "run", network=NET, timeout_s=RUN_TIMEOUT_S,
                 scenario=str(grid_file), **GENEROUS_WAITS)
    s = res.summary
    assert s["up"]["scenario"] == str(grid_file)
    assert s["barrier_misses"] == 0 and s["missed_deadlines"] == 0
    assert s["collisions"] == 0 and s["conflicts"] == 0 and s["headway_violations"] == 0
    assert s["vehicles_finished"] == N_AGENTS
    scenario, dem = small_scenario(N_AGENTS, 200.0, load_scenario(str(grid_file)))
    assert (scenario.grid.rows, scenario.grid.cols) == (2, 3)
    ref = run(scenario, "kuramoto", demand=dem).trajectories
    assert_same_trajectories(tmp_path / "run" / "trajectories.npz", ref)
    # the paper design differs from this one: the check is not vacuous
    paper = small_scenario(N_AGENTS)[0]
    assert sha(paper) != sha(scenario)
    assert [p for p in res.pids if pid_alive(p)] == []


def _spawn(args: list[str], log: Path) -> subprocess.Popen[bytes]:
    return subprocess.Popen(
        [sys.executable, "-m", *args], stdout=log.open("wb"), stderr=subprocess.STDOUT,
        stdin=subprocess.DEVNULL,
        env={k: v for k, v in __import__("os").environ.items() if not k.startswith("KV2X_")},
    )


@pytest.mark.network
def test_agent_refuses_a_plant_with_another_scenario(grid_file: Path, tmp_path: Path) -> None:
    from kv2x.up_processes import free_port, wait_listening

    port = free_port()
    ep = f"tcp/127.0.0.1:{port}"
    procs: list[subprocess.Popen[bytes]] = []
    try:
        router = _spawn(["infrastructure.roadside.router", "--listen", ep, "--insecure"],
                        tmp_path / "router.log")
        procs.append(router)
        wait_listening("127.0.0.1", port, router, 30.0)
        agent = _spawn(["agent.onboard.node", "--vehicle", "0", "--connect", ep, "--network", NET],
                       tmp_path / "agent.log")  # paper
        procs.append(agent)
        plant = _spawn(["simulator_bridge.plant_process.node", "--connect", ep, "--network", NET,
                        "--vehicles", "1", "--scenario", str(grid_file),
                        # its vehicle reaches the network after its 1 km entry link (~95 s)
                        "--max-steps", "1200"],
                       tmp_path / "plant.log")
        procs.append(plant)
        assert agent.wait(timeout=60.0) == 2
        lines = [ln for ln in (tmp_path / "agent.log").read_text().splitlines()
                 if "error:" in ln]
        assert len(lines) == 1, lines
        assert "not the plant's 'grid-2x3-k0.6'" in lines[0] and "'paper'" in lines[0]
        # it ran its steps without the agent (1200 steps: 60 s was too short at a load of 40)
        assert plant.wait(timeout=300.0) in (0, 1)
    finally:
        for p in procs:
            if p.poll() is None:
                p.terminate()
        for p in procs:
            try:
                p.wait(timeout=10.0)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait(timeout=10.0)
    assert [p.pid for p in procs if pid_alive(p.pid)] == []
