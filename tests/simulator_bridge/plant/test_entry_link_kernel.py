"""The entry link's compiled step and scan (:func:`simulator_bridge.plant.kernels.link_step`,
:func:`~simulator_bridge.plant.kernels.link_scan`) against their numpy form, kept here as the
oracle: on random link states (links empty, single, long, tight queues, heads with and without
a network leader, gated and not) every output is bit-identical: positions, speeds,
accelerations, braking and fuel sums, then the smallest gap and the slow-vehicle counts."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from agent.scenario.model import PAPER
from simulator_bridge.plant import compiled
from simulator_bridge.plant.entry_link import (
    EMERGENCY_BRAKING_MPS2,
    QUEUE_SPEED_MPS,
    STOP_MARGIN_M,
    link_step_params,
)
from simulator_bridge.plant.fuel import (
    SMALL_CAR_1L2_GASOLINE_LINE,
    SMALL_HATCHBACK_1L2,
    VehicleBodyParams,
    step_fuel_and_losses,
)
from simulator_bridge.plant.gipps import GippsParams, gipps_speed, human_gipps, stop_line_leader

K = compiled.kernels("plant.kernels")
GIPPS = human_gipps(PAPER).with_desired_speed(13.9)
BODY = SMALL_HATCHBACK_1L2
FUEL = SMALL_CAR_1L2_GASOLINE_LINE
DT = PAPER.sim.dt_s


def numpy_link_step(  # noqa: PLR0913 - the old EntryLinks._advance, its check and queue count
    ids: np.ndarray, sizes: list[int], entries: np.ndarray, rear: np.ndarray, x: np.ndarray,
    seg_len: np.ndarray, gated: bool, dt: float, g: GippsParams, body: VehicleBodyParams,
    y_all: np.ndarray, v_all: np.ndarray, a_all: np.ndarray, fuel_all: np.ndarray,
    brake_all: np.ndarray,
) -> tuple[float, list[int], float]:
    """One step in numpy, in place; returns the smallest gap after the step, the slow counts
    per entry and the smallest position of a slow vehicle (the old check and queue count)."""
    size = np.asarray(sizes, dtype=np.int64)
    ends = np.cumsum(size)
    on = size > 0
    heads = (ends - size)[on]
    head_seg = entries[on]
    n = ids.size
    y, v = y_all[ids], v_all[ids]
    last = rear[head_seg]
    net_lead = last >= 0
    head_y = np.where(net_lead, x[last, 0] + seg_len[head_seg], math.inf)
    head_v = np.where(net_lead, x[last, 1], 0.0)
    lead_y = np.empty(n)
    lead_v = np.empty(n)
    lead_y[1:] = y[:-1]
    lead_v[1:] = v[:-1]
    lead_y[heads] = head_y
    lead_v[heads] = head_v
    gap = lead_y - y - g.vehicle_length_m
    if gated:
        vh = v[heads]
        dist = np.maximum(-y[heads], 0.0)
        line_gap, line_v = stop_line_leader(dist, g)
        both = gipps_speed(
            np.concatenate((v, vh)), np.concatenate((gap, line_gap)),
            np.concatenate((lead_v, line_v)), g,
        )
        target = both[:n]
        target[heads] = np.minimum(target[heads], both[n:])
    else:
        target = gipps_speed(v, gap, lead_v, g)
    acc = np.clip((target - v) / g.reaction_time_s, g.max_braking_mps2, g.max_accel_mps2)
    if gated:
        a_hold = 2.0 * (dist - STOP_MARGIN_M - vh * dt) / (dt * dt)
        acc[heads] = np.minimum(
            acc[heads], np.maximum(a_hold, np.maximum(-vh / dt, EMERGENCY_BRAKING_MPS2))
        )
    sf = step_fuel_and_losses(v, acc, dt, body, FUEL)
    fuel_all[ids] += sf.fuel_g
    brake_all[ids] += sf.brake_j
    y_new = y + v * dt + 0.5 * acc * dt * dt
    v_new = v + acc * dt
    stopped = v_new < 0.0
    if stopped.any():
        y_new[stopped] = y[stopped] - v[stopped] ** 2 / (2.0 * acc[stopped])
        v_new[stopped] = 0.0
        acc[stopped] = 0.0
    y_all[ids], v_all[ids], a_all[ids] = y_new, v_new, acc
    # the check's gaps and the queue count
    lead_y[1:] = y_new[:-1]
    lead_y[heads] = head_y
    low = float((lead_y - y_new).min())
    slow = v_new < QUEUE_SPEED_MPS
    slow_before = np.concatenate(([0], np.cumsum(slow)))
    slow_n = (slow_before[ends] - slow_before[ends - size]).tolist()
    slow_y = float(y_new[slow].min()) if slow.any() else math.inf
    return low, slow_n, slow_y


def random_links(seed: int, n_veh: int) -> dict[str, Any]:
    """Vehicles on up to four links (random sizes, some empty; front first, a quarter bunched
    at the jam spacing, some standing, some overlapping), network leaders on some entries."""
    rng = np.random.default_rng(seed)
    n_links = int(rng.integers(1, 5))
    cuts = np.sort(rng.integers(0, n_veh + 1, n_links - 1))
    sizes = np.diff(np.concatenate(([0], cuts, [n_veh]))).tolist()
    ids = rng.permutation(n_veh + 10)[:n_veh].astype(np.int64)
    n_all = n_veh + 10
    y_all = np.full(n_all, math.nan)
    v_all = np.zeros(n_all)
    start = 0
    for size in sizes:
        rows = ids[start:start + size]
        front = -rng.random() * 60.0 + rng.choice([0.0, 5.0])
        spacing = np.where(rng.random(size) < 0.25, 6.5, rng.random(size) * 60.0 + 0.5)
        spacing[rng.random(size) < 0.05] = rng.random() * 4.0  # a collision now and then
        y_all[rows] = front - np.concatenate(([0.0], np.cumsum(spacing[1:])))
        v_all[rows] = np.where(rng.random(size) < 0.3, 0.0, rng.random(size) * 16.0)
        start += size
    n_seg = 8
    entries = rng.choice(n_seg, size=n_links, replace=False).astype(np.int64)
    rear = np.where(rng.random(n_seg) < 0.6, rng.integers(0, 5, n_seg), -1).astype(np.int64)
    x = np.column_stack([-rng.random(5) * 100.0, rng.random(5) * 14.0, np.zeros(5)])
    seg_len = 100.0 + rng.random(n_seg) * 200.0
    return {"ids": ids, "sizes": sizes, "entries": entries, "rear": rear, "x": x,
            "seg_len": seg_len, "y": y_all, "v": v_all,
            "a": rng.normal(0.0, 1.0, n_all), "fuel": rng.random(n_all),
            "brake": rng.random(n_all) * 1e4}


@settings(max_examples=200, deadline=None)
@given(st.integers(0, 2**32 - 1), st.integers(1, 60), st.booleans())
def test_link_step_equals_the_numpy_step(seed: int, n_veh: int, gated: bool) -> None:
    s = random_links(seed, n_veh)
    ids, sizes, entries = s["ids"], s["sizes"], s["entries"]
    assert isinstance(ids, np.ndarray) and isinstance(sizes, list)
    assert isinstance(entries, np.ndarray)
    ref = {k: np.array(s[k]) for k in ("y", "v", "a", "fuel", "brake")}
    got = {k: np.array(s[k]) for k in ("y", "v", "a", "fuel", "brake")}
    ref_low, ref_slow_n, ref_slow_y = numpy_link_step(
        ids, sizes, entries, s["rear"], s["x"], s["seg_len"], gated, DT, GIPPS, BODY,
        ref["y"], ref["v"], ref["a"], ref["fuel"], ref["brake"],
    )
    gp, body = link_step_params(GIPPS, BODY)
    ends = np.cumsum(np.asarray(sizes, dtype=np.int64))
    p_engine = np.empty(ids.size)
    K.link_step(
        ids, ends, entries, s["rear"], s["x"], s["seg_len"], gated, DT, gp, body, got["y"],
        got["v"], got["a"], got["brake"], p_engine,
    )
    got["fuel"][ids] += FUEL.fuel_rate_gps(p_engine) * DT
    for k in ref:
        np.testing.assert_array_equal(got[k], ref[k], err_msg=k, strict=True)
    slow_n = np.empty(entries.size, dtype=np.int64)
    low, slow_y = K.link_scan(ids, ends, entries, s["rear"], s["x"], s["seg_len"], got["y"],
                              got["v"], QUEUE_SPEED_MPS, slow_n)
    assert low == ref_low
    assert slow_n.tolist() == ref_slow_n
    assert slow_y == ref_slow_y


def test_a_standing_head_held_at_the_line_stays_and_a_free_one_accelerates() -> None:
    """Closed form: a head at rest exactly at its hold point stays there (acceleration 0);
    an ungated head at rest with no leader starts at Gipps' free-flow acceleration, capped at
    ``a_n`` (``2.5 a tau sqrt(0.025) / tau`` = 0.395 a_n < a_n)."""
    for gated, y0 in ((True, -STOP_MARGIN_M), (False, -50.0)):
        y, v, a = np.array([y0]), np.zeros(1), np.zeros(1)
        gp = np.array([13.9, GIPPS.max_accel_mps2, GIPPS.max_braking_mps2,
                       GIPPS.leader_braking_estimate_mps2, GIPPS.reaction_time_s,
                       GIPPS.min_gap_m, GIPPS.vehicle_length_m, STOP_MARGIN_M,
                       EMERGENCY_BRAKING_MPS2])
        K.link_step(np.zeros(1, dtype=np.int64), np.ones(1, dtype=np.int64),
                    np.zeros(1, dtype=np.int64), np.full(1, -1, dtype=np.int64),
                    np.zeros((1, 3)), np.ones(1), gated, DT, gp, np.ones(4), y, v, a,
                    np.zeros(1), np.empty(1))
        if gated:
            assert a[0] == 0.0 and y[0] == y0 and v[0] == 0.0
        else:
            expect = 2.5 * GIPPS.max_accel_mps2 * math.sqrt(0.025)
            assert math.isclose(a[0], expect, rel_tol=1e-12)
            assert math.isclose(v[0], expect * DT, rel_tol=1e-12)
