"""The compiled plant kernels (:mod:`simulator_bridge.plant.kernels`) against the plant's numpy
reference: on random states of the paper network (vehicles anywhere on their routes, in the
boxes, in tight queues, in any id order) :meth:`GridPlant.observe` equals
:meth:`GridPlant.observe_reference` field by field, bit for bit, and one :meth:`GridPlant.apply`
step (integration, stop-line transitions, exits, admissions) leaves the same state."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from agent.design.network_design import design
from agent.scenario.model import PAPER
from simulator_bridge.plant import compiled
from simulator_bridge.plant.build import grid_plant
from simulator_bridge.plant.demand import generate_demand
from simulator_bridge.plant.grid import GridPlant, Observation

DSG = design(PAPER)
NET = DSG.network
DEM = generate_demand(NET, PAPER.demand)
FIELDS = (
    "ids", "seg", "move", "s_m", "v_mps", "a_mps2", "entered", "leader", "leader_s_m",
    "leader_same_segment", "next_seg", "leader_merging",
)


def random_state(seed: int, n_active: int, sort_ids: bool) -> dict[str, np.ndarray]:
    """Active vehicles of the paper demand at random hops of their routes and random positions
    (a quarter of them bunched a few metres apart, some in the box of their movement)."""
    rng = np.random.default_rng(seed)
    ids = rng.choice(DEM.n, size=n_active, replace=False)
    if sort_ids:
        ids = np.sort(ids)
    n_hops = (DEM.routes[ids] >= 0).sum(axis=1)
    hop = (rng.random(n_active) * n_hops).astype(np.int64)
    seg = DEM.routes[ids, hop]
    move = DEM.route_moves[ids, hop]
    box = np.where(move >= 0, NET.move_length_m[np.maximum(move, 0)], 0.0)
    start = -(NET.length_m[seg] + box)
    s = start + rng.random(n_active) * -start
    bunch = rng.random(n_active) < 0.25
    s[bunch] = np.round(s[bunch] / 5.0) * 5.0 + rng.random(bunch.sum()) * 0.5  # near-ties
    s = np.minimum(s, -1e-3)
    twins = np.flatnonzero(rng.random(n_active) < 0.05)  # exact ties (the sort is stable)
    for i in twins:
        same = np.flatnonzero(seg == seg[i])
        s[same[: 2]] = s[i]
    x = np.column_stack([s, rng.random(n_active) * 15.0, rng.normal(0.0, 1.5, n_active)])
    return {"ids": ids, "seg": seg, "hop": hop, "move": move, "x": x,
            "entered": rng.random(n_active) < 0.1}


def loaded(state: dict[str, np.ndarray], compiled: bool) -> GridPlant:
    """A plant holding ``state`` at t = 60 s (the arrivals of the first minute queue at the
    entries on the next step and are admitted behind the random vehicles)."""
    plant = grid_plant(PAPER, DSG, DEM)
    plant.compiled = compiled
    plant.load_state(60.0, state["ids"], state["seg"], state["hop"], state["move"], state["x"],
                     state["entered"])
    plant.step_index = 600  # the next step ends at t = 60.1 s
    return plant


def assert_same_observation(a: Observation, b: Observation) -> None:
    assert a.t_s == b.t_s
    for f in FIELDS:
        x, y = getattr(a, f), getattr(b, f)
        assert x.dtype == y.dtype, f
        np.testing.assert_array_equal(x, y, err_msg=f)


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 2**32 - 1), st.integers(0, 160), st.booleans())
def test_observe_kernel_equals_the_numpy_reference(seed: int, n: int, sort_ids: bool) -> None:
    state = random_state(seed, n, sort_ids)
    ref = loaded(state, compiled=False).observe_reference()
    got = loaded(state, compiled=True).observe()
    assert_same_observation(got, ref)


def test_observe_finds_leaders_on_random_states() -> None:
    """The comparison above is not vacuous: leaders on the same and on the next segment,
    and merging pairs, all occur in the random states."""
    obs = loaded(random_state(7, 150, True), compiled=True).observe()
    assert obs.leader_same_segment.sum() > 20
    assert ((obs.leader >= 0) & ~obs.leader_same_segment).sum() > 5
    assert obs.leader_merging is not None


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 2**32 - 1), st.integers(1, 160), st.booleans())
def test_apply_kernels_equal_the_numpy_reference(seed: int, n: int, jerk: bool) -> None:
    state = random_state(seed, n, True)
    state["x"][:, 0] = np.minimum(state["x"][:, 0] + 3.0, 2.0)  # some past their line now
    rng = np.random.default_rng(seed + 1)
    acc = rng.normal(0.0, 3.0, n)
    acc[rng.random(n) < 0.05] = np.nan  # non-finite commands: np.nan_to_num in both
    acc[rng.random(n) < 0.02] = np.inf
    acc[rng.random(n) < 0.02] = -np.inf
    plants = [loaded(state, compiled=c) for c in (False, True)]
    for p in plants:
        if jerk:  # the triple integrator (Kuramoto), else the double one (human drivers)
            p.apply(jerk_mps3=acc.copy())
        else:
            p.apply(accel_mps2=acc.copy())
    ref, got = plants
    for name in ("x", "seg", "move", "hop", "status", "entered", "t_exit", "t_admit",
                 "_active_idx"):
        np.testing.assert_array_equal(getattr(got, name), getattr(ref, name), err_msg=name)
    assert got.t_s == ref.t_s
    assert got.queue_lengths() == ref.queue_lengths()
    assert got.queue_samples == ref.queue_samples
    assert_same_observation(got.observe(), ref.observe_reference())


def test_kernels_are_compiled() -> None:
    """numba is a dependency: the plant steps compiled unless it is missing."""
    assert compiled.AVAILABLE
    assert grid_plant(PAPER, DSG, DEM).compiled


def test_importing_the_bridge_imports_no_numba() -> None:
    """The kernels (and numba) are imported when a plant, controller or monitor is built."""
    from tests.helpers import assert_python_ok

    assert_python_ok(
        "import sys\n"
        "import simulator_bridge.runs.simulate, simulator_bridge.baselines.drivers\n"
        "assert 'numba' not in sys.modules, 'numba imported'\n"
    )


@settings(max_examples=200, deadline=None)
@given(
    st.lists(st.tuples(st.integers(0, 5), st.sampled_from([-3.0, -1.5, -0.0, 0.0, float("nan"),
                                                            -7.25, 2.0])),
             max_size=40),
    st.integers(0, 2**32 - 1),
)
def test_the_observation_sort_is_lexsort(rows: list[tuple[int, float]], seed: int) -> None:
    """The kernel's row order (by segment, then position: ties, signed zeros and NaN as
    ``np.lexsort``), on rows of few distinct values so that ties are common."""
    from simulator_bridge.plant.kernels import _sort_rows

    rng = np.random.default_rng(seed)
    seg = np.array([r[0] for r in rows], dtype=np.int64)
    s = np.array([r[1] for r in rows], dtype=np.float64) + np.where(
        rng.random(len(rows)) < 0.3, rng.random(len(rows)), 0.0)
    order = np.full(len(rows), -1, dtype=np.int64)
    _sort_rows(seg, s, order, np.empty(6, dtype=np.int64))
    np.testing.assert_array_equal(order, np.lexsort((s, seg)))
