"""The SUMO-side AIM scheduler (simulator_bridge/sumo/aim_zones.py on the bundled manager,
simulator_bridge/competitors/aim_manager.py) against a hand-computed schedule.

A hand-built junction: two movements crossing 5 m past their stop lines (box paths 10 m), a
third one without a foe. Settings: g = 1 s, L = 5 m, W = 2 m, static buffer 0.2 m, time buffer
0.1 s. The zone of the crossing is the conflict point +- W, until the rear has passed, widened
by the buffer: front progress [5 - 2 - 0.2, 5 + 2 + 5 + 0.2] = [2.8, 12.2] m on both movements;
the box is clear at max(12.2, 10 + 5) = 15 m.

A vehicle at 10 m/s with its front at -20 m at t0, sampled every 0.1 s (front -20 + k m at
t0 + 0.1 k): the last sample before 2.8 m is k = 22 (2 m), the first at or after 12.2 m is
k = 33 (13 m); with the time buffer its window is [t0 + 2.1, t0 + 3.4] s. A foe with the same
profile conflicts unless its window starts at least g after the other's ends:
t0_B + 2.1 >= t0_A + 3.4 + 1.0, i.e. t0_B >= t0_A + 2.3 s.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from simulator_bridge.competitors.aim_manager import AimParams, ReservationManager
from simulator_bridge.sumo.aim_zones import ZoneMap
from tests.hand_built import crossing_box_graph

DT = 0.1
P = AimParams(gap_s=1.0, length_m=5.0, width_m=2.0, static_buffer_m=0.2, time_buffer_s=0.1)


def _trajectory(t0_s: float, clear_m: float = 15.0) -> tuple[np.ndarray, np.ndarray]:
    k = np.arange(0, int(round((clear_m + 20.0) / (10.0 * DT))) + 1)
    return t0_s + DT * k, -20.0 + 10.0 * DT * k


def test_zone_geometry_is_the_monitors_zone_with_the_static_buffer() -> None:
    zm = ZoneMap(crossing_box_graph(free_right_turn=True), P)
    assert zm.n_boxes == 1 and zm.n_resources(0) == 1
    for m in (0, 1):
        mt = zm.movements[m]
        assert mt.tiles.tolist() == [0] and mt.intersection == 0 and mt.approach == m
        assert mt.q_in_m[0] == pytest.approx(2.8) and mt.q_out_m[0] == pytest.approx(12.2)
        assert mt.clear_m == pytest.approx(15.0)
    free = zm.movements[2]
    assert free.tiles.size == 0 and free.clear_m == pytest.approx(11.0)  # 6 + L
    assert zm.first_zone_m(0) == pytest.approx(2.8) and zm.first_zone_m(2) == 0.0


def test_hand_computed_windows_and_the_first_foe_slot() -> None:
    mgr = ReservationManager(ZoneMap(crossing_box_graph(free_right_turn=True), P))
    t, q = _trajectory(0.0)
    a = mgr.request(1, 0, t, q, arrival_s=2.0)
    assert a is not None
    assert a.start_s[0] == pytest.approx(2.1) and a.end_s[0] == pytest.approx(3.4)
    # the foe with its window 1.0 s later overlaps, 2.2 s later it is 0.9 s after A's: refused
    for t0 in (1.0, 2.2):
        tb, qb = _trajectory(t0)
        assert mgr.request(2, 1, tb, qb, arrival_s=t0 + 2.0) is None
    # a second vehicle on A's approach (same lane, kept apart by car-following), its window
    # [2.9, 4.2] overlapping A's: the table does not refuse it
    tc, qc = _trajectory(0.8)
    c = mgr.request(3, 0, tc, qc, arrival_s=2.8)
    assert c is not None and c.end_s[0] == pytest.approx(4.2)
    # the foe 2.4 s after A would now be 0.3 s after C (window [4.5, 5.8]): refused; it needs
    # t0 >= 0.8 + 2.3 = 3.1 s; at 3.2 s its window [5.3, 6.6] is 1.1 s >= g after C's
    tb, qb = _trajectory(2.4)
    assert mgr.request(2, 1, tb, qb, arrival_s=4.4) is None
    tb, qb = _trajectory(3.2)
    b = mgr.request(2, 1, tb, qb, arrival_s=5.2)
    assert b is not None and b.start_s[0] == pytest.approx(5.3)
    assert b.start_s[0] - max(a.end_s[0], c.end_s[0]) >= P.gap_s
    # one behind B on its lane, overlapping B's window: granted
    td, qd = _trajectory(3.5)
    assert mgr.request(4, 1, td, qd, arrival_s=5.5) is not None
    assert mgr.report.granted == 4 and mgr.report.refused == 3


def test_first_come_first_served_and_a_movement_without_foe() -> None:
    mgr = ReservationManager(ZoneMap(crossing_box_graph(free_right_turn=True), P))
    tb, qb = _trajectory(0.5)
    assert mgr.request(2, 1, tb, qb, arrival_s=2.5) is not None  # asked first: B keeps it
    t, q = _trajectory(0.0)
    assert mgr.request(1, 0, t, q, arrival_s=2.0) is None  # earlier in time, but later asked
    tf, qf = _trajectory(0.0, clear_m=11.0)
    free = mgr.request(5, 2, tf, qf, arrival_s=2.0)
    assert free is not None and free.tiles.size == 0 and free.last_s == -math.inf
    # released vehicles free their zone: A then gets its passage
    mgr.release(2)
    assert mgr.request(1, 0, t, q, arrival_s=2.0) is not None


def test_a_trajectory_that_ends_before_the_box_is_clear_is_an_error() -> None:
    mgr = ReservationManager(ZoneMap(crossing_box_graph(free_right_turn=True), P))
    t, q = _trajectory(0.0, clear_m=10.0)
    with pytest.raises(ValueError, match="before the box is clear"):
        mgr.request(1, 0, t, q, arrival_s=2.0)
