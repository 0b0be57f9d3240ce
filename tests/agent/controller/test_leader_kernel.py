"""The leaders' predicted positions (KuramotoController._predict_leaders): the compiled loop
(agent/controller/leader_kernel.py) equals the numpy form to the bit, and both equal the closed form
of a
leader whose plan is uniform motion."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from agent.controller.kuramoto import CoordinationParams, KuramotoController
from agent.design.network_design import design
from agent.scenario.model import PAPER, scenario_tracker_params

DSG = design(PAPER)
DT = PAPER.sim.dt_s


def _controller(compiled: bool) -> KuramotoController:
    tp = scenario_tracker_params(PAPER).model_copy(update={"compiled_kernels": compiled})
    return KuramotoController(CoordinationParams.from_design(DSG, DT), tp, DSG.offsets_rad)


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 2**31), st.integers(1, 30), st.sampled_from([0.0, 0.2]))
def test_predict_leaders_compiled_equals_numpy(seed: int, n: int, no_plan_share: float) -> None:
    rng = np.random.default_rng(seed)
    ctrls = [_controller(False), _controller(True)]
    assert ctrls[0]._leader_kernel is None and ctrls[1]._leader_kernel is not None
    h = ctrls[0].tracker_params.horizon_steps
    ids = rng.permutation(1000)[:n].astype(np.int64)
    for i in ids.tolist():
        if rng.random() >= no_plan_share:
            plan = rng.uniform(-100.0, 0.0) + np.cumsum(rng.uniform(0.0, 1.5, h))
            for c in ctrls:
                c.seed_plan(i, plan)
    state = np.column_stack([rng.uniform(-150, 0, n), rng.uniform(0, 14, n), rng.uniform(-3, 2, n)])
    leader = np.where(rng.random(n) < 0.7, rng.integers(0, n, n), -1).astype(np.int64)
    leader_s = state[:, 0] + rng.uniform(5.0, 50.0, n)
    out = [c._predict_leaders(ids, state, leader, leader_s) for c in ctrls]
    if out[0] is None:
        assert out[1] is None and not (leader >= 0).any()
        return
    assert out[1] is not None
    assert np.array_equal(out[0], out[1], equal_nan=True)


def test_uniform_plan_is_extended_at_its_speed() -> None:
    """A leader planned at 10 m/s: the prediction is its position plus 10 m/s times k dt."""
    for compiled in (False, True):
        c = _controller(compiled)
        h = c.tracker_params.horizon_steps
        c.seed_plan(7, -50.0 + 10.0 * DT * np.arange(1, h + 1))
        pred = c._predict_leaders(
            np.array([3, 7]), np.zeros((2, 3)), np.array([1, -1]), np.array([20.0, np.nan])
        )
        assert pred is not None
        np.testing.assert_allclose(pred[0], 20.0 + 10.0 * DT * np.arange(1, h + 1), atol=1e-9)
        assert np.isnan(pred[1]).all()
