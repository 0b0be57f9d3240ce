"""A vehicle held at its stop line for STARVE_S is starved (simulator_bridge/sumo/
net_kuramoto.py): its movement is listed for the phased foes to yield to, and forgotten once
it is released or no longer a candidate."""

from __future__ import annotations

import math
from types import SimpleNamespace

from infrastructure.roads.yield_rule import Candidate
from simulator_bridge.sumo.net_kuramoto import STARVE_S, NetKuramotoControl


def _cand(vid: int, move: int) -> Candidate:
    return Candidate(vid, move, -0.5, 0.0, 0.0, math.inf, 0.0)


def test_a_candidate_held_starve_s_is_starved_until_released() -> None:
    ctl = SimpleNamespace(_cand_since={}, _starved=set())
    starve = NetKuramotoControl._starve
    starve(ctl, 0.0, [_cand(1, 4), _cand(2, 5)], set())  # type: ignore[arg-type]
    assert ctl._starved == set()
    starve(ctl, STARVE_S - 0.1, [_cand(1, 4), _cand(2, 5)], set())  # type: ignore[arg-type]
    assert ctl._starved == set()
    # 2 is released at STARVE_S: only 1's movement is starved
    starve(ctl, STARVE_S, [_cand(1, 4), _cand(2, 5)], {2})  # type: ignore[arg-type]
    assert ctl._starved == {4}
    # 1 gone (released earlier, or no longer held): nothing starved; a new candidate of
    # the same movement starts its own wait
    starve(ctl, STARVE_S + 1.0, [_cand(3, 4)], set())  # type: ignore[arg-type]
    assert ctl._starved == set() and ctl._cand_since == {(3, 4): STARVE_S + 1.0}
