"""The conflict points of a box (crossings of straight flows, merges of turns into a lane) and
the occupancy interval of a vehicle at one of them (pure numpy)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from agent.arrays import FloatArray, IntArray
from agent.design.network import MovementKind, Network


def merge_progress_m(net: Network, vehicle_width_m: float) -> FloatArray:
    """Per movement, the box progress [m] from which a vehicle occupies its new lane.

    Straight movements: 0. A right turn is a quarter circle of radius ``R`` ending on the new
    lane's centreline; its lateral distance to that centreline is ``R (1 - sin alpha)``, and two
    bodies of width ``W`` overlap laterally below ``W``, i.e. from ``alpha = asin(1 - W/R)``.
    """
    out = np.zeros(len(net.movements))
    for mv in net.movements:
        if mv.kind == MovementKind.RIGHT:
            r = mv.length_m / (math.pi / 2.0)
            alpha = math.asin(max(0.0, 1.0 - vehicle_width_m / r))
            out[mv.index] = r * alpha
    return out


@dataclass(frozen=True)
class ConflictZone:
    """One movement's stretch through one conflict point: its front is in the zone while its box
    progress (distance past the stop line) is in ``[enter_m, leave_m]``."""

    point: int
    enter_m: float
    leave_m: float
    #: True for a crossing point (kept apart by the design gap), False for a merge point (kept
    #: apart by the headway: the zone is the headway ``S`` long, and occupancies may touch).
    crossing: bool = True


def conflict_zones(
    net: Network, length_m: float, width_m: float, headway_m: float
) -> list[list[ConflictZone]]:
    """Per movement, its conflict zones.

    * Crossing point of the two straight movements of a box (point ``2 i``): ``C -/+ W/2`` around
      the collision point, plus the body length (as :mod:`simulator_bridge.evaluation.safety`).
    * Merge point of a right turn into the crossing road's exit (point ``2 i + 1``), where the
      turn's body reaches the new lane (:func:`merge_progress_m`); for the straight movement into
      that exit the same lane position, ``len_straight - len_turn`` further on (both paths end on
      the exit lane). Zones run from the merge point for the headway ``S``; admission checks the
      car-following invariant of the pair when the second one merges (:meth:`BoxGate.step`).
    """
    merge = merge_progress_m(net, width_m)
    out: list[list[ConflictZone]] = [[] for _ in net.movements]
    for inter in net.intersections:
        straight = [net.movements[m] for m in inter.movements
                    if net.movements[m].kind == MovementKind.STRAIGHT]
        rights = [net.movements[m] for m in inter.movements
                  if net.movements[m].kind == MovementKind.RIGHT]
        for mv in straight:
            c = mv.to_conflict_m
            out[mv.index].append(
                ConflictZone(2 * inter.index, c - width_m / 2.0, c + width_m / 2.0 + length_m)
            )
        for rt in rights:
            m0 = float(merge[rt.index])
            out[rt.index].append(ConflictZone(2 * inter.index + 1, m0, m0 + headway_m, False))
            for mv in straight:
                if mv.to_segment == rt.to_segment:
                    # The same lane position: after the merge both run on the exit lane, the
                    # turn ``len_straight - len_turn`` ahead of where its progress says.
                    start = m0 + (mv.length_m - rt.length_m)
                    out[mv.index].append(
                        ConflictZone(2 * inter.index + 1, start, start + headway_m, False)
                    )
    return out


def movement_between(net: Network, seg: IntArray, nxt: IntArray) -> IntArray:
    """Movement index from segment ``seg`` into ``nxt`` (-1 if none or ``nxt < 0``)."""
    seg = np.asarray(seg, dtype=np.int64)
    nxt = np.asarray(nxt, dtype=np.int64)
    out = np.full(seg.size, -1, dtype=np.int64)
    ok = nxt >= 0
    st = ok & (net.next_straight[seg] == nxt)
    out[st] = net.move_straight[seg[st]]
    rt = ok & ~st & (net.next_right[seg] == nxt)
    out[rt] = net.move_right[seg[rt]]
    return out


def occupancy_interval(
    plan_m: FloatArray, now_m: float, enter_m: float, leave_m: float, dt_s: float
) -> tuple[float, float]:
    """Times [s from now] at which a front following ``plan_m`` (positions at ``t + k dt``,
    ``k = 1..H``, in box progress) enters and leaves ``[enter_m, leave_m]``; beyond the plan it
    continues at the plan's last speed (``inf`` if it has stopped)."""
    if now_m >= leave_m:
        return (-math.inf, -math.inf)
    h = plan_m.size

    def first_reach(x: float) -> float:
        if now_m >= x:
            return 0.0
        k = int(np.searchsorted(np.maximum.accumulate(plan_m), x))
        if k < h:
            return (k + 1) * dt_s
        v_end = (plan_m[-1] - plan_m[-2]) / dt_s if h >= 2 else 0.0
        if v_end <= 1e-3:
            return math.inf
        return h * dt_s + (x - plan_m[-1]) / v_end

    return (first_reach(enter_m), first_reach(leave_m))
