"""Slots for the fallback movements of a general road network (issue 22, pure numpy).

A movement the design does not serve by phase (a left turn, a k-way conflict, a violated
continuity: :mod:`infrastructure.roads.design`) used to wait at its stop line for a gap in the
worst-case occupancy of every foe (:mod:`infrastructure.roads.yield_rule`). Here it takes a
**slot** instead: the half-wave instants of the network's clock (every ``pi`` of the
controller's unwrapped mean phase ``Psi``, :func:`slot_launches`) are the instants at which a
vehicle held at its stop line may start its crossing. A vehicle asks for the **earliest slot
whose crossing keeps every conflict zone it shares with a foe movement at least ``g`` (plus
one step) apart from every granted crossing of that foe** (:meth:`FallbackSlots.request`;
first come, first served: the caller asks longest held first). Its crossing is the yield rule's
profile (:func:`~infrastructure.roads.yield_rule.crossing_plan`) from its state, each zone from
its earliest entry to its latest exit however the plant integrates the commanded speeds
(:func:`plant_plans`: SUMO's default Euler step runs ahead of the exact plan): a vehicle
standing at its stop line may take any later slot (it stands until then, so its occupancy is
known); one still moving only the slot of the current step.

The granted crossings a request keeps apart from (absolute times, per conflict zone):

* **booked** ones: the grants of this book (fallback and off-slot vehicles), their zones'
  occupancy along their crossing plan;
* **phased** vehicles on their slot (the design grants them their crest): a vehicle whose arrival
  at its stop line is ``t_c`` (the controller's time to go, kept to the slot tolerance by its
  slot check) occupies a zone from ``t_c + enter / v_hi - tol`` to ``t_c + leave / v_lo + tol``
  (:func:`crest_windows`);
* every **other** vehicle (SUMO's drivers, vehicles past their stop line or further upstream,
  those committed off their slot): the yield rule's worst-case bounds
  (:func:`bound_windows`: earliest entry accelerating at ``a_max`` to ``v_max``, latest exit
  under its hardest brake, ``inf`` if it can stop first).

At the granted instant the caller checks again from the vehicle's state then
(:meth:`FallbackSlots.confirm`): still free, it crosses and its booking is replaced by the
plan from that state; otherwise the grant is revoked (counted) and the vehicle asks again.
While it crosses, every step's state extends its booking to the plan from there
(:meth:`FallbackSlots.track`): one held up is booked until it really leaves.
A booking is dropped ``g`` after its last zone is left (:meth:`FallbackSlots.expire`) or when
its vehicle leaves. PET >= g between two granted crossings holds by construction as long as
each follows its crossing plan (the caller keeps room on the exit) or its crest.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from agent.safety.box_gate import occupancy_interval
from agent.safety.noncooperative import NonCooperating, occupancy_bounds
from infrastructure.roads.foe_exit import latest_exit_s, left_at_least_s
from infrastructure.roads.graph import RoadGraph
from infrastructure.roads.yield_rule import (
    PLAN_STEPS,
    Approach,
    YieldParams,
    Zone,
    crossing_step,
    road_zones,
)

#: A zone's occupancy: (conflict index, from [s], to [s]), absolute times.
Window = tuple[int, float, float]
#: How many slots ahead a standing vehicle may be granted.
MAX_SLOTS_AHEAD = 24


def slot_launches(t_s: float, psi_unwrapped_rad: float, omega_rad_s: float, dt_s: float,
                  n: int) -> list[float]:
    """The next ``n`` half-wave instants of the clock (``Psi`` a multiple of ``pi``, ``Psi``
    advancing at ``omega``) at or after ``t_s``, each rounded up to a step start
    (``t_s + j dt``) [s]; the first is ``t_s`` itself if an instant falls in this step."""
    if not (omega_rad_s > 0 and dt_s > 0):
        raise ValueError(f"omega_rad_s and dt_s must be > 0, got {omega_rad_s!r}, {dt_s!r}")
    half = math.pi / omega_rad_s
    k0 = math.ceil(psi_unwrapped_rad / math.pi - 1e-12)
    first = (k0 * math.pi - psi_unwrapped_rad) / omega_rad_s  # >= 0
    out: list[float] = []
    for i in range(n):
        j = math.ceil((first + i * half) / dt_s - 1e-9)
        out.append(t_s + j * dt_s)
    return out


def conflict_zones(graph: RoadGraph, p: YieldParams) -> dict[int, list[tuple[int, Zone]]]:
    """Every movement's conflict zones (:func:`~infrastructure.roads.yield_rule.road_zones`)
    with the index of their conflict in ``graph.conflicts`` (both sides share it)."""
    zones = road_zones(graph, p)
    left = {m: iter(zs) for m, zs in zones.items()}
    out: dict[int, list[tuple[int, Zone]]] = {}
    for ci, c in enumerate(graph.conflicts):
        for m in (c.move_a, c.move_b):
            out.setdefault(m, []).append((ci, next(left[m])))
    return out


def plant_plans(s_m: float, v_mps: float, a_mps2: float, p: YieldParams, until_m: float
                ) -> tuple[np.ndarray, ...]:
    """The positions at ``t + k dt`` (``k = 1..``) of the crossing profile
    (:func:`~infrastructure.roads.yield_rule.crossing_step`, the steps of
    :func:`~infrastructure.roads.yield_rule.crossing_plan`) as a plant integrates them from the
    commanded speeds: exactly (the plan), ballistically (the mean of the step's two speeds:
    SUMO with ``--step-method.ballistic``) and by Euler (the step's new speed: SUMO's
    default, ahead of the plan by half the step's speed gain, about 0.4 m at 8 m/s from a
    standstill), each until past ``until_m`` (at most :data:`PLAN_STEPS`) [m]."""
    dt = p.dt_s
    s, v, a = s_m, v_mps, a_mps2
    xs: tuple[list[float], list[float], list[float]] = ([], [], [])
    x_b = x_e = s_m
    for _ in range(PLAN_STEPS):
        s, v1, a = crossing_step(s, v, a, p)
        x_b += 0.5 * (v + v1) * dt
        x_e += v1 * dt
        v = v1
        for x, out in zip((s, x_b, x_e), xs, strict=True):
            out.append(x)
        if min(s, x_b, x_e) > until_m:
            break
    return tuple(np.asarray(x, dtype=np.float64) for x in xs)


def own_windows(zones: list[tuple[int, Zone]], p: YieldParams, prog_m: float, v_mps: float,
                a_mps2: float, t0_s: float) -> list[Window]:
    """The zones' occupancy of a crossing that starts at ``t0_s`` from ``(prog, v, a)`` along
    the crossing profile, however the plant integrates it (:func:`plant_plans`): from the
    earliest entry to the latest exit of the three."""
    if not zones:
        return []
    clear = max(z.leave_m for _, z in zones)
    plans = plant_plans(prog_m, v_mps, a_mps2, p, clear)
    out: list[Window] = []
    for ci, z in zones:
        ws = [occupancy_interval(x, prog_m, z.enter_m, z.leave_m, p.dt_s) for x in plans]
        out.append((ci, t0_s + min(w[0] for w in ws), t0_s + max(w[1] for w in ws)))
    return out


def crest_windows(zones: list[tuple[int, Zone]], t_cross_s: float, v_lo_mps: float,
                  v_hi_mps: float, tol_s: float) -> list[Window]:
    """The foe side of every zone of a phased vehicle that crosses its stop line at
    ``t_cross_s`` at a speed in ``[v_lo, v_hi]`` through the box (its crest)."""
    if not (0 < v_lo_mps <= v_hi_mps):
        raise ValueError(f"need 0 < v_lo <= v_hi, got {v_lo_mps!r}, {v_hi_mps!r}")
    out: list[Window] = []
    for ci, z in zones:
        b0 = t_cross_s + (z.enter_m / v_hi_mps if z.enter_m > 0 else z.enter_m / v_lo_mps)
        out.append((ci, b0 - tol_s, t_cross_s + z.leave_m / v_lo_mps + tol_s))
    return out


def bound_windows(zones: list[tuple[int, Zone]], o: Approach, p: YieldParams, t_s: float
                  ) -> list[Window]:
    """The worst-case occupancy of ``o``'s zones (the yield rule's bounds, module docstring);
    a zone it has left ends at the latest instant it can have left it."""
    bound = NonCooperating(str(o.vehicle_id), o.move, o.prog_m, o.v_mps, p.a_max_mps2)
    out: list[Window] = []
    for ci, z in zones:
        since = left_at_least_s(o.prog_m, z.leave_m, p.v_max_mps)
        if since >= 0.0:
            out.append((ci, -math.inf, t_s - since))
            continue
        b0, _ = occupancy_bounds(bound, z.enter_m, z.leave_m, p.dt_s, p.v_max_mps)
        if o.prog_m >= z.enter_m:
            b0 = 0.0
        b1 = latest_exit_s(o.prog_m, o.v_mps, o.a_mps2, z.leave_m, o.brake_mps2,
                           o.brake_jerk_mps3)
        out.append((ci, t_s + b0, t_s + b1))
    return out


@dataclass(frozen=True)
class Booking:
    """A granted crossing: its vehicle, movement, start [s] and zone windows."""

    vehicle_id: int
    move: int
    start_s: float
    windows: tuple[Window, ...]


@dataclass
class SlotReport:
    """Counters of the fallback slots."""

    grants: int = 0
    granted_ahead: int = 0  # grants of a later slot than the current step's
    confirmed: int = 0
    revoked: int = 0
    slots_waited: list[int] = field(default_factory=list)

    def as_dict(self) -> dict[str, object]:
        """JSON-ready."""
        w = self.slots_waited
        return {"grants": self.grants, "granted_ahead": self.granted_ahead,
                "confirmed": self.confirmed, "revoked": self.revoked,
                "slots_ahead_mean": round(float(np.mean(w)), 3) if w else None}


class FallbackSlots:
    """The slot book of the fallback movements of ``graph`` (module docstring)."""

    def __init__(self, graph: RoadGraph, p: YieldParams) -> None:
        self.p = p
        self.zones = conflict_zones(graph, p)
        #: conflict index -> the movement on each side (a, b)
        self._sides = {ci: (c.move_a, c.move_b) for ci, c in enumerate(graph.conflicts)}
        self.book: dict[int, Booking] = {}
        self.report = SlotReport()

    @property
    def margin_s(self) -> float:
        """The least time between two occupancies of one zone: ``g`` plus one step [s]."""
        return self.p.gap_s + self.p.dt_s

    def zones_of(self, move: int) -> list[tuple[int, Zone]]:
        """The movement's conflict zones with their conflict index."""
        return self.zones.get(move, [])

    def fits(self, vehicle_id: int, move: int, own: list[Window], foes: list[tuple[int, Window]]
             ) -> bool:
        """Whether the windows ``own`` of ``vehicle_id`` on ``move`` keep the margin to every
        booked crossing of another vehicle and to every ``(foe movement, window)`` of
        ``foes`` on the other side of the same conflict."""
        m = self.margin_s
        mine = {ci: (a0, a1) for ci, a0, a1 in own}
        for b in self.book.values():
            if b.vehicle_id == vehicle_id or b.move == move:
                continue
            for ci, b0, b1 in b.windows:
                w = mine.get(ci)
                if w is not None and not (w[1] + m <= b0 or b1 + m <= w[0]):
                    return False
        for fm, (ci, b0, b1) in foes:
            w = mine.get(ci)
            if w is None or fm == move or move not in self._sides[ci]:
                continue
            if not (w[1] + m <= b0 or b1 + m <= w[0]):
                return False
        return True

    def request(self, vehicle_id: int, move: int, state: tuple[float, float, float],
                launches: list[float], foes: list[tuple[int, Window]]) -> Booking | None:
        """The earliest of ``launches`` at which the crossing of ``vehicle_id`` on ``move``
        from ``state`` (box progress, speed, acceleration; standing until the launch) fits,
        booked; None if none does."""
        zones = self.zones_of(move)
        for i, t0 in enumerate(launches):
            own = own_windows(zones, self.p, *state, t0)
            if self.fits(vehicle_id, move, own, foes):
                b = Booking(vehicle_id, move, t0, tuple(own))
                self.book[vehicle_id] = b
                self.report.grants += 1
                self.report.granted_ahead += int(i > 0)
                self.report.slots_waited.append(i)
                return b
        return None

    def confirm(self, vehicle_id: int, state: tuple[float, float, float], t_s: float,
                foes: list[tuple[int, Window]]) -> bool:
        """At its granted instant: the crossing from ``state`` now still fits (its booking
        becomes that plan's) or the grant is revoked (False)."""
        b = self.book.get(vehicle_id)
        if b is None:
            return False
        own = own_windows(self.zones_of(b.move), self.p, *state, t_s)
        if self.fits(vehicle_id, b.move, own, foes):
            self.book[vehicle_id] = Booking(vehicle_id, b.move, t_s, tuple(own))
            self.report.confirmed += 1
            return True
        self.revoke(vehicle_id)
        return False

    def track(self, vehicle_id: int, state: tuple[float, float, float], t_s: float) -> None:
        """A started crossing, observed at ``t_s`` in ``state``: its booking grows to cover
        the plan from that state (a crossing held up, behind its leader or by a hold, leaves
        its zones later than booked; a later request or confirmation sees the real end), and
        a zone it has left ends no later than now (never later than it really did)."""
        b = self.book.get(vehicle_id)
        if b is None or b.start_s > t_s + 1e-9:
            return
        now = own_windows(self.zones_of(b.move), self.p, *state, t_s)
        ws: list[Window] = []
        for (ci, a0, a1), (_, n0, n1) in zip(b.windows, now, strict=True):
            ws.append((ci, a0, min(a1, t_s)) if n1 == -math.inf
                      else (ci, min(a0, n0), max(a1, n1)))
        self.book[vehicle_id] = Booking(vehicle_id, b.move, b.start_s, tuple(ws))

    def revoke(self, vehicle_id: int) -> None:
        """Drop a grant not used (counted)."""
        if self.book.pop(vehicle_id, None) is not None:
            self.report.revoked += 1

    def forget(self, vehicle_id: int) -> None:
        """The vehicle left the network."""
        self.book.pop(vehicle_id, None)

    def expire(self, t_s: float) -> None:
        """Drop the bookings whose every zone was left more than the margin ago."""
        m = self.margin_s
        for v in [v for v, b in self.book.items()
                  if b.start_s <= t_s and all(w[2] + m < t_s for w in b.windows)]:
            del self.book[v]


__all__ = ["MAX_SLOTS_AHEAD", "Booking", "FallbackSlots", "SlotReport", "Window",
           "bound_windows", "conflict_zones", "crest_windows", "own_windows", "plant_plans",
           "slot_launches"]
