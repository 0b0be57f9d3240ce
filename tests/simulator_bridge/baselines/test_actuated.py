"""Vehicle-actuated lights against hand-made detector sequences (gap-out, max-out, min green)."""

from __future__ import annotations

import numpy as np
import pytest

from simulator_bridge.baselines.actuated import (
    H_ALL_RED,
    H_AMBER,
    H_GREEN,
    V_GREEN,
    ActuatedTiming,
    actuated_step,
    initial_state,
)

DT = 0.1
TIMING = ActuatedTiming(
    min_green_s=7.0, max_green_s=45.0, passage_s=3.0, amber_s=3.0, all_red_s=2.0
)


def green_end_s(occupied_until_s: float | None, always: bool = False) -> float:
    """Time the horizontal green of one intersection ends for a detector occupied on
    ``(0, occupied_until_s]`` (None: never occupied; ``always``: occupied throughout)."""
    st = initial_state(1)
    for k in range(1, 1000):
        t = k * DT
        occ_h = always or (occupied_until_s is not None and t <= occupied_until_s + 1e-9)
        st = actuated_step(st, np.array([[occ_h, True]]), DT, TIMING)
        if st.phase[0] != H_GREEN:
            return round(t, 6)
    raise AssertionError("green never ended")


def test_empty_detector_ends_the_green_at_min_green() -> None:
    assert green_end_s(None) == pytest.approx(7.0)


def test_gap_out_passage_time_after_the_last_occupancy() -> None:
    # Last occupied at 5.0 s: the gap reaches 3 s at 8.0 s (> min green 7 s).
    assert green_end_s(5.0) == pytest.approx(8.0)
    # Last occupied at 2.0 s: gap-out would be at 5 s, but the minimum green holds to 7 s.
    assert green_end_s(2.0) == pytest.approx(7.0)


def test_max_out_with_a_standing_queue() -> None:
    assert green_end_s(None, always=True) == pytest.approx(45.0)


def test_clearance_and_next_green_and_counters() -> None:
    """Max-out at 45 s, amber 3 s, all-red 2 s: the vertical green starts at 50 s."""
    st = initial_state(1)
    phases = []
    for k in range(1, 600):
        st = actuated_step(st, np.array([[True, True]]), DT, TIMING)
        phases.append((round(k * DT, 6), int(st.phase[0])))
    first = {p: t for t, p in reversed(phases)}
    assert first[H_AMBER] == pytest.approx(45.0)
    assert first[H_ALL_RED] == pytest.approx(48.0)
    assert first[V_GREEN] == pytest.approx(50.0)
    assert st.max_outs[0, 0] == 1 and st.greens_ended[0, 0] == 1
    assert st.green_total_s[0, 0] == pytest.approx(45.0, abs=DT)


def test_gaps_of_platoon_shorter_than_passage_extend_the_green() -> None:
    """Occupancy pulses every 2.5 s (< passage 3 s) until 20 s: gap-out at 20 + 3 = 23 s."""
    st = initial_state(1)
    end = None
    for k in range(1, 600):
        t = k * DT
        pulse = t <= 20.0 + 1e-9 and (k % 25) == 0
        st = actuated_step(st, np.array([[pulse, False]]), DT, TIMING)
        if st.phase[0] != H_GREEN:
            end = t
            break
    assert end == pytest.approx(23.0)


def test_vectorised_over_intersections() -> None:
    """Three intersections with different sequences evolve independently."""
    st = initial_state(3)
    ends = [None, None, None]
    for k in range(1, 600):
        t = k * DT
        occ = np.array([[False, False], [t <= 5.0 + 1e-9, False], [True, False]])
        st = actuated_step(st, occ, DT, TIMING)
        for i in range(3):
            if ends[i] is None and st.phase[i] != H_GREEN:
                ends[i] = round(t, 6)
    assert ends == [pytest.approx(7.0), pytest.approx(8.0), pytest.approx(45.0)]


def test_zero_clearance_passes_straight_to_the_next_green() -> None:
    timing = TIMING.model_copy(update={"amber_s": 0.0, "all_red_s": 0.0})
    st = initial_state(1)
    for _ in range(70):
        st = actuated_step(st, np.array([[False, False]]), DT, timing)
    assert int(st.phase[0]) == V_GREEN
