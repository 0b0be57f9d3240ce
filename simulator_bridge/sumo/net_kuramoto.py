"""The Kuramoto control of ``kv2x sumo run --net`` (:class:`NetKuramotoControl`): the batched
:class:`~agent.controller.kuramoto.KuramotoController` on the road design, the yield rule of the
fallback movements (:class:`infrastructure.roads.yield_rule.FallbackYield`: a vehicle about to
take one is held at its stop line until its crossing keeps the gap), the vehicles that lost
their slot (braked, standing, or pushed back a wave by the slot check) yielding the same way,
the others yielding to one pushed back too late to stop, the phased foes of a vehicle held
:data:`STARVE_S` at its stop line yielding to it, the entry admission
(:class:`infrastructure.roads.admission.EntryAdmission`: a vehicle waits in a point queue
outside the network, SUMO not yet told of it, while its route cannot take it) and the
car-following rule over it all (:func:`agent.safety.safe_following.filter_jerk`)."""

from __future__ import annotations

import math

import numpy as np

from agent.controller.factory import kuramoto_controller, road_coordination
from agent.coordination.phase import order_parameter
from agent.safety.safe_following import SupervisorParams, filter_jerk, step_state, stop_distance_m
from agent.scenario.model import Scenario
from infrastructure.roads.admission import AdmissionParams, EntryAdmission
from infrastructure.roads.design import RoadDesign
from infrastructure.roads.yield_rule import (
    Approach,
    Candidate,
    FallbackYield,
    YieldParams,
    approach_jerk,
    crossing_jerk,
)
from simulator_bridge.evaluation.episode import Command
from simulator_bridge.evaluation.metrics import STOP_SPEED_MPS
from simulator_bridge.plant.grid import Observation
from simulator_bridge.runs.simulate import SlotTally
from simulator_bridge.sumo.config import SumoExportConfig
from simulator_bridge.sumo.net_fallback_slots import NetFallbackSlots, latest_accel_mps2
from simulator_bridge.sumo.net_passages import Passages, siblings
from simulator_bridge.sumo.net_plant import NetSumoPlant, served_movements

__all__ = ["CANDIDATE_RANGE_M", "STARVE_S", "YIELD_HORIZON_S", "NetKuramotoControl",
           "car_following", "latest_accel_mps2"]

#: A held fallback vehicle is considered for release from this far before its stop line [m].
CANDIDATE_RANGE_M = 30.0
#: Other vehicles are considered by the yield rule up to this far (route distance) [s at v_max].
YIELD_HORIZON_S = 30.0
#: A vehicle held this long at its stop line (a candidate of the yield rule, not released) is
#: starved: the phased vehicles of its foe movements that can still stop yield to it [s]
#: (a continuous phased flow leaves the yield rule no gap: fallback queues grew until SUMO
#: teleported their vehicles).
STARVE_S = 10.0


class NetKuramotoControl:
    """The Kuramoto controller, the yield rule of the fallback movements and the episode
    callback (the instance itself) that drives both through the car-following rule."""

    def __init__(
        self, d: RoadDesign, scenario: Scenario, plant: NetSumoPlant, slots: SlotTally,
        admission: AdmissionParams | None = None, fallback_slots: bool = False,
    ) -> None:
        """``admission``: the entry admission's limits (None: :class:`AdmissionParams`'
        defaults); ``fallback_slots``: held vehicles take slots (False: the yield rule)."""
        self.d = d
        self.plant = plant
        self.slots = slots
        self.dt = scenario.sim.dt_s
        cp = road_coordination(
            scenario, wavelength_m=d.params.wavelength_m, speed_mps=d.params.speed_mps,
            omega_rad_s=d.omega_rad_s, segment_wavelengths_m=d.wavelengths_m,
        )
        self.kur = kuramoto_controller(scenario, cp, d.offsets_rad)
        tp = self.kur.tracker.params
        self.sup = sup = SupervisorParams(headway_m=d.params.safety_distance_m)
        g = d.graph
        self.fallback = {m.index for m in g.movements} - served_movements(d)
        v_cross = d.params.speed_mps
        self.yp = yp = YieldParams(
            dt_s=self.dt, gap_s=d.booking_gap_s,
            v_max_mps=max(tp.v_max_mps, scenario.speed_limit_mps),
            a_max_mps2=max(tp.a_max_mps2, SumoExportConfig().accel_mps2),
            v_cross_mps=v_cross, a_cross_mps2=tp.a_max_mps2, jerk_mps3=tp.jerk_max_mps3,
            # the longest vehicle of the demand clears a box last
            length_m=scenario.vehicle.length_m + float(plant.extra_length_m.max(initial=0.0)),
            width_m=scenario.vehicle.width_m,
            headway_m=d.params.safety_distance_m, hold_margin_m=sup.hold_margin_m,
        )
        self.gate = FallbackYield(g, self.fallback, yp, sup)
        self.fb_slots = NetFallbackSlots(d, self.gate, yp) if fallback_slots else None
        self._t_go = np.zeros(0)  # the controller's time to go of this step's rows [s]
        self._caches()
        #: movement -> box progress up to which a vehicle past it may have left one of its
        #: zones less than the gap (plus two steps) ago at ``v_max`` [m]
        self._recent_m = np.array([
            self.gate.clear_m(m.index) + yp.v_max_mps * (yp.gap_s + 2.0 * yp.dt_s)
            for m in g.movements])
        self.move_of = {(m.from_segment, m.to_segment): m.index for m in g.movements}
        self.seg_len, self.box = plant.length_m, plant.box_m
        self.length_m = scenario.vehicle.length_m
        self.horizon_m = yp.v_max_mps * YIELD_HORIZON_S
        #: phased vehicles pushed off their slot (the car-following rule braked them on the
        #: approach): vehicle -> the movement at whose stop line they yield as a fallback vehicle
        self.off_slot: dict[int, int] = {}
        #: phased vehicles pushed back a wave too late to stop before their box: vehicle ->
        #: that movement; they enter it off their slot, the others yield to them
        self.committed: dict[int, int] = {}
        self.gate.off_slot = self.off_slot
        #: movements at whose stop line a held vehicle has waited :data:`STARVE_S` or more
        #: (the last step's): the phased vehicles of their foe movements yield to it
        self._starved: set[int] = set()
        #: (vehicle, movement) -> since when it is a held candidate there [s]
        self._cand_since: dict[tuple[int, int], float] = {}
        #: the entry admission: a vehicle waits outside the network until the segments of
        #: its route can take it (:mod:`infrastructure.roads.admission`, :meth:`_admit`)
        self.admission = EntryAdmission(self.seg_len, d.speeds_mps, d.wavelengths_m,
                                        d.params.safety_distance_m,
                                        admission or AdmissionParams())
        #: the point queue: arrived vehicles not yet added to SUMO, in order of arrival
        self.queue: list[int] = []
        self._order = np.argsort(plant.demand.arrival_s, kind="stable")
        self._next = 0  # the next vehicle of ``_order`` not yet arrived
        self._drivers_added = False  # SUMO's drivers (not held) added to SUMO
        self._entering: dict[int, int] = {}  # entry -> vehicle added, not yet inserted
        #: movement -> every lane connection between the same two edges: the movements a
        #: vehicle SUMO drives may take instead (it changes lanes by SUMO's rules)
        self.siblings = siblings(d, plant.lane_level)
        self.passages = Passages(plant, sup, self.siblings, self._recent_m, self.horizon_m,
                                 YIELD_HORIZON_S, yp.v_max_mps, d.params.speed_mps)
        #: movement -> the movements in conflict with it (the foe matrix)
        self.foes: dict[int, set[int]] = {}
        for c in g.conflicts:
            self.foes.setdefault(c.move_a, set()).add(c.move_b)
            self.foes.setdefault(c.move_b, set()).add(c.move_a)

    def _caches(self) -> None:
        """What is computed once per observation (the rows' emergency stopping distances [m]
        and next movements, and the observations they are of) and once per movement (the
        yield rule's hold position, :meth:`_hold_m`; and per vehicle its route for the
        entry admission)."""
        self._stop_obs: Observation | None = None
        self._moves_obs: Observation | None = None
        self._stop_m, self._next_moves = np.zeros(0), list[int]()
        self._hold_at: dict[int, float] = {}
        self._route_of: dict[int, tuple[int, int, tuple[int, ...]]] = {}  # :meth:`_waiting`

    def _hold_m(self, move: int) -> float:
        """The yield rule's hold position before ``move`` [m] (its zones are fixed)."""
        got = self._hold_at.get(move)
        if got is None:
            got = self._hold_at[move] = self.gate.hold_position_m(move)
        return got

    def forget(self, vid: int) -> None:
        """A vehicle left: the controller, the yield rule and the off-slot and committed lists
        forget it."""
        self.kur.forget(vid)
        self.gate.forget(vid)
        if self.fb_slots is not None:
            self.fb_slots.forget(vid)
        self.admission.forget(vid)
        self.off_slot.pop(vid, None)
        self.committed.pop(vid, None)

    def __call__(self, obs: Observation, step: int) -> Command:
        self._admit(obs)
        n = obs.ids.size
        if not n:
            return Command(jerk_mps3=np.zeros(0))
        state = np.column_stack([obs.s_m, obs.v_mps, obs.a_mps2])
        out = self.kur.step(obs.ids, obs.seg, state, obs.entered, obs.leader, obs.leader_s_m,
                            obs.leader_same_segment)
        self.slots.add(obs.ids, out.slot_miss)
        r, psi = order_parameter(out.theta_rad)
        if self.fb_slots is not None:
            self.fb_slots.clock(float(psi))
            self._t_go = np.asarray(out.time_to_go_s, dtype=np.float64)
        jerk = np.asarray(out.jerk_mps3, dtype=np.float64).copy()
        mine = np.array([self.plant.is_controlled(int(i)) for i in obs.ids], dtype=bool)
        # pushed back a wave, or off its slot and not pushed back (too late to stop for the
        # controller's comfortable brake, or pushed back once on this approach already): it
        # arrives off its slot, so it yields at its box or, committed, is yielded to
        off = np.zeros(n, dtype=bool)
        for m in (out.slot_miss, out.slot_late):
            if m is not None:
                off |= m
        if off.any():
            self._mark_slot_misses(obs, off & mine)
        free = self._off_plan(obs, mine)
        if free.any() or self._starved:
            self._yield_to_others(obs, mine, free)
        hold, cross = self._yield_at_boxes(obs, mine)
        # yielding (held ahead) with its wave passed (time to go <= 0): the tracker (its
        # fallback law) sees the leader but not the hold, so it would run at v_d into the
        # hold and the car-following rule's emergency brake; it closes up on its hold or
        # leader at the comfortable deceleration (``approach_jerk``), the rule bounds it
        creep = np.isfinite(hold) & ~cross & (np.asarray(out.time_to_go_s) <= 0.0)
        if creep.any():
            behind_m = np.where(obs.leader >= 0, obs.leader_s_m - self.sup.headway_m
                                - self.sup.headway_margin_m, np.inf)
            jerk[creep] = approach_jerk(obs.v_mps[creep], obs.a_mps2[creep], (np.minimum(
                behind_m, hold) - obs.s_m)[creep], self.yp, self.sup.comfort_decel_mps2)
        if not mine.all():
            self.plant.ignored_by_others(obs.ids[np.isfinite(hold)].tolist())
        if cross.any():
            jerk[cross] = crossing_jerk(obs.v_mps[cross], obs.a_mps2[cross], self.yp)
        jerk, braked = car_following(state, jerk, obs.leader, obs.leader_s_m, hold, self.sup,
                                      self.dt)
        self._mark_off_slot(obs, braked, cross, hold)
        return Command(jerk_mps3=jerk, r=float(r), path=out.path)

    def _next_move(self, obs: Observation, k: int) -> int:
        """The movement vehicle row ``k`` takes at its next box (-1: none)."""
        if self._moves_obs is not obs:  # every row's, once per observation
            move_of = self.move_of
            self._next_moves = [move_of.get((sg, nx), -1) if nx >= 0 else -1 for sg, nx in
                                zip(obs.seg.tolist(), obs.next_seg.tolist(), strict=True)]
            self._moves_obs = obs
        return self._next_moves[k]

    def _emergency_stop_m(self, obs: Observation) -> np.ndarray:
        """Every vehicle's jerk-limited stopping distance at the emergency limits [m] (computed
        once per observation: three steps of the control read it)."""
        if self._stop_obs is obs:
            return self._stop_m
        sup = self.sup
        self._stop_m = np.asarray(stop_distance_m(obs.v_mps, obs.a_mps2,
                                                  sup.emergency_decel_mps2,
                                                  sup.emergency_jerk_mps3), dtype=np.float64)
        self._stop_obs = obs
        return self._stop_m

    def _mark_slot_misses(self, obs: Observation, miss: np.ndarray) -> None:
        """A phased vehicle the controller pushed back a wave (its slot check, ``slot_miss``),
        or whose plan misses its slot without a push-back (``slot_late``), is off its slot
        from now on: it yields at its next box as a fallback vehicle, held
        this very step (the push-back comes a few metres before the stop line; the tracker,
        jerk-limited, may no longer reach the later wave and would enter the box between the
        slots: rand-2027 junction 39 at 12.7 s, vehicle 1 pushed back 17 m before its stop
        line at 9.3 m/s crossed it 3 s early into vehicle 0's slot). Only if it can still
        stop before its hold position at the emergency limits; a committed one keeps its
        slot plan and is *committed* (:meth:`_off_plan`): the others yield to it."""
        d_em = self._emergency_stop_m(obs)
        for k in np.flatnonzero(miss).tolist():
            mn = self._next_move(obs, k)
            if mn < 0 or mn in self.fallback:
                continue
            if obs.s_m[k] + d_em[k] <= self._hold_m(mn):
                self.off_slot[int(obs.ids[k])] = mn
            else:
                self.committed[int(obs.ids[k])] = mn

    def _off_plan(self, obs: Observation, mine: np.ndarray) -> np.ndarray:
        """The rows whose movements the others yield to: SUMO's drivers and the committed
        vehicles still before or in their box (forgotten once out of it)."""
        free = ~mine
        if self.committed:
            for k, vid in enumerate(obs.ids.tolist()):
                m = self.committed.get(vid)
                if m is None:
                    continue
                mk = int(obs.move[k])
                in_box = mk >= 0 and obs.s_m[k] < -self.seg_len[int(obs.seg[k])]
                if self._next_move(obs, k) == m or (in_box and mk == m):
                    free[k] = True
                else:
                    del self.committed[vid]
        return free

    def _yield_to_others(self, obs: Observation, mine: np.ndarray, free: np.ndarray) -> None:
        """Mixed traffic: a vehicle the method does not drive (SUMO's driver: a bus, another
        class) keeps SUMO's rules, a committed one (:meth:`_mark_slot_misses`) is off its
        slot (rows ``free``); every one of ours whose next movement conflicts with the
        movement such a vehicle is on or takes next, or with the movement of a vehicle
        starved at its stop line (:data:`STARVE_S`), yields at its stop line (off its slot),
        if it can still stop there."""
        theirs: set[int] = set()
        rmoves, hop = self.plant.demand.route_moves, self.plant.hop
        for k in np.flatnonzero(free).tolist():
            theirs.add(int(obs.move[k]))
            vid = int(obs.ids[k])
            if hop[vid] + 1 < rmoves.shape[1] and rmoves[vid, hop[vid] + 1] >= 0:
                theirs.update(self.siblings[int(rmoves[vid, hop[vid] + 1])])
        theirs.discard(-1)
        # a held vehicle starved at its stop line (:data:`STARVE_S`): its foes yield to it
        theirs |= self._starved
        d_em = self._emergency_stop_m(obs)
        for k in np.flatnonzero(mine & ~free).tolist():
            mn = self._next_move(obs, k)
            vid = int(obs.ids[k])
            # (an entry of an earlier box may outlive it: only one for this box counts)
            if (mn < 0 or self.off_slot.get(vid) == mn or mn in self.fallback
                    or not self.foes.get(mn, set()) & theirs):
                continue
            if obs.s_m[k] + d_em[k] <= self._hold_m(mn):
                self.off_slot[vid] = mn

    def _admit(self, obs: Observation) -> None:
        """The entry admission's step on a gated plant (:attr:`NetSumoPlant.gated`): the
        vehicles the method drives wait, once arrived, in a point queue at their first segment
        outside the network, in order of arrival, until the admission lets them in (its
        segments' tokens and room over the whole route, one per entry and step, none while
        the last one admitted there has not entered); then they are added to SUMO
        (:meth:`NetSumoPlant.insert`). SUMO's drivers are added at their arrival. On a plant
        that is not gated every vehicle is already in SUMO: none is held."""
        adm, plant, dem = self.admission, self.plant, self.plant.demand
        for vid, sg, v in zip(obs.ids.tolist(), obs.seg.tolist(), obs.v_mps.tolist(), strict=True):
            if vid in adm.admitted:  # standing: counted only where it stands (a queue)
                adm.reached(vid, sg, v < STOP_SPEED_MPS)
            else:
                adm.admitted.add(vid)  # in SUMO without the gate (a plant not gated)
        if not plant.gated:
            return
        order, t = self._order, obs.t_s
        if not self._drivers_added:  # SUMO's drivers depart at their arrival, as ungated
            self._drivers_added = True
            for v in np.flatnonzero(~plant.added).tolist():
                if not plant.is_controlled(v):
                    plant.insert(v, at_arrival=True)
                    adm.admitted.add(v)
        while self._next < order.size and dem.arrival_s[order[self._next]] <= t + 1e-9:
            v = int(order[self._next])
            self._next += 1
            if not plant.added[v]:
                self.queue.append(v)
        self._entering = {e: v for e, v in self._entering.items()
                          if not math.isfinite(plant.depart_s[v])}
        if not self.queue:
            return
        waiting = [self._waiting(v) for v in self.queue]
        occ = np.bincount(obs.seg, minlength=self.seg_len.size)
        got = adm.step(t, occ, waiting, closed_entries=set(self._entering))
        for v, e, _ in waiting:
            if v in got:
                plant.insert(v)
                self._entering[e] = v
        self.queue = [v for v in self.queue if v not in got]

    def _waiting(self, v: int) -> tuple[int, int, tuple[int, ...]]:
        """A queued vehicle as the admission reads it (id, entry, route; made once)."""
        got = self._route_of.get(v)
        if got is None:
            r = self.plant.demand.routes[v]
            got = self._route_of[v] = (v, int(r[0]), tuple(int(x) for x in r if x >= 0))
        return got

    def _yield_at_boxes(self, obs: Observation, mine: np.ndarray
                        ) -> tuple[np.ndarray, np.ndarray]:
        """The hold position of every vehicle (``inf``: none) and the mask of those crossing
        by their profile: a fallback (or off-slot) vehicle near its stop line is held unless
        the yield rule releases it (vehicles SUMO drives, ``~mine``, are never held)."""
        gate, off_slot, seg_len, box = self.gate, self.off_slot, self.seg_len, self.box
        n = obs.ids.size
        hold = np.full(n, math.inf)
        cross = np.zeros(n, dtype=bool)
        cands: list[tuple[int, Candidate]] = []
        released: set[int] = set()
        for k in range(n):
            if not mine[k]:
                continue
            vid, sg, s = int(obs.ids[k]), int(obs.seg[k]), float(obs.s_m[k])
            m = int(obs.move[k])
            in_box = m >= 0 and s < -seg_len[sg]
            if m >= 0 and off_slot.get(vid) == m:  # crossed (in or past that box, also while
                off_slot.pop(vid)  # released: ``continue`` below), not off slot at later boxes
            if in_box and gate.crossing(vid, m, s + seg_len[sg] + box[m]):
                cross[k] = True
                continue
            mn = self._next_move(obs, k)
            if mn < 0 or (mn not in self.fallback and off_slot.get(vid) != mn):
                continue
            if gate.crossing(vid, mn, s):
                cross[k] = True
                continue
            hold[k] = self._hold_m(mn)
            if s >= -CANDIDATE_RANGE_M:
                lead = int(obs.leader[k])
                cands.append((k, Candidate(
                    vid, mn, s, float(obs.v_mps[k]), float(obs.a_mps2[k]),
                    float(obs.leader_s_m[k]), float(obs.v_mps[lead]) if lead >= 0 else 0.0,
                    float(obs.a_mps2[lead]) if lead >= 0 else 0.0,
                    # ours brake no harder than the car-following rule's emergency limits
                    lead >= 0 and self.plant.is_controlled(int(obs.ids[lead])),
                )))
        if cands:
            # at most one release per junction and step, the longest held first: a vehicle
            # queued behind a held one counts as held there (:meth:`_others`), which is true
            # only while that one stays held
            # every candidate's wait at this stop line counts from now on
            since = {c.vehicle_id: gate.report.hold(c.vehicle_id, c.move, obs.t_s)
                     for _, c in cands}
            by_junction: dict[str, list[Candidate]] = {}
            for _, c in sorted(cands, key=lambda kc: (since[kc[1].vehicle_id],
                                                      kc[1].vehicle_id)):
                j = self.d.graph.movements[c.move].junction
                by_junction.setdefault(j, []).append(c)
            # the yield rule looks only at the foes of the candidates' movements (its zones'):
            # the others' passages of any other movement are not built (the fallback slots
            # read them all)
            wanted = None if self.fb_slots is not None else {
                z.foe for _, c in cands for z in gate.zones.get(c.move, ())}
            others = self._others(obs, hold, wanted)
            if self.fb_slots is not None:
                released = self.fb_slots.releases(
                    obs, mine, [self._next_move(obs, k) for k in range(n)], self._t_go,
                    (self.fallback, self.off_slot, self.committed), by_junction, others)
            for cs in by_junction.values() if self.fb_slots is None else ():
                for c in cs:
                    got = gate.step(obs.t_s, [c], others)
                    if got:
                        released |= got
                        break
            for k, c in cands:
                if c.vehicle_id in released:
                    hold[k], cross[k] = math.inf, True
                elif self.fb_slots is not None and self.fb_slots.pending(c.vehicle_id, obs.t_s):
                    hold[k] = min(hold[k], c.prog_m)  # stands until its slot
                    released.add(c.vehicle_id)  # granted: not starved (:meth:`_starve`)
        self._starve(obs.t_s, [c for _, c in cands], released)
        return hold, cross

    def _starve(self, t_s: float, cands: list[Candidate], released: set[int]) -> None:
        """The movements of the candidates held :data:`STARVE_S` or more (for the next
        step's :meth:`_yield_to_others`)."""
        since = self._cand_since
        now = {(c.vehicle_id, c.move) for c in cands if c.vehicle_id not in released}
        for key in list(since):
            if key not in now:
                del since[key]
        for key in now:
            since.setdefault(key, t_s)
        self._starved = {m for (_, m), t0 in since.items() if t_s - t0 >= STARVE_S}

    def _mark_off_slot(self, obs: Observation, braked: np.ndarray, cross: np.ndarray,
                       hold: np.ndarray) -> None:
        """A phased vehicle braked by the rule, or standing (a queue, a hold for a later wave:
        from a standstill it crosses too slowly for its slot), before its stop line has lost
        its slot: from now on it yields at that box, if it can still stop before it."""
        d_em = self._emergency_stop_m(obs)
        lost = braked | (obs.v_mps < STOP_SPEED_MPS) | self._exit_blocked(obs)
        for k in np.flatnonzero(lost & ~cross & ~np.isfinite(hold)).tolist():
            mn = self._next_move(obs, k)
            if mn >= 0 and obs.s_m[k] + d_em[k] <= self._hold_m(mn):
                self.off_slot[int(obs.ids[k])] = mn

    def _exit_blocked(self, obs: Observation) -> np.ndarray:
        """The vehicles on an approach whose leader, beyond the stop line, would stop (from
        its state now, at the emergency deceleration) so near that they would stand with their
        rear still in the box: the box is kept clear, they yield at the stop line instead
        (a queue reaching back from the exit)."""
        n = obs.ids.size
        out = np.zeros(n, dtype=bool)
        k = np.flatnonzero((obs.leader >= 0) & ~obs.leader_same_segment
                           & (obs.s_m < 0.0))
        if not k.size:
            return out
        sup, plant = self.sup, self.plant
        lr = obs.leader[k]
        d_l = stop_distance_m(obs.v_mps[lr], obs.a_mps2[lr], sup.emergency_decel_mps2,
                              sup.emergency_jerk_mps3)
        free_m = obs.leader_s_m[k] + d_l - (sup.headway_m + sup.headway_margin_m)
        nxt = np.array([self._next_move(obs, int(i)) for i in k], dtype=np.int64)
        own = self.length_m + plant.extra_length_m[obs.ids[k]]
        need = np.where(nxt >= 0, self.box[np.maximum(nxt, 0)], -np.inf) + own
        out[k] = (nxt >= 0) & (free_m < need)
        return out

    def _others(self, obs: Observation, hold: np.ndarray, moves: set[int] | None = None
                ) -> list[Approach]:
        """Every vehicle's passages of the boxes ahead within the horizon, and the vehicles
        the demand inserts within it (only those of the movements ``moves``, None: all, in
        the same order; :class:`~simulator_bridge.sumo.net_passages.Passages`). A vehicle
        behind a held one on its lane (not in the box) cannot reach that box before it and
        counts as held there too."""
        return self.passages.approaches(obs, hold, self.queue, moves)


def car_following(
    state: np.ndarray, jerk: np.ndarray, leader: np.ndarray, lead_s: np.ndarray,
    hold_m: np.ndarray, p: SupervisorParams, dt: float,
) -> tuple[np.ndarray, np.ndarray]:
    """The stopping invariant towards the leader and the hold position (``inf``: none); the
    jerk and the mask of the vehicles it braked."""
    n = state.shape[0]
    obstacle = hold_m.copy()
    limit = hold_m.copy()
    has = leader >= 0
    if has.any():
        lr = leader[has]
        s_hw = p.headway_m + p.headway_margin_m
        d_l = stop_distance_m(state[lr, 1], state[lr, 2], p.emergency_decel_mps2,
                              p.emergency_jerk_mps3)
        obstacle[has] = np.minimum(obstacle[has], lead_s[has] + d_l - s_hw)
        s1, _, _ = step_state(lead_s[has], state[lr, 1], state[lr, 2],
                              np.full(lr.size, -p.emergency_jerk_mps3), dt)
        limit[has] = np.minimum(limit[has], np.maximum(s1, lead_s[has]) - s_hw)
    assert obstacle.size == n
    out, changed = filter_jerk(state, jerk, obstacle, dt, p, position_limit_m=limit)
    return np.asarray(out, dtype=np.float64), np.asarray(changed, dtype=bool)
