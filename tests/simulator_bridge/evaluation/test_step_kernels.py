"""The compiled episode bookkeeping (:mod:`simulator_bridge.evaluation.kernels`) against its numpy
references, bit for bit: the safety monitor on random (crowded, overlapping) states, the fuel
and loss sums on random speeds and accelerations (NaN for absent vehicles), the stop and hop
accumulator over random steps; and whole short runs of every controller with every kernel
switched off equal the compiled runs exactly."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from agent.design.network_design import design
from agent.scenario.model import PAPER
from simulator_bridge.evaluation.episode import EnergyLosses
from simulator_bridge.evaluation.metrics import StopAndHopAccumulator
from simulator_bridge.plant import compiled
from simulator_bridge.plant.fuel import SMALL_CAR_1L2_GASOLINE_LINE, SMALL_HATCHBACK_1L2
from simulator_bridge.runs.simulate import run, safety_monitor, summarize
from tests.simulator_bridge.plant.test_plant_kernels import loaded, random_state

DSG = design(PAPER)


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 2**32 - 1), st.integers(0, 160), st.integers(1, 4))
def test_safety_scan_equals_the_reference(seed: int, n: int, steps: int) -> None:
    monitors = [safety_monitor(PAPER, DSG) for _ in range(2)]
    monitors[0].compiled = False
    for k in range(steps):  # several steps: pairs counted once, zone intervals open and close
        state = random_state(seed + k, n, True)
        obs = loaded(state, compiled=True).observe()
        for m in monitors:
            m.check(obs)
    reps = [m.finish(10.0) for m in monitors]
    assert reps[1].as_dict() == reps[0].as_dict()
    assert reps[1].pet_s == reps[0].pet_s
    assert monitors[1]._occ == monitors[0]._occ


def test_safety_scan_cache_is_stamped_with_the_plant_kernels_file() -> None:
    """safety_scan inlines the plant's box_progress: its cached machine code must go stale when
    only simulator_bridge/plant/kernels.py changes (agent.jit's dependency stamp)."""
    from agent.jit import callee_files
    from simulator_bridge.evaluation import kernels as ek
    from simulator_bridge.plant import kernels as pk

    assert callee_files(ek.safety_scan.py_func) == [pk.__file__]


def test_random_states_collide_and_conflict() -> None:
    """The random states above do overlap and cross, so the comparison counts events."""
    m = safety_monitor(PAPER, DSG)
    for k in range(4):
        m.check(loaded(random_state(k, 160, True), compiled=True).observe())
    rep = m.finish(10.0)
    assert rep.collisions > 0 and rep.headway_violations > 0 and rep.conflicts > 0


finite = st.floats(-5.0, 40.0, allow_nan=False)


@settings(max_examples=100, deadline=None)
@given(st.lists(st.tuples(finite, st.floats(-8.0, 8.0), st.booleans()), min_size=1,
                max_size=80), st.floats(0.01, 1.0))
def test_fuel_accumulate_equals_step_fuel_and_losses(rows: list, dt: float) -> None:
    v = np.array([r[0] if r[2] else np.nan for r in rows])
    a = np.array([r[1] for r in rows])
    ids = np.random.default_rng(len(rows)).permutation(100)[: len(rows)]
    obs = type("O", (), {"ids": ids, "v_mps": v, "a_mps2": a, "seg": np.zeros(ids.size, int),
                         "s_m": np.zeros(ids.size)})()
    sums = [EnergyLosses(100, dt, SMALL_HATCHBACK_1L2, SMALL_CAR_1L2_GASOLINE_LINE)
            for _ in range(2)]
    assert sums[1].compiled
    for _ in range(2):
        sums[0].add_reference(obs)  # type: ignore[arg-type]
        sums[1].add(obs)  # type: ignore[arg-type]
    for name in ("fuel_g", "brake_j", "drag_j", "rolling_j"):
        np.testing.assert_array_equal(getattr(sums[1], name), getattr(sums[0], name))


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 2**32 - 1), st.integers(1, 30))
def test_stop_hop_accumulate_equals_the_reference(seed: int, steps: int) -> None:
    rng = np.random.default_rng(seed)
    accs = [StopAndHopAccumulator(50, 6, 0.1) for _ in range(2)]
    for _ in range(steps):
        ids = np.sort(rng.choice(50, size=rng.integers(0, 50), replace=False))
        v = rng.random(ids.size) * rng.choice([1.0, 10.0])
        hop = rng.integers(0, 9, ids.size)  # beyond the last hop: charged to the last
        accs[0].add_reference(ids, v, hop)
        accs[1].add(ids, v, hop)
    for name in ("stops", "stopped_s", "hop_time_s", "_moved", "_stopped"):
        np.testing.assert_array_equal(getattr(accs[1], name), getattr(accs[0], name))


def short(seed: int) -> object:
    dem = PAPER.demand.model_copy(update={"duration_s": 90.0, "seed": seed})
    base = PAPER.baseline.model_copy(update={"plan": "paper"})
    return PAPER.model_copy(update={"demand": dem, "baseline": base,
                                    "sim": PAPER.sim.model_copy(update={"drain_s": 60.0})})


@pytest.mark.parametrize("controller", ["baseline", "actuated", "kuramoto"])
def test_whole_runs_equal_the_numpy_references(
    controller: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    sc = short(11)  # a development seed
    got = run(sc, controller, record=False)  # type: ignore[arg-type]
    monkeypatch.setattr(compiled, "AVAILABLE", False)
    ref = run(sc, controller, record=False)  # type: ignore[arg-type]
    a, b = summarize(got), summarize(ref)
    for k in ("wall_s", "vehicle_steps_per_s"):
        a.pop(k), b.pop(k)
    assert a == b
    assert a["vehicles_finished"] > 50
    for name in ("fuel_g", "exit_s", "admit_s", "brake_j", "stops", "stopped_s", "hop_time_s"):
        np.testing.assert_array_equal(getattr(got, name), getattr(ref, name), err_msg=name)
