"""Continuous occupancy of the conflict zones: entry and exit times between samples.

The safety monitor (:mod:`simulator_bridge.evaluation.safety`) samples the plant once per step; a
vehicle's
time in a conflict zone read off the samples is exact to one step ``dt`` only, and two vehicles
can overlap in a zone between two samples without ever being seen inside together. This module
times every crossing of a zone boundary between the two samples that bracket it:

* a vehicle on a straight movement ``m`` occupies the conflict zone of ``m`` while its front's
  progress ``p`` through the box (0 at the stop line of the approach) lies in
  ``[C - W/2, C + W/2 + L]`` (``C`` the collision point of the movement, ``W`` the vehicle width,
  ``L`` its length: the zone of :mod:`simulator_bridge.evaluation.safety`);
* between two consecutive samples ``(t0, p0, v0)`` and ``(t1, p1, v1)`` the progress is the cubic
  Hermite interpolant of the positions and speeds (:func:`hermite_crossing_time`). The plant's
  vehicles move with constant jerk (Kuramoto, a cubic in time) or constant acceleration (human
  drivers, a quadratic) over a step, and a cubic with the same end positions and speeds is the
  Hermite interpolant, so the crossing time is exact up to the root finder's tolerance (unless the
  plant clipped a speed at zero within the step);
* each vehicle's zone visit is one interval ``(intersection, axis, t_in, t_out)``; a **conflict**
  is two intervals of crossing axes at one intersection that overlap in time
  (:func:`overlapping_pairs`), and the post-encroachment times come from the same intervals
  (:func:`simulator_bridge.evaluation.safety.post_encroachment_times`).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from agent.arrays import FloatArray, IntArray
from agent.design.network import MovementKind, Network
from simulator_bridge.plant import compiled as _compiled
from simulator_bridge.plant.grid import Observation

#: Bisection steps of :func:`hermite_crossing_time` (2^-50 of a step: far below a nanosecond).
BISECTION_STEPS = 50

__all__ = [
    "BISECTION_STEPS",
    "ZoneCrossings",
    "hermite_crossing_time",
    "overlapping_pairs",
]


def _hermite(s: FloatArray, p0: FloatArray, v0h: FloatArray, p1: FloatArray,
             v1h: FloatArray) -> FloatArray:
    s2 = s * s
    s3 = s2 * s
    return ((2 * s3 - 3 * s2 + 1) * p0 + (s3 - 2 * s2 + s) * v0h
            + (-2 * s3 + 3 * s2) * p1 + (s3 - s2) * v1h)


def hermite_crossing_time(
    t0_s: FloatArray, p0_m: FloatArray, v0_mps: FloatArray,
    t1_s: FloatArray, p1_m: FloatArray, v1_mps: FloatArray, threshold_m: FloatArray,
) -> FloatArray:
    """Time [s] at which the cubic Hermite interpolant of ``(t0, p0, v0)`` and ``(t1, p1, v1)``
    reaches ``threshold_m`` (elementwise; needs ``p0 < threshold <= p1``). Bisection on the
    interval, so a root inside it is always found; ``t1`` where ``t1 <= t0``."""
    t0 = np.asarray(t0_s, dtype=np.float64)
    t1 = np.asarray(t1_s, dtype=np.float64)
    h = t1 - t0
    p0 = np.asarray(p0_m, dtype=np.float64)
    p1 = np.asarray(p1_m, dtype=np.float64)
    v0h = np.asarray(v0_mps, dtype=np.float64) * h
    v1h = np.asarray(v1_mps, dtype=np.float64) * h
    thr = np.asarray(threshold_m, dtype=np.float64)
    lo = np.zeros_like(p0)
    hi = np.ones_like(p0)
    for _ in range(BISECTION_STEPS):
        mid = 0.5 * (lo + hi)
        below = _hermite(mid, p0, v0h, p1, v1h) < thr
        lo = np.where(below, mid, lo)
        hi = np.where(below, hi, mid)
    return np.where(h > 0, t0 + hi * h, t1)


def overlapping_pairs(
    intervals: list[tuple[int, int, float, float]],
) -> list[tuple[int, int, int, float]]:
    """Pairs ``(i, j, intersection, t_overlap_start)`` of intervals (indices into
    ``intervals`` = ``(intersection, axis, t_in, t_out)``) of crossing axes at one intersection
    that overlap in time (``max(t_in) < min(t_out)``)."""
    by_inter: dict[int, list[int]] = {}
    for k, iv in enumerate(intervals):
        by_inter.setdefault(iv[0], []).append(k)
    out: list[tuple[int, int, int, float]] = []
    for inter, ks in by_inter.items():
        ks.sort(key=lambda k: intervals[k][2])
        active: list[int] = []
        for k in ks:
            _, ax, t_in, _t_out = intervals[k]
            active = [a for a in active if intervals[a][3] > t_in]
            out.extend((a, k, inter, t_in) for a in active if intervals[a][1] != ax)
            active.append(k)
    return out


class ZoneCrossings:
    """Per-step tracker of the conflict-zone intervals of every vehicle (module docstring).

    Call :meth:`add` with every observation of a run (in time order) and :meth:`finish` at the
    end; the intervals are ``(intersection, axis, t_in_s, t_out_s, vehicle)``."""

    def __init__(self, net: Network, length_m: float, width_m: float) -> None:
        self.net = net
        mv = net.movements
        self._straight = np.array([m.kind == MovementKind.STRAIGHT for m in mv], dtype=bool)
        self._inter = np.array([m.intersection for m in mv], dtype=np.int64)
        self._axis = np.array([int(net.segments[m.from_segment].axis) for m in mv],
                              dtype=np.int64)
        self._from = np.array([m.from_segment for m in mv], dtype=np.int64)
        conf = np.array([m.to_conflict_m for m in mv], dtype=np.float64)
        self._lo = np.where(self._straight, conf - width_m / 2, np.inf)
        self._hi = np.where(self._straight, conf + width_m / 2 + length_m, np.inf)
        self._n = 0
        self._t = np.zeros(0)
        self._seg = np.zeros(0, dtype=np.int64)
        self._move = np.zeros(0, dtype=np.int64)
        self._s = np.zeros(0)
        self._v = np.zeros(0)
        self._open: dict[int, tuple[int, int, float]] = {}
        self.intervals: list[tuple[int, int, float, float, int]] = []
        #: zone visits whose entry had no bracketing sample (the vehicle first seen inside)
        self.entries_unbracketed = 0
        #: Scan with the compiled kernel
        #: (:func:`simulator_bridge.evaluation.zone_kernels.zone_scan`);
        #: False: the numpy reference :meth:`add_reference` (same intervals).
        self.compiled = _compiled.AVAILABLE
        self._k: Any = _compiled.kernels("evaluation.zone_kernels") if self.compiled else None

    def _grow(self, n: int) -> None:
        if n <= self._n:
            return
        size = max(n, 2 * self._n, 64)
        pad = size - self._n
        self._t = np.concatenate([self._t, np.full(pad, np.nan)])
        self._seg = np.concatenate([self._seg, np.full(pad, -1, dtype=np.int64)])
        self._move = np.concatenate([self._move, np.full(pad, -1, dtype=np.int64)])
        self._s = np.concatenate([self._s, np.zeros(pad)])
        self._v = np.concatenate([self._v, np.zeros(pad)])
        self._n = size

    def _close_unseen(self, t_s: float, seen: IntArray) -> None:
        """Close at ``t_s`` the open visits of vehicles not in ``seen`` (in or crossing a zone at
        this sample): a vehicle taken out of the plant, or a state the plant replaced."""
        keep = set(seen.tolist())
        for v in [v for v in self._open if v not in keep]:
            i_id, ax, start = self._open.pop(v)
            self.intervals.append((i_id, ax, start, max(t_s, start), v))

    def _begin(self, obs: Observation) -> bool:
        """Whether ``obs`` has vehicles to scan (the buffers then sized for its ids); without
        any, the open visits are closed at its time."""
        ids = obs.ids
        if not ids.size:
            if self._open:
                self._close_unseen(obs.t_s, ids)
            return False
        self._grow(int(ids.max()) + 1)
        return True

    def add(self, obs: Observation) -> None:
        """Time the zone entries and exits between the previous observation and ``obs``."""
        if not self.compiled:
            self.add_reference(obs)
            return
        if not self._begin(obs):
            return
        ids = obs.ids
        net = self.net
        n = ids.size
        near, row = np.empty(n, dtype=np.int64), np.empty(n, dtype=np.int64)
        flag = np.empty(n, dtype=np.int8)
        t_in, t_out = np.empty(n), np.empty(n)
        n_near, n_ev = self._k.zone_scan(
            ids, obs.seg, obs.move, obs.s_m, obs.v_mps, float(obs.t_s), self._straight,
            self._from, self._lo, self._hi, net.length_m, net.move_length_m, self._t, self._seg,
            self._move, self._s, self._v, BISECTION_STEPS, near, row, flag, t_in, t_out,
        )
        if self._open:
            self._close_unseen(obs.t_s, near[:n_near])
        if n_ev:
            self._events(obs, row[:n_ev], flag[:n_ev], t_in[:n_ev], t_out[:n_ev])

    def add_reference(self, obs: Observation) -> None:
        """:meth:`add` in numpy (the reference the compiled scan is tested against)."""
        if not self._begin(obs):
            return
        ids = obs.ids
        mv = obs.move
        net = self.net
        t1 = float(obs.t_s)
        cand = np.flatnonzero(mv >= 0)
        cand = cand[self._straight[mv[cand]]]
        m = mv[cand]
        vid = ids[cand]
        seg = obs.seg[cand]
        base = net.length_m[seg] + net.move_length_m[m]
        p1 = obs.s_m[cand] + base
        lo, hi = self._lo[m], self._hi[m]
        seen = np.isfinite(self._t[vid])
        same = seen & (self._move[vid] == m) & (self._seg[vid] == seg)
        came = seen & ~same & (self._seg[vid] == self._from[m])
        bracket = same | came
        p0 = np.where(same, self._s[vid] + base, np.where(came, self._s[vid], lo - 1.0))
        near = (p1 >= lo) & ~(bracket & (p0 >= hi))
        enter = bracket & (p0 < lo)
        leave = p1 >= hi
        ev = np.flatnonzero(near & (enter | leave | ~bracket))
        if self._open:
            self._close_unseen(t1, vid[near])
        if ev.size:
            t0 = np.where(bracket[ev], self._t[vid[ev]], t1)
            v0, v1 = self._v[vid[ev]], obs.v_mps[cand[ev]]
            t1a = np.full(ev.size, t1)
            t_in = hermite_crossing_time(t0, p0[ev], v0, t1a, p1[ev], v1, lo[ev])
            t_out = hermite_crossing_time(t0, p0[ev], v0, t1a, p1[ev], v1, hi[ev])
            flag = (np.where(enter[ev], 1, 0) | np.where(leave[ev], 2, 0)
                    | np.where(bracket[ev], 4, 0)).astype(np.int8)
        self._t[ids] = t1
        self._seg[ids] = obs.seg
        self._move[ids] = mv
        self._s[ids] = obs.s_m
        self._v[ids] = obs.v_mps
        if ev.size:
            self._events(obs, cand[ev], flag, t_in, t_out)

    def _events(self, obs: Observation, rows: IntArray, flag: NDArray[np.int8],
                t_in: FloatArray, t_out: FloatArray) -> None:
        """Open and close the zone visits of one sample's events (flags: 1 entered, 2 left,
        4 bracketed by a previous sample)."""
        t1 = float(obs.t_s)
        for k in range(rows.size):
            r = int(rows[k])
            v = int(obs.ids[r])
            f = int(flag[k])
            if v not in self._open:
                if f & 1:
                    start = float(t_in[k])
                elif not f & 2:
                    # inside without a sample before its entry (e.g. first seen there)
                    self.entries_unbracketed += 1
                    start = t1
                else:
                    continue  # past the zone, never seen in it
                mk = int(obs.move[r])
                self._open[v] = (int(self._inter[mk]), int(self._axis[mk]), start)
            if f & 2:
                i_id, ax, start = self._open.pop(v)
                end = float(t_out[k]) if f & 4 else t1
                self.intervals.append((i_id, ax, start, max(end, start), v))

    def finish(self, t_end_s: float) -> list[tuple[int, int, float, float, int]]:
        """Close the intervals still open at ``t_end_s`` and return every interval."""
        for v, (i_id, ax, start) in self._open.items():
            self.intervals.append((i_id, ax, start, max(t_end_s, start), v))
        self._open.clear()
        return self.intervals
