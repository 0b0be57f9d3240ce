"""Box admission (pure numpy): the conflict points of a box (crossings of straight flows, merges
of right turns), each vehicle's predicted occupancy of them, the first-come admission gate that
keeps the design gap between admitted passages, and the optional merge projection (see
:mod:`agent.safety.supervisor`).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from agent.arrays import BoolArray, FloatArray, IntArray
from agent.counters import Counters
from agent.design.network import Network
from agent.safety.conflict_zones import (
    ConflictZone,
    conflict_zones,
    merge_progress_m,
    movement_between,
    occupancy_interval,
)
from agent.safety.safe_following import SupervisorParams, stop_distance_m

# ---------------------------------------------------------------------------------------------
# Conflict points of a box and admission
# ---------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class FleetStep:
    """What the supervisor sees of the batch at one step: time [s] and step [s], and per row
    the vehicle id, segment, movement (-1 before a box), next segment, state ``(s, v, a)``,
    leader row (-1 none) and its position in the row's frame [m], and the vehicle's planned
    positions (own frame) at ``t + k dt``, ``k = 1..H``, or None."""

    t_s: float
    dt_s: float
    ids: IntArray
    seg: IntArray
    move: IntArray
    next_seg: IntArray
    state: FloatArray
    leader: IntArray
    leader_s_m: FloatArray
    plans: list[FloatArray | None]
    """Each row's last plan (read by box admission only; may be empty when it is off)."""


@dataclass(frozen=True)
class Passage:
    """A vehicle's predicted passage through its box: occupancy intervals per conflict point
    (absolute times) and its planned box progress ``prog_m[k]`` at ``t_s + k dt_s``."""

    move: int
    intervals: dict[int, tuple[float, float]]
    t_s: float
    dt_s: float
    prog_m: FloatArray
    #: Admission order (earlier admitted: smaller; -1 not admitted).
    order: int = -1

    def at(self, t: float) -> tuple[float, float]:
        """Predicted box progress [m] and speed [m/s] at time ``t`` (held at the plan's last
        speed beyond it)."""
        x = self.prog_m
        k = (t - self.t_s) / self.dt_s
        n = x.size
        v_end = (x[-1] - x[-2]) / self.dt_s if n >= 2 else 0.0
        if k >= n - 1:
            return float(x[-1] + v_end * (k - (n - 1)) * self.dt_s), float(max(v_end, 0.0))
        k = max(k, 0.0)
        i = int(k)
        f = k - i
        v = (x[i + 1] - x[i]) / self.dt_s
        return float(x[i] + f * (x[i + 1] - x[i])), float(max(v, 0.0))


@dataclass
class GateReport(Counters):
    """Counters of the supervisor over a run."""

    holds: int = 0  # vehicle-steps held before a stop line
    held_vehicles: set[int] = field(default_factory=set)
    spillback_holds: int = 0  # holds because the exit had no room
    interventions: int = 0  # vehicle-steps whose jerk the car-following rule lowered
    forced_admissions: int = 0  # vehicles admitted although in conflict (could not stop)
    revoked: int = 0  # admissions withdrawn (the passage no longer fitted; it could still stop)


class BoxGate:
    """Admission of vehicles into boxes (first come, predicted intervals, design gap)."""

    def __init__(self, net: Network, params: SupervisorParams, length_m: float, width_m: float):
        self.net = net
        self.params = params
        self.length_m = length_m
        self.zones = conflict_zones(net, length_m, width_m, params.headway_m)
        self._crossing = {z.point: z.crossing for zs in self.zones for z in zs}
        # Box progress a front must pass for the body to have cleared the movement's conflict
        # points (crossing zones; a turn: the box exit plus a body length).
        self._clear_m = [
            max([z.leave_m for z in zs if z.crossing]
                or [float(net.move_length_m[m]) + length_m])
            for m, zs in enumerate(self.zones)
        ]
        self._merge_at = {(z.point, m): z.enter_m for m, zs in enumerate(self.zones) for z in zs}
        #: vehicle -> its admitted passage
        self.admitted: dict[int, Passage] = {}
        self._order = 0
        self.report = GateReport()

    def forget(self, vehicle_id: int) -> None:
        """Drop a vehicle that left the network."""
        self.admitted.pop(int(vehicle_id), None)

    def _passage(
        self,
        move: int,
        plan: FloatArray | None,
        prog: float,
        v: float,
        t_s: float,
        dt: float,
        order: int = -1,
    ) -> Passage:
        if plan is None:
            plan = np.asarray(prog + v * dt * np.arange(1, 51), dtype=np.float64)
        iv: dict[int, tuple[float, float]] = {}
        for z in self.zones[move]:
            t_in, t_out = occupancy_interval(plan, prog, z.enter_m, z.leave_m, dt)
            iv[z.point] = (t_s + t_in, t_s + t_out)
        return Passage(move, iv, t_s, dt, np.concatenate([[prog], plan]), order)

    def _conflicts(
        self,
        vid: int,
        cand: Passage,
        y_of: Callable[[int, int], float | None],
        row_of: dict[int, int],
        d_em: FloatArray,
    ) -> bool:
        """Whether ``cand`` (vehicle ``vid``) conflicts with a passage admitted before it.

        Crossing points: the occupancy intervals keep the design gap. Merge points: whichever of
        the two is admitted later goes second: it must already satisfy the car-following
        invariant towards the other along the shared lane (then the car-following rule keeps it
        there through the merge, see :meth:`step`)."""
        gap = self.params.gap_s
        s_hw = self.params.headway_m + self.params.headway_margin_m
        j = row_of.get(vid)
        for other, pas in self.admitted.items():
            if other == vid or pas.move == cand.move:
                continue
            if cand.order >= 0 and pas.order > cand.order:
                continue  # admitted after it: they yield to it
            for pt, (a0, a1) in cand.intervals.items():
                b = pas.intervals.get(pt)
                if b is None:
                    continue
                b0, b1 = b
                if b1 == -math.inf or a1 == -math.inf:  # one has left that point
                    continue
                if self._crossing[pt]:
                    if a0 < b1 + gap and b0 < a1 + gap:
                        return True
                    continue
                k = row_of.get(other)
                if j is None or k is None:
                    continue
                yj, yk = y_of(j, pt), y_of(k, pt)
                if yj is None or yk is None or not (math.isfinite(yj) and math.isfinite(yk)):
                    continue
                # The candidate goes second: it must already keep the invariant behind it.
                if yj + float(d_em[j]) + s_hw > yk + float(d_em[k]) or yj + s_hw > yk:
                    return True
        return False

    def step(self, fleet: FleetStep) -> GateStep:
        """Admit or hold the vehicles approaching boxes.
        Vehicles inside a box are admitted implicitly (their passages are refreshed from their
        plans, so later requests see where they really are). An admitted vehicle that can still
        stop is checked again every step against the vehicles admitted before it, and held if
        its passage no longer fits (the others were slowed). Returns the held mask and the
        merge pairs whose follower must keep the car-following invariant to its leader-to-be.
        """
        n = fleet.ids.size
        held = np.zeros(n, dtype=bool)
        if n == 0:
            return GateStep(held, np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros(0))
        fr = _GateFrame.of(fleet, self.net, self.params, self._merge_at)
        self._refresh_in_box(fleet, fr)
        for _key, j, m, pas in self._requests(fleet, fr):
            self._decide(fleet, fr, j, m, pas, held)
        fol, led, pos = self._merge_pairs(fleet, fr)
        return GateStep(
            held, np.asarray(fol, np.int64), np.asarray(led, np.int64), np.asarray(pos)
        )

    def _refresh_in_box(self, fleet: FleetStep, fr: _GateFrame) -> None:
        """Refresh the passages of the vehicles inside a box (forced: they cannot stop)."""
        ids, move, plans = fleet.ids, fleet.move, fleet.plans
        for j in np.flatnonzero(fr.in_box).tolist():
            m = int(move[j])
            off = float(fr.length[j] + self.net.move_length_m[m])
            pl = plans[j]
            old = self.admitted.get(int(ids[j]))
            self.admitted[int(ids[j])] = self._passage(
                m, None if pl is None else pl + off, float(fr.s[j]) + off, float(fr.v[j]),
                fleet.t_s, fleet.dt_s,
                order=old.order if old is not None and old.move == m else self._next_order(),
            )

    def _requests(
        self, fleet: FleetStep, fr: _GateFrame
    ) -> list[tuple[float, int, int, Passage]]:
        """Requests: approaching vehicles about to lose a comfortable stop before the line, as
        ``(key, row, movement, passage)``; admitted ones first (in admission order), then new
        requests by predicted entry."""
        p = self.params
        s, v = fr.s, fr.v
        x_hold = -p.hold_margin_m
        reach = s + fr.d_comf + v * (p.admission_lead_steps * fleet.dt_s)
        asking = fr.approach & (fr.nxt_move >= 0) & (reach >= x_hold)
        reqs: list[tuple[float, int, int, Passage]] = []
        for j in np.flatnonzero(asking).tolist():
            vid = int(fleet.ids[j])
            m = int(fr.nxt_move[j])
            got = self.admitted.get(vid)
            keep = got is not None and got.move == m
            pas = self._passage(
                m, fleet.plans[j], float(s[j]), float(v[j]), fleet.t_s, fleet.dt_s,
                order=got.order if keep and got is not None else -1,
            )
            first = min((t0 for t0, _ in pas.intervals.values()), default=math.inf)
            reqs.append((-1.0 if keep else first, j, m, pas))
        reqs.sort(key=lambda r: (r[3].order < 0, r[3].order if r[3].order >= 0 else r[0]))
        return reqs

    def _room_ok(self, fleet: FleetStep, fr: _GateFrame, j: int, m: int) -> bool:
        """Whether row ``j``'s leader leaves it room to clear the conflict zones of ``m``."""
        p = self.params
        lj = int(fleet.leader[j])
        if lj >= 0 and int(fleet.seg[lj]) == int(fleet.seg[j]) and not fr.in_box[lj]:
            # Its leader is before the same stop line: the leader asked for room itself.
            got_l = self.admitted.get(int(fleet.ids[lj]))
            return got_l is not None and got_l.move == int(fr.nxt_move[lj])
        if lj >= 0:
            # Room: the leader lets it clear its conflict zones. While it could still stop
            # later, a leader moving on (not a queue) or already beyond is enough; at its
            # last chance to stop, the leader's emergency stop point must be beyond.
            s, v, d_em = fr.s, fr.v, fr.d_em
            clear = self._clear_m[m]
            room_l = float(fleet.leader_s_m[j]) - p.headway_m
            if float(s[j] + d_em[j] + 2.0 * v[j] * fleet.dt_s) > 0.0:
                return room_l + float(d_em[lj]) >= clear
            return room_l >= clear or float(v[lj]) >= p.room_speed_mps
        return True

    def _decide(
        self, fleet: FleetStep, fr: _GateFrame, j: int, m: int, pas: Passage, held: BoolArray
    ) -> None:
        """Admit row ``j``'s request ``pas`` (or keep its admission), or hold it (``held[j]``)
        while it can still stop before the line; count what was done."""
        vid = int(fleet.ids[j])
        was = pas.order >= 0
        room_ok = self._room_ok(fleet, fr, j, m)
        ok = room_ok and not self._conflicts(vid, pas, fr.y_of, fr.row_of, fr.d_em)
        # (to the stop line itself: a vehicle already held keeps its invariant to x_hold only
        # up to rounding)
        can_stop = float(fr.s[j] + fr.d_em[j]) <= 0.0
        if ok or not can_stop:
            if not ok and not was:
                self.report.forced_admissions += 1
            self.admitted[vid] = pas if was else Passage(
                pas.move, pas.intervals, pas.t_s, pas.dt_s, pas.prog_m, self._next_order()
            )
        else:
            if was:
                self.report.revoked += 1
            self.admitted.pop(vid, None)
            held[j] = True
            self.report.holds += 1
            self.report.held_vehicles.add(vid)
            if not room_ok:
                self.report.spillback_holds += 1

    def _merge_pairs(
        self, fleet: FleetStep, fr: _GateFrame
    ) -> tuple[list[int], list[int], list[float]]:
        """Merge pairs: the later of two admitted vehicles of one merge point keeps the
        car-following invariant to the earlier one until the plant has them in one lane."""
        fol: list[int] = []
        led: list[int] = []
        pos: list[float] = []
        row_of = fr.row_of
        for pt, members in self._merge_members().items():
            rows = [(pas.order, row_of[vid], pas.move) for vid, pas in members if vid in row_of]
            rows.sort()
            for (_o1, r1, m1), (_o2, r2, m2) in zip(rows, rows[1:], strict=False):
                if m1 == m2 or int(fleet.leader[r2]) == r1:
                    continue
                y1, y2 = fr.y_of(r1, pt), fr.y_of(r2, pt)
                if y1 is None or y2 is None or not (math.isfinite(y1) and math.isfinite(y2)):
                    continue
                fol.append(r2)
                led.append(r1)
                pos.append(float(fr.s[r2]) + (y1 - y2))
        return fol, led, pos

    def _next_order(self) -> int:
        self._order += 1
        return self._order

    def _merge_members(self) -> dict[int, list[tuple[int, Passage]]]:
        out: dict[int, list[tuple[int, Passage]]] = {}
        for vid, pas in self.admitted.items():
            for pt, (_t0, t1) in pas.intervals.items():
                if not self._crossing[pt] and t1 != -math.inf:
                    out.setdefault(pt, []).append((vid, pas))
        return out


@dataclass(frozen=True)
class _GateFrame:
    """What :meth:`BoxGate.step` derives from a :class:`FleetStep` once per step: the state
    columns, box and approach masks, the movement each row takes next, the box progress of
    rows past their stop line (frame of the segment entered by ``move``), the emergency and
    comfortable stop distances, and the row of each vehicle id."""

    net: Network
    merge_at: dict[tuple[int, int], float]
    s: FloatArray
    v: FloatArray
    length: FloatArray
    in_box: BoolArray
    approach: BoolArray
    nxt_move: IntArray
    cur_move: IntArray
    prog_past: FloatArray
    d_em: FloatArray
    d_comf: FloatArray
    row_of: dict[int, int]

    @classmethod
    def of(
        cls,
        fleet: FleetStep,
        net: Network,
        p: SupervisorParams,
        merge_at: dict[tuple[int, int], float],
    ) -> _GateFrame:
        seg, move, state = fleet.seg, fleet.move, fleet.state
        s, v, a = state[:, 0], state[:, 1], state[:, 2]
        length = net.length_m[seg]
        in_box = (move >= 0) & (s < -length)
        cur_move = np.where(move >= 0, move, -1)
        return cls(
            net=net,
            merge_at=merge_at,
            s=s,
            v=v,
            length=length,
            in_box=in_box,
            approach=(~in_box) & (fleet.next_seg >= 0),
            nxt_move=movement_between(net, seg, fleet.next_seg),
            cur_move=cur_move,
            prog_past=s + length + net.move_length_m[np.maximum(cur_move, 0)],
            d_em=stop_distance_m(v, a, p.emergency_decel_mps2, p.emergency_jerk_mps3),
            d_comf=stop_distance_m(v, a, p.comfort_decel_mps2, p.comfort_jerk_mps3),
            row_of={int(i): j for j, i in enumerate(fleet.ids.tolist())},
        )

    def y_of(self, j: int, pt: int) -> float | None:
        """Position of row ``j`` along the shared lane of merge point ``pt`` (0 = merge)."""
        inter = pt // 2
        movements = self.net.movements
        mn = int(self.nxt_move[j])
        if self.approach[j] and mn >= 0 and movements[mn].intersection == inter:
            return float(self.s[j]) - self.merge_at.get((pt, mn), math.nan)
        m = int(self.cur_move[j])
        if m >= 0 and movements[m].intersection == inter:
            return float(self.prog_past[j]) - self.merge_at.get((pt, m), math.nan)
        return None


@dataclass(frozen=True)
class GateStep:
    """One step of :meth:`BoxGate.step`: held rows, and merge pairs (follower row, leader row,
    the leader's front in the follower's frame [m])."""

    held: BoolArray
    merge_follower: IntArray
    merge_leader: IntArray
    merge_leader_s_m: FloatArray


def merge_projection(
    net: Network,
    merge_at: dict[tuple[int, int], float],
    seg: IntArray,
    move: IntArray,
    next_seg: IntArray,
    s_m: FloatArray,
    leader: IntArray,
    window_m: float,
    past_m: float,
) -> tuple[IntArray, IntArray, FloatArray]:
    """Virtual leaders across a merge: the vehicles of a right turn and of the straight movement
    into the same exit are projected onto the exit lane (``y``: distance past the merge point,
    :func:`conflict_zones`); each one within ``[-window_m, past_m]`` follows the vehicle just
    ahead of it in ``y`` when that one comes by the other movement (the same movement is the
    plant's own leader). Returns follower rows, leader rows and the leader's front in the
    follower's frame, so that the car-following rule holds through the merge."""
    length = net.length_m[seg]
    in_box = (move >= 0) & (s_m < -length)
    nxt = movement_between(net, seg, next_seg)
    groups: dict[int, list[tuple[float, int, int]]] = {}
    for j in range(seg.size):
        if not in_box[j] and nxt[j] >= 0:
            m, prog = int(nxt[j]), float(s_m[j])
        elif move[j] >= 0:
            m = int(move[j])
            prog = float(s_m[j] + length[j] + net.move_length_m[m])
        else:
            continue
        inter = net.movements[m].intersection
        for pt in (2 * inter + 1,):
            at = merge_at.get((pt, m))
            if at is None:
                continue
            y = prog - at
            if -window_m <= y <= past_m:
                groups.setdefault(pt, []).append((y, j, m))
    fol: list[int] = []
    led: list[int] = []
    pos: list[float] = []
    for members in groups.values():
        members.sort(reverse=True)
        for (y1, r1, m1), (y2, r2, m2) in zip(members, members[1:], strict=False):
            if m1 == m2 or int(leader[r2]) == r1:
                continue
            fol.append(r2)
            led.append(r1)
            pos.append(float(s_m[r2]) + (y1 - y2))
    return np.asarray(fol, np.int64), np.asarray(led, np.int64), np.asarray(pos, np.float64)


__all__ = [
    "BoxGate",
    "ConflictZone",
    "FleetStep",
    "GateReport",
    "GateStep",
    "Passage",
    "conflict_zones",
    "merge_progress_m",
    "merge_projection",
    "movement_between",
    "occupancy_interval",
]
