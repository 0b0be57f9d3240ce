"""Safety monitors run on every step of every simulation, whatever the controller.

* **Collisions**: two vehicles on one path (same segment, or a follower and the rearmost vehicle
  of its next segment) closer front-to-front than a body length, i.e. bodies overlapping.
* **Headway violations**: the same pairs closer than the safety distance ``S``.
* **Conflicts**: two vehicles of crossing straight movements inside the conflict zone of one
  intersection at once. The conflict zone is the square where the two lanes' swept paths overlap
  around the collision point ``C`` (side = vehicle width); a vehicle occupies it from when its
  front reaches ``C - W/2`` until its rear passes ``C + W/2``, i.e. over ``L + W`` of travel: the
  "occupied portion of the wave" of paper Section III. (The whole 10 m box cannot be exclusive at
  lambda = 20 m: half a wave is 10 m, less than box plus body length.) Right turns merge into the
  crossing road and are checked as same-path pairs on the segment they merge into.
* **Minimum conflict gap** and **post-encroachment time (PET)**: for every vehicle entering a
  conflict zone after a vehicle of the crossing movement left it, the time between the one leaving
  and the other entering (:func:`post_encroachment_times`, one value per consecutive crossing
  pair); the minimum is ``min_conflict_gap_s`` (= ``pet_s_min``), the 1 % quantile ``pet_s_p01``,
  the share under 1 s ``pet_share_lt_1s``.

Conflicts and PET are judged on **continuous** occupancy (``pet_method = "interpolated"``): each
zone entry and exit is timed between the two samples that bracket it
(:class:`simulator_bridge.evaluation.zone_crossings.ZoneCrossings`), and a conflict is two crossing
intervals that overlap in time, seen at a sample or not. The sampled figures (both bodies
inside at one 0.1 s sample, PET exact to one step) are kept beside them as
``conflicts_sampled`` and ``pet_s_min_sampled``.

Each violating pair is counted once (when it starts); the minimum distances are kept too.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from agent.design.network import MovementKind, Network
from simulator_bridge.evaluation.zone_crossings import ZoneCrossings, overlapping_pairs
from simulator_bridge.plant import compiled as _compiled
from simulator_bridge.plant.grid import Observation

#: How :class:`SafetyReport`'s PET and conflicts are measured (``pet_method`` in the summary).
PET_METHOD = "interpolated"


def same_ids(a: np.ndarray, b: np.ndarray) -> bool:
    """Whether two id arrays are equal: ``np.array_equal``'s answer for arrays of one shape and
    dtype (another dtype counts as different), compared as bytes (~0.4 us against ~4 us; the
    episode and this monitor ask it every step)."""
    return a.shape == b.shape and a.dtype == b.dtype and a.tobytes() == b.tobytes()


@dataclass
class SafetyReport:
    """Counts and extremes of a run's safety monitors."""

    collisions: int = 0
    headway_violations: int = 0
    conflicts: int = 0
    min_front_gap_m: float = math.inf
    min_conflict_gap_s: float = math.inf
    events: list[dict[str, object]] = field(default_factory=list)
    #: Post-encroachment times [s] of every consecutive crossing pair (negative: overlap),
    #: from the interpolated zone intervals.
    pet_s: list[float] = field(default_factory=list)
    #: The same from the sampled occupancy (exact to one step) and its conflict count.
    pet_s_sampled: list[float] = field(default_factory=list)
    conflicts_sampled: int = 0
    #: Zone visits first seen inside (no sample before the entry; timed from that sample).
    zone_entries_unbracketed: int = 0
    #: On a road network: the least PET [s] per conflict kind (``crossing``: paths that cross,
    #: which the design gap ``g`` bounds; ``merging``: into one exit lane, where the PET is the
    #: following time gap at the merge point); empty on the grid (every conflict crosses).
    pet_s_min_by_kind: dict[str, float] = field(default_factory=dict)

    def as_dict(self) -> dict[str, object]:
        """JSON-ready summary (infinities as null)."""

        def fin(x: float) -> float | None:
            return None if not math.isfinite(x) else round(x, 4)

        return {
            "collisions": self.collisions,
            "headway_violations": self.headway_violations,
            "conflicts": self.conflicts,
            "min_front_gap_m": fin(self.min_front_gap_m),
            "min_conflict_gap_s": fin(self.min_conflict_gap_s),
            "pet_method": PET_METHOD,
            "pet_s_min": fin(min(self.pet_s, default=math.inf)),
            "pet_s_p01": fin(float(np.quantile(self.pet_s, 0.01)) if self.pet_s else math.inf),
            "pet_share_lt_1s": (
                round(float(np.mean(np.asarray(self.pet_s) < 1.0)), 6) if self.pet_s else None
            ),
            "pet_pairs": len(self.pet_s),
            "conflicts_sampled": self.conflicts_sampled,
            "pet_s_min_sampled": fin(min(self.pet_s_sampled, default=math.inf)),
            "zone_entries_unbracketed": self.zone_entries_unbracketed,
            **({"pet_s_min_by_kind": {k: fin(v) for k, v in sorted(
                self.pet_s_min_by_kind.items())}} if self.pet_s_min_by_kind else {}),
            "first_events": self.events[:20],
        }


class SafetyMonitor:
    """Checks every step; call :meth:`check` after each plant step, :meth:`finish` at the end."""

    def __init__(self, net: Network, length_m: float, width_m: float, headway_m: float) -> None:
        self.net = net
        self._init_counters(length_m, width_m, headway_m)
        n_mv = len(net.movements)
        self._mv_straight = np.array([m.kind == MovementKind.STRAIGHT for m in net.movements])
        self._mv_inter = np.array([m.intersection for m in net.movements], dtype=np.int64)
        self._mv_axis = np.array(
            [int(net.segments[m.from_segment].axis) for m in net.movements], dtype=np.int64
        )
        self._mv_conf = np.array([m.to_conflict_m for m in net.movements])
        assert n_mv == self._mv_straight.size
        # occupancy bookkeeping: vehicle -> (intersection, axis, t_in)
        self._occ: dict[int, tuple[int, int, float]] = {}
        self._intervals: list[tuple[int, int, float, float]] = []
        self._n_inter = len(net.intersections)
        self._axes = np.zeros(self._n_inter, dtype=np.int8)  # safety_scan's scratch
        self._mv_table = np.stack(
            [self._mv_straight.astype(np.int64), self._mv_inter, self._mv_axis]
        )
        self._sizes = np.array([length_m, width_m, headway_m], dtype=np.float64)
        self._no_merging = np.zeros(0, dtype=bool)
        self._occ_ids = np.zeros(0, dtype=np.int64)
        self.crossings = ZoneCrossings(net, length_m, width_m)
        #: Scan with the compiled kernel (:func:`simulator_bridge.evaluation.kernels.safety_scan`);
        #: False: the numpy reference :meth:`check_reference` (same counts and extremes).
        self.compiled = _compiled.AVAILABLE
        self._k: Any = _compiled.kernels("evaluation.kernels") if self.compiled else None

    def _init_counters(self, length_m: float, width_m: float, headway_m: float) -> None:
        self.length_m = length_m
        self.width_m = width_m
        self.headway_m = headway_m
        self.report = SafetyReport()
        self._coll_pairs: set[tuple[int, int]] = set()
        self._head_pairs: set[tuple[int, int]] = set()
        self._conf_pairs: set[tuple[int, int]] = set()

    def _event(self, kind: str, t: float, a: int, b: int, value: float) -> None:
        if len(self.report.events) < 200:
            self.report.events.append(
                {"kind": kind, "t_s": round(t, 3), "vehicles": [a, b], "value": round(value, 4)}
            )

    def check(self, obs: Observation) -> None:
        """Check one step's observation."""
        if not self.compiled:
            self.check_reference(obs)
            return
        self.crossings.add(obs)
        merging = obs.leader_merging
        if merging is None:
            if self._no_merging.size != obs.ids.size:
                self._no_merging = np.zeros(obs.ids.size, dtype=bool)
            merging = self._no_merging
        net = self.net
        n = obs.ids.size
        gap = np.empty(n)
        flags = np.empty(n, dtype=np.int8)
        occ = np.empty(n, dtype=np.bool_)
        min_gap, n_flag, n_occ, both = self._k.safety_scan(
            obs.leader, merging, obs.leader_s_m, obs.s_m, obs.move, obs.seg, net.length_m,
            net.move_length_m, self._mv_table, self._mv_conf, self._sizes, gap, flags, occ,
            self._axes,
        )
        rep = self.report
        if min_gap < rep.min_front_gap_m:
            rep.min_front_gap_m = float(min_gap)
        if n_flag:
            for bit, pairs, kind in ((1, self._coll_pairs, "collision"),
                                     (2, self._head_pairs, "headway")):
                rows = np.flatnonzero(flags & bit)
                self._count_pairs(obs, rows, gap[rows], pairs, kind)
        if both:
            rows = np.flatnonzero(occ)
            self._count_conflicts(obs, rows, obs.move[rows])
        if n_occ or self._occ:
            occ_ids = obs.ids[occ]
            if not same_ids(occ_ids, self._occ_ids):  # else no zone entered or left
                self._occ_ids = occ_ids
                self._track_occupancy(obs, occ)

    def _count_pairs(
        self, obs: Observation, rows: np.ndarray, gap: np.ndarray, pairs: set[tuple[int, int]],
        kind: str,
    ) -> None:
        """Count the new (follower, leader) pairs of ``rows`` closer than allowed."""
        rep = self.report
        for r, g in zip(rows, gap, strict=True):
            key = (int(obs.ids[r]), int(obs.ids[obs.leader[r]]))
            if key not in pairs:
                pairs.add(key)
                if kind == "collision":
                    rep.collisions += 1
                else:
                    rep.headway_violations += 1
                self._event(kind, obs.t_s, key[0], key[1], float(g))

    def _count_conflicts(self, obs: Observation, rows: np.ndarray, m: np.ndarray) -> None:
        """Count new crossing pairs among the conflict-zone occupants ``rows`` (movements m)."""
        if rows.size <= 1:
            return
        inter = self._mv_inter[m]
        axis = self._mv_axis[m]
        for i_id in np.unique(inter):
            sel = inter == i_id
            if np.unique(axis[sel]).size > 1:
                ids_h = obs.ids[rows[sel & (axis == 0)]]
                ids_v = obs.ids[rows[sel & (axis == 1)]]
                for a in ids_h:
                    for b in ids_v:
                        key = (int(a), int(b))
                        if key not in self._conf_pairs:
                            self._conf_pairs.add(key)
                            self.report.conflicts += 1
                            self._event("conflict", obs.t_s, key[0], key[1], float(i_id))

    def _track_occupancy(self, obs: Observation, occ: np.ndarray) -> None:
        """Open and close the conflict-zone occupancy intervals (minimum conflict gap)."""
        t = obs.t_s
        now_occ = set(obs.ids[occ].tolist())
        for vid in list(self._occ):
            if vid not in now_occ:
                i_id, ax, t_in = self._occ.pop(vid)
                self._intervals.append((i_id, ax, t_in, t))
        if now_occ:
            for r in np.flatnonzero(occ).tolist():
                vid = int(obs.ids[r])
                if vid not in self._occ:
                    m_i = int(obs.move[r])
                    self._occ[vid] = (int(self._mv_inter[m_i]), int(self._mv_axis[m_i]), t)

    def _check_following(self, obs: Observation) -> None:
        """Collisions and headway violations of every vehicle and its leader (numpy)."""
        rep = self.report
        # Pairs still in different lanes before a merge cannot overlap (see Observation).
        has = obs.leader >= 0
        if obs.leader_merging is not None:
            has &= ~obs.leader_merging
        if has.any():
            rows = np.flatnonzero(has)
            gap = obs.leader_s_m[rows] - obs.s_m[rows]
            rep.min_front_gap_m = min(rep.min_front_gap_m, float(gap.min()))
            for mask, pairs, kind in (
                (gap < self.length_m, self._coll_pairs, "collision"),
                (gap < self.headway_m - 1e-9, self._head_pairs, "headway"),
            ):
                if mask.any():
                    self._count_pairs(obs, rows[mask], gap[mask], pairs, kind)

    def check_reference(self, obs: Observation) -> None:
        """:meth:`check` in numpy (the reference the compiled scan is tested against)."""
        self.crossings.add_reference(obs)
        self._check_following(obs)
        # Conflict zones.
        mv = obs.move
        in_box = (mv >= 0) & (obs.s_m < -self.net.length_m[obs.seg])
        occ = np.zeros(obs.ids.size, dtype=bool)
        if in_box.any():
            rows = np.flatnonzero(in_box)
            m = mv[rows]
            st = self._mv_straight[m]
            rows, m = rows[st], m[st]
            prog = obs.s_m[rows] + self.net.length_m[obs.seg[rows]] + self.net.move_length_m[m]
            c = self._mv_conf[m]
            inside = (prog >= c - self.width_m / 2) & (prog <= c + self.width_m / 2 + self.length_m)
            occ[rows[inside]] = True
            self._count_conflicts(obs, rows[inside], m[inside])
        # Occupancy intervals for the minimum conflict gap.
        self._track_occupancy(obs, occ)

    def finish(self, t_end_s: float) -> SafetyReport:
        """Close open intervals and compute the minimum conflict gap."""
        for _vid, (i_id, ax, t_in) in self._occ.items():
            self._intervals.append((i_id, ax, t_in, t_end_s))
        self._occ.clear()
        rep = self.report
        rep.pet_s_sampled = post_encroachment_times(self._intervals)
        rep.conflicts_sampled = rep.conflicts
        cont = self.crossings.finish(t_end_s)
        ivs = [(i, ax, t_in, t_out) for i, ax, t_in, t_out, _v in cont]
        rep.pet_s = post_encroachment_times(ivs)
        rep.min_conflict_gap_s = min(rep.pet_s, default=math.inf)
        rep.zone_entries_unbracketed = self.crossings.entries_unbracketed
        # a conflict: crossing visits that overlap in time, or a pair seen inside together at
        # a sample (the same pair unless a visit had no duration), each vehicle pair once
        for a, b, i_id, t in overlapping_pairs(ivs):
            h, v = (a, b) if cont[a][1] == 0 else (b, a)
            key = (cont[h][4], cont[v][4])
            if key not in self._conf_pairs:
                self._conf_pairs.add(key)
                rep.conflicts += 1
                self._event("conflict", t, key[0], key[1], float(i_id))
        return rep


def post_encroachment_times(intervals: list[tuple[int, int, float, float]]) -> list[float]:
    """PET [s] per consecutive crossing pair from occupancy intervals
    ``(intersection, axis, t_in_s, t_out_s)`` of conflict zones.

    For each interval, in order of entry per intersection, the PET is its ``t_in`` minus the
    latest ``t_out`` of an earlier-entering interval of the other axis (negative when the two
    overlapped); intervals with no crossing predecessor give none.
    """
    by_inter: dict[int, list[tuple[float, float, int]]] = {}
    for i_id, ax, t_in, t_out in intervals:
        by_inter.setdefault(i_id, []).append((t_in, t_out, ax))
    out: list[float] = []
    for ivs in by_inter.values():
        ivs.sort()
        last_out = {0: -math.inf, 1: -math.inf}
        for t_in, t_out, ax in ivs:
            other = 1 - ax
            if math.isfinite(last_out[other]):
                out.append(t_in - last_out[other])
            last_out[ax] = max(last_out[ax], t_out)
    return out
