"""The tracker's explicit fallback law (agent.tracker.fallback) behind a leader: it starts from a
stand when the gap allows (issue 22: a vehicle whose time to go went negative stood for good
behind a leader 30.8 m ahead at 9 m/s, jerk exactly 0), and in closed loop it never closes below
the headway, whatever the leader does within the acceleration bounds. Numpy (one vehicle) and the
compiled loop (a fleet) both."""

from __future__ import annotations

import numpy as np
import pytest

from agent.tracker.batch import TrackerParams
from agent.tracker.dynamics import triple_integrator_step
from agent.tracker.fallback import fallback_jerk, fallback_rollout, fallback_rollout_numpy
from agent.tracker.plan import predict_leader_constant_accel

P = TrackerParams()
V_D = 10.67  # the rand-seed11 vehicle's desired speed


def _lead(s0: float, v0: float, a0: float = 0.0) -> np.ndarray:
    return predict_leader_constant_accel(np.array([[s0, v0, a0]]), P)


@pytest.mark.parametrize("batch_n", [1, 100])  # numpy, compiled
def test_standing_behind_a_leader_30_m_ahead_at_9_mps_accelerates(batch_n: int) -> None:
    """Hand-worked: v = a = 0, leader 30 m ahead at 9 m/s (next position 30.9 m), S = 6 m.
    Speed term 0.5 * 10.67 = 5.3; time-gap term 0.5 * (30.9 - 0 - 6 - 0) + 9 = 21.5; not
    closing (no stopping term); safe speed with tau = 0.1 + (0 + 3) / 3 = 1.1 s, b = 3:
    -3.3 + sqrt(3.3^2 + 81 + 6 * 24.9) = 12.23 m/s, bound 11.1 m/s^2. So a_des = a_max = 2,
    jerk 2 * (2 - 0) = 4, saturated to jerk_max = 3 (was 0: the stopping term -0^2 / (2 gap)
    capped a_des at 0 behind any leader)."""
    x = np.array([[0.0, 0.0, 0.0]])
    lead = _lead(30.0, 9.0)
    u0, traj = fallback_rollout(x, V_D, lead, P, batch_n=batch_n)
    assert u0[0] == pytest.approx(P.jerk_max_mps3, abs=1e-12)
    v = traj[0, :, 1]
    assert v[-1] > 5.0 and np.all(np.diff(v) >= -1e-12)  # 5 s later it is moving
    assert np.all(lead[0] - traj[0, :, 0] >= P.headway_m)


def test_standing_behind_a_standing_leader_closes_up_to_the_headway_and_no_closer() -> None:
    """Leader standing 20 m ahead: the follower creeps up and stops between S and S + 1 m
    behind it (time-gap and stopping terms), never inside S."""
    x = np.array([[0.0, 0.0, 0.0]])
    lead = _lead(20.0, 0.0)
    for _ in range(300):  # 30 s, replanned every step
        u = fallback_jerk(x, V_D, lead, P)
        x = triple_integrator_step(x, u, P.dt_s)
        assert 20.0 - x[0, 0] >= P.headway_m
    assert 20.0 - x[0, 0] <= P.headway_m + 1.0 and abs(x[0, 1]) < 0.05


def _closed_loop(
    x0: tuple[float, float, float], l0: tuple[float, float, float], lead_a: np.ndarray
) -> tuple[float, np.ndarray, np.ndarray]:
    """Follower under the fallback law, replanned every step with the constant-acceleration
    prediction of a leader driving ``lead_a`` (jerk-limited, speed >= 0). Least front-to-front
    distance, follower accelerations, follower speeds."""
    x = np.array([x0], dtype=float)
    ls, lv, la = l0
    d_min, acc, spd = np.inf, [], []
    for a_cmd in lead_a:
        pred = _lead(ls, lv, la)
        u = fallback_jerk(x, V_D, pred, P)
        x = triple_integrator_step(x, u, P.dt_s)
        la += float(np.clip((a_cmd - la) / P.dt_s, P.jerk_min_mps3, P.jerk_max_mps3)) * P.dt_s
        if lv <= 0.0 and la < 0.0:
            la = 0.0
        lv = max(lv + la * P.dt_s, 0.0)
        ls += lv * P.dt_s
        d_min = min(d_min, ls - x[0, 0])
        acc.append(x[0, 2])
        spd.append(x[0, 1])
    return d_min, np.array(acc), np.array(spd)


@pytest.mark.parametrize("v0", [0.0, 5.0, 9.0, 14.0])
@pytest.mark.parametrize("brake_at_s", [2.0, 6.0, 15.0])
def test_closed_loop_never_closes_below_the_headway_when_the_leader_brakes_hard(
    v0: float, brake_at_s: float
) -> None:
    """Leader 30 m ahead at 9 m/s, cruising, then braking at a_min to a stand; the follower
    starts at v0 with no acceleration. The front-to-front distance stays >= S, the follower's
    acceleration within [a_min, a_max], and the follower moves (it does not stand behind a
    moving leader)."""
    n = 400
    lead_a = np.where(np.arange(n) * P.dt_s < brake_at_s, 0.0, P.a_min_mps2)
    d_min, acc, spd = _closed_loop((0.0, v0, 0.0), (30.0, 9.0, 0.0), lead_a)
    assert d_min >= P.headway_m
    assert acc.min() >= P.a_min_mps2 - 1e-12 and acc.max() <= P.a_max_mps2 + 1e-12
    k = int(brake_at_s / P.dt_s)
    assert spd[:k].max() >= min(v0, 9.0) + (0.5 if v0 < 9.0 else 0.0)


def test_closed_loop_follows_a_leader_that_accelerates_and_brakes() -> None:
    """Leader from a stand 8 m ahead: +2 m/s^2 for 5 s, cruise, -3 m/s^2 to a stand, again. The
    follower starts standing, follows (it reaches 8 m/s) and keeps >= S throughout."""
    seg = [(50, 2.0), (60, 0.0), (40, -3.0), (30, 0.0), (60, 2.0), (50, -3.0), (60, 0.0)]
    lead_a = np.concatenate([np.full(k, a) for k, a in seg])
    d_min, acc, spd = _closed_loop((0.0, 0.0, 0.0), (8.0, 0.0, 0.0), lead_a)
    assert d_min >= P.headway_m
    assert spd.max() >= 8.0
    assert acc.min() >= P.a_min_mps2 - 1e-12


def test_numpy_and_compiled_agree_on_the_standing_case() -> None:
    """The two forms of the law give the same roll-out from the issue's state."""
    x = np.array([[0.0, 0.0, 0.0], [-5.0, 3.0, 0.5]])
    lead = np.vstack([_lead(30.0, 9.0), _lead(10.0, 0.0)])
    ref_u, ref_traj = fallback_rollout_numpy(x, V_D, lead, P)
    u, traj = fallback_rollout(x, V_D, lead, P, batch_n=100)
    np.testing.assert_allclose(u, ref_u, rtol=0, atol=1e-12)
    np.testing.assert_allclose(traj, ref_traj, rtol=1e-12, atol=1e-9)
