"""The parts of the agent read and tested alone: peer selection and store (``agent.onboard.peers``),
the aggregate view (``agent.onboard.aggregate``) and the latency samples
(``agent.onboard.metrics``); no zenoh,
no controller."""

from __future__ import annotations

import math
import time

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from agent import wire
from agent.coordination.phase import order_parameter
from agent.design.network_design import design
from agent.onboard.aggregate import AggregateView
from agent.onboard.metrics import MAX_SAMPLES, LoopCounters, Samples, percentile, quantiles_ms
from agent.onboard.peers import (
    EXIT_ID,
    HISTORY_STEPS,
    PeerSelection,
    PeerStore,
    next_intersection_id,
    peer_phase,
)
from agent.scenario.model import PAPER

DSG = design(PAPER)


def _phase(vid: str, *, step: int | None = 0, stamp_ns: int = 0, theta: float = 1.0,
           omega: float = 0.5, seg: str = "H0-1", inter: str = "I01",
           xy: tuple[float, float] | None = None) -> wire.PhaseMsg:
    return wire.PhaseMsg(
        sender_id=vid, epoch=1, seq=0, stamp_ns=stamp_ns, vehicle_id=vid, intersection_id=inter,
        segment_id=seg, phase_rad=theta % (2 * math.pi), phase_unwrapped_rad=theta,
        omega_rad_s=omega, speed_mps=10.0, s_m=-50.0, step=step,
        x_m=None if xy is None else xy[0], y_m=None if xy is None else xy[1],
    )


def test_selection_parse_and_rules() -> None:
    assert str(PeerSelection.parse("radius:150")) == "radius:150"
    assert str(PeerSelection.parse("knn:3")) == "knn:3"
    for bad in ("ring", "radius:0", "knn:1.5", "knn:0", "all:1"):
        with pytest.raises(ValueError, match="topology"):
            PeerSelection.parse(bad)
    own = _phase("0", xy=(0.0, 0.0))
    peers = [_phase("1", xy=(3.0, 4.0)), _phase("2", xy=(30.0, 40.0)),
             _phase("3", seg="V1-0", inter="I11", xy=(6.0, 8.0)), _phase("4")]
    assert PeerSelection.parse("all").select(own, peers) == {"1", "2", "3", "4"}
    assert PeerSelection.parse("aggregate").select(own, peers) == set()
    assert PeerSelection.parse("radius:10").select(own, peers) == {"1", "3"}  # 5 m and 10 m
    assert PeerSelection.parse("knn:2").select(own, peers) == {"1", "3"}
    assert PeerSelection.parse("corridor").select(own, peers) == {"1", "2", "4"}


def test_peer_phase_moves_along_its_rate() -> None:
    m = _phase("1", stamp_ns=0, theta=6.0, omega=0.5)
    # 2 s later: 6 + 1 rad, wrapped to [0, 2pi) unless unwrapped
    assert peer_phase(m, 2_000_000_000, unwrapped=True) == pytest.approx(7.0)
    assert peer_phase(m, 2_000_000_000) == pytest.approx(7.0 - 2 * math.pi)
    assert peer_phase(m, -1_000_000_000, unwrapped=True) == pytest.approx(5.5)  # stamped ahead


def test_store_keeps_latest_and_steps_and_reports_missing() -> None:
    store = PeerStore("0", max_age_ns=1_000, max_skew_ns=100)
    store.take(_phase("0", step=0))  # own: ignored
    assert store.peers == {}
    for k in range(HISTORY_STEPS + 2):
        store.take(_phase("1", step=k, stamp_ns=k * 100))
    assert sorted(store.steps["1"]) == list(range(2, HISTORY_STEPS + 2))
    store.take(_phase("1", step=1, stamp_ns=50))  # older stamp: not the latest
    assert store.peers["1"].stamp_ns == (HISTORY_STEPS + 1) * 100
    assert store.missing(["0", "1", "2"], HISTORY_STEPS + 1) == ["2"]
    assert store.missing(["1"], HISTORY_STEPS + 2) == ["1"]
    assert store.for_step("1", 3, 0).step == 3  # exact step held
    latest = (HISTORY_STEPS + 1) * 100
    assert store.for_step("1", 99, latest + 1_000) is not None  # fresh (age = limit)
    assert store.for_step("1", 99, latest + 1_001) is None  # too old
    assert store.for_step("1", 99, latest - 101) is None  # too far ahead
    assert store.count_at("I01", 3) == 1 and store.count_at("I11", 3) == 0
    # complete() is "nothing missing", for every peer list and step
    for ids in (["0"], ["0", "1"], ["1", "2"], ["2", "1"], [], ["0", "2"]):
        for step in (0, HISTORY_STEPS + 1, HISTORY_STEPS + 2):
            assert store.complete(ids, step) == (not store.missing(ids, step)), (ids, step)


def test_aggregate_view_mean_field_is_the_all_to_all_one() -> None:
    view = AggregateView(DSG, "rsu")
    assert view.ids[-1] == EXIT_ID and len(view.ids) == len(DSG.network.intersections) + 1
    rng = np.random.default_rng(3)
    theta = rng.uniform(0, 2 * math.pi, 17)
    groups = np.array_split(theta, len(view.ids))
    assert view.mean_field(5) is None
    for inter, th in zip(view.ids, groups, strict=True):
        view.take(wire.AggregateMsg(
            sender_id="rsu", epoch=1, seq=0, stamp_ns=0, intersection_id=inter, r=0.0, psi_rad=0.0,
            n_vehicles=len(th), window_start_ns=0, window_end_ns=0,
            sum_cos=float(np.cos(th).sum()), sum_sin=float(np.sin(th).sum()), step=5,
        ))
    view.take(wire.AggregateMsg(
        sender_id="evil", epoch=1, seq=0, stamp_ns=0, intersection_id=view.ids[0], r=0.0,
        psi_rad=0.0,
        n_vehicles=0, window_start_ns=0, window_end_ns=0, step=5,
    ))
    assert view.foreign == 1 and view.vehicles(5) == theta.size
    r, psi = view.mean_field(5)
    r0, psi0 = order_parameter(theta)
    assert r == pytest.approx(float(r0), abs=1e-12)
    assert math.remainder(psi - float(psi0), 2 * math.pi) == pytest.approx(0.0, abs=1e-12)
    # the local keys depend on the road graph: the next intersection is always among them
    seg = DSG.network.segments[DSG.network.entries[0]]
    assert next_intersection_id(DSG, seg.index) in view.local_intersections(seg.id)


def test_samples_are_bounded_and_summarised() -> None:
    s = Samples()
    for k in range(MAX_SAMPLES + 5):
        s.add(k)
    assert len(s) == MAX_SAMPLES
    assert quantiles_ms([]) == {"n": 0}
    q = quantiles_ms([1_000_000, 2_000_000, 3_000_000])
    assert q["n"] == 3 and q["p50"] == 2.0 and q["max"] == 3.0


def test_loop_counters_cpu_accounting_spans_first_to_last_step() -> None:
    loop = LoopCounters()
    assert loop.cpu_report(0)["cpu_start_s"] is None
    loop.step_ended()  # before any step: nothing counted
    assert loop.cpu_steps_s == 0.0
    loop.step_began()
    start = loop.cpu_start_s
    assert start is not None and start > 0.0
    busy_until = time.process_time() + 0.05
    while time.process_time() < busy_until:  # 50 ms of CPU on this thread
        pass
    loop.step_ended()
    loop.step_began()  # later steps do not move the start
    assert loop.cpu_start_s == start
    rep = loop.cpu_report(10)
    assert 0.05 <= rep["cpu_steps_s"] < 5.0
    assert rep["cpu_ms_per_step"] == round(loop.cpu_steps_s * 100.0, 4)
    assert 0.0 < rep["loop_thread_cpu_ms_per_step"] <= rep["cpu_ms_per_step"] + 1e-3


@settings(max_examples=200, deadline=None)
@given(st.lists(st.integers(min_value=0, max_value=10**12), min_size=1, max_size=300),
       st.sampled_from([0.0, 1.0, 50.0, 90.0, 99.0, 99.9, 100.0]))
def test_percentile_is_numpys_to_the_bit(samples_ns: list[int], q: float) -> None:
    """The pure-Python percentile of the agent's report is numpy's default (linear) one."""
    ordered = sorted(x / 1e6 for x in samples_ns)
    want = float(np.percentile(np.asarray(samples_ns, dtype=np.float64) / 1e6, q))
    assert percentile(ordered, q) == want


def test_percentile_refuses_no_samples_and_bad_q() -> None:
    with pytest.raises(ValueError, match="no samples"):
        percentile([], 50.0)
    with pytest.raises(ValueError, match=r"q=101"):
        percentile([1.0], 101.0)
