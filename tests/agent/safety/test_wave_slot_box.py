"""No braking in the box (agent.safety.wave_slot_box) and the arrival tolerance of a half-wave
slot (agent.safety.wave_clock.slot_arrival_tolerance_s): a vehicle that waits k crests on its
link arrives inside its slot and crosses its box at the design speed."""

from __future__ import annotations

import math

import numpy as np
import pytest

from agent.controller.factory import tracker_params
from agent.design.network_design import design
from agent.safety import wave_clock
from agent.safety.wave_clock import slot_arrival_tolerance_s
from agent.safety.wave_slot_box import BOX_HOLD_TAIL_M, hold_through_box, in_box_mask
from agent.scenario.model import PRESETS
from agent.tracker.batch import BatchTracker
from simulator_bridge.runs.kuramoto_episode import wave_slot_design
from tests.agent.tracker.closed_loop import drive_to_line

ATOL_S = 1e-9


def test_arrival_tolerance_hand_computed() -> None:
    # paper-safe's half-wave clock: lambda/2 = 100/6 m, v = 0.97 * 32/3 m/s, S = 6 m, g = 1 s
    half, v = 100.0 / 6.0, 0.97 * 32.0 / 3.0
    expect = 0.5 * ((100.0 / 6.0 - 6.0) / (0.97 * 32.0 / 3.0) - 1.0)  # 0.015464 s
    assert slot_arrival_tolerance_s(half, 6.0, v, 1.0) == pytest.approx(expect, abs=ATOL_S)
    assert expect == pytest.approx(0.015464, abs=1e-6)
    # the paper preset's clock: lambda/2 = 10 m at 0.97 * 10 m/s, g = 0.4 s
    assert slot_arrival_tolerance_s(10.0, 6.0, 9.7, 0.4) == pytest.approx(
        0.5 * (4.0 / 9.7 - 0.4), abs=ATOL_S)
    with pytest.raises(ValueError, match="under gap_s"):
        slot_arrival_tolerance_s(10.0, 6.0, 10.0, 0.5)
    with pytest.raises(ValueError, match="speed_mps"):
        slot_arrival_tolerance_s(10.0, 6.0, 0.0, 0.4)


def test_in_box_mask_and_hold() -> None:
    seg_len, move_len = np.array([200.0, 90.0]), np.array([10.0, 7.85])
    # progress past the line behind: -1 (entry segment), 0, 9.9, 15.9, 16.1 m
    s = np.array([-150.0, -210.0, -200.1, -194.1, -193.9])
    mask = in_box_mask(s, np.zeros(5, dtype=np.int64), np.array([-1, 0, 0, 0, 0]), seg_len,
                       move_len)
    assert mask.tolist() == [False, True, True, True, False]
    assert 10.0 + BOX_HOLD_TAIL_M == pytest.approx(16.0)
    jerk = hold_through_box(np.array([-3.0, -3.0, 1.0, -3.0]), np.array([0.0, 0.2, 0.0, -1.0]),
                            np.array([True, True, True, False]), 0.1, 3.0)
    # a = 0: no braking; a = 0.2: down to 0 over the step (-2); raising jerk kept; not held
    assert jerk.tolist() == pytest.approx([0.0, -2.0, 1.0, -3.0])
    braking = hold_through_box(np.array([-3.0]), np.array([-1.0]), np.array([True]), 0.1, 3.0)
    assert braking.tolist() == pytest.approx([3.0])  # recovers at the jerk bound
    with pytest.raises(ValueError, match="tail_m"):
        in_box_mask(s, np.zeros(5, dtype=np.int64), np.zeros(5, dtype=np.int64), seg_len,
                    move_len, tail_m=-1.0)


def _drive_link(k_crests: int, hold: bool) -> tuple[float, float, float, float]:
    """A vehicle at its stop line at ``(v_d, a = 0)`` crossing a 10 m box onto a 200 m link of
    paper-safe's grid, granted the crest ``k_crests`` after its nominal one at the next stop
    line; the real tracker of ``kuramoto-slots`` every 0.1 s with the true time to go, as the
    controller drives it (:func:`tests.agent.tracker.closed_loop.drive_to_line`: constant
    jerk in between, as the plant). Returns (arrival error [s], arrival speed [m/s], least
    speed in the box and its tail [m/s], v_d)."""
    sc = PRESETS["paper-safe"]
    half = wave_slot_design(sc, design(sc))
    v_d, period = float(half.speed_mps), float(half.wavelength_m) / float(half.speed_mps)
    tp = tracker_params(sc)
    seg_len, move_len = np.array([200.0]), np.array([10.0])
    t_arrive = 210.0 / v_d + k_crests * period
    v_box = [math.inf]

    def box_hold(x: np.ndarray, jerk: np.ndarray) -> np.ndarray:
        box = in_box_mask(x[:, 0], np.zeros(1, dtype=np.int64), np.zeros(1, dtype=np.int64),
                          seg_len, move_len)
        if box[0]:
            v_box[0] = min(v_box[0], float(x[0, 1]))
        return hold_through_box(jerk, x[:, 2], box, tp.dt_s, tp.jerk_max_mps3) if hold else jerk

    run = drive_to_line(BatchTracker(tp), np.array([-210.0, v_d, 0.0]), t_arrive, v_d,
                        shape=box_hold)
    return run.t_cross_s - t_arrive, run.v_cross_mps, v_box[0], v_d


#: A link wait's tracked arrival: within this of v_d [m/s] (tests/agent/tracker/test_tracker.py,
#: WAIT_SPEED_TOL_MPS).
WAIT_SPEED_TOL_MPS = 0.01


@pytest.mark.parametrize("margin", [None, 0.005, 0.0125, 0.03])
@pytest.mark.parametrize("k_crests", [1, 2, 3])
def test_link_wait_arrives_inside_its_slot(
    k_crests: int, margin: float | None, monkeypatch: pytest.MonkeyPatch
) -> None:
    """At the scenario's clock (None) and at the speed margins 0.005-0.03 of
    ``GAP_DESIGN_SPEED_MARGIN`` (tolerance 2.5 / 6.3 / 15.5 ms per vehicle)."""
    if margin is not None:
        monkeypatch.setattr(wave_clock, "GAP_DESIGN_SPEED_MARGIN", margin)
    sc = PRESETS["paper-safe"]
    half = wave_slot_design(sc, design(sc))
    tol = slot_arrival_tolerance_s(float(half.wavelength_m), sc.design.safety_distance_m,
                                   float(half.speed_mps), float(sc.design.target_gap_s or 0))
    err, v_end, v_box, v_d = _drive_link(k_crests, hold=True)
    if margin is not None:
        assert v_d == pytest.approx((1.0 - margin) * 32.0 / 3.0, abs=1e-9)
    s_m = sc.design.safety_distance_m
    # off its instant at the line, and its zone exit later still by the slower crossing
    assert abs(err) + s_m / min(v_end, v_d) - s_m / v_d <= tol, (err, v_end, tol)
    assert abs(v_end - v_d) <= WAIT_SPEED_TOL_MPS
    assert v_box >= v_d - 1e-9  # crossed its box at the design speed
    # without the hold the same wait brakes in the box (the cause of the sub-g PET)
    _err, _v, v_box_free, _ = _drive_link(k_crests, hold=False)
    assert v_box_free < v_d - 0.05
