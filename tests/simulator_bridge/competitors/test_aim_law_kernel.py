"""The AIM driver's compiled laws (``simulator_bridge.competitors.aim_law_kernel``) give the
bits of the same code run as Python (numba's ``NUMBA_DISABLE_JIT``, in a child process), on
random states, and the roll-out keeps the plant's and the supervisor's rules."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import numpy as np
import pytest

from agent.jit import AVAILABLE
from agent.safety.stop_distance import stop_distance_one_m
from agent.scenario.model import PAPER_SAFE
from simulator_bridge.competitors.aim_plans import (
    aim_driver_params,
    free_rollout,
)

_CASES = """
import json
import numpy as np
from simulator_bridge.competitors.aim_law_kernel import (
    bounded_k, euler_rollout_k, free_rollout_k, plan_rollout_k, speed_law_k)
from simulator_bridge.competitors.aim_plans import MIN_JERK_ROW0
lim = (0.1, -6.0, 3.0, 13.89, -8.0, 8.0)  # dt, a_min, a_max, v_max, jerk_min, jerk_max
law = (1.0, 3.0, 2.5)  # speed gain, accel gain, comfort decel
brake = (2.5 / 2.0, 6.0, 10.0, 13.89, 0.1**3 / 6.0)  # lag, emergency decel/jerk, cruise, dt3/6
rng = np.random.default_rng(7)
out = []
for _ in range(60):
    s, v, a = rng.uniform(-90, 5), rng.uniform(0, 14), rng.uniform(-4, 2)
    u = rng.uniform(-30, 30)
    x_stop = float(rng.uniform(-5, 30)) if rng.random() < 0.7 else float("inf")
    n = int(rng.integers(2, 120))
    has = bool(rng.random() < 0.6)
    hard = np.cumsum(rng.uniform(0, 1.5, n)) + rng.uniform(-40, 20) if has else np.empty(0)
    roll = np.empty((3, n))
    free_rollout_k(lim, law, brake, s, v, a, x_stop, hard, has, roll)
    plan = np.zeros((4, n + 1))
    target = (float(rng.uniform(0.5, 12.0)), float(rng.uniform(0, 14)), float(rng.uniform(-1, 1)))
    k_plan = plan_rollout_k(lim, law, (13.89, 3.0, 0.1**3 / 6.0, *MIN_JERK_ROW0), s, v, a,
                            float(rng.uniform(0, 20)), target, has, plan)
    euler = np.zeros((4, n + 1))
    k_euler = euler_rollout_k(lim, law, 13.89, s, v, a, float(rng.uniform(0, 20)), euler)
    out.append([bounded_k(lim, v, a, u).hex(), speed_law_k(lim, law, v, a, u / 2).hex(),
                [x.hex() for x in roll.ravel().tolist()],
                k_plan, [x.hex() for x in plan.ravel().tolist()],
                k_euler, [x.hex() for x in euler.ravel().tolist()]])
print(json.dumps(out))
"""


def _cases(disable_jit: bool) -> list[object]:
    env = {**os.environ, "NUMBA_DISABLE_JIT": "1" if disable_jit else "0"}
    got = subprocess.run([sys.executable, "-c", _CASES], check=True, capture_output=True,
                         text=True, timeout=300, env=env)
    return list(json.loads(got.stdout))


@pytest.mark.skipif(not AVAILABLE, reason="numba absent: the kernels are plain Python")
def test_compiled_laws_give_the_bits_of_the_python_form() -> None:
    compiled, plain = _cases(False), _cases(True)
    assert len(compiled) == 60
    # the request roll-outs both reached their clearing point and failed among the cases
    assert {c[3] > 0 for c in compiled} == {True, False}  # type: ignore[index]
    assert any(c[5] > 0 for c in compiled)  # type: ignore[index]
    for i, (c, q) in enumerate(zip(compiled, plain, strict=True)):
        assert c == q, f"case {i}"


def test_free_rollout_stops_before_a_hard_point_and_never_rolls_back() -> None:
    """A vehicle at 12 m/s, 40 m before a hard point: the roll-out's speed stays >= 0 and its
    emergency stop point stays behind the hard point (it starts 40 m before, with an emergency
    stop of about 14 m), and it comes to a stop; without a hard point it cruises on."""
    p = aim_driver_params(PAPER_SAFE)
    n = 200
    hard = np.full(n, 0.0)
    s, v, a = free_rollout(p, -40.0, 12.0, 0.0, float("inf"), n, hard)
    assert np.all(v >= 0.0)
    stop = np.array([stop_distance_one_m(vk, ak, p.emergency_decel_mps2, p.emergency_jerk_mps3)
                     for vk, ak in zip(v, a, strict=True)])
    # (standing, the law and the plant's stop clamp move it by +-0.1 mm a step)
    assert np.all(s + stop <= 1e-3) and v[-1] < 0.05
    s2, v2, _ = free_rollout(p, -40.0, 12.0, 0.0, float("inf"), n)
    assert s2[-1] > 100.0 and abs(v2[-1] - p.cruise_speed_mps) < 0.5
