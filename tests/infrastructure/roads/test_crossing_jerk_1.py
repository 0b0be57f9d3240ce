"""The scalar crossing jerk (infrastructure/roads/yield_rule.crossing_jerk_1) that the crossing
plan steps with is the array form's value to the bit, so the plan (and every yield decision)
is unchanged by it (issue 23: the --sumocfg run's wall time)."""

from __future__ import annotations

import numpy as np

from infrastructure.roads.yield_rule import (
    PLAN_STEPS,
    YieldParams,
    crossing_jerk,
    crossing_jerk_1,
    crossing_plan,
)

P = YieldParams(dt_s=0.1, gap_s=0.4, v_max_mps=15.0, a_max_mps2=2.6, v_cross_mps=10.0,
                a_cross_mps2=2.0, jerk_mps3=3.0, length_m=4.0, width_m=1.8, headway_m=6.0)


def test_scalar_jerk_is_the_array_jerk_to_the_bit() -> None:
    rng = np.random.default_rng(3)
    v = np.concatenate([rng.uniform(-1.0, 20.0, 4000), [0.0, 10.0, 10.0 - 1e-12, 10.0 + 1e-12]])
    a = np.concatenate([rng.uniform(-8.0, 4.0, 4000), [0.0, 0.0, 2.0, -2.0]])
    want = crossing_jerk(v, a, P)
    got = np.array([crossing_jerk_1(float(x), float(y), P) for x, y in zip(v, a, strict=True)])
    assert np.array_equal(got.view(np.int64), want.view(np.int64))
    # the limits bind somewhere in the sample (the test covers both clips)
    assert (np.abs(want) == P.jerk_mps3).any() and (np.abs(want) < P.jerk_mps3).any()


def _plan_by_arrays(s: float, v: float, a: float, until_m: float) -> np.ndarray:
    """The crossing plan as it was stepped before: one-element arrays per step."""
    dt, out = P.dt_s, []
    for _ in range(PLAN_STEPS):
        j = float(crossing_jerk(np.array([v]), np.array([a]), P)[0])
        s += v * dt + 0.5 * a * dt * dt + j * dt**3 / 6.0
        v1 = v + a * dt + 0.5 * j * dt * dt
        a += j * dt
        if v1 < 0.0:
            v1, a = 0.0, max(a, 0.0)
        v = v1
        out.append(s)
        if s > until_m:
            break
    return np.asarray(out)


def test_crossing_plan_is_unchanged() -> None:
    for s, v, a, until in ((-2.0, 0.0, 0.0, 25.0), (-10.0, 8.0, -3.0, 30.0),
                           (-1.0, 13.0, 1.0, 18.0), (-0.5, 0.3, -4.0, 5.0)):
        got, want = crossing_plan(s, v, a, P, until), _plan_by_arrays(s, v, a, until)
        assert got.shape == want.shape and np.array_equal(got, want)
        assert got[-1] > until
