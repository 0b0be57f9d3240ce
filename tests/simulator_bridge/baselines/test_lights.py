"""Tests of simulator_bridge.baselines.lights: hand-computed timings and safety properties."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from pydantic import ValidationError

from simulator_bridge.baselines.lights import (
    PAPER_FIXED_TIME_PLAN,
    Approach,
    FixedTimePlan,
    SignalState,
    green_wave_offsets,
    grid_green_wave_offsets,
    signal_state,
)

PLAN = PAPER_FIXED_TIME_PLAN
ATOL_S = 1e-9


def test_paper_plan() -> None:
    assert PLAN.cycle_s == 60.0
    assert PLAN.green_s == 25.0
    assert PLAN.clearing_s == 10.0
    assert PLAN.amber_s + PLAN.all_red_s == 5.0
    assert [s.value for s in SignalState] == ["green", "amber", "red"]
    with pytest.raises(ValidationError):
        FixedTimePlan(cycle_s=60.0, green_s=26.0, amber_s=3.0, all_red_s=2.0, offset_s=0.0)
    with pytest.raises(ValidationError):
        FixedTimePlan.model_validate({**PLAN.model_dump(), "yellow_s": 3.0})
    with pytest.raises(ValidationError):
        setattr(PLAN, "offset_s", 3.0)  # noqa: B010
    assert PLAN.with_offset(12.0).offset_s == 12.0


# (t, approach-0 state, remaining, approach-1 state, remaining), 60 s cycle, offset 0.
HAND_TIMES = [
    (0.0, "green", 25.0, "red", 30.0),
    (10.0, "green", 15.0, "red", 20.0),
    (25.0, "amber", 3.0, "red", 5.0),
    (27.0, "amber", 1.0, "red", 3.0),
    (28.0, "red", 32.0, "red", 2.0),  # all-red
    (29.5, "red", 30.5, "red", 0.5),  # all-red
    (30.0, "red", 30.0, "green", 25.0),
    (54.0, "red", 6.0, "green", 1.0),
    (55.0, "red", 5.0, "amber", 3.0),
    (58.0, "red", 2.0, "red", 32.0),  # all-red
    (60.0, "green", 25.0, "red", 30.0),
    (145.0, "amber", 3.0, "red", 5.0),
    (125.0, "green", 20.0, "red", 25.0),
    (-5.0, "red", 5.0, "amber", 3.0),
]


@pytest.mark.parametrize(("t", "s0", "r0", "s1", "r1"), HAND_TIMES)
def test_states_at_hand_computed_times(t: float, s0: str, r0: float, s1: str, r1: float) -> None:
    for approach, state, remaining in ((Approach.HORIZONTAL, s0, r0), (Approach.VERTICAL, s1, r1)):
        timing = signal_state(t, PLAN, approach)
        assert SignalState(str(timing.state)) is SignalState(state)
        assert float(timing.remaining_s) == pytest.approx(remaining, abs=ATOL_S)


def test_offset_shifts_the_plan() -> None:
    shifted = PLAN.with_offset(10.0)
    t0 = signal_state(10.0, shifted, 0)
    assert str(t0.state) == SignalState.GREEN
    assert float(t0.remaining_s) == pytest.approx(25.0)
    # t = 5: local time 55 for approach 0 (red, 5 s left), 25 for approach 1 (amber, 3 s left).
    assert str(signal_state(5.0, shifted, 0).state) == "red"
    t1 = signal_state(5.0, shifted, 1)
    assert str(t1.state) == "amber"
    assert float(t1.remaining_s) == pytest.approx(3.0)
    # Per-intersection offsets argument overrides the plan's offset.
    by_arg = signal_state(5.0, PLAN, 1, offset_s=10.0)
    assert str(by_arg.state) == "amber"


def test_vectorised_over_intersections_and_approaches() -> None:
    offsets = np.array([0.0, 10.0, 20.0])[:, None]  # 3 intersections
    approaches = np.array([0, 1])[None, :]  # 2 approaches each
    timing = signal_state(26.0, PLAN, approaches, offset_s=offsets)
    assert timing.state.shape == (3, 2)
    expected = [["amber", "red"], ["green", "red"], ["green", "red"]]
    np.testing.assert_array_equal(timing.state, expected)
    np.testing.assert_allclose(timing.remaining_s, [[2.0, 4.0], [9.0, 14.0], [19.0, 24.0]])
    assert np.all(timing.state == SignalState.GREEN) == False  # noqa: E712
    with pytest.raises(ValueError):
        signal_state(0.0, PLAN, 2)


@settings(max_examples=300, deadline=None)
@given(t=st.floats(-1e4, 1e4), offset=st.floats(-100.0, 100.0))
def test_never_conflicting_greens(t: float, offset: float) -> None:
    timing = signal_state(t, PLAN, np.array([0, 1]), offset_s=offset)
    states = list(timing.state)
    assert states.count("green") <= 1
    # At most one approach is not red (amber is still a right of way).
    assert sum(s != "red" for s in states) <= 1
    durations = {"green": PLAN.green_s, "amber": PLAN.amber_s, "red": PLAN.cycle_s - PLAN.green_s}
    for state, remaining in zip(states, timing.remaining_s, strict=True):
        assert 0.0 < remaining <= durations[state] + ATOL_S


@settings(max_examples=200, deadline=None)
@given(t=st.floats(0.0, 1e4), approach=st.sampled_from([0, 1]))
def test_remaining_time_is_time_to_next_change(t: float, approach: int) -> None:
    eps = 1e-4  # well above the 1 us resolution of signal_state
    now = signal_state(t, PLAN, approach)
    rem = float(now.remaining_s)
    assert str(signal_state(t + rem - eps, PLAN, approach).state) == str(now.state)
    assert str(signal_state(t + rem + eps, PLAN, approach).state) != str(now.state)


def test_green_wave_offsets_hand_computed() -> None:
    d = np.array([0.0, 100.0, 200.0, 300.0])
    np.testing.assert_allclose(green_wave_offsets(d, 10.0, 60.0), [0.0, 10.0, 20.0, 30.0])
    np.testing.assert_allclose(green_wave_offsets(d, 5.0, 60.0), [0.0, 20.0, 40.0, 0.0])
    np.testing.assert_allclose(
        green_wave_offsets(d, 10.0, 60.0, reference_offset_s=50.0), [50.0, 0.0, 10.0, 20.0]
    )
    grid = grid_green_wave_offsets([0.0, 100.0, 200.0], [0.0, 100.0], 10.0, 60.0)
    np.testing.assert_allclose(grid, [[0.0, 10.0, 20.0], [10.0, 20.0, 30.0]])
    with pytest.raises(ValueError):
        green_wave_offsets(d, 0.0, 60.0)


def test_platoon_rides_the_green_wave() -> None:
    speed = 13.9
    x = np.array([0.0, 100.0, 200.0])  # columns along the eastbound rows
    y = np.array([0.0, 100.0, 200.0])  # rows along the southbound columns
    offsets = grid_green_wave_offsets(x, y, speed, PLAN.cycle_s, reference_offset_s=7.0)
    for i in range(3):
        # Eastbound platoon on row i, released at the start of green at column 0.
        t0 = offsets[i, 0]
        timing = signal_state(t0 + x / speed, PLAN, 0, offset_s=offsets[i])
        np.testing.assert_array_equal(timing.state, ["green"] * 3)
        np.testing.assert_allclose(timing.remaining_s, PLAN.green_s, atol=1e-6)
        # Southbound platoon on column i, released at the start of its green at row 0.
        t0v = offsets[0, i] + PLAN.half_cycle_s
        timing_v = signal_state(t0v + y / speed, PLAN, 1, offset_s=offsets[:, i])
        np.testing.assert_array_equal(timing_v.state, ["green"] * 3)
        np.testing.assert_allclose(timing_v.remaining_s, PLAN.green_s, atol=1e-6)
