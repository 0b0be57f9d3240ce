"""``kv2x simulate`` flags and the parallel runner (kv2x/cli_simulate.py)."""

from __future__ import annotations

import atexit
import gc
import subprocess
import sys
from collections.abc import Callable
from functools import partial
from pathlib import Path

import pytest

from agent.scenario.model import PAPER
from kv2x.cli import main
from kv2x.cli_simulate import START_ORDER, run_parallel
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


def test_simulate_freezes_the_collector_at_exit(monkeypatch: pytest.MonkeyPatch) -> None:
    """At exit every object goes to gc's permanent generation (the shutdown's collections skip
    them), registered before anything else the command does."""
    registered: list[Callable[[], None]] = []
    monkeypatch.setattr(atexit, "register", lambda fn, *a, **kw: registered.append(fn))
    assert main(["simulate", "--seeds", "0", "--no-plots"]) == 2
    assert registered == [gc.freeze]


def test_parallel_runs_equal_the_sequential_ones(tmp_path: Path) -> None:
    """Started in START_ORDER (here the reverse of the input), returned in input order, equal
    to the runs in this process; ``then`` runs in a worker before ``run_parallel`` returns."""
    sc = PAPER.model_copy(
        update={
            "demand": PAPER.demand.model_copy(update={"duration_s": 40.0}),
            "sim": PAPER.sim.model_copy(update={"drain_s": 30.0}),
            "metrics": PAPER.metrics.model_copy(update={"first_vehicle": 1, "last_vehicle": 30}),
        }
    )
    cells = [(sc, "actuated", False, None), (sc, "kuramoto", False, None)]
    assert START_ORDER.index("kuramoto") < START_ORDER.index("actuated")
    marker = tmp_path / "then-ran"
    par = run_parallel(cells, 2, then=partial(Path.touch, marker))
    assert marker.exists()
    assert [res.controller for res in par] == ["actuated", "kuramoto"]
    for (scen, c, _rec, _cache), res in zip(cells, par, strict=True):
        seq = run(scen, c, record=False)
        a, b = summarize(res), summarize(seq)
        for key in ("fuel_g_mean", "delay_s_per_km_mean", "collisions", "vehicles_finished"):
            assert a.get(key) == b.get(key), key


def test_kuramoto_over_capacity_is_refused_before_any_run(tmp_path: Path) -> None:
    """paper-safe's gap at 1,000 veh/h per entry is over the wave capacity: ``kv2x simulate``
    with ``kuramoto`` among its controllers exits 2 at once, naming the capacity and what runs
    there; nothing is written."""
    scen = tmp_path / "busy.json"
    scen.write_text('{"design": {"target_gap_s": 1.0}, "demand": {"rate_veh_h": 1000}}')
    out = tmp_path / "out"
    proc = subprocess.run(
        [sys.executable, "-m", "kv2x.cli", "simulate", "--scenario", str(scen), "--controller",
         "both", "--no-plots", "--no-hbefa", "--out", str(out)],
        capture_output=True, text=True, timeout=120,
    )
    assert proc.returncode == 2, proc.stderr
    assert "kuramoto is refused over capacity" in proc.stderr
    assert "1240 veh/h" in proc.stderr and "1152 veh/h" in proc.stderr
    assert "kuramoto-slots" in proc.stderr and "Traceback" not in proc.stderr
    assert not (out / "summary.json").exists()
