"""Continuous conflict-zone occupancy (simulator_bridge/evaluation/zone_crossings.py) against
closed forms.

Two vehicles cross one intersection on crossing straight movements with known motions (constant
speed, constant acceleration); the observation stream is what the plant would give at every
0.1 s sample. The true zone entry and exit times solve the motion in closed form, and the
interpolated PET must match them where the sampled one is off by up to a step."""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
import pytest

from agent.design.network import MovementKind
from agent.design.network_design import design
from agent.scenario.model import PAPER
from simulator_bridge.evaluation.safety import SafetyMonitor
from simulator_bridge.evaluation.zone_crossings import hermite_crossing_time, overlapping_pairs
from simulator_bridge.plant.grid import Observation

DSG = design(PAPER)
NET = DSG.network
LENGTH_M, WIDTH_M = PAPER.vehicle.length_m, PAPER.vehicle.width_m
DT = 0.1
ATOL_S = 1e-9


def _crossing_pair() -> tuple[int, int]:
    """Two straight movements of crossing axes at intersection 0."""
    st = [k for k, m in enumerate(NET.movements)
          if m.kind == MovementKind.STRAIGHT and m.intersection == 0]
    by_axis = {int(NET.segments[NET.movements[k].from_segment].axis): k for k in st}
    return by_axis[0], by_axis[1]


MOVES = _crossing_pair()

Motion = Callable[[float], tuple[float, float, float]]  # t -> (progress p [m], v, a)


def _constant_speed(p0: float, v: float) -> Motion:
    return lambda t: (p0 + v * t, v, 0.0)


def _constant_accel(p0: float, v0: float, a: float) -> Motion:
    return lambda t: (p0 + v0 * t + 0.5 * a * t * t, v0 + a * t, a)


def _observation(t: float, motions: list[tuple[int, Motion]]) -> Observation:
    """Where each vehicle (id k, on movement ``move``) is at ``t``: on the approach before the
    stop line (p < 0), else in the box frame of its next segment."""
    seg, move, s = [], [], []
    v, a = [], []
    for mv, motion in motions:
        p, vel, acc = motion(t)
        m = NET.movements[mv]
        if p < 0.0:
            seg.append(m.from_segment)
            move.append(-1)
            s.append(p)
        else:
            seg.append(m.to_segment)
            move.append(mv)
            s.append(p - NET.length_m[m.to_segment] - m.length_m)
        v.append(vel)
        a.append(acc)
    n = len(motions)
    return Observation(
        t_s=t, ids=np.arange(n, dtype=np.int64), seg=np.array(seg, dtype=np.int64),
        move=np.array(move, dtype=np.int64), s_m=np.array(s), v_mps=np.array(v),
        a_mps2=np.array(a), entered=np.zeros(n, dtype=bool), leader=np.full(n, -1),
        leader_s_m=np.full(n, np.inf), leader_same_segment=np.zeros(n, dtype=bool),
        next_seg=np.full(n, -1, dtype=np.int64),
    )


def _run(motions: list[tuple[int, Motion]], t_end: float, compiled: bool) -> dict[str, object]:
    mon = SafetyMonitor(NET, LENGTH_M, WIDTH_M, PAPER.design.safety_distance_m)
    mon.compiled = compiled and mon.compiled
    for k in range(int(round(t_end / DT)) + 1):
        mon.check(_observation(k * DT, motions))
    return mon.finish(t_end).as_dict() | {"intervals": mon.crossings.intervals}


def _zone(mv: int) -> tuple[float, float]:
    c = NET.movements[mv].to_conflict_m
    return c - WIDTH_M / 2, c + WIDTH_M / 2 + LENGTH_M


def _time_at(p0: float, v0: float, a: float, p: float) -> float:
    """Closed-form time at which p0 + v0 t + a t^2 / 2 reaches p."""
    if a == 0.0:
        return (p - p0) / v0
    return (-v0 + math.sqrt(v0 * v0 + 2.0 * a * (p - p0))) / a


@pytest.mark.parametrize("compiled", [True, False], ids=["compiled", "numpy"])
def test_pet_between_samples_matches_closed_form(compiled: bool) -> None:
    """A leaves the zone at 2.99 s (constant 10 m/s); B, accelerating from 6 m/s at 1.5 m/s^2,
    enters it between two samples; the interpolated PET is the closed-form one."""
    m_a, m_b = MOVES
    lo_a, hi_a = _zone(m_a)
    lo_b, _hi_b = _zone(m_b)
    t_out_a = _time_at(-20.0, 10.0, 0.0, hi_a)
    # B starts at p = -p_b0 at t = 0 and enters its zone 0.937 s after A has left
    target_pet = 0.937
    t_in_b = t_out_a + target_pet
    a_b, v_b = 1.5, 6.0
    p_b0 = lo_b - (v_b * t_in_b + 0.5 * a_b * t_in_b**2)
    rep = _run([(m_a, _constant_speed(-20.0, 10.0)), (m_b, _constant_accel(p_b0, v_b, a_b))],
               8.0, compiled)
    true_pet = _time_at(p_b0, v_b, a_b, lo_b) - t_out_a
    assert true_pet == pytest.approx(target_pet, abs=1e-12)
    assert rep["pet_method"] == "interpolated"
    assert rep["pet_s_min"] == pytest.approx(round(true_pet, 4), abs=1e-4)
    ivs = {v: (t_in, t_out) for _i, _ax, t_in, t_out, v in rep["intervals"]}  # type: ignore[attr-defined]
    assert ivs[0][0] == pytest.approx(_time_at(-20.0, 10.0, 0.0, lo_a), abs=ATOL_S)
    assert ivs[0][1] == pytest.approx(t_out_a, abs=ATOL_S)
    assert ivs[1][0] == pytest.approx(_time_at(p_b0, v_b, a_b, lo_b), abs=ATOL_S)
    # the sampled PET is off by most of a step (first sample inside minus first sample outside)
    assert abs(rep["pet_s_min_sampled"] - true_pet) > 0.03  # type: ignore[operator]
    assert rep["pet_share_lt_1s"] == 1.0 and rep["conflicts"] == 0


def test_overlap_between_samples_is_a_conflict() -> None:
    """The two bodies share the zone for 0.05 s between two samples: never both inside at a
    sample (the sampled monitor sees no conflict), one conflict on continuous occupancy."""
    m_a, m_b = MOVES
    lo_a, hi_a = _zone(m_a)
    lo_b, _ = _zone(m_b)
    t_out_a = (hi_a + 20.0) / 10.0  # 2.99 s
    t_in_b = t_out_a - 0.05  # 2.94 s: B's first sample inside is 3.0 s, after A's last (2.9 s)
    p_b0 = lo_b - 10.0 * t_in_b
    rep = _run([(m_a, _constant_speed(-20.0, 10.0)), (m_b, _constant_speed(p_b0, 10.0))],
               8.0, True)
    assert rep["conflicts_sampled"] == 0
    assert rep["conflicts"] == 1
    assert rep["pet_s_min"] == pytest.approx(-0.05, abs=1e-4)
    assert lo_a < hi_a


def test_hermite_crossing_is_exact_for_constant_jerk() -> None:
    """Constant jerk over a step is a cubic in time: the Hermite interpolant is exact."""
    rng = np.random.default_rng(3)
    n = 200
    p0 = rng.uniform(-5, 0, n)
    v0 = rng.uniform(2, 14, n)
    a0 = rng.uniform(-2, 2, n)
    j = rng.uniform(-5, 5, n)
    h = 0.1

    def p(t: np.ndarray) -> np.ndarray:
        return p0 + v0 * t + a0 * t**2 / 2 + j * t**3 / 6

    t_true = rng.uniform(0.001, 0.099, n)
    thr = p(t_true)
    p1 = p(np.full(n, h))
    v1 = v0 + a0 * h + j * h**2 / 2
    ok = (v1 > 0) & (thr > p0) & (thr <= p1)
    t = hermite_crossing_time(np.zeros(n), p0, v0, np.full(n, h), p1, v1, thr)
    np.testing.assert_allclose(t[ok], t_true[ok], atol=1e-12)
    assert ok.sum() > 150


def test_overlapping_pairs_only_crossing_axes() -> None:
    ivs = [(0, 0, 1.0, 2.0), (0, 1, 1.5, 2.5), (0, 0, 1.8, 2.2), (1, 1, 1.0, 3.0)]
    pairs = overlapping_pairs(ivs)
    assert sorted((a, b) for a, b, _i, _t in pairs) == [(0, 1), (1, 2)]
    assert overlapping_pairs([(0, 0, 1.0, 2.0), (0, 1, 2.0, 3.0)]) == []  # touching: no overlap
