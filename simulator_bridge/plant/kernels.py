"""Compiled per-step kernels of :class:`simulator_bridge.plant.grid.GridPlant` (numba, cached).

One pass per step instead of dozens of small numpy calls (at 50-150 vehicles numpy's per-call
overhead, about 1 us, is most of the cost). Each kernel computes exactly what the plant's
numpy reference does (:meth:`GridPlant.observe_reference`, the numpy branch of
:meth:`GridPlant.apply`), operation for operation, so results are bit-identical; the tests
compare them on random states (tests/simulator_bridge/plant/test_plant_kernels.py).

The entry links (:class:`simulator_bridge.plant.entry_link.EntryLinks`) step with
:func:`link_step` (Gipps car following, :func:`gipps_speed_1` = :func:`simulator_bridge.plant.
gipps.gipps_speed` for one vehicle, also the baseline drivers'; the stop-line hold; braking
and engine power as :func:`simulator_bridge.plant.fuel.step_fuel_and_losses`) and check with
:func:`link_scan`; those are their only form (the numpy step they replaced is the oracle of
tests/simulator_bridge/plant/test_entry_link_kernel.py).

Without numba (:data:`agent.jit.AVAILABLE` False) the functions run as plain Python
(correct, slow); the plant then takes its numpy reference path instead.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from agent.arrays import FloatArray, IntArray
from agent.jit import AVAILABLE as AVAILABLE
from agent.jit import jit as _jit
from agent.jit import jit_inline as _jit_inline

_BIG = np.iinfo(np.int64).max
_FMAX = float(np.finfo(np.float64).max)  # what np.nan_to_num puts for +inf


@_jit
def box_progress(
    s_m: float, seg: int, move: int, length_m: FloatArray, move_length_m: FloatArray
) -> tuple[bool, float]:
    """Of one vehicle at ``s_m`` on segment ``seg`` with movement ``move`` (-1: none): whether
    it is in the box of its movement, and its progress along the movement [m] (for ``move``
    -1, along movement 0: meaningless outside the box). The plant's lanes (:func:`_lanes`)
    and the safety scan (:func:`simulator_bridge.evaluation.kernels.safety_scan`) both call
    it; compiled once for both rather than inlined into each (inlined, each kernel's cold
    compile took ~0.15-0.2 s of CPU more; called, the scan at 150 vehicles ~0.1 us more)."""
    mv0 = move if move > 0 else 0
    return move >= 0 and s_m < -length_m[seg], s_m + length_m[seg] + move_length_m[mv0]


@_jit_inline
def _lanes(  # noqa: PLR0913
    seg: IntArray,
    s: FloatArray,
    move: IntArray,
    length_m: FloatArray,
    move_length_m: FloatArray,
    merge_m: FloatArray,
    in_box: NDArray[np.bool_],
    prog: FloatArray,
    on_lane: NDArray[np.bool_],
) -> None:
    """Per row: in the box of its movement, progress along the movement, on its new lane
    (a turning vehicle joins the new lane only when its body reaches it)."""
    for i in range(seg.size):
        in_box[i], prog[i] = box_progress(s[i], seg[i], move[i], length_m, move_length_m)
        on_lane[i] = (not in_box[i]) or prog[i] >= merge_m[move[i] if move[i] > 0 else 0]


@_jit_inline
def _same_segment_leaders(  # noqa: PLR0913
    order: IntArray,
    seg: IntArray,
    s: FloatArray,
    move: IntArray,
    in_box: NDArray[np.bool_],
    prog: FloatArray,
    on_lane: NDArray[np.bool_],
    merge_m: FloatArray,
    nxt_on_incl: IntArray,
    leader: IntArray,
    lead_s: FloatArray,
    same_seg: NDArray[np.bool_],
    merging: NDArray[np.bool_],
) -> None:
    """Leader on the follower's own segment (the next vehicle ahead, or the next on-lane one
    ahead), its position and the merging flag; ``nxt_on_incl``: per sorted position, the
    next on-lane position ahead, inclusive (``_BIG``: none)."""
    m = order.size
    best = _BIG
    for p in range(m - 1, -1, -1):
        if on_lane[order[p]]:
            best = p
        nxt_on_incl[p] = best
    for p in range(m):
        r = order[p]
        res = -1
        if p + 1 < m:
            ra = order[p + 1]
            if seg[ra] == seg[r] and (on_lane[ra] or move[ra] == move[r]):
                res = ra
            if res < 0:
                q_on = nxt_on_incl[p + 1]
                if q_on < m and seg[order[q_on]] == seg[r]:
                    res = order[q_on]
        leader[r] = res
    for r in range(m):
        c = leader[r]
        same_seg[r] = c >= 0
        merging[r] = False
        lead_s[r] = math.inf
        if c >= 0:
            merging[r] = move[r] != move[c] and in_box[r] and prog[r] < merge_m[move[r]]
            lead_s[r] = s[c]


@_jit_inline
def _front_leaders(  # noqa: PLR0913
    order: IntArray,
    idx: IntArray,
    seg: IntArray,
    s: FloatArray,
    move: IntArray,
    on_lane: NDArray[np.bool_],
    nxt_on_incl: IntArray,
    hop_all: IntArray,
    routes: IntArray,
    route_moves: IntArray,
    length_m: FloatArray,
    move_length_m: FloatArray,
    merge_m: FloatArray,
    rear_any: IntArray,
    rear_on: IntArray,
    leader: IntArray,
    lead_s: FloatArray,
    same_seg: NDArray[np.bool_],
    merging: NDArray[np.bool_],
    nxt: IntArray,
) -> None:
    """Next route segment of every row and, for a row without a leader on its own segment,
    the rearmost usable vehicle on that next segment (``rear_any``/``rear_on``: scratch of one
    slot per segment)."""
    m = order.size
    n_hops = routes.shape[1]
    for k in range(rear_any.size):
        rear_any[k] = _BIG
        rear_on[k] = _BIG
    for p in range(m):
        if p == 0 or seg[order[p]] != seg[order[p - 1]]:
            rear_any[seg[order[p]]] = p
            rear_on[seg[order[p]]] = nxt_on_incl[p]
    for r in range(m):
        vid = idx[r]
        h1 = hop_all[vid] + 1
        hop_next = h1 if h1 < n_hops - 1 else n_hops - 1
        nxt[r] = routes[vid, hop_next] if h1 < n_hops else -1
        if same_seg[r] or nxt[r] < 0:
            continue
        ns = nxt[r]
        mv = route_moves[vid, hop_next]
        c = -1
        if rear_any[ns] < m:
            ra = order[rear_any[ns]]
            if on_lane[ra] or move[ra] == mv:
                c = ra
        if c < 0 and rear_on[ns] < m:
            ro = order[rear_on[ns]]
            if seg[ro] == ns:
                c = ro
        if c >= 0:
            leader[r] = c
            lead_s[r] = s[c] + length_m[ns] + move_length_m[mv]
            merging[r] = move[c] != mv and merge_m[mv] > 0


@_jit_inline
def _sort_rows(seg: IntArray, s: FloatArray, order: IntArray, start: IntArray) -> None:
    """``order`` = ``np.lexsort((s, seg))`` (NaN last, ties in row order): a counting sort by
    segment (``start``: scratch), then a stable insertion sort of each segment's few rows (~1 us
    at 60 vehicles, ``np.lexsort`` ~8 us; a compiled ``np.argsort`` costs seconds of compile)."""
    m = seg.size
    start[:] = 0
    for r in range(m):
        start[seg[r]] += 1
    acc = 0  # exclusive prefix sum: each segment's first slot
    for k in range(start.size):
        start[k], acc = acc, acc + start[k]
    for r in range(m):
        order[start[seg[r]]] = r
        start[seg[r]] += 1
    lo = hi = 0
    while lo < m:
        while hi < m and seg[order[hi]] == seg[order[lo]]:
            hi += 1
        for a in range(lo + 1, hi):
            key, ks, b = order[a], s[order[a]], a - 1
            while b >= lo and (s[order[b]] > ks or (np.isnan(s[order[b]]) and not np.isnan(ks))):
                order[b + 1] = order[b]
                b -= 1
            order[b + 1] = key
        lo = hi


@_jit
def observe_state(  # noqa: PLR0913
    order: IntArray,
    idx: IntArray,
    seg_all: IntArray,
    x_all: FloatArray,
    move_all: IntArray,
    hop_all: IntArray,
    entered_all: NDArray[np.bool_],
    routes: IntArray,
    route_moves: IntArray,
    length_m: FloatArray,
    move_length_m: FloatArray,
    merge_m: FloatArray,
    ints: IntArray,
    floats: FloatArray,
    flags: NDArray[np.bool_],
    scratch: IntArray,
) -> None:
    """The whole observation of the vehicles ``idx``, written into three row-stacked arrays
    (the rows are the observation's fields): ints ``(ids, seg, move, leader, next_seg,
    nxt_on_incl)``, floats ``(s, v, a, leader_s, prog)``, flags ``(entered, same_seg,
    merging, in_box, on_lane)`` (the last row of each is scratch), each of ``idx.size``
    columns; ``scratch``: ``(2, n_segments)``; ``order``: the rows sorted (:func:`_sort_rows`).
    As :func:`simulator_bridge.plant.reference.observe_numpy`, bit for bit."""
    for r in range(idx.size):
        i = idx[r]
        ints[0, r] = i
        ints[1, r] = seg_all[i]
        ints[2, r] = move_all[i]
        floats[0, r] = x_all[i, 0]
        floats[1, r] = x_all[i, 1]
        floats[2, r] = x_all[i, 2]
        flags[0, r] = entered_all[i]
    seg, move, s = ints[1], ints[2], floats[0]
    _sort_rows(seg, s, order, scratch[0])
    _lanes(seg, s, move, length_m, move_length_m, merge_m, flags[3], floats[4], flags[4])
    _same_segment_leaders(order, seg, s, move, flags[3], floats[4], flags[4], merge_m, ints[5],
                          ints[3], floats[3], flags[1], flags[2])
    _front_leaders(order, idx, seg, s, move, flags[4], ints[5], hop_all, routes, route_moves,
                   length_m, move_length_m, merge_m, scratch[0], scratch[1], ints[3], floats[3],
                   flags[1], flags[2], ints[4])


@_jit_inline
def _finite(c: float) -> float:
    """``c`` as ``np.nan_to_num`` puts it (NaN 0, infinities the largest finite floats)."""
    if np.isnan(c):
        return 0.0
    if c == math.inf:
        return _FMAX
    if c == -math.inf:
        return -_FMAX
    return c


@_jit
def advance_and_move(  # noqa: PLR0913
    x: FloatArray,
    idx: IntArray,
    cmd: FloatArray,
    dt: float,
    status: NDArray[np.int8],
    seg: IntArray,
    move: IntArray,
    hop: IntArray,
    entered: NDArray[np.bool_],
    t_exit: FloatArray,
    routes: IntArray,
    route_moves: IntArray,
    length_m: FloatArray,
    move_length_m: FloatArray,
    t_s: float,
    done: int,
    jerk: bool,
    c2: float,
    c3: float,
) -> int:
    """One plant step of the rows ``idx`` of ``x`` (position, speed, acceleration) in place,
    as :meth:`GridPlant.apply` and its stop-line transitions; returns how many vehicles left.

    ``cmd`` (non-finite values as ``np.nan_to_num``) are accelerations held over the step (a
    double integrator), or with ``jerk`` jerks (the exact triple-integrator step of
    :func:`agent.tracker.dynamics.triple_integrator_step`, ``c2 = dt**2 / 2``, ``c3 = dt**3 /
    6``); the speed saturates at 0 (the acceleration then no lower than 0). Then the entered
    flags are cleared and the vehicles past their stop line move onto their next segment (at
    most four stop lines per step) or out of the network at the new time ``t_s``."""
    for k in range(idx.size):
        i = idx[k]
        c = _finite(cmd[k])
        if jerk:
            s, v, a = x[i, 0], x[i, 1], x[i, 2]
            x[i, 0] = s + v * dt + a * c2 + c * c3
            x[i, 1] = v + a * dt + c * c2
            x[i, 2] = a + c * dt
        else:
            x[i, 0] += x[i, 1] * dt + 0.5 * c * dt * dt
            x[i, 1] += c * dt
            x[i, 2] = c
        if x[i, 1] < 0.0:
            x[i, 1] = 0.0
            x[i, 2] = max(x[i, 2], 0.0)
    for i in range(entered.size):
        entered[i] = False
    n_hops = routes.shape[1]
    left = 0
    for k in range(idx.size):
        j = idx[k]
        for _ in range(4):
            if not x[j, 0] >= 0.0:
                break
            nh = hop[j] + 1
            nxt = routes[j, nh] if nh < n_hops else -1
            if nxt < 0:
                v = max(x[j, 1], 1e-9)
                t_exit[j] = t_s - x[j, 0] / v
                status[j] = done
                left += 1
                break
            mv = route_moves[j, nh]
            x[j, 0] -= length_m[nxt] + move_length_m[mv]
            seg[j] = nxt
            move[j] = mv
            hop[j] += 1
            entered[j] = True
    return left


@_jit
def rearmost(act: IntArray, seg: IntArray, x: FloatArray, n_seg: int) -> IntArray:
    """Per segment, the vehicle of ``act`` with the smallest position (the first of ``act``'s
    order on a tie, as ``argmin``), -1 where none is."""
    rear = np.full(n_seg, -1, dtype=np.int64)
    for k in range(act.size):
        i = act[k]
        sg = seg[i]
        if rear[sg] < 0 or x[i, 0] < x[rear[sg], 0]:
            rear[sg] = i
    return rear


@_jit
def gipps_speed_1(
    v: float,
    gap: float,
    v_lead: float,
    v_des: float,
    a_max: float,
    b: float,
    b_hat: float,
    tau: float,
    min_gap: float,
) -> float:
    """:func:`simulator_bridge.plant.gipps.gipps_speed` of one vehicle (same operations)."""
    vp = max(v, 0.0)
    ratio = vp / v_des
    free = vp + 2.5 * a_max * tau * (1.0 - ratio) * math.sqrt(0.025 + ratio)
    if gap == math.inf:
        safe = math.inf
    else:
        lead = max(v_lead, 0.0)
        spacing = gap - min_gap
        radicand = b * b * tau * tau - b * (2.0 * spacing - vp * tau - lead * lead / b_hat)
        if radicand >= 0.0:
            safe = max(b * tau + math.sqrt(radicand), 0.0)
        else:
            safe = 0.0
    return max(min(free, safe), 0.0)


@_jit_inline
def _link_accel_1(
    y: float, v: float, ly: float, lv: float, hold: bool, dt: float, gp: FloatArray
) -> float:
    """The acceleration [m/s^2] of one link vehicle at ``y`` [m] and ``v`` [m/s] behind a
    leader with front ``ly`` [m] (+inf: none) and speed ``lv`` [m/s]: Gipps' speed after
    ``tau`` as an acceleration clipped to ``[b_n, a_n]``; with ``hold`` (a gated head) also
    stopping at the admission point, with the stop-line hold (``gp`` as :func:`link_step`)."""
    v_des, a_max, b, b_hat, tau, min_gap, veh_len = (
        gp[0], gp[1], gp[2], gp[3], gp[4], gp[5], gp[6]
    )
    target = gipps_speed_1(v, ly - y - veh_len, lv, v_des, a_max, b, b_hat, tau, min_gap)
    dist = 0.0
    if hold:  # the head stops at the admission point until admitted
        dist = max(-y, 0.0)
        line = gipps_speed_1(v, dist + min_gap, 0.0, v_des, a_max, b, b_hat, tau, min_gap)
        target = min(target, line)
    acc = min(max((target - v) / tau, b), a_max)
    if hold:
        a_hold = 2.0 * (dist - gp[7] - v * dt) / (dt * dt)
        acc = min(acc, max(a_hold, max(-v / dt, gp[8])))
    return acc


@_jit
def link_step(  # noqa: PLR0913
    ids: IntArray,
    ends: IntArray,
    entries: IntArray,
    rear: IntArray,
    x: FloatArray,
    seg_len_m: FloatArray,
    gated: bool,
    dt: float,
    gp: FloatArray,
    body: FloatArray,
    y_all: FloatArray,
    v_all: FloatArray,
    a_all: FloatArray,
    brake_all: FloatArray,
    p_engine: FloatArray,
) -> None:
    """One Gipps step of every entry-link vehicle in place
    (:meth:`simulator_bridge.plant.entry_link.EntryLinks.update`'s advance).

    ``ids``: the link vehicles stacked (entries in order, front first), link ``k`` in the rows
    ``[ends[k] - n_k, ends[k])``; the head of a link follows the rearmost vehicle ``rear[e]``
    (-1: none) of its entry segment ``e = entries[k]`` (front ``x[., 0] + seg_len_m[e]`` in
    the link frame), and with ``gated`` also stops for the admission point (front at 0). ``gp``:
    Gipps ``(V_n, a_n, b_n, b_hat, tau, min_gap, length)`` and the hold's ``(stop margin [m],
    emergency braking [m/s^2])``; ``body``: ``(0.5 rho C_d A, C_r m g, k_m m, eta_t)``. Per
    row: speed target ``min(gipps, stop line)`` [m/s], the acceleration clipped to
    ``[b_n, a_n]`` (and, held, to the stop-line hold, no harder than the emergency braking
    unless stopping within the step), the step's braking loss added to ``brake_all`` [J] and
    its engine power put in ``p_engine`` [W] (row order; the fuel is the caller's model's),
    both sampled at the step's start; then position and speed (no rolling backwards)."""
    k_drag, f_roll, k_mass, eta = body[0], body[1], body[2], body[3]
    start = 0
    for k in range(ends.size):
        end = ends[k]
        ly = math.inf  # the leader's front and speed before the step
        lv = 0.0
        if end > start:
            e = entries[k]
            last = rear[e]
            if last >= 0:
                ly = x[last, 0] + seg_len_m[e]
                lv = x[last, 1]
        for r in range(start, end):
            i = ids[r]
            y, v = y_all[i], v_all[i]
            acc = _link_accel_1(y, v, ly, lv, gated and r == start, dt, gp)
            # energy of the step at its start (step_fuel_and_losses of a present vehicle)
            vp = max(v, 0.0)
            force = k_mass * acc + k_drag * (vp * vp) + (f_roll if vp > 0.0 else 0.0)
            p_wheel = force * vp
            p_engine[r] = p_wheel / eta if p_wheel > 0.0 else 0.0
            brake_all[i] += max(-force, 0.0) * (vp * dt)
            y_new = y + v * dt + 0.5 * acc * dt * dt
            v_new = v + acc * dt
            if v_new < 0.0:  # it does not roll backwards: it stops within the step
                y_new = y - v * v / (2.0 * acc)
                v_new = 0.0
                acc = 0.0
            y_all[i], v_all[i], a_all[i] = y_new, v_new, acc
            ly, lv = y, v
        start = end


@_jit
def link_scan(  # noqa: PLR0913
    ids: IntArray,
    ends: IntArray,
    entries: IntArray,
    rear: IntArray,
    x: FloatArray,
    seg_len_m: FloatArray,
    y_all: FloatArray,
    v_all: FloatArray,
    slow_v_mps: float,
    slow_n: IntArray,
) -> tuple[float, float]:
    """The entry links as they are (layout as :func:`link_step`): the smallest front-to-front
    gap [m] to the leader (the vehicle ahead, at a head the rearmost on its entry segment;
    +inf: none), and the vehicles slower than ``slow_v_mps`` (``slow_n`` per link, and the
    smallest position of one of them, +inf: none)."""
    low = math.inf
    slow_y = math.inf
    start = 0
    for k in range(ends.size):
        end = ends[k]
        slow_n[k] = 0
        ly = math.inf
        if end > start:
            e = entries[k]
            last = rear[e]
            if last >= 0:
                ly = x[last, 0] + seg_len_m[e]
        for r in range(start, end):
            i = ids[r]
            y = y_all[i]
            low = min(low, ly - y)
            if v_all[i] < slow_v_mps:
                slow_n[k] += 1
                slow_y = min(slow_y, y)
            ly = y
        start = end
    return low, slow_y
