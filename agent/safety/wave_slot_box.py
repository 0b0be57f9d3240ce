"""The crossing of a granted half-wave slot at the design speed (pure numpy): no braking in the
box (issue 22, ``kuramoto-slots``).

A granted slot is an instant at a stop line, and the scheduler keeps crossing instants
``(lambda/2)/v_d`` apart, so that two vehicles of crossing roads on consecutive instants are
``g = (lambda/2 - S)/v_d`` apart *while both cross at* ``v_d``. The tracker brings a vehicle to
``(0, v_d, 0)`` at its instant, but the moment its front passes the stop line it is on its next
segment and plans for that segment's crest: a vehicle granted a later crest there (a *link
wait*, :data:`~agent.safety.wave_slot_reservation.MAX_LINK_WAVES`) starts braking for it at
once, inside the box. On calibration seed 1000003 of paper-safe with up to two link waves
every crossing pair with a PET under 1.035 s had a leaving vehicle that waited two crests on
its next link and crossed the conflict zone at 9.5-9.9 m/s instead of 10.35 (its exit up to
0.064 s late: least PET 0.987 s, docs/results/wave_slots.md, "Link waits at the design
speed").

:func:`hold_through_box` is the fix: from its stop line until its rear has left the box
(front ``box + tail_m`` past the line) a vehicle does not decelerate (its acceleration is kept
at or above 0 through the jerk, within the jerk bound). It then crosses at least at the speed
it reached its line with, and does its slowing on the link. The supervisor's car-following
rule still runs after it: safety overrides.

:class:`BoxHold` is the same rule for an agent process (``kv2x up``), which knows the movement
it is crossing on only from the segment its state says it came from (``from_segment_id``).
:func:`hold_tail_m` may lengthen the hold by the lane separation (until the follower has left
its box too; off by default, :data:`~agent.safety.wave_slot_reservation.HOLD_FOR_FOLLOWER`).
"""

from __future__ import annotations

import numpy as np

from agent.arrays import FloatArray, IntArray
from agent.design.network import Network

#: Distance [m] past the far edge of the box over which a crossing vehicle keeps its speed: at
#: least the vehicle length (4 m on every preset), so that its rear has left the box; the
#: design's safety distance ``S`` = 6 m of both presets.
BOX_HOLD_TAIL_M = 6.0


def in_box_mask(
    s_m: FloatArray, seg: IntArray, move: IntArray, segment_length_m: FloatArray,
    move_length_m: FloatArray, tail_m: float | FloatArray = BOX_HOLD_TAIL_M,
) -> np.ndarray:
    """Vehicles whose front is past the stop line behind them and less than the box length plus
    ``tail_m`` beyond it: the segment ``seg`` was entered by movement ``move`` (-1: an entry
    segment, never in a box), and its front's progress from the stop line, ``s + L_seg +
    L_move`` (``s_m`` signed, 0 at ``seg``'s own stop line), is under ``L_move + tail_m``.
    ``tail_m``: one distance, or one per segment (indexed by ``seg``, :func:`hold_tail_m`)."""
    tails = np.asarray(tail_m, dtype=np.float64)
    if tails.ndim > 1 or not (np.all(np.isfinite(tails)) and np.all(tails >= 0.0)):
        raise ValueError(f"tail_m must be finite and >= 0 (one or one per segment), "
                         f"got {tail_m!r}")
    if tails.ndim == 1 and tails.size != len(segment_length_m):
        raise ValueError(f"tail_m has {tails.size} entries for {len(segment_length_m)} segments")
    seg = np.asarray(seg, dtype=np.int64)
    move = np.asarray(move, dtype=np.int64)
    out = np.zeros(seg.shape, dtype=bool)
    ok = (move >= 0) & (move < len(move_length_m)) & (seg >= 0) & (seg < len(segment_length_m))
    if not ok.any():
        return out
    lm = np.asarray(move_length_m, dtype=np.float64)[move[ok]]
    prog = np.asarray(s_m, dtype=np.float64)[ok] + np.asarray(
        segment_length_m, dtype=np.float64)[seg[ok]] + lm
    tail = tails if tails.ndim == 0 else tails[seg[ok]]
    out[ok] = (prog >= 0.0) & (prog < lm + tail)
    return out


def hold_tail_m(
    half_wavelength_m: FloatArray, lane_sep: int, tail_m: float = BOX_HOLD_TAIL_M
) -> FloatArray:
    """The distance past the far edge of the box [m], per segment, over which a crossing
    vehicle keeps from decelerating: ``tail_m`` plus ``lane_sep`` half waves of the segment.

    Why the half waves: the lane rule keeps every vehicle on a segment ``lane_sep`` crests
    (``lane_sep lambda/2``) behind the one ahead of it there, whatever box approach it came
    from. A vehicle ``L`` that starts slowing for a link wait while its front is ``tail_m``
    past the box has its follower ``F`` on the same path ``lane_sep lambda/2`` behind it,
    still at (or before) its own stop line, and the car-following rule, which runs after the
    hold, brakes ``F`` there: ``F`` reaches its line late and crosses slower, taking time
    from the crossing pair after it (the paper preset, g = 0.4 s, whose clock leaves each
    vehicle 6 ms: least PET 0.388 s with three link waves, docs/results/wave_slots.md). Held
    until its front is ``tail_m + lane_sep lambda/2`` past the box, ``L`` starts slowing only
    when ``F``, on its crest, is itself ``tail_m`` past its box: its rear has left the box
    (``tail_m`` >= the vehicle length), so the follower crosses as with no link wait, and so,
    by the same rule, does every vehicle behind it."""
    if lane_sep < 0:
        raise ValueError(f"lane_sep must be >= 0, got {lane_sep!r}")
    if not (np.isfinite(tail_m) and tail_m >= 0.0):
        raise ValueError(f"tail_m must be finite and >= 0, got {tail_m!r}")
    half = np.asarray(half_wavelength_m, dtype=np.float64)
    if not (np.all(np.isfinite(half)) and np.all(half > 0.0)):
        raise ValueError(f"half_wavelength_m must be finite and > 0, got {half_wavelength_m!r}")
    return tail_m + lane_sep * half


def hold_through_box(
    jerk_mps3: FloatArray, a_mps2: FloatArray, hold: np.ndarray, dt_s: float,
    jerk_max_mps3: float,
) -> FloatArray:
    """``jerk_mps3`` with the rows of ``hold`` kept from decelerating over the next step: the
    jerk is raised to at least ``-a / dt`` (so ``a + j dt >= 0``), at most ``jerk_max_mps3``
    (a vehicle already braking recovers at the jerk bound). Other rows unchanged."""
    if not (dt_s > 0.0 and jerk_max_mps3 > 0.0):
        raise ValueError(f"dt_s={dt_s!r} and jerk_max_mps3={jerk_max_mps3!r} must be > 0")
    jerk = np.array(jerk_mps3, dtype=np.float64, copy=True)
    if not np.any(hold):
        return jerk
    a = np.asarray(a_mps2, dtype=np.float64)[hold]
    floor = np.minimum(-a / dt_s, jerk_max_mps3)
    jerk[hold] = np.maximum(jerk[hold], floor)
    return jerk


class BoxHold:
    """The box hold of one network (:func:`in_box_mask` over :func:`hold_tail_m` and
    :func:`hold_through_box`) for a reader that knows a vehicle's movement only by the segment
    it came from: an agent process, whose state names ``from_segment_id``
    (:class:`~agent.wire.lockstep_msgs.StateMsg`). ``half_wavelength_m`` per segment,
    ``lane_sep`` crests on a lane (0: the box and ``tail_m`` alone); ``dt_s`` and
    ``jerk_max_mps3`` the step and the tracker's jerk bound."""

    def __init__(
        self, network: Network, half_wavelength_m: FloatArray, lane_sep: int, dt_s: float,
        jerk_max_mps3: float, tail_m: float = BOX_HOLD_TAIL_M,
    ) -> None:
        if not (dt_s > 0.0 and jerk_max_mps3 > 0.0):
            raise ValueError(f"dt_s={dt_s!r} and jerk_max_mps3={jerk_max_mps3!r} must be > 0")
        self.segment_length_m = np.asarray(network.length_m, dtype=np.float64)
        self.move_length_m = np.asarray(network.move_length_m, dtype=np.float64)
        self.tail_m = hold_tail_m(np.broadcast_to(np.asarray(
            half_wavelength_m, dtype=np.float64), self.segment_length_m.shape), lane_sep, tail_m)
        self.dt_s, self.jerk_max_mps3 = float(dt_s), float(jerk_max_mps3)
        self._move_of = {(m.from_segment, m.to_segment): m.index for m in network.movements}

    def movement(self, from_segment: int, segment: int) -> int:
        """The movement from ``from_segment`` into ``segment`` (-1: none, an entry segment)."""
        return self._move_of.get((int(from_segment), int(segment)), -1)

    def mask(self, s_m: FloatArray, seg: IntArray, move: IntArray) -> np.ndarray:
        """The rows the hold keeps from decelerating (:func:`in_box_mask`)."""
        return in_box_mask(s_m, seg, move, self.segment_length_m, self.move_length_m,
                           self.tail_m)

    def jerk(
        self, jerk_mps3: FloatArray, a_mps2: FloatArray, s_m: FloatArray, seg: IntArray,
        move: IntArray,
    ) -> FloatArray:
        """``jerk_mps3`` with the held rows kept from decelerating (:func:`hold_through_box`)."""
        return hold_through_box(jerk_mps3, a_mps2, self.mask(s_m, seg, move), self.dt_s,
                                self.jerk_max_mps3)


__all__ = ["BOX_HOLD_TAIL_M", "BoxHold", "hold_tail_m", "hold_through_box", "in_box_mask"]
