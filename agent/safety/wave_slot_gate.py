"""The grant gate of ``kuramoto-slots`` (issue 22): a vehicle crosses its stop line only on a
grant it can meet, whatever the slot clock's settings (pure numpy, no I/O).

The scheduler (:mod:`agent.safety.wave_slot_reservation`) guarantees PET >= ``g`` at the
conflict points *for vehicles that cross on their granted instants*: two crossing vehicles on
different instants of one box are at least one period ``P = (lambda/2)/v_d`` apart at the stop
line, and at the design speed each holds the conflict zone (front at ``C - W/2`` to rear at
``C + W/2``, the safety monitor's zone) for ``o = (W + L)/v_d``, so their PET is at least
``P - o``. The gate makes that premise a rule instead of a hope. Each step, for every vehicle
before the stop line of a box that can still stop there (the supervisor's jerk-limited
emergency stop, :func:`~agent.safety.safe_following.stop_distance_m`, ends before the line
less the hold margin), it predicts the zone interval from the vehicle's state (speeding up at
``reach_accel_mps2`` to ``v_d`` if slower, else at its speed; a vehicle's emergency stopping
point is about 1.2 s before its line at ``v_d``, so this is short-range) and **holds it at its
line** (the supervisor's virtual obstacle, enforced by its car-following rule) unless

* **grant**: the interval lies inside its granted instant's nominal interval widened by the
  tolerance ``tau = (P - o - g)/2`` on each side (``extra`` more periods at the end for a slow
  crossing's extra instants): two vehicles each inside their own instant's window keep
  ``P - o - 2 tau = g``;
* **exit room**: its leader's *comfortable* stop point (the supervisor's comfort profile,
  less the headway) lies a body length beyond the conflict zone: a queue forming ahead of it
  cannot stop it inside the zone (a leader's emergency stop still can, on the shipped
  one-crest spacing; then the foe rule holds the foes that can still stop);
* **foes**: it keeps PET >= ``g`` (either order) to every crossing straight vehicle of the same
  box that is *committed* (past its own stopping point) or inside the conflict zone, judged on
  the same predicted intervals (entries at the earliest: speeding up at the tracker's limit;
  exits at the latest: at the speed it has now), a foe standing inside predicted to stay;
* **merges**: its pass through the box's exit (front at the far side until its rear is a
  headway past it) does not overlap that of a committed or in-box vehicle merging into the
  same exit from the other approach (a right turn and a straight: neither is the other's
  leader before the merge, so the car-following rule cannot separate them).

A vehicle past its stopping point is committed: it is never held (holding it would stop it in
the box) and it keeps its instant; the gate holds its foes instead. What it cannot
guarantee: a committed vehicle slowed by its leader after the fact (the exit-room rule bounds
where it can stop, not when), which the foe rule then protects by holding the foes. The held
vehicle's stale grant is re-granted by the caller (:meth:`GrantGate.stale`)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from agent.arrays import BoolArray, FloatArray, IntArray
from agent.coordination.phase import TWO_PI
from agent.design.network import MovementKind, Network
from agent.safety.safe_following import stop_distance_m

#: A leader slower than this share of the design speed is judged on its emergency stop point
#: in the exit-room rule (a queue forming ahead), a faster one on its comfortable one
SLOW_LEADER_RATIO = 0.8
#: How many vehicles down a queue the exit-room rule follows the stop points
QUEUE_DEPTH = 4


@dataclass(frozen=True)
class GrantGateParams:
    """The gate's limits: body, design gap, the supervisor's emergency stop and hold margin,
    the headway, and the acceleration a slower vehicle is predicted to speed up at."""

    length_m: float
    width_m: float
    gap_s: float
    emergency_decel_mps2: float
    emergency_jerk_mps3: float
    comfort_decel_mps2: float
    comfort_jerk_mps3: float
    hold_margin_m: float
    headway_m: float
    reach_accel_mps2: float
    #: the tracker's acceleration limit: the earliest a vehicle slower than ``v_d`` can be
    #: somewhere (the foe and merge rules; the grant window reads ``reach_accel_mps2``)
    max_accel_mps2: float


def travel_time_s(
    x_m: FloatArray, v_mps: FloatArray, accel: float, v_cap: FloatArray
) -> FloatArray:
    """Time [s] to cover ``x_m`` (>= 0) from ``v_mps`` speeding up at ``accel`` to ``v_cap``
    (no faster once at or above it: a faster vehicle keeps its speed)."""
    x = np.maximum(np.asarray(x_m, dtype=np.float64), 0.0)
    v = np.maximum(np.asarray(v_mps, dtype=np.float64), 0.0)
    cap = np.maximum(v, v_cap)
    d_acc = (cap * cap - v * v) / (2.0 * accel)
    t_acc = (-v + np.sqrt(v * v + 2.0 * accel * x)) / accel
    t_cruise = (cap - v) / accel + (x - d_acc) / np.maximum(cap, 1e-9)
    return np.where(x <= d_acc, t_acc, t_cruise)


class GrantGate:
    """The gate (module docstring) over one network; one :meth:`step` per control step."""

    def __init__(self, net: Network, params: GrantGateParams) -> None:
        self.net = net
        self.p = params
        self._move_of = {(m.from_segment, m.to_segment): m.index for m in net.movements}
        self._straight = np.array([m.kind == MovementKind.STRAIGHT for m in net.movements])
        self._inter = np.array([m.intersection for m in net.movements], dtype=np.int64)
        self._axis = np.array([int(net.segments[m.from_segment].axis) for m in net.movements])
        self._conf = np.array([m.to_conflict_m if m.kind == MovementKind.STRAIGHT else 0.0
                               for m in net.movements])
        self._to = np.array([m.to_segment for m in net.movements], dtype=np.int64)
        self._from = np.array([m.from_segment for m in net.movements], dtype=np.int64)
        #: vehicle -> the segment on whose stop line it is committed (past its stopping point)
        self.committed: dict[int, int] = {}
        #: why each row of the last :meth:`step` was held: off its grant, no exit room, a
        #: crossing foe, a merging one (diagnosis: docs/results/wave_slots.md, session 12)
        self.why: tuple[BoolArray, ...] = ()
        self._stale = np.zeros(0, dtype=bool)
        #: vehicle -> the segment on whose stop line it was held last step: it stays held
        #: until approved (braking on the hold's profile it sits on the stopping boundary)
        self._held: dict[int, int] = {}

    def forget(self, vehicle_id: int) -> None:
        """Drop a vehicle that left the network."""
        self.committed.pop(int(vehicle_id), None)
        self._held.pop(int(vehicle_id), None)

    @property
    def stale(self) -> BoolArray:
        """Rows of the last :meth:`step` held whose granted instant has passed (re-grant them)."""
        return self._stale

    def step(
        self, t_s: float, ids: IntArray, seg: IntArray, move: IntArray, next_seg: IntArray,
        state: FloatArray, leader: IntArray, leader_s_m: FloatArray,
        grant_time_s: FloatArray, extra: IntArray, v_d: FloatArray, period_s: float,
    ) -> BoolArray:
        """The rows to hold at their stop line this step. ``grant_time_s``: the instant [s] at
        which each row's granted crest reaches its stop line (NaN without a grant), ``extra``
        its slow crossing's extra instants, ``v_d`` the design speed of its segment."""
        p, net = self.p, self.net
        n = ids.size
        s, v, a = state[:, 0], state[:, 1], state[:, 2]
        hold = np.zeros(n, dtype=bool)
        self._stale = np.zeros(n, dtype=bool)
        seg_len = net.length_m[seg]
        approach = (next_seg >= 0) & (s < 0.0) & (s >= -seg_len)  # on the segment, not its box
        if not approach.any():
            self._held = {}
            return hold
        up = np.full(n, -1, dtype=np.int64)
        for j in np.flatnonzero(approach).tolist():
            up[j] = self._move_of.get((int(seg[j]), int(next_seg[j])), -1)
        d_stop = stop_distance_m(v, a, p.emergency_decel_mps2, p.emergency_jerk_mps3)
        ids_l, seg_l = ids.tolist(), seg.tolist()
        was_held = np.array([self._held.get(i) == sg for i, sg in zip(ids_l, seg_l,
                                                                      strict=True)])
        can_stop = approach & (up >= 0) & ((s + d_stop < -p.hold_margin_m) | was_held
                                           | (v < 0.05))  # standing before its line
        for j in np.flatnonzero(approach & ~can_stop).tolist():
            self.committed[ids_l[j]] = seg_l[j]
        committed = np.array([self.committed.get(i) == sg for i, sg in zip(ids_l, seg_l,
                                                                            strict=True)])
        gate = can_stop & ~committed
        if not gate.any():
            self._held = {}
            return hold
        # each row's progress past its box's stop line and its box movement
        mv = np.where(approach, up, move)
        prog = np.where(approach, s, s + seg_len
                        + np.where(move >= 0, net.move_length_m[np.maximum(move, 0)], 0.0))
        in_box = (move >= 0) & (s < -seg_len)  # front in the box before the segment
        m_ok = mv >= 0
        mvc = np.maximum(mv, 0)
        z_in = self._conf[mvc] - 0.5 * p.width_m
        z_out = self._conf[mvc] + 0.5 * p.width_m + p.length_m
        t_in = t_s + travel_time_s(z_in - prog, v, p.reach_accel_mps2, v_d)
        t_out = t_s + travel_time_s(z_out - prog, v, p.reach_accel_mps2, v_d)
        t_out = np.where(in_box & (v < 0.05), math.inf, t_out)  # a standing foe stays
        t_early = t_s + travel_time_s(z_in - prog, v, p.max_accel_mps2, v_d)
        # the latest a foe leaves: at its speed now (inside, standing: never)
        t_late = t_s + np.maximum(z_out - prog, 0.0) / np.maximum(v, 0.05)
        t_late = np.where(in_box & (v < 0.05), math.inf, np.maximum(t_late, t_out))
        # grant: inside the instant's window
        o = (p.width_m + p.length_m) / v_d
        tau = np.maximum(0.0, 0.5 * (period_s - o - p.gap_s))
        nom_in = grant_time_s + z_in / v_d
        nom_out = grant_time_s + z_out / v_d + extra * period_s
        on_grant = np.isfinite(grant_time_s) & (t_in >= nom_in - tau) & (t_out <= nom_out + tau)
        room = self._exit_room(state, leader, leader_s_m, mvc, v_d)
        ok = on_grant & room
        # foes: committed or inside, crossing straight movements of the same box
        foe = m_ok & self._straight[mvc] & ((approach & committed) | (in_box & (prog < z_out)))
        if foe.any():
            self._clear_of_foes(ok, gate & ok & self._straight[mvc], foe, mvc, t_early, t_late)
        merge = self._merge_clear(gate & ok, approach, committed, in_box, mvc, m_ok, prog, v,
                                  v_d, t_s)
        foe_hit = on_grant & room & ~ok
        ok &= merge
        hold = gate & ~ok
        self.why = (~on_grant, ~room, foe_hit, on_grant & room & ~merge)
        self._held = {i: sg for i, sg, h in zip(ids_l, seg_l, hold.tolist(), strict=True) if h}
        if hold.any():
            self._stale = hold & ~(grant_time_s > t_s)
        return hold

    def _exit_room(
        self, state: FloatArray, leader: IntArray, leader_s_m: FloatArray, mvc: IntArray,
        v_d: FloatArray,
    ) -> BoolArray:
        """Rows whose leader's stop point (less the headway) lets their rear leave the conflict
        zone (a straight) or the box (a right turn, which merges: stopped inside it, it blocks
        the box and the queue behind it). A vehicle's stop point is its comfortable one (an
        emergency one under :data:`SLOW_LEADER_RATIO` ``v_d``), and no further than its own
        leader's less the headway, down a queue of up to :data:`QUEUE_DEPTH` vehicles (a fast
        leader behind a standing queue brakes harder than comfortably)."""
        p = self.p
        room = np.ones(state.shape[0], dtype=bool)
        has = leader >= 0
        if not has.any():
            return room
        v, a, s = state[:, 1], state[:, 2], state[:, 0]
        reach = s + stop_distance_m(v, a, p.comfort_decel_mps2, p.comfort_jerk_mps3)
        slow = v < SLOW_LEADER_RATIO * v_d
        if slow.any():
            reach[slow] = s[slow] + stop_distance_m(v[slow], a[slow], p.emergency_decel_mps2,
                                                    p.emergency_jerk_mps3)
        lr = leader[has]
        shift = leader_s_m[has] - s[lr]  # the leader's frame into the follower's
        for _ in range(QUEUE_DEPTH):
            capped = reach.copy()
            capped[has] = np.minimum(reach[has], reach[lr] + shift - p.headway_m)
            reach = capped
        stop_pt = reach[lr] + shift - p.headway_m
        m = mvc[has]  # rear past the zone (a straight), or the box (a right turn)
        need = np.where(self._straight[m], self._conf[m] + 0.5 * p.width_m,
                        self.net.move_length_m[m]) + p.length_m
        room[has] = stop_pt >= need
        return room

    def _merge_clear(
        self, rows: BoolArray, approach: BoolArray, committed: BoolArray, in_box: BoolArray,
        mvc: IntArray, m_ok: BoolArray, prog: FloatArray, v: FloatArray, v_d: FloatArray,
        t_s: float,
    ) -> BoolArray:
        """False for the ``rows`` whose pass through their box's exit (front at its far side
        to rear a headway past it) overlaps that of a committed or in-box vehicle of another
        approach into the same exit segment (a right turn and a straight merging: neither
        sees the other as its leader before the merge)."""
        p, net = self.p, self.net
        out = np.ones(rows.shape[0], dtype=bool)
        other = m_ok & ((approach & committed) | in_box)
        if not (rows.any() and other.any()):
            return out
        ml = net.move_length_m[mvc]
        m_in = t_s + travel_time_s(ml - prog, v, p.max_accel_mps2, v_d)
        m_out = t_s + np.maximum(ml + p.length_m + p.headway_m - prog, 0.0) / np.maximum(v, 0.05)
        m_out = np.where(in_box & (v < 0.05), math.inf, m_out)
        other &= prog < ml + p.length_m + p.headway_m
        for j in np.flatnonzero(rows).tolist():
            same = other & (self._to[mvc] == self._to[mvc[j]]) \
                & (self._from[mvc] != self._from[mvc[j]])
            if same.any():
                out[j] = bool(((m_in[j] >= m_out[same]) | (m_out[j] <= m_in[same])).all())
        return out

    def _clear_of_foes(
        self, ok: BoolArray, rows: BoolArray, foe: BoolArray, mvc: IntArray, t_in: FloatArray,
        t_out: FloatArray,
    ) -> None:
        """Clear ``ok`` (in place) of the ``rows`` within ``g`` (either order) of a ``foe`` of
        a crossing axis at the same box (``t_in``: the earliest zone entries, ``t_out`` the
        latest exits)."""
        for j in np.flatnonzero(rows).tolist():
            same = foe & (self._inter[mvc] == self._inter[mvc[j]]) \
                & (self._axis[mvc] != self._axis[mvc[j]])
            if same.any():
                g = self.p.gap_s
                clear = (t_in[j] >= t_out[same] + g) | (t_out[j] + g <= t_in[same])
                ok[j] = bool(clear.all())


def grant_times(
    wave: object, ids: IntArray, seg: IntArray, t_s: float, rows: BoolArray | None = None
) -> tuple[FloatArray, IntArray]:
    """Each row's (of ``rows``, default all) granted crest's instant [s] at its segment's stop
    line (NaN without one) and its slow crossing's extra instants, from a
    :class:`~agent.safety.wave_slot_reservation.WaveSlotReservation` ``wave``."""
    n = ids.size
    out = np.full(n, np.nan)
    extra = np.zeros(n, dtype=np.int64)
    psi = wave.psi_at(t_s)  # type: ignore[attr-defined]
    if psi is None:
        return out, extra
    om = float(wave.omega_rad_s)  # type: ignore[attr-defined]
    off = wave.offsets_rad  # type: ignore[attr-defined]
    idx = range(n) if rows is None else np.flatnonzero(rows).tolist()
    for j in idx:
        vid, sg = int(ids[j]), int(seg[j])
        k = wave.slot_of(vid, sg)  # type: ignore[attr-defined]
        if k is None:
            continue
        out[j] = t_s + (float(off[sg]) + TWO_PI * k - psi) / om
        h = wave._hop_on(vid, sg)  # type: ignore[attr-defined]
        extra[j] = wave._extra.get((vid, h), 0)  # type: ignore[attr-defined]
    return out, extra


__all__ = ["QUEUE_DEPTH", "SLOW_LEADER_RATIO", "GrantGate", "GrantGateParams", "grant_times",
           "supervised_gate", "travel_time_s"]


def supervised_gate(
    net: Network, sup: object, length_m: float, width_m: float, a_max_mps2: float
) -> GrantGate | None:
    """The grant gate of a ``kuramoto-slots`` run on ``net`` enforced by the supervisor ``sup``
    (:class:`~agent.safety.supervisor.Supervisor`: its emergency stop, hold margin, headway and
    gap), for vehicles of ``length_m`` x ``width_m``; a slower vehicle is predicted to speed up
    at half the tracker's ``a_max_mps2`` (what the re-grant assumes it can reach). None without
    a supervisor (nothing could hold a vehicle at its line)."""
    if sup is None:
        return None
    sp = sup.params  # type: ignore[attr-defined]
    return GrantGate(net, GrantGateParams(
        length_m=float(length_m), width_m=float(width_m), gap_s=float(sp.gap_s),
        emergency_decel_mps2=float(sp.emergency_decel_mps2),
        emergency_jerk_mps3=float(sp.emergency_jerk_mps3),
        comfort_decel_mps2=float(sp.comfort_decel_mps2),
        comfort_jerk_mps3=float(sp.comfort_jerk_mps3), hold_margin_m=float(sp.hold_margin_m),
        headway_m=float(sp.headway_m + sp.headway_margin_m),
        reach_accel_mps2=0.5 * float(a_max_mps2), max_accel_mps2=float(a_max_mps2),
    ))
