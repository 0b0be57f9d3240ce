"""Compiled step of the human-driver baseline (numba, cached): Gipps drivers under signals.

:func:`baseline_accel` is
:meth:`simulator_bridge.baselines.signalised.BaselineController.step_reference`
in one pass over the vehicles, and :func:`plan_codes` is
:func:`simulator_bridge.baselines.signal_plan.plan_signal_timing` with the states as integer codes
(:data:`simulator_bridge.baselines.lights.STATE_CODES`). Both repeat the reference's floating-point
operations in the same order, so results are bit-identical (tests/simulator_bridge/
test_baseline_kernels.py checks them against the references on random inputs). The Gipps
terms (:func:`simulator_bridge.plant.kernels.gipps_speed_1`) are those of
:mod:`simulator_bridge.plant.gipps` for one vehicle.

The amber stop-or-go decisions are latched per vehicle id in three arrays (intersection,
stop?, time last seen) instead of the reference's dict; intersection -1 means none.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from agent.arrays import FloatArray, IntArray
from agent.jit import AVAILABLE as AVAILABLE
from agent.jit import jit as _jit
from agent.jit import jit_inline as _jit_inline
from simulator_bridge.plant.kernels import gipps_speed_1


@_jit
def _round6(x: float) -> float:
    # np.round(x, 6): multiply by 10**6, round half to even, divide back.
    return np.rint(x * 1e6) / 1e6


@_jit
def _pymod(a: float, b: float) -> float:
    # np.mod / Python % for floats: the result has the sign of b.
    r = np.fmod(a, b)
    if r != 0.0:
        if (b < 0.0) != (r < 0.0):
            r += b
    else:
        r = math.copysign(0.0, b)
    return r


@_jit
def plan_codes(
    t_s: float,
    cycle_s: float,
    amber_s: float,
    all_red_s: float,
    green_h: FloatArray,
    green_v: FloatArray,
    offsets: FloatArray,
) -> tuple[IntArray, FloatArray, FloatArray]:
    """``(I, 2)`` state codes, time left in them and time until the crossing approach's green
    of a fixed-time plan at ``t_s`` (as
    :func:`simulator_bridge.baselines.signal_plan.plan_signal_timing`).
    """
    n = offsets.size
    c, a, ar = cycle_s, amber_s, all_red_s
    state = np.empty((n, 2), dtype=np.int64)
    remaining = np.empty((n, 2))
    crossing = np.empty((n, 2))
    for i in range(n):
        tc0 = _round6(_pymod(t_s - offsets[i], c))
        if tc0 >= c:
            tc0 = tc0 - c
        start_v = green_h[i] + a + ar
        for k in range(2):
            if k == 0:
                tc, g = tc0, green_h[i]
            else:
                tc, g = _pymod(tc0 - start_v, c), green_v[i]
            tc = _round6(tc)
            if tc >= c:
                tc = tc - c
            green = tc < g
            amber = (not green) and tc < g + a
            all_red_end = g + a + ar
            if green:
                state[i, k] = 0
                remaining[i, k] = g - tc
                crossing[i, k] = 0.0
            elif amber:
                state[i, k] = 1
                remaining[i, k] = g + a - tc
                crossing[i, k] = g + a - tc + ar
            else:
                state[i, k] = 2
                remaining[i, k] = c - tc
                crossing[i, k] = all_red_end - tc if tc < all_red_end else 0.0
    return state, remaining, crossing


@_jit_inline
def _light_stop_1(  # noqa: PLR0913 - one vehicle's light decision, flat
    st: int,
    cross: float,
    dist: float,
    vi: float,
    v_hold: float,
    vid: int,
    down: int,
    t_s: float,
    dt_s: float,
    box_m: float,
    latch_inter: IntArray,
    latch_stop: NDArray[np.bool_],
    latch_t: FloatArray,
    gp: FloatArray,
) -> bool:
    """Whether one driver before its line stops for the light (state code ``st``): red, the
    latched amber stop-or-go decision, or going on into the all-red while it can clear (the
    reference's ``_amber_decisions`` and ``_go_on_into_all_red``); the latch is updated in
    place. ``v_hold``: the speed it can hold (its own, or its leader's when slower)."""
    veh_len, amber_b = gp[4], gp[6]
    width, clear_margin, emergency, box_clear = gp[7], gp[8], gp[11], gp[14]
    stop = st == 2
    li = latch_inter[vid]
    new_event = li < 0 or li != down or t_s - latch_t[vid] > 1.5 * dt_s
    if st == 1:
        clear_m = box_m / 2.0 + width / 2.0 + veh_len
        # must_stop_for_amber(dist - box_clear, v, 0): comfortable stop possible
        # BOX_STOP_CLEAR_M short of the line, not already nearer.
        vp = max(vi, 0.0)
        d_m = dist - box_clear
        before = d_m > 0.0
        safe_d = d_m if before else 1.0
        can_stop = before and (vp * vp / (2.0 * safe_d) <= -amber_b)
        can_stop = can_stop and not (d_m <= vp * 0.0)
        can_clear = dist + clear_m <= v_hold * cross * clear_margin
        fresh = can_stop and not can_clear
        decision = fresh if new_event else latch_stop[vid]
        latch_inter[vid] = down
        latch_stop[vid] = decision
        latch_t[vid] = t_s
        stop = decision
    elif st == 2 and not new_event:
        # A driver who went on amber keeps going into the all-red while it can clear, or
        # while it can no longer rest BOX_STOP_CLEAR_M short of the line.
        clear_m = box_m / 2.0 + width / 2.0
        clear_m = clear_m + veh_len
        can_clear = dist + clear_m <= vi * max(cross, 0.0)
        no_stop = vi**2 > 2.0 * -emergency * max(dist - box_clear, 0.0)
        if not latch_stop[vid] and (can_clear or no_stop):
            stop = False
            latch_inter[vid] = down
            latch_stop[vid] = False
            latch_t[vid] = t_s
    return stop


@_jit_inline
def _box_blocked_1(  # noqa: PLR0913 - one vehicle's do-not-block-the-box test, flat
    nxs: int,
    n_next: int,
    next_length_m: float,
    ld: int,
    same_seg: bool,
    lead_s: float,
    exit_m: float,
    v_l: float,
    a_l: float,
    gp: FloatArray,
) -> bool:
    """Do not block the box (the reference's ``_box_blocked``): the next segment ``nxs``
    (``n_next`` vehicles on it) is full, or the leader there (``ld``, not on the same segment)
    is slowing with no room behind it; ``exit_m``: the box length of the driver's next
    movement."""
    b_hat, veh_len, min_gap = gp[2], gp[4], gp[5]
    queue_v, braking, stop_margin = gp[9], gp[10], gp[13]
    need_m = n_next * (veh_len + min_gap) + veh_len + stop_margin
    box = nxs >= 0 and need_m > next_length_m
    if (not same_seg) and ld >= 0:
        stop_l = v_l * v_l / (2.0 * -b_hat)
        room = lead_s - veh_len + stop_l - exit_m
        slowing = v_l < queue_v or a_l < braking
        if room < veh_len + min_gap and slowing:
            box = True
    return box


@_jit_inline
def _hold_short_1(
    ai: float, vi: float, dist: float, short_m: float, box: bool, dt_s: float, gp: FloatArray
) -> float:
    """A stopping driver's acceleration kept STOP_MARGIN_M short of the line over the step, and
    a box stop's constant deceleration to the margin when harder than b_n (the reference's
    ``_hold_short_of_line``)."""
    b, emergency, stop_margin = gp[1], gp[11], gp[13]
    d = dist - stop_margin
    a_hold = 2.0 * (d - vi * dt_s) / (dt_s * dt_s)
    ai = min(ai, max(a_hold, max(-vi / dt_s, emergency)))
    if box:
        a_box = -(vi**2) / (2.0 * max(short_m, 1e-6))
        if a_box < b:
            ai = min(ai, max(a_box, emergency))
    return ai


@_jit_inline
def _stops_1(  # noqa: PLR0913 - the reference's inputs, flat
    i: int, t_s: float, dt_s: float, ids: IntArray, v: FloatArray, a_obs: FloatArray,
    leader: IntArray, leader_s: FloatArray, same_seg: NDArray[np.bool_], next_seg: IntArray,
    sg: int, dist: float, seg_table: IntArray, length_m: FloatArray, box_m: FloatArray,
    move_length_m: FloatArray, n_on_seg: IntArray, box_occ: IntArray, states: IntArray,
    crossing: FloatArray, latch_inter: IntArray, latch_stop: NDArray[np.bool_],
    latch_t: FloatArray, gp: FloatArray,
) -> tuple[bool, bool]:
    """Whether vehicle ``i``, ``dist`` [m] before its line on segment ``sg``, stops there
    (light, yield or box: the reference's ``_line_stops``), and whether for the box."""
    emergency, overshoot, box_clear = gp[11], gp[12], gp[14]
    down, ax = seg_table[0, sg], seg_table[1, sg]
    vi = v[i]
    ld = leader[i]
    v_hold = min(vi, v[ld]) if ld >= 0 else vi
    stop = _light_stop_1(
        states[down, ax], crossing[down, ax], dist, vi, v_hold, ids[i], down, t_s, dt_s,
        box_m[down], latch_inter, latch_stop, latch_t, gp,
    )
    # Do not block the box: storage, then the leader's room (see the reference).
    nxs = next_seg[i]
    nx = nxs if nxs > 0 else 0
    exit_m, v_l, a_l = 0.0, 0.0, 0.0
    if (not same_seg[i]) and ld >= 0:
        nxt_mv = seg_table[3, sg] if seg_table[2, sg] == nxs else seg_table[4, sg]
        exit_m, v_l, a_l = move_length_m[nxt_mv], v[ld], a_obs[ld]
    box = _box_blocked_1(
        nxs, n_on_seg[nx], length_m[nx], ld, same_seg[i], leader_s[i], exit_m, v_l, a_l, gp
    )
    if box_occ[down, 1 - ax] > 0:
        stop = True
    stop = stop and vi**2 <= 2.0 * -emergency * (dist + overshoot)
    box = box and vi**2 <= 2.0 * -emergency * max(dist - box_clear, 0.0)
    return stop or box, box


@_jit
def baseline_accel(  # noqa: PLR0913 - the reference's inputs, flat
    t_s: float, dt_s: float, ids: IntArray, seg: IntArray, s_m: FloatArray, v: FloatArray,
    a_obs: FloatArray, leader: IntArray, leader_s: FloatArray, same_seg: NDArray[np.bool_],
    next_seg: IntArray, v_des: FloatArray, seg_table: IntArray, length_m: FloatArray,
    box_m: FloatArray, move_length_m: FloatArray, n_on_seg: IntArray, box_occ: IntArray,
    plan: FloatArray, states: IntArray, crossing: FloatArray, latch_inter: IntArray,
    latch_stop: NDArray[np.bool_], latch_t: FloatArray, gp: FloatArray,
) -> tuple[FloatArray, int]:
    """Acceleration command [m/s^2] per observed vehicle (see the module docstring), and 0;
    or, if a vehicle id does not fit the latch arrays, an empty array and the size needed
    (nothing is changed then).

    ``seg_table``: per segment (downstream intersection, axis, next straight segment,
    straight movement, right movement), shape (5, S). ``gp``: Gipps ``(a_n, b_n, b_hat, tau,
    length, min_gap, amber_braking)`` then ``(width, AMBER_CLEAR_MARGIN, QUEUE_SPEED,
    BRAKING, EMERGENCY_BRAKING, OVERSHOOT, STOP_MARGIN, BOX_STOP_CLEAR)`` of
    :mod:`simulator_bridge.baselines.signalised`.
    ``states``/``crossing`` are the lights' ``(I, 2)`` codes and crossing-green times (only
    read for vehicles before a stop line); or, where ``plan`` is not empty, a fixed-time plan
    whose states :func:`plan_codes` gives in the same call (``plan``: ``(cycle, amber,
    all_red)`` then the horizontal greens, vertical greens and offsets of the ``I``
    intersections [s], shape ``(3 + 3 I,)``; ``states``/``crossing`` are then not read). The
    latch arrays are updated in place."""
    a_max, b, b_hat, tau, veh_len, min_gap = gp[0], gp[1], gp[2], gp[3], gp[4], gp[5]
    emergency, stop_margin = gp[11], gp[13]
    n = ids.size
    need = 0
    for i in range(n):
        if ids[i] >= latch_inter.size and ids[i] + 1 > need:
            need = ids[i] + 1
    if need:
        return np.empty(0), need
    if plan.size:
        n_i = (plan.size - 3) // 3
        states, _, crossing = plan_codes(
            t_s, plan[0], plan[1], plan[2], plan[3 : 3 + n_i], plan[3 + n_i : 3 + 2 * n_i],
            plan[3 + 2 * n_i :],
        )
    down_of = seg_table[0]
    acc = np.empty(n)
    for i in range(n):
        vi = v[i]
        gap = math.inf
        v_lead = 0.0
        ld = leader[i]
        if ld >= 0:
            gap = leader_s[i] - s_m[i] - veh_len
            v_lead = v[ld]
        target = gipps_speed_1(vi, gap, v_lead, v_des[i], a_max, b, b_hat, tau, min_gap)
        sg = seg[i]
        down = down_of[sg]
        stop = False
        box = False
        dist = 0.0
        short_m = 0.0
        if down >= 0 and s_m[i] >= -length_m[sg]:
            dist = -s_m[i]
            short_m = max(dist - stop_margin, 0.0)
            stop, box = _stops_1(
                i, t_s, dt_s, ids, v, a_obs, leader, leader_s, same_seg, next_seg, sg, dist,
                seg_table, length_m, box_m, move_length_m, n_on_seg, box_occ, states, crossing,
                latch_inter, latch_stop, latch_t, gp,
            )
            if stop:
                # every stop aims STOP_MARGIN_M short of the line (see the reference)
                line = gipps_speed_1(
                    vi, short_m + min_gap, 0.0, v_des[i], a_max, b, b_hat, tau, min_gap
                )
                target = min(target, line)
        ai = min(max((target - vi) / tau, emergency), a_max)
        if stop:
            ai = _hold_short_1(ai, vi, dist, short_m, box, dt_s, gp)
        acc[i] = ai
    return acc, 0
