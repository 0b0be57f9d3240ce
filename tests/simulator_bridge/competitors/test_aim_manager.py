"""The AIM-style reservation manager (simulator_bridge/competitors/aim_manager.py): refusal of a
hand-computed overlap, FCFS order, buffers that keep the conflict gap g, cancel / expire."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from agent.design.network import build_grid
from agent.scenario.specs import GridSpec
from simulator_bridge.competitors.aim_manager import (
    AimParams,
    AimReport,
    ReservationManager,
    TileMap,
)

G_S = 1.0
L_M, W_M = 4.0, 1.8
DT_S = 0.1


@pytest.fixture(scope="module")
def tiles() -> TileMap:
    """One box (10 m), east-bound H (movement 0), south-bound V (movement 1), H's right turn
    into V's exit (movement 2); tiles 0.5 m, static buffer 0.2 m, time buffer 0.1 s."""
    net = build_grid(GridSpec(rows=1, cols=1))
    return TileMap(net, AimParams(gap_s=G_S, length_m=L_M, width_m=W_M))


def constant_speed(t0_s: float, v_mps: float, clear_m: float) -> tuple[np.ndarray, np.ndarray]:
    """Front progress at steps of DT_S: at the stop line at ``t0_s`` (from 2 m before it)."""
    n = int(math.ceil((clear_m + 2.0) / (v_mps * DT_S))) + 2
    t = t0_s - 2.0 / v_mps + DT_S * np.arange(n)
    return t, v_mps * (t - t0_s)


def request(mgr: ReservationManager, vid: int, move: int, t0_s: float, v_mps: float) -> bool:
    clear = mgr.tiles.movements[move].clear_m
    t, q = constant_speed(t0_s, v_mps, clear)
    return mgr.request(vid, move, t, q, t0_s) is not None


def zone_interval(t0_s: float, v_mps: float) -> tuple[float, float]:
    """The safety monitor's conflict-zone occupancy of a straight crossing at constant speed:
    front at C - W/2 until rear at C + W/2 (C = 5 m past the stop line)."""
    return t0_s + (5.0 - W_M / 2) / v_mps, t0_s + (5.0 + W_M / 2 + L_M) / v_mps


def test_hand_computed_overlap_is_refused(tiles: TileMap) -> None:
    """H at the stop line at t = 0, V at t_b, both 10 m/s; C at (0, 0), 5 m past each stop
    line. A body is covered by discs of radius r = hypot(0.9, 0.05) + 0.2 = 1.1014 m along its
    centreline. H's rear disc leaves tile [x0, x0 + .5] x [y0, y0 + .5] at rear
    x = x0 + .5 + sqrt(r^2 - dy^2) (dy: distance of the tile from y = 0), front progress
    x + 4 + 5; V's front disc reaches it at y = y0 + .5 + sqrt(r^2 - dx^2), progress 5 - y.
    The binding tile is [.5, 1] x [.5, 1] (dx = dy = .5, sqrt(r^2 - .25) = .9814): H leaves at
    (1.9814 + 9) / 10 = 1.0981 s, V enters at t_b + (5 - 1.9814) / 10 = t_b + .3019 s; tile
    gap t_b - .7962 s. Sampling (0.1 m of progress, one 0.1 s step) and the 0.1 s time buffer
    on each side widen the gap needed by .2 to .42 s: with g = 1 s, V is refused for
    t_b < 1.996 s and granted for t_b >= 2.216 s."""
    r = math.hypot(W_M / 2, 0.05) + 0.2
    assert math.sqrt(r * r - 0.25) == pytest.approx(0.9814, abs=1e-4)
    for t_b, ok in ((0.0, False), (1.0, False), (1.9, False), (2.3, True), (3.0, True)):
        mgr = ReservationManager(tiles)
        assert request(mgr, 1, 0, 0.0, 10.0)
        assert request(mgr, 2, 1, t_b, 10.0) is ok, t_b
    # V first: H is refused until its own gap clears (the same geometry, mirrored)
    mgr = ReservationManager(tiles)
    assert request(mgr, 2, 1, 0.0, 10.0)
    assert not request(mgr, 1, 0, 1.9, 10.0)
    assert request(mgr, 1, 0, 2.3, 10.0)


def test_fcfs_request_order_decides(tiles: TileMap) -> None:
    """The first request is served, whatever its arrival time: a later request for an earlier
    passage through the same tiles is refused."""
    mgr = ReservationManager(tiles)
    assert request(mgr, 1, 0, 5.0, 10.0)  # H asks first, for t = 5 s
    assert not request(mgr, 2, 1, 4.5, 10.0)  # V asks second, for an earlier time: refused
    mgr2 = ReservationManager(tiles)
    assert request(mgr2, 2, 1, 4.5, 10.0)  # the other order: V served, H refused
    assert not request(mgr2, 1, 0, 5.0, 10.0)
    assert mgr.report.granted == 1 and mgr.report.refused == 1


def test_same_approach_is_not_a_tile_conflict(tiles: TileMap) -> None:
    """Followers in one lane are kept apart by the car-following rule, not by the table."""
    mgr = ReservationManager(tiles)
    assert request(mgr, 1, 0, 0.0, 10.0)
    assert request(mgr, 2, 0, 0.3, 10.0)
    assert request(mgr, 3, 2, 0.6, 8.0)  # H's right turn: same approach


def test_right_turn_conflicts_with_the_crossing_flow_it_merges_into(tiles: TileMap) -> None:
    mgr = ReservationManager(tiles)
    assert request(mgr, 1, 2, 0.0, 8.0)  # H turns right into V's exit
    assert not request(mgr, 2, 1, 0.0, 10.0)


def test_cancel_and_expire_free_the_tiles(tiles: TileMap) -> None:
    mgr = ReservationManager(tiles)
    assert request(mgr, 1, 0, 0.0, 10.0)
    assert not request(mgr, 2, 1, 0.5, 10.0)
    mgr.cancel(1, 0)
    assert request(mgr, 2, 1, 0.5, 10.0)
    assert mgr.report.cancelled == 1
    last = max(r.last_s for r in mgr.reservations(0))
    mgr.expire(last + G_S - 0.01)
    assert mgr.holds(2, 0)
    mgr.expire(last + G_S + 0.01)
    assert not mgr.holds(2, 0)


def test_an_amended_reservation_covers_the_late_passage_and_names_the_conflicts(
    tiles: TileMap,
) -> None:
    """H granted at the line at t = 0 (10 m/s), V after it at t_b = 2.3 s (the least gap of
    the hand-computed test). H is pushed off its plan too late to stop and will cross at 5 m/s:
    the amended reservation (the union of both passages) conflicts with V's, which is named;
    a request that H's 10 m/s passage allowed (V at 2.3 s) is now refused, and the bound moves
    by the hand-computed 1.098 s (the 10 m/s test's 1.996 / 2.216 s). A passage that does
    not clear the box (H stops in it) holds the tiles it has not left to +inf: no later
    crossing is granted until H is amended again."""
    mgr = ReservationManager(tiles)
    assert request(mgr, 1, 0, 0.0, 10.0)
    assert request(mgr, 2, 1, 2.3, 10.0)
    held = mgr.reservations(0)[0]
    clear = tiles.movements[0].clear_m
    t, q = constant_speed(0.0, 5.0, clear)
    assert mgr.amend(1, 0, t, q, 0.0) == [2]
    res = next(r for r in mgr.reservations(0) if r.vehicle == 1)
    assert np.all(res.start_s <= held.start_s) and np.all(res.end_s >= held.end_s)
    assert np.any(res.end_s > held.end_s + 1.0)  # the 5 m/s passage leaves the tiles later
    mgr.cancel(2, 0)
    # at 5 m/s H leaves the binding tile at (1.9814 + 9) / 5 = 2.1963 s, 1.0981 s later than
    # at 10 m/s: V is refused for t_b < 1.996 + 1.098 = 3.094 s, granted from 3.314 s
    assert not request(mgr, 2, 1, 2.3, 10.0)
    assert not request(mgr, 2, 1, 3.0, 10.0)
    assert request(mgr, 2, 1, 3.4, 10.0)
    mgr2 = ReservationManager(tiles)
    assert request(mgr2, 1, 0, 0.0, 10.0)
    t, q = constant_speed(0.0, 10.0, clear)
    inside = q <= 6.0  # stopped 6 m past its line, in the box
    assert mgr2.amend(1, 0, t[inside], q[inside], 0.0) == []
    assert not request(mgr2, 2, 1, 100.0, 10.0)
    assert mgr2.report.amended == 1


def test_a_trajectory_that_does_not_clear_the_box_is_an_error(tiles: TileMap) -> None:
    mgr = ReservationManager(tiles)
    t = np.arange(5, dtype=np.float64) * DT_S
    with pytest.raises(ValueError, match="before the box is clear"):
        mgr.request(1, 0, t, 10.0 * t, 0.0)
    with pytest.raises(ValueError, match="must not decrease"):
        mgr.request(1, 0, np.arange(3.0), np.array([0.0, -1.0, 20.0]), 0.0)


@settings(max_examples=60, deadline=None)
@given(
    st.lists(
        st.tuples(st.sampled_from([0, 1]), st.floats(0.0, 20.0), st.floats(2.0, 13.9)),
        min_size=2, max_size=8,
    )
)
def test_granted_straight_crossings_keep_gap_g(
    tiles: TileMap, reqs: list[tuple[int, float, float]]
) -> None:
    """Random constant-speed requests of both straight movements: every H-V pair granted
    keeps the safety monitor's post-encroachment time >= g in the conflict zone."""
    mgr = ReservationManager(tiles)
    granted: list[tuple[int, float, float]] = []
    for vid, (move, t0, v) in enumerate(reqs):
        if request(mgr, vid, move, t0, v):
            granted.append((move, t0, v))
    for i, (m1, t1, v1) in enumerate(granted):
        for m2, t2, v2 in granted[i + 1:]:
            if m1 == m2:
                continue
            a, b = zone_interval(t1, v1), zone_interval(t2, v2)
            pet = max(b[0] - a[1], a[0] - b[1])
            assert pet >= G_S - 1e-9, (a, b)


def test_report_keys_are_the_summarys() -> None:
    """The manager's counters in the summary (agent.counters.Counters: every field, in order)."""
    assert AimReport(requests=2, granted=1).as_dict() == {
        "requests": 2, "granted": 1, "refused": 0, "cancelled": 0, "amended": 0}
