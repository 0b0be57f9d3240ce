"""The numpy reference of :meth:`simulator_bridge.plant.grid.GridPlant.observe` (the compiled
:func:`simulator_bridge.plant.kernels.observe_state` is tested against it, bit for bit)."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

from agent.arrays import FloatArray, IntArray
from simulator_bridge.plant.protocol import Observation

_BIG = np.iinfo(np.int64).max


def _shift_left(a: IntArray, fill: int) -> IntArray:
    """``a[1:]`` followed by ``fill`` (the value of the position after each one)."""
    out = np.empty_like(a)
    if a.size:
        out[:-1] = a[1:]
        out[-1] = fill
    return out


class _Rows:
    """The active rows of one observation and their sort (by segment, then back to front)."""

    def __init__(self, plant: Any) -> None:
        # ``plant``: a :class:`simulator_bridge.plant.grid.GridPlant` (not imported: it imports us)
        net = plant.net
        self.idx = idx = plant._active_idx
        self.seg = seg = plant.seg[idx]
        self.s = s = plant.x[idx, 0]
        self.move = move = plant.move[idx]
        self.m = idx.size
        self.order = np.lexsort((s, seg))  # ascending segment, then ascending s (back to front)
        self.seg_o = seg[self.order]
        # A turning vehicle joins its new lane only when its body reaches that lane (see
        # _merge_m): before that it leads only vehicles that follow it through the same turn.
        self.in_box = (move >= 0) & (s < -net.length_m[seg])
        self.prog = s + net.length_m[seg] + net.move_length_m[np.maximum(move, 0)]
        self.on_lane = ~self.in_box | (self.prog >= plant._merge_m[np.maximum(move, 0)])
        cand = np.where(self.on_lane[self.order], np.arange(self.m), _BIG)
        #: per sorted position, the next on-lane position ahead, inclusive (_BIG: none)
        self.nxt_on_incl = np.minimum.accumulate(cand[::-1])[::-1] if self.m else cand



def _same_segment_leaders(rows: _Rows) -> IntArray:
    """Row of each row's leader on its own segment (-1: none): the next vehicle ahead if it is
    on its lane or follows the same movement, else the next on-lane vehicle ahead."""
    m, order, seg_o = rows.m, rows.order, rows.seg_o
    leader = np.full(m, -1, dtype=np.int64)
    if not m:
        return leader
    pos = np.arange(m)
    q_any = _shift_left(pos, _BIG)
    q_on = _shift_left(rows.nxt_on_incl, _BIG)

    def same_seg_at(q: IntArray) -> NDArray[np.bool_]:
        ok = q < m
        out = np.zeros(m, dtype=bool)
        out[ok] = seg_o[q[ok]] == seg_o[pos[ok]]
        return out

    res = np.full(m, -1, dtype=np.int64)
    rows_any = order[np.minimum(q_any, m - 1)]
    usable = same_seg_at(q_any) & (
        rows.on_lane[rows_any] | (rows.move[rows_any] == rows.move[order])
    )
    res[usable] = rows_any[usable]
    ok_on = same_seg_at(q_on) & ~usable
    res[ok_on] = order[np.minimum(q_on, m - 1)][ok_on]
    leader[order] = res
    return leader


def _front_leaders(  # noqa: PLR0913
    plant: Any, rows: _Rows, nxt: IntArray, hop_next: IntArray, leader: IntArray,
    lead_s: FloatArray, merging: NDArray[np.bool_],
) -> None:
    """For the rows without a leader on their own segment: the rearmost usable vehicle on the
    next segment of their route, its position in the follower's frame and the merging flag
    (written into ``leader``, ``lead_s``, ``merging``)."""
    m, order, seg_o = rows.m, rows.order, rows.seg_o
    starts = np.empty(m, dtype=bool)
    starts[0] = True
    np.not_equal(seg_o[1:], seg_o[:-1], out=starts[1:])
    first = np.flatnonzero(starts)
    n_seg = len(plant.net.segments)
    rear_any = np.full(n_seg, _BIG, dtype=np.int64)
    rear_on = np.full(n_seg, _BIG, dtype=np.int64)
    rear_any[seg_o[first]] = first
    rear_on[seg_o[first]] = rows.nxt_on_incl[first]
    front = (leader < 0) & (nxt >= 0)
    if not front.any():
        return
    r = np.flatnonzero(front)
    mv = plant.demand.route_moves[rows.idx[r], hop_next[r]]
    q_any = rear_any[nxt[r]]
    q_on = rear_on[nxt[r]]
    # Same-segment test against the next segment: compare with its id directly.
    c = np.full(r.size, -1, dtype=np.int64)
    r_any = order[np.minimum(q_any, m - 1)]
    usable = (q_any < m) & (rows.on_lane[r_any] | (rows.move[r_any] == mv))
    c[usable] = r_any[usable]
    r_on = order[np.minimum(q_on, m - 1)]
    ok_on = (~usable) & (q_on < m) & (rows.seg[r_on] == nxt[r])
    c[ok_on] = r_on[ok_on]
    got = c >= 0
    r, c, mv = r[got], c[got], mv[got]
    leader[r] = c
    lead_s[r] = rows.s[c] + plant.net.length_m[nxt[r]] + plant.net.move_length_m[mv]
    merging[r] = (rows.move[c] != mv) & (plant._merge_m[mv] > 0)


def observe_numpy(plant: Any) -> Observation:
    # ``plant``: a :class:`simulator_bridge.plant.grid.GridPlant` (not imported: it imports us)
    """Active vehicles with their leaders (same segment, else the last one on the next)."""
    rows = _Rows(plant)
    idx, s, move, m = rows.idx, rows.s, rows.move, rows.m
    leader = _same_segment_leaders(rows)
    same_seg = leader >= 0
    merging = np.zeros(m, dtype=bool)
    if same_seg.any():
        r_ = np.flatnonzero(same_seg)
        merging[r_] = (
            (move[r_] != move[leader[r_]]) & rows.in_box[r_]
            & (rows.prog[r_] < plant._merge_m[move[r_]])
        )
    lead_s = np.full(m, math.inf)
    lead_s[same_seg] = s[leader[same_seg]]
    # Front vehicles: leader is the rearmost vehicle on the next segment of the route.
    n_hops = plant.demand.routes.shape[1]
    hop_next = np.minimum(plant.hop[idx] + 1, n_hops - 1)
    nxt = np.where(plant.hop[idx] + 1 < n_hops, plant.demand.routes[idx, hop_next], -1)
    if m:
        _front_leaders(plant, rows, nxt, hop_next, leader, lead_s, merging)
    return Observation(
        t_s=plant.t_s,
        ids=idx.copy(),
        seg=rows.seg,
        move=plant.move[idx],
        s_m=s,
        v_mps=plant.x[idx, 1],
        a_mps2=plant.x[idx, 2],
        entered=plant.entered[idx],
        leader=leader,
        leader_s_m=lead_s,
        leader_same_segment=same_seg,
        leader_merging=merging,
        next_seg=nxt,
    )
