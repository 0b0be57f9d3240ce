"""Hand-built inputs shared by the tests (``from tests.hand_built import ...``): a one-box road
graph with two crossing movements (:func:`crossing_box_graph`), the yield rule's limits of the
tests that step it (:func:`yield_params`) and the few fields of a plant observation that the
roadside checks read (:class:`ObservationStub`)."""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from agent.safety.safe_following import SupervisorParams
from infrastructure.roads.graph import RoadConflict, RoadGraph, RoadMovement, RoadSegment
from infrastructure.roads.yield_rule import YieldParams

YIELD_PARAMS = YieldParams(dt_s=0.1, gap_s=0.5, v_max_mps=15.0, a_max_mps2=2.0, v_cross_mps=10.0,
                           a_cross_mps2=2.0, jerk_mps3=3.0, length_m=4.5, width_m=1.8,
                           headway_m=6.0)
"""The yield rule's limits of the hand-built tests: a 4.5 m car, 0.5 s gap, crossing at
10 m/s with 2 m/s^2 and 3 m/s^3, 15 m/s at most."""


FOLLOW = SupervisorParams(headway_m=6.0)
"""The car-following rule of the hand-built tests (its emergency limits, 6 m headway): what the
yield rule's room on the exit is checked against."""


def yield_params(**changes: float) -> YieldParams:
    """:data:`YIELD_PARAMS` with the fields named in ``changes`` replaced (e.g. ``gap_s=0.4``)."""
    return replace(YIELD_PARAMS, **changes)


def crossing_box_graph(free_right_turn: bool = False) -> RoadGraph:
    """One box ``J``: entries ``e0``, ``e1`` (100 m, 13.89 m/s) whose straight movements (box
    paths 10 m) cross at right angles 5 m past each stop line, onto their exits; with
    ``free_right_turn`` a third entry ``e2`` turns right (box path 6 m) without a foe.
    Segments: the entries first, then one exit per entry in the same order."""
    n_in = 3 if free_right_turn else 2
    segs = tuple(
        RoadSegment(i, f"e{i}", f"e{i}_0", 100.0, 13.89, "entry" if i < n_in else "exit", "a", "b")
        for i in range(2 * n_in)
    )
    moves = [RoadMovement(i, "J", i, i, n_in + i, "s", 0.0, 10.0, True) for i in (0, 1)]
    if free_right_turn:
        moves.append(RoadMovement(2, "J", 2, 2, 5, "r", -90.0, 6.0, True))
    conf = (RoadConflict("J", 0, 1, 5.0, 5.0, "crossing", 1),)
    return RoadGraph("hand", "single", segs, tuple(moves), conf, ("J",))


@dataclass
class ObservationStub:
    """The fields of a plant observation (:class:`simulator_bridge.plant.grid.Observation`)
    that the roadside monitor, the slot re-grant and the wave-slot desks read (the last through
    :func:`tests.helpers.FakeObs`); ``v_mps`` only where it is read; ``leader``/
    ``leader_same_segment`` default to nobody ahead, ``entered`` to every vehicle in."""

    t_s: float
    ids: np.ndarray
    seg: np.ndarray
    s_m: np.ndarray
    v_mps: np.ndarray | None = None
    leader: np.ndarray | None = None
    leader_same_segment: np.ndarray | None = None
    entered: np.ndarray | None = None

    def __post_init__(self) -> None:
        if self.leader is None:
            self.leader = np.full(self.ids.size, -1, dtype=np.int64)
        if self.leader_same_segment is None:
            self.leader_same_segment = self.leader >= 0
        if self.entered is None:
            self.entered = np.ones(self.ids.size, dtype=np.bool_)
