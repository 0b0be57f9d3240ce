"""The yield rule of a fallback movement on a general road network (issue 14, pure numpy).

A movement that the design does not serve by phase (:func:`infrastructure.roads.design` lists it
with a
fallback: no phase, a violated continuity or the yielding side of a violated slot pair) carries
traffic under this rule:

* a vehicle whose next movement is a fallback movement is *held*: its front keeps the ability
  to stop before :attr:`FallbackYield.hold_position_m` (the stop line less
  ``SupervisorParams.hold_margin_m``, and before every conflict zone of the movement), a virtual
  obstacle for the car-following rule;
* it is *released* when its crossing, driven by :func:`crossing_jerk` (towards ``v_cross`` at
  ``a_cross``, jerk-limited) from its current state, keeps ``gap_s`` in time to every occupancy
  window of every conflicting movement, and the vehicle ahead on its exit leaves room for it
  (the car-following rule would not slow the crossing before it has left its zones, whatever
  that vehicle does within its braking limits: :func:`infrastructure.roads.exit_room.
  exit_room`);
  the windows are bounds: another vehicle enters a zone no earlier than accelerating at
  ``a_max`` from its speed now up to ``v_max``
  (:func:`agent.safety.noncooperative.occupancy_bounds`), and leaves it no later than under its
  hardest jerk-limited brake (never, if that stops it inside, or if its braking is unbounded:
  :func:`infrastructure.roads.foe_exit.latest_exit_s`); one that has left keeps counting until
  ``gap_s`` after the latest instant it can have left
  (:func:`~infrastructure.roads.foe_exit.left_at_least_s`). Held vehicles do not move past
  their hold position, so they are left out; a released vehicle counts for the later ones of
  the same step (releases are decided one at a time, longest wait first);
* once released it is driven by :func:`crossing_jerk` (the car-following rule still applies)
  until its front is past the last zone of the movement; then its controller resumes.

The caller applies the same rule to a vehicle of a movement served by phase that has lost its
slot (:attr:`FallbackYield.off_slot`, e.g. braked by the car-following rule behind a held
vehicle): the design keeps only vehicles on their slots apart.

The zones are those of :mod:`simulator_bridge.evaluation.safety` widened for oblique crossings
(:func:`zone_half_m`, ``h = W``): the conflict point +- h, occupied from the front reaching
``d - h`` until the rear passes ``d + h``; at a merge point the zone extends by the safety
distance ``S`` plus ``v_cross^2 / (2 a_cross)`` (the vehicles continue in one lane, the
follower need not brake for the fallback vehicle still accelerating).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from agent.arrays import FloatArray
from agent.safety.box_gate import occupancy_interval
from agent.safety.noncooperative import NonCooperating, occupancy_bounds
from agent.safety.safe_following import SupervisorParams
from infrastructure.roads.exit_room import exit_room
from infrastructure.roads.foe_exit import latest_exit_s, left_at_least_s
from infrastructure.roads.graph import RoadGraph

#: Longest crossing plan [steps].
PLAN_STEPS = 600


@dataclass(frozen=True)
class YieldParams:
    """Limits of the yield rule."""

    dt_s: float
    gap_s: float  # kept between own and every foe occupancy of a shared zone [s]
    v_max_mps: float  # no vehicle is faster [m/s]
    a_max_mps2: float  # no vehicle accelerates harder [m/s^2]
    v_cross_mps: float  # crossing speed [m/s]
    a_cross_mps2: float  # crossing acceleration [m/s^2]
    jerk_mps3: float  # crossing jerk limit [m/s^3]
    length_m: float
    width_m: float
    headway_m: float
    hold_margin_m: float = 0.5


@dataclass(frozen=True)
class Zone:
    """A conflict zone of movement ``move`` shared with ``foe``: the own front's box progress
    range ``[enter_m, leave_m]`` and the foe's ``[foe_enter_m, foe_leave_m]``."""

    move: int
    foe: int
    enter_m: float
    leave_m: float
    foe_enter_m: float
    foe_leave_m: float


def zone_half_m(width_m: float) -> float:
    """Half the extent of a conflict zone along a path [m]: ``W / (2 sin theta)`` for paths
    crossing at ``theta`` >= 30 degrees, i.e. ``W`` (a left turn meets the straight flows at an
    oblique angle; ``W / 2`` would hold only at right angles)."""
    return width_m


def zone_extent_m(width_m: float, length_m: float) -> tuple[float, float]:
    """``(entry, exit)`` [m]: a vehicle of length ``length_m`` occupies a conflict zone from
    its front ``entry = h`` before the conflict point until its front is ``exit = h + L``
    past it (its rear ``h`` past it), ``h`` = :func:`zone_half_m`; ``2 h + L`` of its path in
    all. The safety monitor's zone on a road network
    (:class:`simulator_bridge.evaluation.net_safety.NetSafetyMonitor`), of every conflict
    kind; the design's gaps are measured on it (:func:`infrastructure.roads.rows.row_gaps_s`).
    """
    half = zone_half_m(width_m)
    return half, half + length_m


def road_zones(graph: RoadGraph, p: YieldParams) -> dict[int, list[Zone]]:
    """Every movement's conflict zones (both sides of every conflict of the graph)."""
    out: dict[int, list[Zone]] = {}
    half = zone_half_m(p.width_m)
    for c in graph.conflicts:
        # past a merge point the two continue in one lane: the zone extends by the safety
        # distance and the distance the crossing profile needs to reach v_cross, so that a
        # vehicle following at v_cross never closes up on a fallback vehicle still accelerating
        extra = p.length_m + (
            p.headway_m + p.v_cross_mps**2 / (2.0 * p.a_cross_mps2) if c.kind == "merging"
            else 0.0
        )
        a0, a1 = c.dist_a_m - half, c.dist_a_m + half + extra
        b0, b1 = c.dist_b_m - half, c.dist_b_m + half + extra
        out.setdefault(c.move_a, []).append(Zone(c.move_a, c.move_b, a0, a1, b0, b1))
        out.setdefault(c.move_b, []).append(Zone(c.move_b, c.move_a, b0, b1, a0, a1))
    return out


def crossing_jerk(v_mps: FloatArray, a_mps2: FloatArray, p: YieldParams) -> FloatArray:
    """Jerk [m/s^3] of the crossing profile: towards ``a_cross`` below ``v_cross``, towards 0 at
    it (braking if faster), the jerk limited, the acceleration reaching 0 as the speed reaches
    ``v_cross``."""
    v = np.asarray(v_mps, dtype=np.float64)
    a = np.asarray(a_mps2, dtype=np.float64)
    room = p.v_cross_mps - v  # speed still to gain [m/s]
    # the largest acceleration from which the jerk limit still levels off at v_cross
    # (a^2 / 2j of speed gained while it falls to 0), one step early for the step's lag
    def level(dv: FloatArray) -> FloatArray:
        lag = p.jerk_mps3 * p.dt_s
        return np.asarray(np.clip(np.sqrt(2.0 * p.jerk_mps3 * np.clip(dv, 0.0, None)) - lag,
                                  0.0, p.a_cross_mps2), dtype=np.float64)

    a_tgt = np.where(room > 0.0, level(room), -level(-room))
    return _jerk_towards(a_tgt, a, p)


def _jerk_towards(a_tgt: FloatArray, a: FloatArray, p: YieldParams) -> FloatArray:
    """Jerk [m/s^3] that takes the acceleration ``a`` to ``a_tgt`` in one step, limited."""
    return np.asarray(np.clip((a_tgt - a) / p.dt_s, -p.jerk_mps3, p.jerk_mps3), dtype=np.float64)


def approach_jerk(v_mps: FloatArray, a_mps2: FloatArray, free_m: FloatArray, p: YieldParams,
                  decel_mps2: float) -> FloatArray:
    """Jerk [m/s^3] of a held vehicle closing up on its obstacle ``free_m`` ahead of its front
    (its hold position, or its leader less the headway, taken as standing): the acceleration
    (at most ``a_cross``, at least ``-decel``) towards the speed from which it stops there at
    ``decel_mps2`` (at most ``v_cross``), reached at 1 /s, the jerk limited. The car-following
    rule still bounds it (this only starts it from a stand, gently)."""
    v = np.asarray(v_mps, dtype=np.float64)
    free = np.clip(np.asarray(free_m, dtype=np.float64), 0.0, None)
    v_tgt = np.minimum(p.v_cross_mps, np.sqrt(2.0 * decel_mps2 * free))
    a_tgt = np.clip(v_tgt - v, -decel_mps2, p.a_cross_mps2)
    return _jerk_towards(a_tgt, np.asarray(a_mps2, dtype=np.float64), p)


def crossing_jerk_1(v_mps: float, a_mps2: float, p: YieldParams) -> float:
    """:func:`crossing_jerk` of one vehicle in plain floats (the same operations in the same
    order, so the same value to the bit; :func:`crossing_plan` calls it every step of a plan,
    where one-element arrays cost ~30x the arithmetic)."""
    jerk, dt, a_cross = p.jerk_mps3, p.dt_s, p.a_cross_mps2
    lag = jerk * dt
    room = p.v_cross_mps - v_mps
    # the acceleration level reachable for a speed change |room| (the same expression for
    # both signs, written out: this runs ~36 times per room check)
    if room > 0.0:
        a_tgt = min(max(math.sqrt(2.0 * jerk * room) - lag, 0.0), a_cross)
    else:
        a_tgt = -min(max(math.sqrt(2.0 * jerk * max(-room, 0.0)) - lag, 0.0), a_cross)
    return min(max((a_tgt - a_mps2) / dt, -jerk), jerk)


def crossing_step(s_m: float, v_mps: float, a_mps2: float, p: YieldParams
                  ) -> tuple[float, float, float]:
    """One step ``dt`` of the crossing profile from position [m], speed [m/s] and acceleration
    [m/s^2]: the new ones, the jerk of :func:`crossing_jerk_1` held over the step (exact
    triple-integrator update; a speed that would turn negative stops at 0, the acceleration
    no longer below 0)."""
    dt = p.dt_s
    j = crossing_jerk_1(v_mps, a_mps2, p)
    s = s_m + (v_mps * dt + 0.5 * a_mps2 * dt * dt + j * dt**3 / 6.0)
    v = v_mps + a_mps2 * dt + 0.5 * j * dt * dt
    a = a_mps2 + j * dt
    if v < 0.0:
        v, a = 0.0, max(a, 0.0)
    return s, v, a


def crossing_plan(s_m: float, v_mps: float, a_mps2: float, p: YieldParams, until_m: float
                  ) -> FloatArray:
    """Positions at ``t + k dt`` (``k = 1..``) under :func:`crossing_step` until past
    ``until_m`` (at most :data:`PLAN_STEPS`) [m]."""
    s, v, a = s_m, v_mps, a_mps2
    out = []
    for _ in range(PLAN_STEPS):
        s, v, a = crossing_step(s, v, a, p)
        out.append(s)
        if s > until_m:
            break
    return np.asarray(out, dtype=np.float64)


@dataclass(frozen=True)
class Approach:
    """A vehicle that will pass (or is passing) ``move``: its front's box progress [m] (distance
    past the movement's stop line), speed [m/s] and acceleration [m/s^2]. ``held``: a fallback
    vehicle held before this movement. ``brake_mps2`` and ``brake_jerk_mps3``: the hardest
    braking it is capable of (its slowest progress, :func:`infrastructure.roads.foe_exit.
    latest_exit_s`); ``inf`` (unbounded): it occupies a zone it may reach until it has
    cleared it."""

    vehicle_id: int
    move: int
    prog_m: float
    v_mps: float
    a_mps2: float
    held: bool = False
    brake_mps2: float = math.inf
    brake_jerk_mps3: float = math.inf


@dataclass(frozen=True)
class Candidate:
    """A held fallback vehicle: its movement, box progress [m], speed, acceleration, and the
    position of the vehicle ahead on its path in box progress (``inf``: none) [m], its speed
    [m/s] and acceleration [m/s^2]; ``leader_bounded``: that vehicle brakes no harder than
    the car-following rule's emergency limits (one of ours; else it is taken as standing)."""

    vehicle_id: int
    move: int
    prog_m: float
    v_mps: float
    a_mps2: float
    leader_prog_m: float
    leader_v_mps: float
    leader_a_mps2: float = 0.0
    leader_bounded: bool = False


@dataclass
class YieldReport:
    """The holds of the yield rule: a vehicle held before a movement (a fallback one, or a
    phased one off its slot) from the first step it is a candidate there to its release.

    ``held_since_s``: vehicle -> the start of its current hold (dropped at the release);
    ``wait_s``: (vehicle, movement) -> the wait of that hold [s]; ``moves``: (vehicle,
    movement) -> movement, every hold begun. (Until issue 22 the wait counted from a
    vehicle's first hold anywhere to its last release: a vehicle held at two boxes was
    reported as waiting through the drive between them.)"""

    held_since_s: dict[int, float] = field(default_factory=dict)
    wait_s: dict[tuple[int, int], float] = field(default_factory=dict)
    moves: dict[tuple[int, int], int] = field(default_factory=dict)

    def hold(self, vehicle_id: int, move: int, t_s: float) -> float:
        """Vehicle ``vehicle_id`` is a candidate before ``move`` at ``t_s``: the start of its
        hold [s] (begun now if it had none)."""
        self.moves.setdefault((vehicle_id, move), move)
        return self.held_since_s.setdefault(vehicle_id, t_s)

    def release(self, vehicle_id: int, move: int, t_s: float) -> None:
        """Its hold before ``move`` ends at ``t_s`` (its wait recorded, the hold dropped)."""
        t0 = self.held_since_s.pop(vehicle_id, t_s)
        self.moves.setdefault((vehicle_id, move), move)
        self.wait_s[(vehicle_id, move)] = t_s - t0

    def as_dict(self, fallback_moves: set[int]) -> dict[str, object]:
        """JSON-ready: the holds before a fallback movement (``fallback_*``) and those of the
        phased vehicles that yielded off their slot (``off_slot_*``): how many vehicles, how
        many holds, how many released, mean and largest wait [s] (hold to release, per hold);
        per fallback movement the holds."""
        out: dict[str, object] = {}
        for key, on in (("fallback", True), ("off_slot", False)):
            holds = [h for h, m in self.moves.items() if (m in fallback_moves) == on]
            waits = [self.wait_s[h] for h in holds if h in self.wait_s]
            out[f"{key}_vehicles"] = len({v for v, _ in holds})
            out[f"{key}_holds"] = len(holds)
            out[f"{key}_released"] = len(waits)
            out[f"{key}_wait_s_mean"] = round(float(np.mean(waits)), 3) if waits else None
            out[f"{key}_wait_s_max"] = round(float(np.max(waits)), 3) if waits else None
        per: dict[int, int] = {}
        for m in self.moves.values():
            if m in fallback_moves:
                per[m] = per.get(m, 0) + 1
        out["fallback_vehicles_by_movement"] = per
        return out


class FallbackYield:
    """The yield rule (module docstring) for the fallback movements of ``graph``."""

    def __init__(self, graph: RoadGraph, fallback_moves: set[int], p: YieldParams,
                 follow: SupervisorParams) -> None:
        """``follow``: the car-following rule's limits (its emergency brake, the headway it
        keeps), for the room on the exit (:meth:`room`)."""
        self.graph = graph
        self.fallback = set(fallback_moves)
        self.p = p
        self.zones = road_zones(graph, p)
        self.follow = follow
        self.released: dict[int, int] = {}  # vehicle -> movement it crosses
        #: Phased vehicles that yield as fallback vehicles (off their slot): vehicle -> the
        #: movement at whose stop line (kept by the caller).
        self.off_slot: dict[int, int] = {}
        self.report = YieldReport()
        self._clear = {
            m.index: max((z.leave_m for z in self.zones.get(m.index, [])),
                         default=m.length_m + p.length_m)
            for m in graph.movements
        }
        #: movement -> box progress past which its rear has left every conflict zone as the
        #: safety monitor and the design's gaps take them (``zone_extent_m``), without the
        #: merge zones' run-out beyond the merge point (that keeps a foe merging in behind
        #: from closing up; once both are in one lane the car-following rule keeps them apart)
        past = zone_extent_m(p.width_m, p.length_m)[1]  # front past the point, rear out
        ends: dict[int, list[float]] = {}
        for c in graph.conflicts:
            ends.setdefault(c.move_a, []).append(c.dist_a_m + past)
            ends.setdefault(c.move_b, []).append(c.dist_b_m + past)
        self._room_clear = {m.index: max(ends.get(m.index, [m.length_m + p.length_m]))
                            for m in graph.movements}

    def hold_position_m(self, move: int) -> float:
        """Where a held vehicle's front must stop, in box progress [m]."""
        enter = min((z.enter_m for z in self.zones.get(move, [])), default=0.0)
        return min(-self.p.hold_margin_m, enter - self.p.hold_margin_m)

    def clear_m(self, move: int) -> float:
        """Box progress [m] past which a released vehicle's front has left every zone."""
        return self._clear[move]

    def room_clear_m(self, move: int) -> float:
        """Box progress [m] past which a crossing's rear has left every conflict zone of
        ``move`` as the safety monitor takes them (:func:`zone_extent_m`; a merge zone without
        its run-out, :func:`road_zones`); with none, the box and a car length."""
        return self._room_clear[move]

    def crossing(self, vehicle_id: int, move: int, prog_m: float) -> bool:
        """True while a released vehicle is still driven by the crossing profile (forgets it
        past the last zone)."""
        if self.released.get(vehicle_id) != move:
            return False
        if prog_m > self._clear[move]:
            del self.released[vehicle_id]
            return False
        return True

    def forget(self, vehicle_id: int) -> None:
        """A vehicle left the network."""
        self.released.pop(vehicle_id, None)

    def step(self, t_s: float, candidates: list[Candidate], others: list[Approach]) -> set[int]:
        """Decide this step's releases among ``candidates`` (held fallback vehicles) given the
        vehicles ``others`` that will pass any movement; returns the released vehicles."""
        rep = self.report
        out: set[int] = set()
        moving = [o for o in others if not o.held]
        for c in sorted(candidates, key=lambda c: (rep.hold(c.vehicle_id, c.move, t_s),
                                                   c.vehicle_id)):
            if self._free(c, moving):
                self.released[c.vehicle_id] = c.move
                rep.release(c.vehicle_id, c.move, t_s)
                out.add(c.vehicle_id)
                moving.append(Approach(c.vehicle_id, c.move, c.prog_m, c.v_mps, c.a_mps2))
        return out

    def room(self, c: Candidate) -> bool:
        """Room on the exit: the car-following rule does not slow the crossing down before
        its rear has left the movement's conflict zones (:meth:`room_clear_m`), whatever the
        vehicle ahead does within its braking limits (:func:`infrastructure.roads.exit_room.
        exit_room`)."""
        p = self.p
        return exit_room(
            (c.prog_m, c.v_mps, c.a_mps2), lambda s, v, a: crossing_step(s, v, a, p),
            self._room_clear[c.move], (c.leader_prog_m, c.leader_v_mps, c.leader_a_mps2),
            c.leader_bounded, self.follow, p.dt_s)

    def _free(self, c: Candidate, moving: list[Approach]) -> bool:
        p = self.p
        clear = self._clear[c.move]
        if not self.room(c):
            return False
        plan = crossing_plan(c.prog_m, c.v_mps, c.a_mps2, p, clear)
        zones = self.zones.get(c.move, [])
        by_foe: dict[int, list[Zone]] = {}
        for z in zones:
            by_foe.setdefault(z.foe, []).append(z)
        margin = p.gap_s + p.dt_s
        own = {id(z): occupancy_interval(plan, c.prog_m, z.enter_m, z.leave_m, p.dt_s)
               for z in zones}
        for o in moving:
            if o.vehicle_id == c.vehicle_id or o.move not in by_foe:
                continue
            bound = NonCooperating(str(o.vehicle_id), o.move, o.prog_m, o.v_mps, p.a_max_mps2)
            for z in by_foe[o.move]:
                a0, a1 = own[id(z)]
                since = left_at_least_s(o.prog_m, z.foe_leave_m, p.v_max_mps)
                if since >= 0.0:
                    # it has left, at the latest ``since`` ago: the crossing still keeps the
                    # gap after that instant
                    if a0 + since < margin:
                        return False
                    continue
                b0, _ = occupancy_bounds(bound, z.foe_enter_m, z.foe_leave_m, p.dt_s,
                                         p.v_max_mps)
                if o.prog_m >= z.foe_enter_m:
                    b0 = 0.0
                b1 = latest_exit_s(o.prog_m, o.v_mps, o.a_mps2, z.foe_leave_m, o.brake_mps2,
                                   o.brake_jerk_mps3)
                if not (a1 + margin <= b0 or b1 + margin <= a0):
                    return False
        return True


__all__ = [
    "Approach", "Candidate", "FallbackYield", "PLAN_STEPS", "YieldParams", "YieldReport", "Zone",
    "approach_jerk", "crossing_jerk", "crossing_jerk_1", "crossing_plan", "crossing_step",
    "road_zones",
    "zone_extent_m",
    "zone_half_m",
]
