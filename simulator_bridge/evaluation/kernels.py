"""Compiled per-step bookkeeping of an episode (numba, cached): safety scan, fuel and losses,
stops and hop times.

Each kernel repeats the floating-point operations of its numpy reference in the same order,
so the results are bit-identical; tests/simulator_bridge/evaluation/test_step_kernels.py checks them
on
random inputs:

* :func:`safety_scan`: the array part of :meth:`simulator_bridge.evaluation.safety.SafetyMonitor.
  check_reference` (gaps, collision/headway candidates, conflict-zone occupancy); the rare
  events themselves (a violating pair, two crossing movements in one zone) are counted by the
  monitor in Python, as in the reference;
* :func:`fuel_accumulate`: :func:`simulator_bridge.plant.fuel.step_fuel_and_losses` with the
  :class:`~simulator_bridge.plant.fuel.OptimalLineFuelModel`, added into per-vehicle totals;
* :func:`stop_hop_accumulate`:
:meth:`simulator_bridge.evaluation.metrics.StopAndHopAccumulator.add`.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from agent.arrays import FloatArray, IntArray
from agent.jit import AVAILABLE as AVAILABLE
from agent.jit import jit as _jit
from simulator_bridge.plant.kernels import box_progress


@_jit
def safety_scan(  # noqa: PLR0913
    leader: IntArray,
    merging: NDArray[np.bool_],
    leader_s: FloatArray,
    s_m: FloatArray,
    move: IntArray,
    seg: IntArray,
    length_m: FloatArray,
    move_length_m: FloatArray,
    mv_table: IntArray,
    mv_conf: FloatArray,
    sizes: FloatArray,
    gap: FloatArray,
    flags: NDArray[np.int8],
    occ: NDArray[np.bool_],
    axes: NDArray[np.int8],
) -> tuple[float, int, int, bool]:
    """Minimum front gap (inf: no pair), how many rows are flagged and occupy a zone, and
    whether some zone holds vehicles of both axes; written per row (arrays of the rows' size,
    filled here): the front gap ``gap``, ``flags`` (1: closer than a body length, 2: closer
    than the headway) and the conflict-zone occupancy ``occ``. ``axes``: scratch of one slot
    per intersection. (Outputs in the caller's arrays: arrays made and returned here cost
    compile time.)

    ``mv_table``: per movement (straight?, intersection, axis of its approach), shape (3, M);
    ``sizes``: (vehicle length, width, headway) [m]."""
    veh_length, width, headway = sizes[0], sizes[1], sizes[2]
    n = leader.size
    n_flag = 0
    n_occ = 0
    min_gap = math.inf
    for i in range(axes.size):
        axes[i] = 0
    both = False
    half_w = width / 2
    for r in range(n):
        gap[r] = math.inf
        flags[r] = 0
        occ[r] = False
        if leader[r] >= 0 and not merging[r]:
            g = leader_s[r] - s_m[r]
            gap[r] = g
            if g < min_gap:
                min_gap = g
            if g < veh_length:
                flags[r] |= 1
            if g < headway - 1e-9:
                flags[r] |= 2
            if flags[r]:
                n_flag += 1
        m = move[r]
        in_box, prog = box_progress(s_m[r], seg[r], m, length_m, move_length_m)
        if in_box and mv_table[0, m]:
            c = mv_conf[m]
            if prog >= c - half_w and prog <= c + half_w + veh_length:
                occ[r] = True
                n_occ += 1
                i = mv_table[1, m]
                axes[i] |= 1 << mv_table[2, m]
                if axes[i] == 3:
                    both = True
    return min_gap, n_flag, n_occ, both


@_jit
def fuel_accumulate(  # noqa: PLR0913
    ids: IntArray,
    v_raw: FloatArray,
    accel: FloatArray,
    dt: float,
    body: FloatArray,
    idle_gps: float,
    marginal_gpj: float,
    fuel_g: FloatArray,
    brake_j: FloatArray,
    drag_j: FloatArray,
    rolling_j: FloatArray,
) -> None:
    """Add one step's fuel [g] and brake/drag/rolling losses [J] of vehicles ``ids`` into the
    totals. ``body``: ``(0.5 rho C_d A, C_r m g, k_m m, eta_t)``."""
    k_drag, f_roll, k_mass, eta = body[0], body[1], body[2], body[3]
    for k in range(ids.size):
        present = np.isfinite(v_raw[k])
        v = max(v_raw[k], 0.0) if present else 0.0
        a = accel[k] if present else 0.0
        drag = k_drag * (v * v)
        rolling = f_roll if v > 0.0 else 0.0
        force = k_mass * a + drag + rolling
        p_wheel = force * v
        p_engine = p_wheel / eta if p_wheel > 0.0 else 0.0
        rate = idle_gps + marginal_gpj * max(p_engine, 0.0)
        dist = v * dt
        i = ids[k]
        if present:
            fuel_g[i] += rate * dt
        brake_j[i] += max(-force, 0.0) * dist
        drag_j[i] += drag * dist
        rolling_j[i] += rolling * dist


@_jit
def stop_hop_accumulate(  # noqa: PLR0913
    ids: IntArray,
    v_mps: FloatArray,
    hop: IntArray,
    stop_speed: float,
    dt: float,
    stops: IntArray,
    stopped_s: FloatArray,
    hop_time_s: FloatArray,
    moved_flag: NDArray[np.bool_],
    stopped_flag: NDArray[np.bool_],
) -> None:
    """One step of stops, stopped time and time per route hop of vehicles ``ids``."""
    last = hop_time_s.shape[1] - 1
    for k in range(ids.size):
        i = ids[k]
        slow = v_mps[k] < stop_speed
        moved = moved_flag[i]
        if slow and moved and not stopped_flag[i]:
            stops[i] += 1
        if slow and moved:
            stopped_s[i] += dt
        stopped_flag[i] = slow and moved
        moved_flag[i] = moved or not slow
        hop_time_s[i, min(hop[k], last)] += dt
