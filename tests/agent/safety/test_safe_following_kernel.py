"""The compiled car-following rule (agent/safety/safe_following_kernel.py) against its numpy form:
the same jerk and the same intervention mask, to the bit, on random fleets. The form is chosen by
batch size (agent.jit.compiled_for); here both forms run on the same batch by patching that rule."""

from __future__ import annotations

import math
from unittest.mock import patch

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from agent.design.network import build_grid
from agent.jit import compiled_for
from agent.safety.box_gate import FleetStep
from agent.safety.safe_following import SupervisorParams, filter_jerk
from agent.safety.supervisor import Supervisor
from agent.scenario.specs import GridSpec

NET = build_grid(GridSpec())
P = SupervisorParams(headway_m=6.0, gap_s=0.3, admission=False)


def _random_fleet(seed: int, n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """States, leaders (-1: none), leader positions and tracker jerks of ``n`` vehicles; about
    half the followers close enough to their leader that the rule must brake."""
    rng = np.random.default_rng(seed)
    state = np.column_stack([
        rng.uniform(-200.0, 0.0, n),
        np.where(rng.random(n) < 0.1, 0.0, rng.uniform(0.0, 15.0, n)),
        rng.uniform(-7.0, 3.0, n),
    ])
    leader = np.where(rng.random(n) < 0.7, rng.integers(0, n, n), -1).astype(np.int64)
    leader_s = state[:, 0] + rng.uniform(-2.0, 60.0, n)
    jerk = rng.uniform(-12.0, 12.0, n)
    return state, leader, leader_s, jerk


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 2**31), st.integers(1, 40), st.sampled_from([0.05, 0.1, 0.2]))
def test_supervisor_step_compiled_equals_numpy(seed: int, n: int, dt: float) -> None:
    state, leader, leader_s, jerk = _random_fleet(seed, n)
    held = np.random.default_rng(seed + 1).random(n) < 0.2
    out = []
    for compiled in (False, True):
        sup = Supervisor(NET, P, 4.0, 1.8)
        fleet = FleetStep(0.0, dt, np.arange(n), np.zeros(n, np.int64), np.full(n, -1),
                          np.full(n, -1), state, leader, leader_s, [None] * n)
        with patch("agent.safety.supervisor.compiled_for", lambda _n, c=compiled: c):
            u, h = sup.step(fleet, jerk, hold=held)
        out.append((u, h, sup.report.interventions))
    (u_n, h_n, i_n), (u_c, h_c, i_c) = out
    assert np.array_equal(u_n, u_c)
    assert np.array_equal(h_n, h_c)
    assert i_n == i_c


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 2**31), st.integers(1, 40))
def test_filter_jerk_compiled_equals_numpy(seed: int, n: int) -> None:
    rng = np.random.default_rng(seed)
    state, _leader, _ls, jerk = _random_fleet(seed, n)
    obstacle = np.where(rng.random(n) < 0.3, math.inf, state[:, 0] + rng.uniform(-5.0, 40.0, n))
    limit = np.where(rng.random(n) < 0.5, math.inf, state[:, 0] + rng.uniform(-1.0, 3.0, n))
    out = []
    for compiled in (False, True):
        with patch("agent.safety.safe_following.compiled_for", lambda _n, c=compiled: c):
            out.append(filter_jerk(state, jerk, obstacle, 0.1, P, position_limit_m=limit))
    (u_n, c_n), (u_c, c_c) = out
    assert np.array_equal(u_n, u_c)
    assert np.array_equal(c_n, c_c)


def test_random_fleets_exercise_the_bisection() -> None:
    """The fleets above are not all trivially safe: the rule changes some jerks, and some rows
    are past their invariant (the emergency floor)."""
    state, leader, leader_s, jerk = _random_fleet(7, 200)
    assert compiled_for(200)  # a fleet: the compiled rule
    sup = Supervisor(NET, P, 4.0, 1.8)
    fleet = FleetStep(0.0, 0.1, np.arange(200), np.zeros(200, np.int64), np.full(200, -1),
                      np.full(200, -1), state, leader, leader_s, [None] * 200)
    u, _ = sup.step(fleet, jerk)
    changed = u != jerk
    assert 10 < changed.sum() < 190
