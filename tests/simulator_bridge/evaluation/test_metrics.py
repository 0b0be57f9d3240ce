"""Stops, stopped time and per-hop delay bookkeeping."""

from __future__ import annotations

import numpy as np
import pytest

from agent.design.network import build_grid
from agent.scenario.model import PAPER
from simulator_bridge.evaluation.metrics import (
    STOP_SPEED_MPS,
    StopAndHopAccumulator,
    delay_by_approach,
    hop_free_time_s,
)
from simulator_bridge.plant.demand import generate_demand


def test_stops_counted_once_per_fall_after_moving() -> None:
    acc = StopAndHopAccumulator(2, 3, 0.5)
    ids = np.array([0, 1])
    # vehicle 0: moves, stops 2 steps, moves, stops 1 step; vehicle 1 starts stopped, never moves
    v0 = [5.0, 0.1, 0.0, 4.0, 0.2]
    for v in v0:
        acc.add(ids, np.array([v, 0.0]), np.array([0, 0]))
    assert acc.stops.tolist() == [2, 0]
    assert acc.stopped_s.tolist() == pytest.approx([1.5, 0.0])
    assert acc.hop_time_s[0, 0] == pytest.approx(2.5)
    assert STOP_SPEED_MPS == 0.5


def test_free_hop_times_sum_to_route_length() -> None:
    net = build_grid(PAPER.grid)
    dem = generate_demand(net, PAPER.demand.model_copy(update={"duration_s": 60.0}))
    free = hop_free_time_s(net, dem.routes, dem.route_moves, 10.0)
    assert free.sum(axis=1) == pytest.approx(dem.route_length_m / 10.0)


def test_delay_by_approach_is_time_minus_free_time() -> None:
    net = build_grid(PAPER.grid)
    dem = generate_demand(net, PAPER.demand.model_copy(update={"duration_s": 60.0}))
    free = hop_free_time_s(net, dem.routes, dem.route_moves, 10.0)
    hop_time = free + np.where(dem.routes >= 0, 3.0, 0.0)  # 3 s of delay on every hop
    sel = np.zeros(dem.n, dtype=bool)
    sel[:5] = True
    out = delay_by_approach(net, dem.routes, dem.route_moves, hop_time, 10.0, sel)
    assert all(v["delay_s_mean"] == pytest.approx(3.0) for v in out["approach"].values())
    assert all(v["delay_s_mean"] == pytest.approx(3.0) for v in out["movement"].values())
    assert sum(v["vehicles"] for v in out["approach"].values()) == int((dem.routes[:5] >= 0).sum())
    assert out["movement"]["exit"]["vehicles"] == 5
