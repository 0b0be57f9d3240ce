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
