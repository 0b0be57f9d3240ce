"""The numpy reference of :meth:`simulator_bridge.plant.grid.GridPlant.observe` (the compiled
:func:`simulator_bridge.plant.kernels.observe_state` is tested against it, bit for bit)."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

from simulator_bridge.plant.protocol import Observation

IntArray = NDArray[np.int64]


def _shift_left(a: IntArray, fill: int) -> IntArray:
    """``a[1:]`` followed by ``fill`` (the value of the position after each one)."""
    out = np.empty_like(a)
    if a.size:
        out[:-1] = a[1:]
        out[-1] = fill
    return out


def observe_numpy(plant: Any) -> Observation:
    # ``plant``: a :class:`simulator_bridge.plant.grid.GridPlant` (not imported: it imports us)
    """Active vehicles with their leaders (same segment, else the last one on the next)."""
    idx = plant._active_idx
    seg = plant.seg[idx]
    s = plant.x[idx, 0]
    move = plant.move[idx]
    m = idx.size
    order = np.lexsort((s, seg))  # ascending segment, then ascending s (back to front)
    seg_o = seg[order]
    # A turning vehicle joins its new lane only when its body reaches that lane (see
    # _merge_m): before that it leads only vehicles that follow it through the same turn.
    in_box = (move >= 0) & (s < -plant.net.length_m[seg])
    prog = s + plant.net.length_m[seg] + plant.net.move_length_m[np.maximum(move, 0)]
    on_lane = ~in_box | (prog >= plant._merge_m[np.maximum(move, 0)])
    pos = np.arange(m)
    big = np.iinfo(np.int64).max
    # Next vehicle ahead (any) and next on-lane vehicle ahead, in sorted positions.
    nxt_any = _shift_left(pos, big)
    cand = np.where(on_lane[order], pos, big)
    nxt_on_incl = np.minimum.accumulate(cand[::-1])[::-1] if m else cand
    nxt_on = _shift_left(nxt_on_incl, big)

    def same_seg_at(p: NDArray[np.int64], q: NDArray[np.int64]) -> NDArray[np.bool_]:
        ok = q < m
        out = np.zeros(p.size, dtype=bool)
        out[ok] = seg_o[q[ok]] == seg_o[p[ok]]
        return out

    def pick(
        p: NDArray[np.int64],
        q_any: NDArray[np.int64],
        q_on: NDArray[np.int64],
        follower_move: NDArray[np.int64],
    ) -> NDArray[np.int64]:
        """Row index of the leader for sorted positions p (-1 none)."""
        res = np.full(p.size, -1, dtype=np.int64)
        ok_any = same_seg_at(p, q_any)
        rows_any = order[np.minimum(q_any, m - 1)]
        usable = ok_any & (on_lane[rows_any] | (move[rows_any] == follower_move))
        res[usable] = rows_any[usable]
        rest = ~usable
        ok_on = same_seg_at(p, q_on) & rest
        res[ok_on] = order[np.minimum(q_on, m - 1)][ok_on]
        return res

    leader = np.full(m, -1, dtype=np.int64)
    if m:
        leader[order] = pick(pos, nxt_any, nxt_on, move[order])
    same_seg = leader >= 0
    merging = np.zeros(m, dtype=bool)
    if same_seg.any():
        r_ = np.flatnonzero(same_seg)
        merging[r_] = (
            (move[r_] != move[leader[r_]]) & in_box[r_] & (prog[r_] < plant._merge_m[move[r_]])
        )
    lead_s = np.full(m, math.inf)
    has = same_seg.copy()
    lead_s[has] = s[leader[has]]
    # Front vehicles: leader is the rearmost vehicle on the next segment of the route.
    hop_next = np.minimum(plant.hop[idx] + 1, plant.demand.routes.shape[1] - 1)
    nxt = np.where(
        plant.hop[idx] + 1 < plant.demand.routes.shape[1], plant.demand.routes[idx, hop_next], -1
    )
    if m:
        starts = np.empty(m, dtype=bool)
        starts[0] = True
        np.not_equal(seg_o[1:], seg_o[:-1], out=starts[1:])
        first = np.flatnonzero(starts)
        n_seg = len(plant.net.segments)
        rear_any = np.full(n_seg, big, dtype=np.int64)
        rear_on = np.full(n_seg, big, dtype=np.int64)
        rear_any[seg_o[first]] = first
        rear_on[seg_o[first]] = nxt_on_incl[first]
        front = (~has) & (nxt >= 0)
        if front.any():
            rows = np.flatnonzero(front)
            mv = plant.demand.route_moves[idx[rows], hop_next[rows]]
            q_any = rear_any[nxt[rows]]
            q_on = rear_on[nxt[rows]]
            # Same-segment test against the next segment: compare with its id directly.
            c = np.full(rows.size, -1, dtype=np.int64)
            ok_any = q_any < m
            r_any = order[np.minimum(q_any, m - 1)]
            usable = ok_any & (on_lane[r_any] | (move[r_any] == mv))
            c[usable] = r_any[usable]
            ok_on = (~usable) & (q_on < m)
            r_on = order[np.minimum(q_on, m - 1)]
            ok_on &= seg[r_on] == nxt[rows]
            c[ok_on] = r_on[ok_on]
            got = c >= 0
            rows, c, mv = rows[got], c[got], mv[got]
            leader[rows] = c
            lead_s[rows] = s[c] + plant.net.length_m[nxt[rows]] + plant.net.move_length_m[mv]
            merging[rows] = (move[c] != mv) & (plant._merge_m[mv] > 0)
    return Observation(
        t_s=plant.t_s,
        ids=idx.copy(),
        seg=seg,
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
