"""Human-driver baseline: Gipps car following under fixed-time lights (paper Section IV.B).

Each step a driver's target speed is Gipps' speed (:func:`simulator_bridge.gipps.gipps_speed`)
towards the vehicle ahead, or towards a stationary virtual leader at the stop line when the light
of its approach is red, or amber and the driver cannot clear it
(:func:`simulator_bridge.gipps.must_stop_for_amber`). The Gipps update is formulated over one
reaction time ``tau``; at the plant step ``dt < tau`` the driver applies the acceleration
``(v_target - v) / tau`` (clipped to Gipps' own ``[b_n, a_n]`` envelope), recomputed every step.
Light offsets give a green wave along each horizontal arterial in its direction of travel
(offset = distance from the arterial's first stop line / v_d, modulo the cycle); vertical flows
get the complementary half cycle.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from core.network import Axis, Network
from simulator_bridge.gipps import GippsParams, gipps_speed, must_stop_for_amber, stop_line_speed
from simulator_bridge.lights import FixedTimePlan, green_wave_offsets, signal_state
from simulator_bridge.plant import Observation

FloatArray = NDArray[np.float64]

#: Distance [m] a stopped driver keeps between the front bumper and the stop line.
STOP_MARGIN_M = 0.5
#: Below this speed [m/s] the vehicle ahead counts as a standing queue (do-not-block-the-box).
QUEUE_SPEED_MPS = 2.0
#: A leader decelerating harder than this [m/s^2] is treated as stopping (do-not-block-the-box).
BRAKING_MPS2 = -0.5


def arterial_offsets(net: Network, plan: FixedTimePlan, speed_mps: float) -> FloatArray:
    """Per-intersection offsets [s]: green wave along every horizontal road's direction."""
    offsets = np.zeros(len(net.intersections))
    for road in sorted({s.road for s in net.segments if s.axis == Axis.HORIZONTAL}):
        segs = [s for s in net.segments if s.road == road and s.downstream >= 0]
        segs.sort(key=lambda s: int(s.id.split("-")[1]))
        dist = [0.0]
        for a, b in zip(segs[:-1], segs[1:], strict=True):
            box = net.intersections[a.downstream].box_m
            dist.append(dist[-1] + box + b.length_m)
        offs = green_wave_offsets(np.array(dist), speed_mps, plan.cycle_s, plan.offset_s)
        for s, o in zip(segs, offs, strict=True):
            offsets[s.downstream] = o
    return offsets


class BaselineController:
    """Gipps drivers obeying fixed-time lights; outputs accelerations for the plant."""

    def __init__(
        self,
        net: Network,
        gipps: GippsParams,
        plan: FixedTimePlan,
        speed_mps: float,
        width_m: float = 1.8,
        dt_s: float = 0.1,
    ) -> None:
        self.net = net
        self.dt_s = dt_s
        self.width_m = width_m
        self._box_m = np.array([i.box_m for i in net.intersections])
        self.gipps = gipps.with_desired_speed(speed_mps)
        self.plan = plan
        self.offsets_s = arterial_offsets(net, plan, speed_mps)
        self._down = np.array([s.downstream for s in net.segments], dtype=np.int64)
        # Amber stop-or-go decisions, latched per vehicle and intersection (Gipps module note).
        self._amber: dict[int, tuple[int, bool]] = {}

    def light_states(self, t_s: float) -> tuple[NDArray[np.str_], FloatArray]:
        """States and remaining times per (intersection, axis) as (I, 2) arrays."""
        n_i = len(self.net.intersections)
        app = np.tile(np.array([0, 1]), (n_i, 1))
        off = np.repeat(self.offsets_s[:, None], 2, axis=1)
        st = signal_state(t_s, self.plan, app, off)
        return st.state, st.remaining_s

    def _next_move(
        self, ids: NDArray[np.int64], next_seg: NDArray[np.int64], seg: NDArray[np.int64]
    ) -> NDArray[np.int64]:
        """Movement from ``seg`` into ``next_seg`` (straight or right) per vehicle."""
        straight = self.net.next_straight[seg] == next_seg
        return np.where(straight, self.net.move_straight[seg], self.net.move_right[seg])

    def forget(self, vehicle_id: int) -> None:
        """Drop a vehicle that left the network."""
        self._amber.pop(int(vehicle_id), None)

    def step(self, obs: Observation) -> FloatArray:
        """Acceleration command [m/s^2] per observed vehicle."""
        g = self.gipps
        v = obs.v_mps
        n = v.size
        if n == 0:
            return np.zeros(0)
        gap = np.full(n, np.inf)
        v_lead = np.zeros(n)
        has = obs.leader >= 0
        gap[has] = obs.leader_s_m[has] - obs.s_m[has] - g.vehicle_length_m
        v_lead[has] = v[obs.leader[has]]
        target = gipps_speed(v, gap, v_lead, g)
        # Lights: vehicles before their stop line (on the road part of an approach segment).
        down = self._down[obs.seg]
        on_road = (down >= 0) & (obs.s_m >= -self.net.length_m[obs.seg])
        if on_road.any():
            states, remaining = self.light_states(obs.t_s)
            rows = np.flatnonzero(on_road)
            axis = self.net.axis[obs.seg[rows]]
            st = states[down[rows], axis]
            rem = remaining[down[rows], axis]
            dist = -obs.s_m[rows]
            stop = st == "red"
            amber = st == "amber"
            if amber.any():
                # Stop-or-go at amber (Gipps module rule, latched per vehicle and intersection):
                # stop when a comfortable stop at the line is possible, unless the vehicle can
                # clear the crossing conflict zone (box centre + half a width + a body length
                # past the line) before the crossing flow's green (remaining amber + all-red).
                box = self._box_m[down[rows][amber]]
                clear_m = box / 2.0 + self.width_m / 2.0 + g.vehicle_length_m
                d_a, v_a = dist[amber], v[rows][amber]
                can_stop = must_stop_for_amber(d_a, v_a, np.zeros_like(d_a), g)
                can_clear = d_a + clear_m <= v_a * (rem[amber] + self.plan.all_red_s)
                fresh = can_stop & ~can_clear
                a_rows = np.flatnonzero(amber)
                for k, r_local in enumerate(a_rows):
                    vid = int(obs.ids[rows[r_local]])
                    inter = int(down[rows[r_local]])
                    latched = self._amber.get(vid)
                    if latched is None or latched[0] != inter:
                        self._amber[vid] = (inter, bool(fresh[k]))
                    stop[r_local] = self._amber[vid][1]
            red = np.flatnonzero(st == "red")
            if red.size:
                # A driver who decided to go on amber keeps going into the all-red, but only
                # while it can still clear the conflict zone before the crossing green.
                red_s = self.plan.cycle_s - self.plan.green_s - self.plan.amber_s
                all_red_left = rem[red] - (red_s - self.plan.all_red_s)
                clear_m = self._box_m[down[rows][red]] / 2.0 + self.width_m / 2.0
                clear_m = clear_m + g.vehicle_length_m
                can_clear = dist[red] + clear_m <= v[rows][red] * np.maximum(all_red_left, 0.0)
                for k, r_local in enumerate(red):
                    latched = self._amber.get(int(obs.ids[rows[r_local]]))
                    went = latched is not None and latched[0] == int(down[rows[r_local]])
                    if went and not latched[1] and can_clear[k]:  # type: ignore[index]
                        stop[r_local] = False
            # Do not block the box: a driver does not pass the stop line while the next segment
            # will have no room for its whole body beyond the box, judged from where the leader
            # there would stop braking at the driver's estimate of its deceleration.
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
                stop[np.flatnonzero(front)[blocked]] = True
            if stop.any():
                r2 = rows[stop]
                target[r2] = np.minimum(target[r2], stop_line_speed(v[r2], dist[stop], g))
        acc = np.clip((target - v) / g.reaction_time_s, g.max_braking_mps2, g.max_accel_mps2)
        if on_road.any() and stop.any():
            # A driver stopping for the light never creeps over the line: over this step the
            # front bumper stays STOP_MARGIN_M short of it (braking harder when Gipps' asymptotic
            # approach would overshoot within one step).
            dt = self.dt_s
            d = dist[stop] - STOP_MARGIN_M
            a_hold = 2.0 * (d - v[r2] * dt) / (dt * dt)
            acc[r2] = np.minimum(acc[r2], np.maximum(a_hold, -v[r2] / dt))
        return acc
