"""``kv2x simulate`` flags and the parallel runner (kv2x/cli_simulate.py)."""

from __future__ import annotations

import subprocess
import sys

import pytest

from agent.scenario.model import PAPER
from kv2x.cli_simulate import run_parallel
from simulator_bridge.runs.simulate import run, summarize


@pytest.mark.parametrize(("flag", "value"), [("--jobs", "0"), ("--seeds", "0")])
def test_bad_count_flags_exit_2_naming_the_flag(flag: str, value: str) -> None:
    proc = subprocess.run(
        [sys.executable, "-m", "kv2x.cli", "simulate", flag, value, "--no-plots"],
        capture_output=True, text=True, timeout=120,
    )
    assert proc.returncode == 2
    assert flag in proc.stderr and value in proc.stderr
    assert "Traceback" not in proc.stderr


def test_parallel_runs_equal_the_sequential_ones() -> None:
    sc = PAPER.model_copy(
        update={
            "demand": PAPER.demand.model_copy(update={"duration_s": 40.0}),
            "sim": PAPER.sim.model_copy(update={"drain_s": 30.0}),
            "metrics": PAPER.metrics.model_copy(update={"first_vehicle": 1, "last_vehicle": 30}),
        }
    )
    cells = [(sc, "kuramoto", False, None), (sc, "actuated", False, None)]
    par = run_parallel(cells, 2)
    for (scen, c, _rec, _cache), res in zip(cells, par, strict=True):
        seq = run(scen, c, record=False)  # type: ignore[arg-type]
        a, b = summarize(res), summarize(seq)
        for key in ("fuel_g_mean", "delay_s_per_km_mean", "collisions", "vehicles_finished"):
            assert a.get(key) == b.get(key), key
