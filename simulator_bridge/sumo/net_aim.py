"""The ``aim`` control of ``kv2x sumo run --net`` (:class:`NetAimControl`): automated vehicles
that reserve their passage through every junction from an AIM-style intersection manager
(Dresner & Stone, JAIR 2008: first come, first served), on a SUMO network.

* **Manager**: the bundled plant's :class:`~simulator_bridge.competitors.aim_manager.
  ReservationManager` (FCFS, time buffer, the design gap ``g`` between conflicting
  reservations, expiry) on the network's conflict zones (:class:`simulator_bridge.sumo.
  aim_zones.ZoneMap`: every foe pair of SUMO's junction logic one resource, the safety
  monitor's zone plus a static buffer).
* **Drivers** (the bundled AIM driver's laws, :mod:`simulator_bridge.competitors.aim_plans`):
  without a reservation of its next junction a vehicle follows the comfortable braking curve
  to its hold point (the stop line, or the first conflict zone, less the hold margin) and the
  car-following rule holds it there (a virtual obstacle). From ``request_distance_m`` before
  the line, when its lane leader already holds this junction (it cannot pass it) and the exit
  lane has storage for it (an entry lane leaves one place more: gridlock avoidance), it asks
  for its earliest passage: the speed law to cruise speed rolled out on SUMO's own update
  (speed at the end of the step from the commanded jerk, position by that speed), checked
  before it is sent with the supervisor's stopping invariant against its lane leader's
  forecast (its granted plan, else the law of a vehicle without a plan) and against every
  granted plan of another approach into the same exit, in both orders
  (:func:`simulator_bridge.competitors.aim_predict.invariant_ok`). Refused, it asks again
  after ``retry_s``.
* **Granted**, it replays the plan's jerk (SUMO integrates it exactly, so it is where it
  reserved to be). Pushed off its plan by more than ``deviation_m`` (the car-following rule
  braked it) while it can still stop comfortably before its hold point, it cancels and asks
  again (``deviations_cancelled``); too late to stop, it keeps the reservation, which until its
  body has left the junction is amended every step to cover its forecast passage as well; a
  conflicting reservation whose holder can still stop is revoked (``revoked``), the others are
  counted (``revoke_failed``).
* **Safety**: the car-following rule (:func:`simulator_bridge.sumo.net_kuramoto.car_following`, the
  stopping invariant towards the leader) over every command; the run's monitors
  (:class:`simulator_bridge.evaluation.net_safety.NetSafetyMonitor`, SUMO's collisions, the SSM
  device) as for every controller. A movement without a foe has no zone to reserve: its request
  is granted without a table check (counted per movement, ``no_foe_grants``), the room and
  leader checks still apply. Every vehicle is driven (``aim`` has no mixed traffic: a demand
  with vehicles SUMO would drive is refused, :class:`AimMixedTraffic`); a vehicle
  type longer than the scenario's car books its zones with the demand's longest length, and
  its leaders' positions come shifted by their extra length (:class:`NetSumoPlant`).
"""

from __future__ import annotations

import math

import numpy as np

from agent.arrays import BoolArray, FloatArray
from agent.safety.safe_following import SupervisorParams
from agent.safety.stop_distance import stop_distance_one_m
from agent.scenario.model import Scenario
from infrastructure.roads.design import RoadDesign
from simulator_bridge.competitors.aim_law_kernel import euler_rollout_k
from simulator_bridge.competitors.aim_manager import AimParams, ReservationManager
from simulator_bridge.competitors.aim_plans import (
    AimDriverParams,
    aim_driver_params,
    free_rollout,
    free_v_ref,
    rollout_taken,
)
from simulator_bridge.competitors.aim_predict import Motion, invariant_ok
from simulator_bridge.evaluation.episode import Command
from simulator_bridge.plant.grid import Observation
from simulator_bridge.sumo.aim_zones import ZoneMap
from simulator_bridge.sumo.net_kuramoto import car_following
from simulator_bridge.sumo.net_plant import NetSumoPlant

__all__ = ["AimMixedTraffic", "NetAimControl", "NetPlan", "euler_rollout"]


class NetPlan:
    """A granted passage: movement, approach, the step it starts at and the jerk (K,) with the
    states (K + 1,) of the vehicle's front in the approach frame (box progress)."""

    def __init__(self, step0: int, move: int, approach: int, jerk: FloatArray,
                 s: FloatArray, v: FloatArray, a: FloatArray) -> None:
        self.step0, self.move, self.approach = step0, move, approach
        self.jerk, self.s, self.v, self.a = jerk, s, v, a


def euler_rollout(p: AimDriverParams, s0: float, v0: float, a0: float, clear_m: float
                  ) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray] | None:
    """The earliest passage from ``(s0, v0, a0)``: the speed law to cruise speed on SUMO's
    update (:meth:`simulator_bridge.sumo.plant.SumoStepper.apply`: ``v' = v + a dt + u dt^2/2``,
    ``a' = a + u dt``, then SUMO's Euler step ``s' = s + v' dt``), until the front reaches
    ``clear_m``; jerk (K,), s, v, a (K + 1,). None beyond the horizon."""
    out = np.empty((4, p.rollout_steps + 1))
    k = euler_rollout_k(p.bounds, p.law, p.cruise_speed_mps, float(s0), float(v0), float(a0),
                        float(clear_m), out)
    return rollout_taken(out, k)


class AimMixedTraffic(ValueError):
    """``aim`` asked to run beside vehicles that SUMO drives (it reserves for every vehicle)."""


class NetAimControl:
    """The AIM drivers and their manager on a road design (module docstring); the instance is
    the episode callback."""

    def __init__(self, d: RoadDesign, scenario: Scenario, plant: NetSumoPlant) -> None:
        if plant.controlled is not None and not bool(np.all(plant.controlled)):
            theirs = int(np.count_nonzero(~plant.controlled))
            raise AimMixedTraffic(
                f"aim drives every vehicle and has no mixed traffic: {theirs} of "
                f"{plant.controlled.size} vehicles would be SUMO's drivers (another class, or "
                "longer than the design's safety distance)")
        self.d, self.plant = d, plant
        g = d.graph
        base = aim_driver_params(scenario)
        self.p = p = base.model_copy(update={"headway_m": d.params.safety_distance_m})
        self.sup = SupervisorParams(headway_m=d.params.safety_distance_m,
                                    emergency_decel_mps2=p.emergency_decel_mps2,
                                    emergency_jerk_mps3=p.emergency_jerk_mps3,
                                    hold_margin_m=p.hold_margin_m)
        veh = scenario.vehicle
        # every reservation is as long as the longest vehicle's of the demand (the leaders'
        # positions come shifted by their extra length from the plant)
        self.zones = ZoneMap(g, AimParams(
            gap_s=d.booking_gap_s,
            length_m=veh.length_m + float(plant.extra_length_m.max(initial=0.0)),
            width_m=veh.width_m))
        self.manager = ReservationManager(self.zones)
        self.seg_len, self.box = plant.length_m, plant.box_m
        self.move_of = {(m.from_segment, m.to_segment): m.index for m in g.movements}
        self.box_of = [mt.intersection for mt in self.zones.movements]
        self.to_seg = np.array([m.to_segment for m in g.movements], dtype=np.int64)
        self.exit_seg = np.array([s.kind == "exit" for s in g.segments])
        self.entry_seg = np.array([s.kind == "entry" for s in g.segments])
        self.hold_m = np.array([min(-p.hold_margin_m, self.zones.first_zone_m(m.index)
                                    - p.hold_margin_m) for m in g.movements])
        self.s_hw = p.headway_m + p.headway_margin_m
        self._queue_stop_m = stop_distance_one_m(p.cruise_speed_mps, 0.0, p.comfort_decel_mps2,
                                                p.comfort_jerk_mps3)
        self.plans: dict[int, NetPlan] = {}
        #: vehicle -> the movement whose junction it holds (from the grant until its front has
        #: cleared it; the manager's table may expire a reservation of no zone earlier)
        self.granted: dict[int, int] = {}
        self.kept: dict[int, int] = {}  # vehicle -> movement of a reservation kept off-plan
        self.next_request_s: dict[int, float] = {}
        self.first_request_s: dict[int, float] = {}
        self._step = 0
        self._failed: set[tuple[int, int]] = set()  # (kept vehicle, holder it could not revoke)
        #: the first deviations from a granted plan (time, vehicle, how far off)
        self.deviation_events: list[dict[str, object]] = []
        self.counters = {"requests_blocked_downstream": 0, "plans_rejected_locally": 0,
                         "deviations_cancelled": 0, "deviations_kept": 0, "revoked": 0,
                         "revoke_failed": 0, "no_foe_grants": 0, "unreserved_entries": 0}

    # ----------------------------------------------------------------- helpers
    def forget(self, vid: int) -> None:
        """A vehicle left: its plan and reservations go."""
        self.plans.pop(vid, None)
        self.granted.pop(vid, None)
        self.kept.pop(vid, None)
        self.next_request_s.pop(vid, None)
        self.first_request_s.pop(vid, None)
        self.manager.release(vid)

    def _next_move(self, obs: Observation, k: int) -> int:
        nx = int(obs.next_seg[k])
        return self.move_of.get((int(obs.seg[k]), nx), -1) if nx >= 0 else -1

    def _prog(self, obs: Observation, k: int, pl: NetPlan) -> float:
        """Row ``k``'s front in ``pl``'s approach frame."""
        sg = int(obs.seg[k])
        s = float(obs.s_m[k])
        return s if sg == pl.approach else s + float(self.seg_len[sg] + self.box[pl.move])

    def _line_past_m(self, move: int) -> float:
        """The hold point of the junction after ``move``'s exit lane, in its approach frame."""
        to = int(self.to_seg[move])
        if self.exit_seg[to]:
            return math.inf
        return float(self.box[move] + self.seg_len[to]) - self.p.hold_margin_m

    def motion(self, obs: Observation, k: int, n: int) -> tuple[Motion, float]:
        """Row ``k``'s forecast for ``n`` steps (its plan, then the law of a vehicle without
        one) and the offset from that motion's frame into the row's current frame."""
        vid = int(obs.ids[k])
        pl = self.plans.get(vid)
        p = self.p
        if pl is not None:
            i = min(self._step - pl.step0, pl.s.size - 1)
            s, v, a = pl.s[i:i + n], pl.v[i:i + n], pl.a[i:i + n]
            if s.size < n:
                rest = free_rollout(p, float(s[-1]), float(v[-1]), float(a[-1]),
                                    self._line_past_m(pl.move), n - s.size + 1)
                s, v, a = (np.concatenate([x, r[1:]]) for x, r in zip((s, v, a), rest,
                                                                      strict=True))
            return (s, v, a), float(obs.s_m[k]) - self._prog(obs, k, pl)
        mn = self._next_move(obs, k)
        x_stop = self.hold_m[mn] if mn >= 0 and self.granted.get(vid) != mn else math.inf
        if vid in self.kept:
            x_stop = math.inf
        return free_rollout(p, float(obs.s_m[k]), float(obs.v_mps[k]), float(obs.a_mps2[k]),
                            float(x_stop), n), 0.0

    # ----------------------------------------------------------------- the step
    def __call__(self, obs: Observation, step: int) -> Command:
        n = obs.ids.size
        self._step = step
        if not n:
            return Command(jerk_mps3=np.zeros(0))
        p = self.p
        self.manager.expire(obs.t_s)
        jerk = np.zeros(n)
        planned = np.zeros(n, dtype=bool)
        for k in range(n):
            self._follow(obs, k, jerk, planned)
        if self.kept:
            self._amend_kept(obs, planned)
        cands = [k for k in range(n) if not planned[k] and self._wants(obs, k)]
        cands.sort(key=lambda k: (self.first_request_s.setdefault(int(obs.ids[k]), obs.t_s),
                                  int(obs.ids[k])))
        for k in cands:
            self._request(obs, k, jerk, planned)
        hold = np.full(n, math.inf)
        for k in np.flatnonzero(~planned).tolist():
            mn = self._next_move(obs, k)
            vid = int(obs.ids[k])
            if mn >= 0 and vid not in self.kept and self.granted.get(vid) != mn:
                hold[k] = self.hold_m[mn]
        free = ~planned
        if free.any():
            v_ref = free_v_ref(p, obs.s_m, obs.v_mps, hold)
            a_ref = np.clip(p.speed_gain_per_s * (v_ref - obs.v_mps), -p.comfort_decel_mps2,
                            p.a_max_mps2)
            u = np.clip(p.accel_gain_per_s * (a_ref - obs.a_mps2), p.jerk_min_mps3,
                        p.jerk_max_mps3)
            jerk[free] = u[free]
        state = np.column_stack([obs.s_m, obs.v_mps, obs.a_mps2])
        out, _braked = car_following(state, jerk, obs.leader, obs.leader_s_m, hold, self.sup,
                                      p.dt_s)
        self._count_unreserved(obs)
        return Command(jerk_mps3=out)

    def _follow(self, obs: Observation, k: int, jerk: FloatArray, planned: BoolArray) -> None:
        """Row ``k`` with a plan: replay it, or react to a deviation (module docstring)."""
        vid = int(obs.ids[k])
        pl = self.plans.get(vid)
        if pl is None:
            return
        p = self.p
        i = self._step - pl.step0
        sg = int(obs.seg[k])
        if sg != pl.approach and (sg != int(self.to_seg[pl.move]) or int(obs.move[k]) != pl.move):
            del self.plans[vid]  # not on the planned path (beyond its exit lane): through
            self.granted.pop(vid, None)
            return
        q = self._prog(obs, k, pl)
        if i >= pl.jerk.size or q >= self.zones.movements[pl.move].clear_m:
            del self.plans[vid]  # through: the law of a vehicle without a plan takes over
            if q >= self.zones.movements[pl.move].clear_m:
                self.granted.pop(vid, None)
            else:
                self.kept[vid] = pl.move  # the plan ran out before the box was clear
            return
        if abs(q - float(pl.s[i])) > p.deviation_m:
            before = int(obs.seg[k]) == pl.approach
            if len(self.deviation_events) < 20:
                self.deviation_events.append({
                    "t_s": round(obs.t_s, 2), "vehicle": vid, "movement": pl.move,
                    "off_plan_m": round(q - float(pl.s[i]), 3), "front_m": round(q, 2)})
            stop = stop_distance_one_m(float(obs.v_mps[k]), float(obs.a_mps2[k]),
                                      p.comfort_decel_mps2, p.comfort_jerk_mps3)
            del self.plans[vid]
            if before and q + stop <= self.hold_m[pl.move]:
                self.manager.cancel(vid, self.zones.movements[pl.move].intersection)
                self.granted.pop(vid, None)
                self.next_request_s[vid] = obs.t_s + p.retry_s
                self.counters["deviations_cancelled"] += 1
            else:
                self.kept[vid] = pl.move
                self.counters["deviations_kept"] += 1
            return
        jerk[k] = pl.jerk[i]
        planned[k] = True

    def _wants(self, obs: Observation, k: int) -> bool:
        """Row ``k`` asks now: near its line, retry time come, not holding its next junction,
        its lane leader holding it already."""
        vid = int(obs.ids[k])
        mn = self._next_move(obs, k)
        if mn < 0 or vid in self.kept or float(obs.s_m[k]) < -min(
                self.p.request_distance_m, float(self.seg_len[int(obs.seg[k])])):
            return False
        if obs.t_s < self.next_request_s.get(vid, -math.inf):
            return False
        if self.granted.get(vid) == mn:
            return False
        lr = int(obs.leader[k])
        if lr >= 0 and bool(obs.leader_same_segment[k]):
            lm = self.granted.get(int(obs.ids[lr]))  # its leader holds this junction
            return lm is not None and self.box_of[lm] == self.box_of[mn]
        return True
        return True

    def _room(self, obs: Observation, k: int, move: int) -> bool:
        """The exit lane has storage for one more vehicle stopping behind those bound there
        (an entry lane's vehicle leaves one place more)."""
        to = int(self.to_seg[move])
        if self.exit_seg[to]:
            return True
        on = int(np.count_nonzero(obs.seg == to))
        seg_of = dict(zip(obs.ids.tolist(), obs.seg.tolist(), strict=True))
        coming = sum(1 for v, pl in self.plans.items()
                     if int(self.to_seg[pl.move]) == to and seg_of.get(v, to) != to)
        coming += sum(1 for v, m in self.kept.items()
                      if int(self.to_seg[m]) == to and seg_of.get(v, to) != to)
        spare = 1 if self.entry_seg[int(obs.seg[k])] else 0
        room = self.seg_len[to] - (on + coming + 1 + spare) * (self.s_hw + self.p.hold_margin_m)
        return bool(room >= self._queue_stop_m)

    def _request(self, obs: Observation, k: int, jerk: FloatArray, planned: BoolArray) -> None:
        """Row ``k`` asks for its earliest passage (module docstring)."""
        p = self.p
        vid, seg = int(obs.ids[k]), int(obs.seg[k])
        mn = self._next_move(obs, k)
        self.next_request_s[vid] = obs.t_s + p.retry_s
        if not self._room(obs, k, mn):
            self.counters["requests_blocked_downstream"] += 1
            return
        mt = self.zones.movements[mn]
        out = euler_rollout(p, float(obs.s_m[k]), float(obs.v_mps[k]), float(obs.a_mps2[k]),
                            mt.clear_m)
        if out is None or not self._plan_ok(obs, k, vid, mn, out[1:]):
            self.counters["plans_rejected_locally"] += 1
            return
        js, ss, vs, as_ = out
        times = obs.t_s + p.dt_s * np.arange(ss.size)
        q = np.maximum.accumulate(ss)
        arrival = float(np.interp(0.0, q, times)) if q[0] < 0.0 else obs.t_s
        if self.manager.request(vid, mn, times, q, arrival) is None:
            return
        if not mt.tiles.size:
            self.counters["no_foe_grants"] += 1
        self.plans[vid] = NetPlan(self._step, mn, seg, js, ss, vs, as_)
        self.granted[vid] = mn
        self.first_request_s.pop(vid, None)
        jerk[k] = js[0]
        planned[k] = True

    def _plan_ok(self, obs: Observation, k: int, vid: int, move: int, f: Motion) -> bool:
        """The plan ``f`` against the lane leader's forecast and every granted plan of another
        approach into the same exit (both orders, from when the one ahead is in the box)."""
        n = f[0].size
        lr = int(obs.leader[k])
        if lr >= 0:
            (s_l, v_l, a_l), off = self.motion(obs, lr, n)
            shift = float(obs.leader_s_m[k]) - float(obs.s_m[lr]) + off
            if not np.all(invariant_ok(self.p, self.s_hw, f, (s_l + shift, v_l, a_l))):
                return False
        to, seg = int(self.to_seg[move]), int(obs.seg[k])
        e_f = f[0] - float(self.box[move])
        row_of = {int(v): j for j, v in enumerate(obs.ids.tolist())}
        for oid, pl in self.plans.items():
            if oid == vid or pl.approach == seg or int(self.to_seg[pl.move]) != to:
                continue
            j = row_of.get(oid)
            if j is None:
                continue
            (s_o, v_o, a_o), _ = self.motion(obs, j, n)
            len_o = float(self.box[pl.move])
            e_o = s_o - len_o
            behind = e_f <= e_o
            both = np.where(behind, e_o >= -len_o, e_f >= -float(self.box[move]))
            if not both.any():
                continue
            ok_f = invariant_ok(self.p, self.s_hw, (e_f, f[1], f[2]), (e_o, v_o, a_o))
            ok_o = invariant_ok(self.p, self.s_hw, (e_o, v_o, a_o), (e_f, f[1], f[2]))
            if not np.all(np.where(behind, ok_f, ok_o)[both]):
                return False
        return True

    def _amend_kept(self, obs: Observation, planned: BoolArray) -> None:
        """Every vehicle off its plan too late to stop holds, until its body has left the
        junction, the union of its reservation and its forecast passage; conflicting holders
        that can still stop are revoked, the others counted (``revoke_failed``)."""
        p = self.p
        row_of = {int(v): j for j, v in enumerate(obs.ids.tolist())}
        n = int(math.ceil(p.horizon_s / p.dt_s))
        for vid, move in list(self.kept.items()):
            k = row_of.get(vid)
            mt = self.zones.movements[move]
            if k is None:
                del self.kept[vid]
                continue
            sg = int(obs.seg[k])
            off = 0.0 if sg == mt.approach else float(self.seg_len[sg] + self.box[move])
            if float(obs.s_m[k]) + off >= mt.clear_m:
                del self.kept[vid]
                self.granted.pop(vid, None)
                continue
            s, _v, _a = free_rollout(p, float(obs.s_m[k]), float(obs.v_mps[k]),
                                     float(obs.a_mps2[k]), math.inf, n)
            q = np.maximum.accumulate(s + off)
            times = obs.t_s + p.dt_s * np.arange(q.size)
            arrival = float(np.interp(0.0, q, times)) if q[0] < 0.0 else obs.t_s
            for other in self.manager.amend(vid, move, times, q, arrival):
                self._revoke(obs, row_of.get(other), other, vid, planned)

    def _revoke(self, obs: Observation, k: int | None, vid: int, by: int,
                planned: BoolArray) -> None:
        """Take ``vid``'s reservation back (it conflicts with ``by``'s amended one) if it can
        still stop before its hold point; else count the pair once (``revoke_failed``)."""
        pl = self.plans.get(vid)
        p = self.p
        stop = math.inf if k is None else stop_distance_one_m(
            float(obs.v_mps[k]), float(obs.a_mps2[k]), p.emergency_decel_mps2,
            p.emergency_jerk_mps3)
        if pl is None or k is None or int(obs.seg[k]) != pl.approach or (
                float(obs.s_m[k]) + stop > self.hold_m[pl.move]):
            if (by, vid) not in self._failed:
                self._failed.add((by, vid))
                self.counters["revoke_failed"] += 1
            return
        self.manager.cancel(vid, self.zones.movements[pl.move].intersection)
        del self.plans[vid]
        self.granted.pop(vid, None)
        self.next_request_s[vid] = obs.t_s + p.retry_s
        self.counters["revoked"] += 1
        planned[k] = False  # this step already: held, the law of a vehicle without a plan

    def _count_unreserved(self, obs: Observation) -> None:
        """A vehicle past its line (or first zone) without a reservation of that junction (the hold
        failed): counted, and a reservation of its forecast passage is forced in so the later
        requests keep g to it."""
        for k in range(obs.ids.size):
            mn = self._next_move(obs, k)
            vid = int(obs.ids[k])
            # past the line or its first zone (the hold point plus the hold margin; a held
            # vehicle creeps up to its hold point itself)
            if mn < 0 or vid in self.kept or float(obs.s_m[k]) <= (
                    self.hold_m[mn] + self.p.hold_margin_m):
                continue
            if self.granted.get(vid) != mn:
                self.counters["unreserved_entries"] += 1
                self.granted[vid] = mn
                self.kept[vid] = mn

    def report(self) -> dict[str, object]:
        """JSON-ready counters of the manager and the drivers."""
        return {**self.manager.report.as_dict(), **self.counters,
                "junctions": self.zones.n_boxes,
                "conflict_zones": sum(self.zones.n_resources(b)
                                      for b in range(self.zones.n_boxes)),
                "movements_without_foe": sum(1 for m in self.zones.movements if not m.tiles.size),
                "deviation_events": self.deviation_events}
