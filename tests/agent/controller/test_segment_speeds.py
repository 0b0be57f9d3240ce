"""Per-segment wavelengths in the controller: the mapping uses lambda_p, the tracker v_p."""

from __future__ import annotations

import math

import numpy as np
import pytest

from agent.controller.kuramoto import CoordinationParams, KuramotoController
from agent.controller.segment_speeds import track_by_speed
from agent.scenario.model import PAPER, scenario_tracker_params
from agent.tracker.batch import BatchTracker

TRACKER = scenario_tracker_params(PAPER)


def lone_step(wavelengths: tuple[float, ...] | None, seg: int, s_m: float) -> float:
    params = CoordinationParams(20.0, 10.0, math.pi, 0.1, segment_wavelengths_m=wavelengths)
    kur = KuramotoController(params, TRACKER, np.zeros(3))
    out = kur.step(
        np.array([7]), np.array([seg]), np.array([[s_m, 10.0, 0.0]]), np.array([True]),
        np.array([-1]), np.array([np.nan]), np.array([False]),
    )
    return float(out.time_to_go_s[0])


def test_lone_vehicle_time_to_go_uses_the_segment_wavelength() -> None:
    """A lone vehicle is its own mean phase: T = (phi_p - theta)/omega = -s / v_p with
    theta = phi_p + 2 pi s / lambda_p and v_p = omega lambda_p / 2 pi (omega = pi rad/s)."""
    assert lone_step(None, 1, -100.0) == pytest.approx(100.0 / 10.0, rel=1e-12)
    lams = (20.0, 25.0, 16.0)
    assert lone_step(lams, 1, -100.0) == pytest.approx(100.0 / 12.5, rel=1e-12)
    assert lone_step(lams, 2, -100.0) == pytest.approx(100.0 / 8.0, rel=1e-12)
    assert lone_step(lams, 0, -100.0) == lone_step(None, 0, -100.0)


def test_track_by_speed_is_one_call_per_speed_in_input_order() -> None:
    ids = np.array([3, 1, 2, 5])
    state = np.array([[-27.5, 10.0, 0.0], [-19.0, 9.0, 0.0], [-28.75, 11.0, 0.0], [-33.25, 9, 0]])
    t_go = np.array([2.5, 2.0, 2.5, 3.5])
    speeds = np.array([12.0, 10.0, 12.0, 10.0])
    got = track_by_speed(BatchTracker(TRACKER), ids, state, t_go, speeds, None)
    for v in (10.0, 12.0):
        rows = np.flatnonzero(speeds == v)
        ref = BatchTracker(TRACKER).step(ids[rows], state[rows], t_go[rows], v, None)
        np.testing.assert_array_equal(got.jerk_mps3[rows], ref.jerk_mps3)
        np.testing.assert_array_equal(got.trajectory[rows], ref.trajectory)
        np.testing.assert_array_equal(got.path[rows], ref.path)
    # the cruise after arrival is at each row's own speed
    cruise_v = got.trajectory[:, -1, 1]
    assert np.all(t_go < TRACKER.horizon_s - 1.0)  # every plan ends cruising
    np.testing.assert_allclose(cruise_v, speeds, atol=1e-6)
    np.testing.assert_array_equal(got.vehicle_ids, ids)
