"""The grant search of the half-wave slot scheduler (agent/safety/wave_slot_book.py): link
waits and the least-cost sequence against hand-computed schedules on the paper-safe grid.

Half-wave clock of paper-safe (as tests/agent/safety/test_wave_slot_reservation.py): every
offset doubles to 0, so slot k of a segment crosses its box at instant k; road H0 is segments
0 -> 1 -> 2 -> 3 (boxes 0, 1, 2, then the exit), a straight hop is 6 crests and the 200 m
entry 12, so a head on a crest at the entry start at t = 0 is offered the sequence
[12, 18, 24, 30]."""

from __future__ import annotations

import functools
import random

import numpy as np
import pytest

from agent.coordination.phase import TWO_PI
from agent.design.network_design import Design, design
from agent.safety.wave_clock import half_wave_design
from agent.safety.wave_slot_reservation import WaveSlotReservation
from agent.scenario.model import PAPER_SAFE
from tests.helpers import granted_crests_by_segment

H0 = np.array([0, 1, 2, 3])
H0_MOVES = np.array([-1, 0, 3, 6])


@functools.cache
def _half() -> Design:
    return half_wave_design(design(PAPER_SAFE))


def _gate(link_waves: int, cost: float | None, defer: int = 5) -> WaveSlotReservation:
    """The scheduler under the crest rule (a crest at the entry start at t = 0: slot 12)."""
    h = _half()
    g = WaveSlotReservation(h.network, h.offsets_rad, h.wavelengths_m, h.omega_rad_s, 0.1,
                            max_defer_waves=defer, max_link_waves=link_waves,
                            link_wave_cost=cost, admit_rule="crest", admit_reach_mps=0.0)
    g.observe(0.0, 0.0)
    return g


def _block(g: WaveSlotReservation, *keys: tuple[int, int]) -> None:
    """Box instants held by a vehicle that is not in the test (id -1)."""
    for key in keys:
        g._box[key] = (-1, 0)


def _slots(g: WaveSlotReservation, vid: int) -> list[int]:
    return [k for _seg, k in g.grants[vid]]


@pytest.mark.parametrize(
    ("link_waves", "cost", "want"),
    [
        # box 1 busy at 18: no link wait, so the whole sequence shifts a crest
        (0, None, [13, 19, 25, 31]),
        (0, 0.1, [13, 19, 25, 31]),  # a cost without link waves changes nothing
        # lexicographic: entry 12 kept, a crest waited on link 1 (18 -> 19), then +6
        (1, None, [12, 19, 25, 31]),
        # least cost: 12 with one link wait costs 0.5 < 1 (a crest of shift): kept
        (1, 0.5, [12, 19, 25, 31]),
        # least cost: the same link wait at 1.5 costs more than shifting to 13 (cost 1)
        (1, 1.5, [13, 19, 25, 31]),
    ],
)
def test_one_busy_instant_downstream(link_waves: int, cost: float | None,
                                     want: list[int]) -> None:
    g = _gate(link_waves, cost)
    _block(g, (1, 18))
    assert g.admit(0, H0, H0_MOVES, 0.0)
    assert _slots(g, 0) == want
    assert g.report()["link_waits"] == int(want[0] == 12)


@pytest.mark.parametrize(
    ("cost", "want"),
    [
        # entry 12: waits at box 1 (18 -> 19) and box 2 (25 -> 26): 2 link waits
        (None, [12, 19, 26, 32]),
        # 12: 2 x 0.75 = 1.5; 13: 1 + 0.75 (box 2 busy at 25 -> 26) = 1.75; 14: shift 2 >= 1.5
        (0.75, [12, 19, 26, 32]),
        # 12: 3; 13: 1 + 1.5 = 2.5; 14 (20, 26, 32 all free): 2; 15: shift 3 >= 2, stop
        (1.5, [14, 20, 26, 32]),
    ],
)
def test_two_busy_instants_hand_computed(cost: float | None, want: list[int]) -> None:
    g = _gate(1, cost)
    _block(g, (1, 18), (2, 25))
    assert g.admit(0, H0, H0_MOVES, 0.0)
    assert _slots(g, 0) == want
    # the grant holds exactly its own box instants (the exit segment has no box)
    assert {(b, k) for b, k in g.box_taken if g._box[(b, k)][0] == 0} == {
        (0, want[0]), (1, want[1]), (2, want[2])}


def test_least_cost_refuses_when_no_entry_shift_is_feasible() -> None:
    g = _gate(1, 1.5, defer=1)
    _block(g, (0, 12), (0, 13))
    assert not g.admit(0, H0, H0_MOVES, 0.0)
    assert 0 not in g.grants and not any(h[0] == 0 for h in g._box.values())


def test_link_wave_cost_is_validated() -> None:
    for bad in (-0.1, float("nan"), float("inf")):
        with pytest.raises(ValueError, match="link_wave_cost"):
            _gate(1, bad)


def test_random_streams_under_least_cost_never_share_an_instant() -> None:
    """Property over seeded random streams with link waits priced: every box instant is held
    by one grant, each grant's box instants are in the book under its own name (unless
    pruned as past), lane slots of
    a segment are at least one crest apart, and no hop waits more than ``max_link_waves``."""
    from simulator_bridge.plant.demand import generate_demand

    h = _half()
    dem = generate_demand(h.network, PAPER_SAFE.demand)
    period = TWO_PI / h.omega_rad_s
    for seed, lw, cost in ((1, 1, 1.5), (2, 2, 0.5), (3, 2, 2.0)):
        rng = random.Random(seed)
        g = _gate(lw, cost, defer=4)
        for step in range(300):
            t = step * period
            g.observe(t, 0.0)
            for v in rng.sample(range(dem.n), 4):
                if v not in g.grants:
                    g.admit(v, dem.routes[v], dem.route_moves[v], t)
        instants = []
        for vid, sl in g.grants.items():
            for hop, (s, k) in enumerate(sl):
                b = int(g._downstream[s])
                if b >= 0:
                    instants.append((b, k))
                    # under its own name (or pruned, far in the past)
                    assert g._box.get((b, k), (vid, hop)) == (vid, hop)
            incs = g._incs[vid]
            ks = [k for _s, k in sl]
            assert all(0 <= b - a - i <= lw
                       for a, b, i in zip(ks, ks[1:], incs[1:], strict=False))
        assert len(instants) == len(set(instants)) > 100
        for ks in granted_crests_by_segment(g.grants).values():
            assert all(b - a >= 1 for a, b in zip(ks, ks[1:], strict=False))
