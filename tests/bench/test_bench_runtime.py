"""bench/bench_runtime.py measures agents that drive: a run of idle agents fails the bench."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path
from typing import Any

import pytest

BENCH = Path(__file__).resolve().parents[2] / "bench" / "bench_runtime.py"


def _load() -> Any:
    spec = importlib.util.spec_from_file_location("bench_runtime_under_test", BENCH)
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = mod
    spec.loader.exec_module(mod)
    return mod


br = _load()


def _out(vehicle_steps: int, agents: int = 50, steps: int = 300) -> dict[str, Any]:
    return {"agents": agents, "topology": "all", "clock": "realtime", "security": "tcp",
            "steps": steps, "vehicle_steps": vehicle_steps, "missed_fraction": 0.0}


def test_no_vehicle_step_fails_naming_the_run() -> None:
    with pytest.raises(br.IdleAgentsError, match=r"agents=50 topology=all .*no vehicle step"):
        br.check_active(_out(0), 0.8)


def test_too_few_vehicle_steps_fail_with_the_share() -> None:
    # 50 agents, 300 steps: 15000 agent-steps; 11999 driven is 79.99 % < 80 %
    with pytest.raises(br.IdleAgentsError, match=r"80.0% of the agent-steps.*below"):
        br.check_active(_out(11_999), 0.8)
    br.check_active(_out(12_000), 0.8)  # exactly the share: a measurement


def test_measured_window_counts_only_steps_after_the_warmup() -> None:
    lock = {"by_step": {"step": [0, 1, 2, 3, 4], "cmds_expected": [1, 2, 3, 4, 5],
                        "missed": [1, 0, 1, 0, 2]}}
    assert br.measured_window(lock, 2) == {"steps": 3, "cmds_expected": 12, "missed": 3}
    assert br.measured_window(lock, 0) == {"steps": 5, "cmds_expected": 15, "missed": 4}
    assert br.measured_window({}, 0) == {"steps": 0, "cmds_expected": 0, "missed": 0}


def test_bench_scenario_is_the_point_queue_entry(tmp_path: Path) -> None:
    from agent.scenario.model import load_scenario

    sc = load_scenario(br.bench_scenario(tmp_path))
    assert sc.demand.entry_link_length_m == 0.0
    assert sc.demand.right_turn_share == 0.0
    assert br.bench_scenario(tmp_path, "paper") == "paper"


def test_main_exits_non_zero_on_a_run_of_idle_agents(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    monkeypatch.setattr(br, "compile_project", lambda: None)
    monkeypatch.setattr(br, "agent_import_footprint", lambda: {})
    runs: list[int] = []

    def idle_run(n: int, *args: Any, **kwargs: Any) -> tuple[dict[str, Any], dict[str, Any]]:
        runs.append(n)
        return _out(0, agents=n), {"sizes": {}}

    monkeypatch.setattr(br, "bench", idle_run)
    rc = br.main(["--agents", "3", "4", "--clock", "realtime", "--no-floor"])
    out = capsys.readouterr()
    assert rc == 3
    assert runs == [3, 4]  # every run is made and printed ...
    err = out.err
    assert "FAILED" in err and "agents=3" in err and "agents=4" in err
    assert "largest N" in out.out and "none of [3, 4]" in out.out  # ... none counts as a figure


@pytest.mark.network
@pytest.mark.slow
def test_a_real_run_with_the_paper_entry_link_fails() -> None:
    """The bug itself: with the paper's 1 km entry links no vehicle reaches the network in 30
    steps, so the bench must refuse the run (it once printed the figures of idle agents)."""
    rc = br.main(["--agents", "2", "--steps", "30", "--warmup-steps", "0", "--scenario", "paper",
                  "--no-floor", "--no-spat", "--pace-hz", "50"])
    assert rc == 3


def test_sampler_keeps_a_process_that_exited_before_the_measured_window() -> None:
    """A process sampled before the warm-up's end and gone before the next sample has no CPU
    share of the window, but its memory is still reported (it once raised KeyError)."""
    sampler = br.ProcSampler()
    sampler._pids = {1: "agent", 2: "agent"}
    sampler.first = {2: (0.0, 0.0)}  # 1's first sample was dropped at the reset
    sampler.last = {1: (5.0, 1.0, 1024, 2048, 512, 512), 2: (10.0, 0.5, 1024, 4096, 512, 512)}
    out = sampler.finish()
    assert out["cpu_pct_median"] == 5.0  # process 2 only: 0.5 s of CPU over 10 s
    assert out["hwm_mb_max"] == 4.0
