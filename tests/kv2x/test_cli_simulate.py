"""``kv2x simulate`` flags and the parallel runner (kv2x/cli_simulate.py)."""

from __future__ import annotations

import atexit
import gc
import os
import subprocess
import sys
import textwrap
from collections import Counter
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


POOL_PROBE = textwrap.dedent(
    """
    import sys
    from agent.scenario.model import PAPER
    from kv2x.cli_simulate import run_parallel

    sc = PAPER.model_copy(update={
        "demand": PAPER.demand.model_copy(update={"duration_s": 20.0}),
        "sim": PAPER.sim.model_copy(update={"drain_s": 0.0}),
    })
    cells = [(sc, c, False, sys.argv[1]) for c in ("aim", "actuated")]
    for res in run_parallel(cells, 2):
        print("RUN", res.controller, res.safety.collisions, res.safety.conflicts)
    """
)


def test_first_parallel_run_compiles_each_kernel_once(tmp_path: Path) -> None:
    """On an empty numba cache, two runs started together (``aim`` and ``actuated``: the
    plant's and the monitors' kernels in common) save every kernel once: warmed in this process
    before the pool starts, the workers inherit them (without the warm-up 4-5 of 21 kernels were
    compiled and saved by both workers)."""
    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path / "numba-cache"), NUMBA_DEBUG_CACHE="1")
    proc = subprocess.run(
        [sys.executable, "-c", POOL_PROBE, str(tmp_path / "plans")], capture_output=True,
        text=True, env=env, timeout=600,
    )
    assert proc.returncode == 0, proc.stderr
    saved = Counter(
        line.split("data saved to ")[1] for line in proc.stdout.splitlines()
        if line.startswith("[cache] data saved to ")
    )
    assert any("plant_" in f and "link_step" in f for f in saved), sorted(saved)  # compiled here
    assert any("baselines_" in f for f in saved), sorted(saved)  # actuated's, in its worker
    twice = sorted(f for f, n in saved.items() if n > 1)
    assert not twice, f"saved by more than one process: {twice}"
    runs = [line.split() for line in proc.stdout.splitlines() if line.startswith("RUN ")]
    assert runs == [["RUN", "aim", "0", "0"], ["RUN", "actuated", "0", "0"]]
