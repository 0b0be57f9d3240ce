"""Slots for k conflicting flows (agent.design.conflict_slots) against hand-computed separations."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from agent.coordination.phase import wrap_pi
from agent.design.conflict_slots import (
    ConflictPair,
    max_slot_separation,
    slot_capacity_veh_h,
    slot_gap_s,
)
from agent.design.milp import phase_constraints
from agent.design.network import build_grid
from agent.design.network_design import design
from agent.scenario.model import PAPER

LAM = np.full(4, 20.0)
N, E, S, W = range(4)  # the four approaches of one two-way box (segments 0..3)


def pairs(conflicts: list[tuple[int, int]]) -> list[ConflictPair]:
    """Every conflict point 5 m past each stop line (a compact box: all at its centre)."""
    return [ConflictPair("B", a, 5.0, b, 5.0) for a, b in conflicts]


def test_two_way_box_without_left_turns_is_two_slots() -> None:
    """Straight only: N and S never meet, nor E and W; the conflict graph is bipartite
    ({N, S} against {E, W}), so two slots pi apart serve it (the paper's k = 2)."""
    got = max_slot_separation(4, pairs([(N, E), (N, W), (S, E), (S, W)]), [], LAM)
    assert got.separation_rad == pytest.approx(math.pi, abs=1e-6)
    same = float(wrap_pi(got.offsets_rad[S] - got.offsets_rad[N]))
    assert same == pytest.approx(0.0, abs=1e-6)  # N and S share a slot


def test_two_way_box_with_left_turns_is_four_slots() -> None:
    """With left turns every approach meets every other (N's left crosses S's straight, and so
    on): the four approaches are mutually conflicting, slots 2 pi / 4 = pi / 2."""
    got = max_slot_separation(4, pairs(list(itertools.combinations(range(4), 2))), [], LAM)
    assert got.separation_rad == pytest.approx(math.pi / 2, abs=1e-6)
    assert np.all(got.pair_separation_rad >= math.pi / 2 - 1e-6)


def test_three_mutually_conflicting_flows() -> None:
    got = max_slot_separation(3, pairs([(0, 1), (0, 2), (1, 2)]), [], LAM[:3])
    assert got.separation_rad == pytest.approx(2 * math.pi / 3, abs=1e-6)


def test_paper_grid_slots_are_the_paper_offsets() -> None:
    """k = 2 on the paper grid with continuity exact: delta = pi and the offsets 0 / pi."""
    net = build_grid(PAPER.grid)
    cons = phase_constraints(net)
    cont = [c for c in cons if c.kind == "continuity"]
    serv = [
        ConflictPair(c.intersection, c.seg_a, c.dist_a_m, c.seg_b, -c.dist_b_m)
        for c in cons
        if c.kind == "servicing"
    ]
    got = max_slot_separation(len(net.segments), serv, cont, np.full(len(net.segments), 20.0))
    assert got.separation_rad == pytest.approx(math.pi, abs=1e-6)
    ref = design(PAPER).offsets_rad
    np.testing.assert_allclose(wrap_pi(got.offsets_rad - ref), 0.0, atol=1e-6)


def test_gap_and_capacity_cost_of_more_slots() -> None:
    """Section III with slots delta apart: the paper's lambda = 20 m, v_d = 10 m/s, S = 6 m
    gives 0.4 s with two slots but a negative gap with four; for G = 1 s, lambda = 2 pi (S +
    G v) / delta = 32 m (two slots) or 64 m (four), capacity 1125 or 562.5 veh/h."""
    assert slot_gap_s(math.pi, 20.0, 6.0, 10.0) == pytest.approx(0.4)
    assert slot_gap_s(math.pi / 2, 20.0, 6.0, 10.0) == pytest.approx(-0.1)
    assert slot_capacity_veh_h(math.pi, 6.0, 10.0, 1.0) == pytest.approx(1125.0)
    assert slot_capacity_veh_h(math.pi / 2, 6.0, 10.0, 1.0) == pytest.approx(562.5)


def test_pair_gap_of_the_rand_seed77_pair_is_0_31_s() -> None:
    """Issue 22, session 10: two phased flows held 2 pi / 3 apart on 32 m waves at 10 m/s
    (omega = 2 pi 10 / 32 rad/s), a car of L = 4 m, W = 1.8 m in a zone from 1.8 m before
    the point until its front is 5.8 m past it: (32 / 3 - 7.6) / 10 = 0.3067 s, where
    ``slot_gap_s`` with S = 6 m said (32 / 3 - 6) / 10 = 0.467 s."""
    from agent.design.conflict_slots import crossing_gap_s, pair_gap_s

    omega = 2.0 * math.pi * 10.0 / 32.0
    sep = 2.0 * math.pi / 3.0
    assert crossing_gap_s(sep, omega, 10.0, 10.0, 1.8, 5.8) == pytest.approx(
        (32.0 / 3.0 - 7.6) / 10.0, abs=1e-12)
    assert pair_gap_s(sep, omega, 10.0, 10.0, 1.8, 5.8) == pytest.approx(0.30667, abs=1e-5)
    # the other way round the turn (b 4 pi / 3 ahead): the same pair
    assert pair_gap_s(-sep, omega, 10.0, 10.0, 1.8, 5.8) == pytest.approx(0.30667, abs=1e-5)
    assert slot_gap_s(sep, 32.0, 6.0, 10.0) == pytest.approx(0.46667, abs=1e-5)
    # equal speeds: slot_gap_s with S = 2 W + L
    assert pair_gap_s(math.pi, omega, 10.0, 10.0, 1.8, 5.8) == pytest.approx(
        slot_gap_s(math.pi, 32.0, 7.6, 10.0), abs=1e-12)


def test_pair_gap_with_unequal_speeds_takes_the_worse_order() -> None:
    """a at 8 m/s, b at 12 m/s, b's slot 2.0 rad after a's at omega = 2 rad/s (1.0 s), a's
    4.283 rad after b's (2.142 s); zone 1 m before to 5 m past the point: a then b 1.0 - 5/8
    - 1/12 = 0.2917 s, b then a 2.1416 - 5/12 - 1/8 = 1.6 s."""
    from agent.design.conflict_slots import pair_gap_s

    got = pair_gap_s(2.0, 2.0, 8.0, 12.0, 1.0, 5.0)
    assert got == pytest.approx(1.0 - 5.0 / 8.0 - 1.0 / 12.0, abs=1e-12)
    got_b = pair_gap_s(2.0 + 2.0 * math.pi, 2.0, 8.0, 12.0, 1.0, 5.0)  # any turn
    assert got_b == pytest.approx(got, abs=1e-12)
    lag = 2.0 * math.pi - 2.0
    assert pair_gap_s(-lag, 2.0, 8.0, 12.0, 1.0, 5.0) == pytest.approx(got, abs=1e-12)
    assert pair_gap_s(-2.0, 2.0, 8.0, 12.0, 1.0, 5.0) == pytest.approx(
        1.0 - 5.0 / 12.0 - 1.0 / 8.0, abs=1e-12)
