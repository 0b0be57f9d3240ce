"""Queue-discharge test of the human drivers (simulator_bridge/baselines/discharge.py, issue 21)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from agent.design.network_design import design
from agent.scenario.model import PAPER
from simulator_bridge.baselines.discharge import (
    HEADWAY_FROM,
    _time_to_reach,
    discharge_from_crossings,
    discharge_run,
)
from simulator_bridge.baselines.signalised import EMERGENCY_BRAKING_MPS2
from simulator_bridge.plant.gipps import gipps_speed, human_gipps

ATOL_S = 1e-9


def test_estimator_against_hand_computed_headways() -> None:
    # Green at 10 s for 8 s, amber 3 s, all-red 2 s: the crossing green is at 23 s.
    heads = [2.0, 3.0, 2.0, 1.5, 1.5, 1.5, 1.5]
    t = 10.0 + np.cumsum(heads)  # 12, 15, 17, 18.5, 20, 21.5, 23
    h_s, l1, l_phase, got_heads, served = discharge_from_crossings(
        [t], [10.0], [8.0], amber_s=3.0, all_red_s=2.0
    )
    assert served == [6]  # the 7th crosses at the crossing green itself: not served
    assert HEADWAY_FROM == 5
    assert h_s == pytest.approx(1.5, abs=ATOL_S)  # mean of h_5, h_6
    # Start-up lost time: (2 - 1.5) + (3 - 1.5) + (2 - 1.5) + (1.5 - 1.5) = 2.5 s.
    assert l1 == pytest.approx(2.5, abs=ATOL_S)
    # Lost time per phase: G + A + AR - n h_s = 8 + 3 + 2 - 6 * 1.5 = 4 s.
    assert l_phase == pytest.approx(4.0, abs=ATOL_S)
    np.testing.assert_allclose(got_heads[0], heads[:6], atol=ATOL_S)


def test_a_queue_that_clears_does_not_give_a_lost_time() -> None:
    t = 10.0 + np.cumsum([2.0, 3.0, 2.0, 1.5, 1.5])
    _, _, l_phase, _, served = discharge_from_crossings([t], [10.0], [30.0], 3.0, 2.0)
    assert served == [5]
    assert math.isnan(l_phase)
    with pytest.raises(ValueError, match="no headway from vehicle 5"):
        discharge_from_crossings([t[:3]], [10.0], [30.0], 3.0, 2.0)


def test_crossing_time_within_a_step_solves_the_kinematics() -> None:
    # 2 m at 4 m/s and 2 m/s^2: 4 t + t^2 = 2 -> t = -2 + sqrt(6).
    assert _time_to_reach(2.0, 4.0, 2.0, 1.0) == pytest.approx(-2.0 + math.sqrt(6.0), abs=1e-12)
    assert _time_to_reach(0.3, 3.0, 0.0, 0.1) == pytest.approx(0.1, abs=1e-12)


def _platoon_crossings(s0: np.ndarray, v_des: float, dt: float, t_green: float) -> np.ndarray:
    """An independent single-lane Gipps platoon from rest at ``s0`` (front bumpers, < 0, queue
    order) under a green light: the plant's kinematics and the drivers' acceleration rule, no
    plant, no signals, no intersections."""
    g = human_gipps(PAPER)
    n = s0.size
    x = s0.astype(float).copy()
    v = np.zeros(n)
    out = np.full(n, np.nan)
    t = t_green
    while np.isnan(out).any() and t < t_green + 200.0:
        gap = np.full(n, np.inf)
        gap[1:] = x[:-1] - x[1:] - g.vehicle_length_m
        v_lead = np.concatenate([[0.0], v[:-1]])
        target = gipps_speed(v, gap, v_lead, g, np.full(n, v_des))
        a = np.clip((target - v) / g.reaction_time_s, EMERGENCY_BRAKING_MPS2, g.max_accel_mps2)
        x_new = x + v * dt + 0.5 * a * dt * dt
        v_new = np.maximum(v + a * dt, 0.0)
        for k in np.flatnonzero((x < 0.0) & (x_new >= 0.0)):
            out[k] = t + _time_to_reach(-x[k], v[k], a[k], dt)
        x, v, t = x_new, v_new, t + dt
    return out


@pytest.mark.slow
def test_plant_discharge_matches_an_independent_gipps_platoon() -> None:
    """Identical drivers (every V_n = the speed limit): the crossing times measured in the plant
    equal those of a bare Gipps platoon started from the same standing positions."""
    dsg = design(PAPER)
    n = 12
    v_des = np.full(n, PAPER.speed_limit_mps)
    out = discharge_run(PAPER, dsg, v_des, red_s=90.0, green_s=40.0, return_positions=True)
    assert len(out) == 3
    t, t0, s0 = out
    assert s0.size >= 10
    assert -1.0 - 1e-6 <= s0[0] < 0.0  # the first driver waits STOP_MARGIN_M short of the line
    expect = _platoon_crossings(s0, PAPER.speed_limit_mps, PAPER.sim.dt_s, t0)
    np.testing.assert_allclose(t, expect, atol=1e-6)
    h = np.diff(np.concatenate([[t0], t]))
    sat = h[HEADWAY_FROM - 1 :]
    assert 1.3 < sat.mean() < 1.8  # 2,000-2,800 veh/h
