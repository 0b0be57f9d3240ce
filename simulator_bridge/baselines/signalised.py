"""Human-driver baselines: Gipps car following under signals (paper Section IV.B).

Each step a driver's target speed is Gipps' speed
(:func:`simulator_bridge.plant.gipps.gipps_speed`)
towards the vehicle ahead, or towards a stationary virtual leader ``STOP_MARGIN_M`` short of the
stop line when the light of its approach is red, or amber and the driver cannot clear it
(:func:`simulator_bridge.plant.gipps.must_stop_for_amber`, judged for a stop ``BOX_STOP_CLEAR_M``
short of the line: a driver already nearer goes on, and keeps going into the all-red while it
can clear or can no longer rest that far short). The Gipps update is formulated over
one reaction time ``tau``; at the plant step ``dt < tau`` the driver applies the acceleration
``(v_target - v) / tau``, recomputed every step, clipped to ``[EMERGENCY_BRAKING_MPS2, a_n]``
(Gipps' update never asks for more than ``b_n`` while its assumptions hold).

Do not block the box (issue 21): a driver does not pass its stop line while the next segment is
full (every vehicle on it standing one effective size behind the other leaves no room for its
body beyond the box) or its leader there would stop with no room behind it; such a stop is made
only where the driver can still come to rest ``STOP_MARGIN_M`` short of the line. A driver also
does not enter while a vehicle of the crossing axis is still in the crossing conflict zone
(:meth:`BaselineController.box_occupied`).
Every driver has its own desired speed ``V_n`` (the speed limit times a per-driver factor,
:func:`simulator_bridge.plant.gipps.driver_speed_factors`).

The lights are a :class:`Lights` object: fixed-time plans
(:class:`simulator_bridge.baselines.signal_plan.FixedTimeLights`: Webster-timed with searched
offsets, or
the paper's plan with a green wave along the horizontal roads, :func:`arterial_offsets`) or
vehicle-actuated lights (:class:`simulator_bridge.baselines.actuated.ActuatedLights`), which read
the
observation every step through :meth:`Lights.update`.
"""

from __future__ import annotations

from typing import Any, Protocol

import numpy as np
from numpy.typing import ArrayLike, NDArray

from agent.arrays import FloatArray
from agent.design.network import Axis, MovementKind, Network
from simulator_bridge.baselines.lights import FixedTimePlan, green_wave_offsets, state_codes
from simulator_bridge.plant import compiled as _compiled
from simulator_bridge.plant.gipps import (
    GippsParams,
    gipps_speed,
    must_stop_for_amber,
    stop_line_speed,
)
from simulator_bridge.plant.grid import Observation

#: Distance [m] a stopped driver keeps between the front bumper and the stop line.
STOP_MARGIN_M = 1.0
#: Below this speed [m/s] the vehicle ahead counts as a standing queue (do-not-block-the-box).
QUEUE_SPEED_MPS = 2.0
#: How far past the line a driver braking at EMERGENCY_BRAKING_MPS2 for a stop may come to rest
#: [m]; a stop that would end further past it is not attempted.
OVERSHOOT_M = 0.5
#: The hardest a driver brakes for a stop at the line [m/s^2] (an emergency stop on dry
#: asphalt, as the supervisor's emergency deceleration; Gipps' own b_n = -3.4 is the most severe
#: braking the driver *wishes* to use, and a follower expects b_hat = -3.2, so a stop this hard
#: can bring its follower a little under the headway, never into a collision in our runs).
EMERGENCY_BRAKING_MPS2 = -6.0
#: A stop for the box must end at least this far short of the line [m]: a driver standing nearer
#: (about 0.4 m on the paper's grid) is within the headway of a vehicle merging ahead of it from
#: the crossing road's right turn, whose merge point lies inside the box (issue 21).
BOX_STOP_CLEAR_M = 0.5
#: A leader decelerating harder than this [m/s^2] is treated as stopping (do-not-block-the-box).
BRAKING_MPS2 = -0.5
#: Share of the time to the crossing green a driver going on amber plans to need (safety margin).
AMBER_CLEAR_MARGIN = 0.85

# The compiled step's unused inputs: no fixed-time plan (the lights' codes are passed), or no
# codes (the plan is evaluated in the kernel).
_NO_PLAN = np.empty(0)
_NO_CODES = np.empty((0, 2), dtype=np.int64)
_NO_TIMES = np.empty((0, 2))


def arterial_offsets(net: Network, plan: FixedTimePlan, speed_mps: float) -> FloatArray:
    """Per-intersection offsets [s]: green wave along every horizontal road's direction."""
    return horizontal_wave_offsets(net, plan.cycle_s, speed_mps, plan.offset_s)


def horizontal_wave_offsets(
    net: Network, cycle_s: float, speed_mps: float, reference_offset_s: float = 0.0
) -> FloatArray:
    """Offsets [s] of a green wave at ``speed_mps`` along every horizontal road's direction."""
    offsets = np.zeros(len(net.intersections))
    for road in sorted({s.road for s in net.segments if s.axis == Axis.HORIZONTAL}):
        segs = [s for s in net.segments if s.road == road and s.downstream >= 0]
        segs.sort(key=lambda s: int(s.id.split("-")[1]))
        dist = [0.0]
        for a, b in zip(segs[:-1], segs[1:], strict=True):
            box = net.intersections[a.downstream].box_m
            dist.append(dist[-1] + box + b.length_m)
        offs = green_wave_offsets(np.array(dist), speed_mps, cycle_s, reference_offset_s)
        for s, o in zip(segs, offs, strict=True):
            offsets[s.downstream] = o
    return offsets


class Lights(Protocol):
    """Signal heads of every (intersection, axis), as the drivers see them."""

    def update(self, obs: Observation) -> None:
        """Advance the controller to ``obs.t_s`` with what it detects (no-op if fixed)."""
        ...

    def timing(self, t_s: float) -> tuple[NDArray[np.str_], FloatArray, FloatArray]:
        """``(I, 2)`` states, time left in them [s], time until the crossing approach's green [s]
        (for an approach in amber or in its own all-red; 0 otherwise)."""
        ...


class BaselineController:
    """Gipps drivers obeying signals; outputs accelerations for the plant."""

    def __init__(
        self, net: Network, gipps: GippsParams, lights: Lights, desired_speed_mps: ArrayLike,
        width_m: float = 1.8, dt_s: float = 0.1,
    ) -> None:
        """``desired_speed_mps``: ``V_n`` [m/s] per demand vehicle (entry order), or a scalar."""
        self.net = net
        self.dt_s = dt_s
        self.width_m = width_m
        self._box_m = np.array([i.box_m for i in net.intersections])
        v_des = np.atleast_1d(np.asarray(desired_speed_mps, dtype=np.float64))
        if np.any(v_des <= 0):
            raise ValueError("desired_speed_mps must be > 0")
        self._v_des = v_des
        self.gipps = gipps.with_desired_speed(float(v_des.max()))
        self.lights = lights
        self._move_inter = np.array([m.intersection for m in net.movements], dtype=np.int64)
        self._move_straight = np.array(
            [m.kind == MovementKind.STRAIGHT for m in net.movements], dtype=bool
        )
        self._move_clear_m = np.array([
            (m.to_conflict_m + width_m / 2.0 + gipps.vehicle_length_m)
            if m.kind == MovementKind.STRAIGHT else 0.0
            for m in net.movements
        ])
        # Amber stop-or-go decisions, latched per vehicle id for one amber event: intersection
        # (-1: none), stop?, last time the vehicle saw this amber or drove on into its all-red
        # [s]. A vehicle that has not seen the light amber in the previous step meets a new
        # event. Grown to the largest vehicle id seen.
        cap = max(int(v_des.size), 1)
        self._latch_inter = np.full(cap, -1, dtype=np.int64)
        self._latch_stop = np.zeros(cap, dtype=bool)
        self._latch_t = np.zeros(cap)
        g = self.gipps
        self._gp = np.array([
            g.max_accel_mps2, g.max_braking_mps2, g.leader_braking_estimate_mps2,
            g.reaction_time_s, g.vehicle_length_m, g.min_gap_m, g.amber_braking_mps2,
            width_m, AMBER_CLEAR_MARGIN, QUEUE_SPEED_MPS, BRAKING_MPS2, EMERGENCY_BRAKING_MPS2,
            OVERSHOOT_M, STOP_MARGIN_M, BOX_STOP_CLEAR_M,
        ])
        self._seg_table = np.stack(
            [net.downstream, net.axis, net.next_straight, net.move_straight, net.move_right]
        ).astype(np.int64)
        # A fixed-time plan (lights.plan, read here once) is evaluated inside the compiled step.
        plan = getattr(lights, "plan", None)
        self._plan: FloatArray | None = None
        if hasattr(lights, "timing_codes") and plan is not None:
            self._plan = np.concatenate([
                [plan.cycle_s, plan.amber_s, plan.all_red_s], plan.green_h_s, plan.green_v_s,
                plan.offsets_s,
            ]).astype(np.float64)
        #: Step with the compiled kernel (:mod:`simulator_bridge.baselines.kernels`); False: the
        #: numpy reference :meth:`step_reference` (same results, bit for bit).
        self.compiled = _compiled.AVAILABLE
        self._k: Any = _compiled.kernels("baselines.kernels") if self.compiled else None

    def desired_speed(self, ids: NDArray[np.int64]) -> FloatArray:
        """``V_n`` [m/s] of the given vehicles."""
        if self._v_des.size == 1:
            return np.full(ids.size, self._v_des[0])
        return self._v_des[ids]

    def light_states(self, t_s: float) -> tuple[NDArray[np.str_], FloatArray]:
        """States and remaining times per (intersection, axis) as (I, 2) arrays."""
        st, rem, _ = self.lights.timing(t_s)
        return st, rem

    def _next_move(
        self, ids: NDArray[np.int64], next_seg: NDArray[np.int64], seg: NDArray[np.int64]
    ) -> NDArray[np.int64]:
        """Movement from ``seg`` into ``next_seg`` (straight or right) per vehicle."""
        straight = self.net.next_straight[seg] == next_seg
        return np.where(straight, self.net.move_straight[seg], self.net.move_right[seg])

    def _new_event(self, latched: tuple[int, bool, float] | None, inter: int, t_s: float) -> bool:
        """True unless ``latched`` is this intersection's amber seen in the previous step."""
        return latched is None or latched[0] != inter or t_s - latched[2] > 1.5 * self.dt_s

    def _latched(self, vid: int) -> tuple[int, bool, float] | None:
        if vid >= self._latch_inter.size or self._latch_inter[vid] < 0:
            return None
        return int(self._latch_inter[vid]), bool(self._latch_stop[vid]), float(self._latch_t[vid])

    def _latch(self, vid: int, inter: int, stop: bool, t_s: float) -> None:
        self._latch_inter[vid], self._latch_stop[vid], self._latch_t[vid] = inter, stop, t_s

    def _ensure_latch(self, ids: NDArray[np.int64]) -> None:
        need = int(ids.max()) + 1 if ids.size else 0
        if need > self._latch_inter.size:
            grow = need - self._latch_inter.size
            self._latch_inter = np.concatenate([self._latch_inter, np.full(grow, -1)])
            self._latch_stop = np.concatenate([self._latch_stop, np.zeros(grow, dtype=bool)])
            self._latch_t = np.concatenate([self._latch_t, np.zeros(grow)])

    def forget(self, vehicle_id: int) -> None:
        """Drop a vehicle that left the network."""
        if 0 <= vehicle_id < self._latch_inter.size:
            self._latch_inter[vehicle_id] = -1

    def _light_codes(self, t_s: float) -> tuple[NDArray[np.int64], FloatArray]:
        """State codes (:mod:`simulator_bridge.baselines.kernels`) and crossing-green times."""
        codes = getattr(self.lights, "timing_codes", None)
        if codes is not None:
            st, _, crossing = codes(t_s)
            return st, crossing
        states, _, crossing = self.lights.timing(t_s)
        return state_codes(states), np.ascontiguousarray(crossing, dtype=np.float64)

    def box_occupied(self, obs: Observation) -> NDArray[np.int64]:
        """``(I, 2)`` 1 where a vehicle on a straight movement of that axis has not yet cleared
        the intersection's crossing conflict zone (its front past the stop line and short of
        the conflict point + half a width + a body length, as
        :class:`simulator_bridge.evaluation.safety.SafetyMonitor` judges occupancy), else 0."""
        occ = np.zeros((len(self.net.intersections), 2), dtype=np.int64)
        if obs.ids.size == 0:
            return occ
        mv = np.maximum(obs.move, 0)
        prog = obs.s_m + self.net.length_m[obs.seg] + self.net.move_length_m[mv]
        inside = (obs.move >= 0) & self._move_straight[mv] & (prog >= 0.0)
        inside &= prog < self._move_clear_m[mv]
        if inside.any():
            inter = self._move_inter[mv[inside]]
            occ[inter, self.net.axis[obs.seg[inside]]] = 1
        return occ

    def step(self, obs: Observation) -> FloatArray:
        """Acceleration command [m/s^2] per observed vehicle."""
        if not self.compiled:
            return self.step_reference(obs)
        self.lights.update(obs)
        n = obs.ids.size
        if n == 0:
            return np.zeros(0)
        net = self.net
        n_on = np.bincount(obs.seg, minlength=len(net.segments)).astype(np.int64)
        args = (
            obs.t_s, self.dt_s, obs.ids, obs.seg, obs.s_m, obs.v_mps, obs.a_mps2, obs.leader,
            obs.leader_s_m, obs.leader_same_segment, obs.next_seg, self.desired_speed(obs.ids),
            self._seg_table, net.length_m, self._box_m, net.move_length_m, n_on,
            self.box_occupied(obs),
        )
        for _ in range(2):  # a second time only after growing the latch arrays
            latch = (self._latch_inter, self._latch_stop, self._latch_t, self._gp)
            if self._plan is not None:
                plan, states, crossing = self._plan, _NO_CODES, _NO_TIMES
            else:
                plan, (states, crossing) = _NO_PLAN, self._light_codes(obs.t_s)
            acc, need = self._k.baseline_accel(*args, plan, states, crossing, *latch)
            if not need:
                break
            self._ensure_latch(obs.ids)
        return acc

    def step_reference(self, obs: Observation) -> FloatArray:
        """:meth:`step` in numpy (the reference the compiled kernel is tested against)."""
        g = self.gipps
        self.lights.update(obs)
        v = obs.v_mps
        n = v.size
        if n == 0:
            return np.zeros(0)
        v_des = self.desired_speed(obs.ids)
        gap = np.full(n, np.inf)
        v_lead = np.zeros(n)
        has = obs.leader >= 0
        gap[has] = obs.leader_s_m[has] - obs.s_m[has] - g.vehicle_length_m
        v_lead[has] = v[obs.leader[has]]
        target = gipps_speed(v, gap, v_lead, g, v_des)
        # Lights: vehicles before their stop line (on the road part of an approach segment).
        down = self.net.downstream[obs.seg]
        on_road = (down >= 0) & (obs.s_m >= -self.net.length_m[obs.seg])
        held: tuple[NDArray[np.int64], NDArray[np.bool_], NDArray[np.bool_], FloatArray] | None
        held = None
        if on_road.any():
            rows = np.flatnonzero(on_road)
            stop, box, dist, short_m = self._line_stops(obs, rows, down)
            # Every stop (red, amber, yield, box) aims STOP_MARGIN_M short of the line: a red
            # stop aimed at the line left late stoppers 0.07-0.37 m short of it, within the
            # headway of a right-turner merging 5.6 m past the line (issue 21).
            if stop.any():
                r2 = rows[stop]
                d_stop = short_m[stop]
                target[r2] = np.minimum(
                    target[r2], stop_line_speed(v[r2], d_stop, g, v_des[r2])
                )
                held = (rows, stop, box, dist)
        # Gipps' update never asks for more than b_n while its assumptions hold; when a standing
        # obstacle comes into view closer than that allows (a queue in the box behind a leader
        # that turned away), the driver brakes as in an emergency instead of running within the
        # headway at b_n (issue 21).
        acc = np.clip((target - v) / g.reaction_time_s, EMERGENCY_BRAKING_MPS2, g.max_accel_mps2)
        if held is not None:
            self._hold_short_of_line(acc, v, *held)
        return acc

    def _line_stops(
        self, obs: Observation, rows: NDArray[np.int64], down: NDArray[np.int64]
    ) -> tuple[NDArray[np.bool_], NDArray[np.bool_], FloatArray, FloatArray]:
        """For the vehicles ``rows`` before their stop line: whether each stops (light, yield
        or box), whether for the box, its distance to the line and to STOP_MARGIN_M short of
        it [m] (>= 0)."""
        v = obs.v_mps
        states, _, crossing = self.lights.timing(obs.t_s)
        axis = self.net.axis[obs.seg[rows]]
        st = states[down[rows], axis]
        cross = crossing[down[rows], axis]
        dist = -obs.s_m[rows]
        stop = st == "red"
        amber = st == "amber"
        if amber.any():
            self._amber_decisions(obs, rows, down, dist, cross, amber, stop)
        red = np.flatnonzero(st == "red")
        if red.size:
            self._go_on_into_all_red(obs, rows, down, dist, cross, red, stop)
        box = self._box_blocked(obs, rows)
        # A stop the driver can no longer make even braking as in an emergency (the light
        # turned red after a "go", or the box filled up within its braking distance) is not
        # made: the driver goes on and follows its leader instead of braking beyond any
        # physical limit (formerly up to v/dt, 50+ m/s^2, which the follower could not match).
        # A driver does not enter a box a vehicle of the crossing axis is still in (it
        # yields to it as to a red light): a vehicle held in the box by the queue beyond it
        # was run into by the crossing flow on its green (issue 21).
        occ = self.box_occupied(obs)
        stop |= occ[down[rows], 1 - axis] > 0
        stop &= v[rows] ** 2 <= 2.0 * -EMERGENCY_BRAKING_MPS2 * (dist + OVERSHOOT_M)
        # A stop for the box is made only where the driver can still come to rest
        # BOX_STOP_CLEAR_M short of the line (braking at most as in an emergency), aiming at
        # STOP_MARGIN_M (at a constant deceleration when Gipps' b_n is not enough): stopping
        # in the last metre (a late "box blocked") left drivers standing nearer the crossing
        # road than a right-turn merge point there allows, and a merging vehicle came within
        # the headway (issue 21).
        short_m = np.maximum(dist - STOP_MARGIN_M, 0.0)
        box &= v[rows] ** 2 <= 2.0 * -EMERGENCY_BRAKING_MPS2 * np.maximum(
            dist - BOX_STOP_CLEAR_M, 0.0
        )
        stop |= box
        return stop, box, dist, short_m

    def _amber_decisions(
        self, obs: Observation, rows: NDArray[np.int64], down: NDArray[np.int64],
        dist: FloatArray, cross: FloatArray, amber: NDArray[np.bool_], stop: NDArray[np.bool_],
    ) -> None:
        """Stop-or-go at amber (Gipps module rule, latched per vehicle and amber event), into
        ``stop`` in place: stop when a comfortable stop at the line is possible, unless the
        vehicle can clear the crossing conflict zone (box centre + half a width + a body length
        past the line) before the crossing flow's green (remaining amber + all-red)."""
        g = self.gipps
        v = obs.v_mps
        box = self._box_m[down[rows][amber]]
        clear_m = box / 2.0 + self.width_m / 2.0 + g.vehicle_length_m
        d_a, v_a = dist[amber], v[rows][amber]
        # (judged for a stop BOX_STOP_CLEAR_M short of the line: a driver already nearer
        # goes on; stopping there left it nearer the crossing road than a right-turn merge
        # point allows, and a merging vehicle came within the headway. Judged for
        # STOP_MARGIN_M, a driver just moving off its stop line 1 m short went on at amber,
        # could not clear in the all-red and stopped a few cm short of the line instead.)
        can_stop = must_stop_for_amber(d_a - BOX_STOP_CLEAR_M, v_a, np.zeros_like(d_a), g)
        # Clearing is judged at the speed the driver can hold: its own, or its leader's
        # when that is slower, and with AMBER_CLEAR_MARGIN of the time to spare.
        lead_rows = obs.leader[rows][amber]
        v_hold = np.where(lead_rows >= 0, np.minimum(v_a, v[np.maximum(lead_rows, 0)]), v_a)
        can_clear = d_a + clear_m <= v_hold * cross[amber] * AMBER_CLEAR_MARGIN
        fresh = can_stop & ~can_clear
        a_rows = np.flatnonzero(amber)
        t_now = obs.t_s
        self._ensure_latch(obs.ids)
        for k, r_local in enumerate(a_rows):
            vid = int(obs.ids[rows[r_local]])
            inter = int(down[rows[r_local]])
            latched = self._latched(vid)
            if self._new_event(latched, inter, t_now):
                decision = bool(fresh[k])
            else:
                assert latched is not None
                decision = latched[1]
            self._latch(vid, inter, decision, t_now)
            stop[r_local] = decision

    def _go_on_into_all_red(
        self, obs: Observation, rows: NDArray[np.int64], down: NDArray[np.int64],
        dist: FloatArray, cross: FloatArray, red: NDArray[np.int64], stop: NDArray[np.bool_],
    ) -> None:
        """A driver who decided to go on amber keeps going into the all-red while it can still
        clear the conflict zone before the crossing green, or while it can no longer come to
        rest BOX_STOP_CLEAR_M short of the line braking as in an emergency (a stop nearer the
        line is within the headway of a right-turn merge; the crossing flow yields to it in
        the box, :meth:`box_occupied`); ``stop`` in place."""
        g = self.gipps
        v = obs.v_mps
        all_red_left = cross[red]
        clear_m = self._box_m[down[rows][red]] / 2.0 + self.width_m / 2.0
        clear_m = clear_m + g.vehicle_length_m
        v_r = v[rows][red]
        can_clear = dist[red] + clear_m <= v_r * np.maximum(all_red_left, 0.0)
        no_stop = v_r**2 > 2.0 * -EMERGENCY_BRAKING_MPS2 * np.maximum(
            dist[red] - BOX_STOP_CLEAR_M, 0.0
        )
        for k, r_local in enumerate(red):
            vid = int(obs.ids[rows[r_local]])
            inter = int(down[rows[r_local]])
            latched = self._latched(vid)
            if self._new_event(latched, inter, obs.t_s) or latched is None:
                continue
            if not latched[1] and (can_clear[k] or no_stop[k]):
                stop[r_local] = False
                self._latch(vid, inter, False, obs.t_s)

    def _box_blocked(self, obs: Observation, rows: NDArray[np.int64]) -> NDArray[np.bool_]:
        """Do not block the box: True for the vehicles ``rows`` whose next segment will have no
        room for their whole body beyond the box, judged from where the leader there would stop
        braking at the driver's estimate of its deceleration, or whose next segment is full
        (storage: every vehicle on it, its box included, standing one effective size behind the
        other, the first STOP_MARGIN_M short of its own line, leaves no room for this driver's
        body beyond the box; queue spillback into the box otherwise left a driver standing in
        it, and the crossing flow ran into it)."""
        g = self.gipps
        v = obs.v_mps
        box = np.zeros(rows.size, dtype=bool)
        n_on = np.bincount(obs.seg, minlength=len(self.net.segments))
        nxt_s = obs.next_seg[rows]
        nx = np.maximum(nxt_s, 0)
        need = n_on[nx] * g.effective_size_m + g.vehicle_length_m + STOP_MARGIN_M
        box |= (nxt_s >= 0) & (need > self.net.length_m[nx])
        front = ~obs.leader_same_segment[rows] & (obs.leader[rows] >= 0)
        if front.any():
            fr = rows[front]
            nxt_mv = self._next_move(obs.ids[fr], obs.next_seg[fr], obs.seg[fr])
            exit_m = self.net.move_length_m[nxt_mv]
            v_l = v[obs.leader[fr]]
            stop_l = v_l * v_l / (2.0 * -g.leader_braking_estimate_mps2)
            room = obs.leader_s_m[fr] - g.vehicle_length_m + stop_l - exit_m
            # Only a standing/crawling queue or a braking leader blocks: a discharging
            # (accelerating) platoon ahead keeps moving.
            slowing = (v_l < QUEUE_SPEED_MPS) | (obs.a_mps2[obs.leader[fr]] < BRAKING_MPS2)
            blocked = (room < g.vehicle_length_m + g.min_gap_m) & slowing
            box[np.flatnonzero(front)[blocked]] = True
        return box

    def _hold_short_of_line(
        self, acc: FloatArray, v: FloatArray, rows: NDArray[np.int64], stop: NDArray[np.bool_],
        box: NDArray[np.bool_], dist: FloatArray,
    ) -> None:
        """A driver stopping for the light never creeps over the line: over this step the front
        bumper stays STOP_MARGIN_M short of it (braking harder when Gipps' asymptotic approach
        would overshoot within one step; ``acc`` in place)."""
        g = self.gipps
        dt = self.dt_s
        r2 = rows[stop]
        d = dist[stop] - STOP_MARGIN_M
        a_hold = 2.0 * (d - v[r2] * dt) / (dt * dt)
        # (never harder than an emergency stop, EMERGENCY_BRAKING_MPS2)
        acc[r2] = np.minimum(
            acc[r2], np.maximum(a_hold, np.maximum(-v[r2] / dt, EMERGENCY_BRAKING_MPS2))
        )
        # A box stop harder than Gipps' b_n: the constant deceleration to the margin.
        rb = rows[box]
        if rb.size:
            short_m = np.maximum(dist - STOP_MARGIN_M, 0.0)
            a_box = -(v[rb] ** 2) / (2.0 * np.maximum(short_m[box], 1e-6))
            hard = a_box < g.max_braking_mps2
            acc[rb[hard]] = np.minimum(
                acc[rb[hard]], np.maximum(a_box[hard], EMERGENCY_BRAKING_MPS2)
            )
