"""The ``aim`` controller: automated vehicles that reserve their passage through every box from
an AIM-style intersection manager (:mod:`simulator_bridge.competitors.aim_manager`), on the same
plant, dynamics, bounds and safe-following supervisor as the Kuramoto controller.

Each vehicle (a driver agent in Dresner & Stone's terms):

* **cruises** at ``cruise_speed_mps`` (the road's speed limit, the tracker's ``v_max``) with a
  jerk-limited speed law, and without a reservation of its next box it follows a comfortable
  braking curve to its stop line; the supervisor (:class:`agent.safety.supervisor.Supervisor`)
  holds it there as well (a virtual obstacle ``hold_margin_m`` before the line) and keeps every
  headway;
* **asks** once its front is within ``request_distance_m`` of the next stop line, when its lane
  leader (same segment) already holds a reservation of that box (it cannot pass it) and the
  downstream link has storage for it behind the vehicles bound there (no waiting in a box); a
  vehicle coming from an entry road leaves one more place free, so the links' last places are
  kept for the vehicles already inside and a cycle of links cannot fill up and lock (gridlock).
  The request is the vehicle's own trajectory: from its state, the earliest arrival it can make
  at the stop line (accelerating at ``accel_plan_mps2`` up to the cruise speed), reached by the
  minimum-jerk arrival plan (the closed form of :func:`agent.tracker.plan.solve_min_jerk`, with
  the terminal acceleration ``accel_plan_mps2`` when it arrives below cruise speed) re-planned
  each step, jerk, acceleration and speed clipped to the scenario's bounds; through the box it
  accelerates to cruise speed. The trajectory is rolled out on the plant's own step and
  integrator and checked with the supervisor's stopping invariant against the forecast of its
  lane leader and of the granted vehicles merging into its exit
  (:class:`simulator_bridge.competitors.aim_predict.Forecast`: their plans, then the drivers'
  law, braking for their next line or the queue ahead); so a passage is asked for only if the
  vehicle clears the box into free space. The manager grants it first come, first served, or
  refuses;
* **drives** a granted trajectory by replaying its jerk (the plant integrates it exactly, so the
  vehicle is where it reserved to be). Before its line it re-checks the rest of the plan
  against a fresh forecast every ``recheck_s`` and at the last point where it can still stop
  comfortably before the line; if the check fails, or if it is pushed off its plan (the
  supervisor brakes it) while it can still stop, it cancels, stops at the line and asks again
  after ``retry_s``. Refused, it asks again after ``retry_s`` (meanwhile it slows down on its
  braking curve). A vehicle pushed off its plan too late to stop keeps its reservation
  (counted: ``deviations_kept``), and until its body has left the box that reservation is
  amended every step to cover its forecast passage as well
  (:meth:`~simulator_bridge.competitors.aim_manager.ReservationManager.amend`); a crossing
  vehicle whose reservation then conflicts loses it if it can still stop before its line
  (``revoked``; ``revoke_failed`` counts the others). With the forecast checked by the
  supervisor's own rule (:meth:`Forecast._invariant_ok`) no development run pushes a granted
  vehicle off its plan; this is the net under it.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from agent.arrays import BoolArray, FloatArray
from agent.design.network import Network, SegmentKind
from agent.design.network_design import Design
from agent.safety.safe_following import stop_distance_m
from agent.safety.stop_distance import stop_distance_one_m
from agent.safety.supervisor import FleetStep, Supervisor, scenario_supervisor_params
from agent.scenario.model import Scenario
from simulator_bridge.competitors.aim_law_kernel import plan_rollout_k
from simulator_bridge.competitors.aim_manager import ReservationManager
from simulator_bridge.competitors.aim_plans import (
    AimDriverParams,
    Plan,
    aim_driver_params,
    aim_manager,
    free_v_ref,
    min_jerk_u0,
    rollout_taken,
)
from simulator_bridge.competitors.aim_predict import Forecast
from simulator_bridge.evaluation.episode import Command, Control
from simulator_bridge.plant.grid import Observation


class AimController:
    """The AIM driver agents of every vehicle and their manager (module docstring)."""

    def __init__(
        self,
        net: Network,
        manager: ReservationManager,
        params: AimDriverParams,
        supervisor: Supervisor,
    ) -> None:
        self.net = net
        self.manager = manager
        self.p = params
        self.sup = supervisor
        self.plans: dict[int, Plan] = {}
        self.next_request_s: dict[int, float] = {}
        #: vehicles pushed off their plan too late to stop: they keep their reservation and
        #: cross on the speed law (vehicle -> approach segment)
        self.committed: dict[int, int] = {}
        #: vehicles pushed off their plan too late to stop, until their body has left the box
        #: (vehicle -> movement): their reservation follows their forecast (:meth:`_amend_kept`)
        self.kept: dict[int, int] = {}
        self._seg_of: dict[int, int] = {}
        self._exit = np.array([s.kind == SegmentKind.EXIT for s in net.segments])
        self.counters = {"deviations_cancelled": 0, "deviations_kept": 0,
                         "rechecks_cancelled": 0, "requests_blocked_downstream": 0,
                         "plans_rejected_locally": 0, "revoked": 0, "revoke_failed": 0}
        p = params
        self._queue_stop_m = float(stop_distance_m(
            np.array([p.cruise_speed_mps]), np.array([0.0]), p.comfort_decel_mps2,
            p.comfort_jerk_mps3)[0])

    # ------------------------------------------------------------------ helpers
    def _move_of(self, seg: int, next_seg: int) -> int:
        net = self.net
        if net.next_straight[seg] == next_seg:
            return int(net.move_straight[seg])
        return int(net.move_right[seg])

    def forget(self, vehicle_id: int) -> None:
        """A vehicle left: drop its plan and reservations."""
        self.plans.pop(vehicle_id, None)
        self.next_request_s.pop(vehicle_id, None)
        self.committed.pop(vehicle_id, None)
        self.kept.pop(vehicle_id, None)
        self.manager.release(vehicle_id)
        self.sup.forget(vehicle_id)

    def _speed_law(self, v: FloatArray, a: FloatArray, v_ref: FloatArray) -> FloatArray:
        p = self.p
        a_ref = np.clip(p.speed_gain_per_s * (v_ref - v), -p.comfort_decel_mps2, p.a_max_mps2)
        u = np.clip(p.accel_gain_per_s * (a_ref - a), p.jerk_min_mps3, p.jerk_max_mps3)
        return self._bounded(v, a, u)

    def _bounded(self, v: FloatArray, a: FloatArray, u: FloatArray) -> FloatArray:
        """``u`` clipped so that the next acceleration and speed stay inside the bounds."""
        p = self.p
        dt = p.dt_s
        u = np.clip(u, (p.a_min_mps2 - a) / dt, (p.a_max_mps2 - a) / dt)
        v_next = v + a * dt + 0.5 * u * dt * dt
        over = v_next > p.v_max_mps
        if np.any(over):
            u = np.where(over, 2.0 * (p.v_max_mps - v - a * dt) / (dt * dt), u)
        u = np.maximum(u, -2.0 * (v + a * dt) / (dt * dt))  # the speed stays >= 0
        u = np.clip(u, p.jerk_min_mps3, p.jerk_max_mps3)
        return np.asarray(u, dtype=np.float64)

    def rollout(
        self, s0: float, v0: float, a0: float, clear_m: float,
        target: tuple[float, float, float] | None = None,
    ) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray] | None:
        """The vehicle's trajectory rolled out on the plant's step until its front reaches
        ``clear_m``: the speed law to cruise speed (``target`` None: the earliest arrival), or
        the minimum-jerk arrival plan to ``target = (t_go, v_f, a_f)`` (stop line in ``t_go``
        [s] at ``v_f`` with ``a_f``) then the speed law; jerk (K,), s, v, a (K + 1,). None if it
        would crawl in the box or takes longer than the horizon."""
        p = self.p
        out = np.empty((4, p.rollout_steps + 1))
        k = plan_rollout_k(p.bounds, p.law, p.roll, float(s0), float(v0), float(a0),
                           float(clear_m), target or (0.0, 0.0, 0.0), target is not None, out)
        return rollout_taken(out, k)

    def _room_downstream(self, obs: Observation, seg: int, move: int) -> bool:
        """The downstream link can take one more vehicle stopping behind those bound there;
        a vehicle entering the network from an entry road leaves one more place free (the
        links' last places are kept for the vehicles already inside, so the internal links
        of a cycle cannot all fill up and lock: gridlock avoidance)."""
        net = self.net
        to = net.movements[move].to_segment
        if self._exit[to]:
            return True
        on = int(np.count_nonzero(obs.seg == to))
        coming = sum(
            1 for vid, pl in self.plans.items()
            if net.movements[pl.move].to_segment == to
            and vid in self._seg_of and self._seg_of[vid] != to
        )
        spare = 1 if net.segments[seg].kind == SegmentKind.ENTRY else 0
        p = self.p
        room = net.length_m[to] - (on + coming + 1 + spare) * (p.headway_m + p.hold_margin_m)
        return bool(room >= self._queue_stop_m)

    # ------------------------------------------------------------------ the step
    def control(self, obs: Observation, step: int) -> Command:
        """One step: follow plans (re-checking them), ask for reservations, supervise (module
        docstring)."""
        n = obs.ids.size
        if not n:
            return Command(jerk_mps3=np.zeros(0))
        p = self.p
        self.manager.expire(obs.t_s)
        self._seg_of = dict(zip(obs.ids.tolist(), obs.seg.tolist(), strict=True))
        fc = Forecast(self.net, p, obs, step, self.plans, self.committed, self._exit)
        jerk = np.zeros(n)
        planned = np.zeros(n, dtype=bool)
        reserved = np.zeros(n, dtype=bool)
        for j, vid in enumerate(obs.ids.tolist()):
            self._follow(fc, j, vid, jerk, planned, reserved)
        if self.kept:
            self._amend_kept(fc, planned, reserved)
        for j in np.flatnonzero(~planned & (obs.next_seg >= 0) & ~reserved).tolist():
            self._maybe_request(fc, j, jerk, planned, reserved)
        has_box = obs.next_seg >= 0
        down = self.net.downstream[obs.seg]
        free = ~planned
        if free.any():
            x_stop = np.where(has_box & ~reserved & (down >= 0), -p.hold_margin_m, np.inf)
            x_stop = np.minimum(x_stop, fc.lead_stop)
            v_ref = free_v_ref(p, obs.s_m, obs.v_mps, x_stop)
            jerk[free] = self._speed_law(obs.v_mps[free], obs.a_mps2[free], v_ref[free])
        hold = has_box & ~reserved & (down >= 0)
        state = np.column_stack([obs.s_m, obs.v_mps, obs.a_mps2])
        fleet = FleetStep(obs.t_s, p.dt_s, obs.ids, obs.seg, obs.move, obs.next_seg, state,
                          obs.leader, obs.leader_s_m, [])
        out, _held = self.sup.step(fleet, jerk, hold=hold)
        return Command(jerk_mps3=out)

    def _drop(self, vid: int, pl: Plan, t_s: float, counter: str) -> None:
        """Cancel ``vid``'s reservation and plan (it can still stop): it stops at its line and
        asks again after ``retry_s``."""
        self.manager.cancel(vid, pl.intersection)
        del self.plans[vid]
        self.next_request_s[vid] = t_s + self.p.retry_s
        self.counters[counter] += 1

    def _follow(self, fc: Forecast, j: int, vid: int, jerk: FloatArray, planned: BoolArray,
                reserved: BoolArray) -> None:
        """Row ``j``: replay its plan; before its stop line re-check it against the forecast
        every ``recheck_s`` and at its last comfortable stopping point, and give it up if it
        fails or if the vehicle was pushed off it while it can still stop; a vehicle committed
        to its box (kept reservation, no plan) stays reserved until it has entered."""
        obs, p, net = fc.obs, self.p, self.net
        seg = int(obs.seg[j])
        c = self.committed.get(vid)
        if c is not None:
            if c == seg:
                reserved[j] = True
            else:
                del self.committed[vid]
        pl = self.plans.get(vid)
        if pl is None:
            return
        k = fc.step - pl.step0
        if k >= pl.jerk.size:
            del self.plans[vid]
            return
        before = seg == pl.approach
        q = float(obs.s_m[j]) if before else (
            float(obs.s_m[j]) + net.length_m[seg] + net.move_length_m[pl.move])
        if abs(q - pl.s[k]) > p.deviation_m or abs(obs.v_mps[j] - pl.v[k]) > 0.1:
            stop = float(stop_distance_m(np.array([obs.v_mps[j]]), np.array([obs.a_mps2[j]]),
                                         p.emergency_decel_mps2, p.emergency_jerk_mps3)[0])
            if before and q + stop <= -p.hold_margin_m:
                self._drop(vid, pl, obs.t_s, "deviations_cancelled")
                return
            self.counters["deviations_kept"] += 1
            del self.plans[vid]  # keeps its reservation; drives the speed law across
            self.kept[vid] = pl.move
            if before:
                self.committed[vid] = pl.approach
                reserved[j] = True
            return
        every = max(1, round(p.recheck_s / p.dt_s))
        if before and k <= pl.k_commit and (k == pl.k_commit or k % every == 0):
            rest = (pl.s[k:], pl.v[k:], pl.a[k:])
            if not fc.plan_ok(j, vid, seg, pl.move, rest):
                self._drop(vid, pl, obs.t_s, "rechecks_cancelled")
                return
        jerk[j] = pl.jerk[k]
        planned[j] = True
        reserved[j] = before

    def _amend_kept(self, fc: Forecast, planned: BoolArray, reserved: BoolArray) -> None:
        """Every vehicle pushed off its plan too late to stop (``kept``) holds, until its body
        has left the box, the union of its reservation and its forecast passage from its state
        now (:meth:`ReservationManager.amend`); a conflicting reservation whose holder can
        still stop before its line (emergency braking) is revoked (it stops and asks again),
        else counted (``revoke_failed``)."""
        obs, p, net = fc.obs, self.p, self.net
        n = int(math.ceil(p.horizon_s / p.dt_s))
        for vid, move in list(self.kept.items()):
            j = fc.row_of.get(vid)
            if j is None:
                del self.kept[vid]
                continue
            approach = net.movements[move].from_segment
            seg = int(obs.seg[j])
            off = 0.0 if seg == approach else float(net.length_m[seg] + net.move_length_m[move])
            if float(obs.s_m[j]) + off >= self.manager.tiles.movements[move].clear_m:
                del self.kept[vid]
                continue
            (s, _v, _a), m_off = fc.motion(j, n)
            q = np.maximum.accumulate(s + m_off + off)
            times = obs.t_s + p.dt_s * np.arange(q.size)
            arrival = float(np.interp(0.0, q, times)) if q[0] < 0.0 else obs.t_s
            for other in self.manager.amend(vid, move, times, q, arrival):
                self._revoke(fc, other, planned, reserved)

    def _revoke(self, fc: Forecast, vid: int, planned: BoolArray, reserved: BoolArray) -> None:
        """Take ``vid``'s reservation back if it can still stop before its line."""
        obs, p = fc.obs, self.p
        pl = self.plans.get(vid)
        j = fc.row_of.get(vid)
        if pl is None or j is None or int(obs.seg[j]) != pl.approach:
            self.counters["revoke_failed"] += 1
            return
        stop = stop_distance_one_m(float(obs.v_mps[j]), float(obs.a_mps2[j]),
                                   p.emergency_decel_mps2, p.emergency_jerk_mps3)
        if float(obs.s_m[j]) + stop > -p.hold_margin_m:
            self.counters["revoke_failed"] += 1
            return
        self._drop(vid, pl, obs.t_s, "revoked")
        planned[j] = False  # this step already: the law of a vehicle without a plan
        reserved[j] = False

    def _maybe_request(self, fc: Forecast, j: int, jerk: FloatArray, planned: BoolArray,
                       reserved: BoolArray) -> None:
        """Row ``j`` (no plan, next box not reserved) asks for its passage when it is near
        the line, its retry time has come, its lane leader holds this box and the exit link
        has storage for it."""
        obs, p, net = fc.obs, self.p, self.net
        vid = int(obs.ids[j])
        t = obs.t_s
        seg = int(obs.seg[j])
        d_req = min(p.request_distance_m, float(net.length_m[seg]))
        if float(obs.s_m[j]) < -d_req or t < self.next_request_s.get(vid, -math.inf):
            return
        lr = int(obs.leader[j])
        if lr >= 0 and bool(obs.leader_same_segment[j]):
            lead = self.plans.get(int(obs.ids[lr]))
            if lead is None or lead.approach != seg:
                return  # its leader has not got this box yet: ask after it
        move = self._move_of(seg, int(obs.next_seg[j]))
        self.next_request_s[vid] = t + p.retry_s
        if not self._room_downstream(obs, seg, move):
            self.counters["requests_blocked_downstream"] += 1
            return
        plan = self._plan(fc, j, seg, move)
        if plan is None:
            self.counters["plans_rejected_locally"] += 1
            return
        times = t + p.dt_s * np.arange(plan.s.size)
        q = np.maximum.accumulate(plan.s)  # (at rest the plant's front may slip back a hair)
        arrival = float(np.interp(0.0, q, times))
        if self.manager.request(vid, move, times, q, arrival) is not None:
            self.plans[vid] = plan
            jerk[j] = plan.jerk[0]
            planned[j] = True
            reserved[j] = True

    def _plan(self, fc: Forecast, j: int, seg: int, move: int) -> Plan | None:
        """The vehicle's request: its earliest arrival (the speed law to cruise speed), else,
        when that fails the forecast checks, the minimum-jerk plan to the same stop line
        ``retry_s``, 2 ``retry_s``, 3 ``retry_s`` later at the same speed."""
        p, obs = self.p, fc.obs
        vid = int(obs.ids[j])
        s, v, a = float(obs.s_m[j]), float(obs.v_mps[j]), float(obs.a_mps2[j])
        clear = self.manager.tiles.movements[move].clear_m
        first = self.rollout(s, v, a, clear)
        if first is None:
            return None
        k0 = int(np.searchsorted(first[1], 0.0))
        t_go0 = k0 * p.dt_s
        for extra in range(4):
            out = first if extra == 0 else self.rollout(
                s, v, a, clear, (t_go0 + extra * p.retry_s, float(first[2][k0]),
                                 float(first[3][k0])))
            if out is not None and fc.plan_ok(j, vid, seg, move, out[1:]):
                js, ss, vs, as_ = out
                return Plan(fc.step, self.net.movements[move].intersection, move, seg,
                            js, ss, vs, as_, k_commit=self._commit_index(ss, vs, as_))
        return None

    def _commit_index(self, s: FloatArray, v: FloatArray, a: FloatArray) -> int:
        """The last plan index from which the vehicle can still stop before its line with
        the comfortable braking curve (-1: none)."""
        p = self.p
        d = stop_distance_m(v, a, p.comfort_decel_mps2, p.comfort_jerk_mps3)
        can = np.flatnonzero(s + d <= -p.hold_margin_m)
        return int(can[-1]) if can.size else -1

    def report(self) -> dict[str, object]:
        """JSON-ready counters of the manager and the drivers."""
        return {**self.manager.report.as_dict(), **self.counters,
                "supervisor_interventions": self.sup.report.interventions}


def aim_controller(scenario: Scenario, dsg: Design) -> AimController:
    """The ``aim`` controller of ``scenario`` on ``dsg``: its manager, drivers and the same
    car-following supervisor as Kuramoto's (box admission off: the manager decides the box)."""
    sp = scenario_supervisor_params(scenario, dsg)
    if sp is None:
        raise ValueError("controller 'aim' needs the supervisor (scenario supervisor.enabled)")
    veh = scenario.vehicle
    sup = Supervisor(dsg.network, replace(sp, admission=False, merge_projection=False),
                     veh.length_m, veh.width_m)
    return AimController(dsg.network, aim_manager(scenario, dsg), aim_driver_params(scenario), sup)


def aim_control(ctrl: AimController) -> Control:
    """The episode callback of ``ctrl``."""
    return ctrl.control


__all__ = [
    "AimController", "AimDriverParams", "Plan", "aim_control", "aim_controller",
    "aim_driver_params", "aim_manager", "min_jerk_u0",
]
