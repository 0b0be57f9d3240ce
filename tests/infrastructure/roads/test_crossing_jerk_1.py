"""The scalar crossing jerk (infrastructure/roads/yield_rule.crossing_jerk_1) that the crossing
step (``crossing_step``: ``crossing_plan``, ``plant_plans``) steps with is the array form's value
to the bit, so the plans (and every yield decision) are unchanged by it (issue 23: the
--sumocfg run's wall time)."""

from __future__ import annotations

import numpy as np

from infrastructure.roads.fallback_slots import plant_plans
from infrastructure.roads.yield_rule import (
    PLAN_STEPS,
    crossing_jerk,
    crossing_jerk_1,
    crossing_plan,
    crossing_step,
)
from tests.hand_built import yield_params

P = yield_params(gap_s=0.4, a_max_mps2=2.6, length_m=4.0)


def test_scalar_jerk_is_the_array_jerk_to_the_bit() -> None:
    rng = np.random.default_rng(3)
    v = np.concatenate([rng.uniform(-1.0, 20.0, 4000), [0.0, 10.0, 10.0 - 1e-12, 10.0 + 1e-12]])
    a = np.concatenate([rng.uniform(-8.0, 4.0, 4000), [0.0, 0.0, 2.0, -2.0]])
    want = crossing_jerk(v, a, P)
    got = np.array([crossing_jerk_1(float(x), float(y), P) for x, y in zip(v, a, strict=True)])
    assert np.array_equal(got.view(np.int64), want.view(np.int64))
    # the limits bind somewhere in the sample (the test covers both clips)
    assert (np.abs(want) == P.jerk_mps3).any() and (np.abs(want) < P.jerk_mps3).any()


def _plans_by_arrays(s: float, v: float, a: float, until_m: float, *, all_three: bool
                     ) -> tuple[np.ndarray, ...]:
    """The crossing plan as it was stepped before (one-element arrays per step, the update
    written out in place), with the ballistic and Euler tracks of ``plant_plans``; until the
    plan (``all_three``: every track) is past ``until_m``."""
    dt, out = P.dt_s, ([], [], [])
    x_b = x_e = s
    for _ in range(PLAN_STEPS):
        j = float(crossing_jerk(np.array([v]), np.array([a]), P)[0])
        s += v * dt + 0.5 * a * dt * dt + j * dt**3 / 6.0
        v1 = v + a * dt + 0.5 * j * dt * dt
        a += j * dt
        if v1 < 0.0:
            v1, a = 0.0, max(a, 0.0)
        x_b += 0.5 * (v + v1) * dt
        x_e += v1 * dt
        v = v1
        for x, track in zip((s, x_b, x_e), out, strict=True):
            track.append(x)
        if (min(s, x_b, x_e) if all_three else s) > until_m:
            break
    return tuple(np.asarray(track) for track in out)


CASES = ((-2.0, 0.0, 0.0, 25.0), (-10.0, 8.0, -3.0, 30.0), (-1.0, 13.0, 1.0, 18.0),
         (-0.5, 0.3, -4.0, 5.0))


def test_crossing_plan_is_unchanged() -> None:
    for s, v, a, until in CASES:
        got = crossing_plan(s, v, a, P, until)
        want = _plans_by_arrays(s, v, a, until, all_three=False)[0]
        assert got.shape == want.shape and np.array_equal(got, want)
        assert got[-1] > until


def test_plant_plans_are_unchanged() -> None:
    for s, v, a, until in CASES:
        got = plant_plans(s, v, a, P, until)
        want = _plans_by_arrays(s, v, a, until, all_three=True)
        assert len(got) == 3
        for g, w in zip(got, want, strict=True):
            assert g.shape == w.shape and np.array_equal(g, w)
        assert min(g[-1] for g in got) > until
    # case 4 steps through the clamp: its first step would turn the speed negative
    s, v, a, _ = CASES[3]
    assert v + a * P.dt_s + 0.5 * P.jerk_mps3 * P.dt_s**2 < 0.0
    assert crossing_step(s, v, a, P)[1:] == (0.0, 0.0)
