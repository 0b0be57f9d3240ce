"""Entry admission on a general road network (issue 22, pure numpy): vehicles wait at their
entry, counted, instead of the network gridlocking.

Without it every vehicle that arrives drives in: above what the boxes can serve (the design's
capacity, or less where movements fall back to the yield rule) queues grow inside the network
until a ring of full segments blocks itself and SUMO teleports vehicles out (``rand-seed11`` at
500 veh/h per entry: 110 of 252 vehicles finished, 35 teleports). :class:`EntryAdmission`
holds a vehicle at its entry until both of these hold for every segment ``p`` of its route
that the caller names:

* **flow**: ``p`` has a token. Each segment's tokens refill at ``utilisation`` times the
  design's capacity ``v_p / lambda_p`` (one vehicle per wave, :attr:`RoadDesign.
  capacity_veh_h`), up to ``burst``; an admitted vehicle takes one token of every segment of
  its route. So the admitted flow over any segment stays below the capacity the design
  states, whichever entries it comes from.
* **room**: ``p`` is not congested: fewer than ``fill_share`` of its standing storage
  (``length / headway``) are on it or admitted towards it and not yet there (an admitted
  vehicle counts towards the next ``lookahead`` segments of its route, but while it stands
  only on the segment it stands on: a queue is congestion where it stands, not on the
  segments beyond its box, which it does not reach before it moves). A queue behind a
  box that cannot take more (a fallback movement, a jam downstream) stops the admission of
  the vehicles routed over it before it reaches back over the boxes upstream. (Session 12:
  counted on the two segments ahead as well, a queue of 5 standing on a 119 m segment of
  ``rand-seed11`` made the 119 m segment beyond its box read 9-11 of its room of 9 with 1-3
  vehicles on it, and every route over either was refused.)

Vehicles are considered in the order they arrived; one refused waits, the ones behind it on
its entry wait too (they cannot pass it), another entry's may go.

Where it waits is the caller's: ``kv2x sumo run --net`` (:mod:`simulator_bridge.sumo.
net_kuramoto`) keeps it in a point queue outside the network, its whole route checked (entry
segment included), and adds it to SUMO when admitted (``closed_entries``: one per entry and
step). Held at its first stop line instead, a vehicle stood there, and SUMO teleported it
after its ``time-to-teleport`` (300 s): above capacity the run still jammed and teleported.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from agent.arrays import FloatArray, IntArray


@dataclass(frozen=True)
class AdmissionParams:
    """Limits of :class:`EntryAdmission`."""

    #: share of the design's capacity at which the tokens refill
    utilisation: float = 0.9
    #: tokens a segment can hold (a burst of that many vehicles at once)
    burst: float = 2.0
    #: share of a segment's standing storage at which it counts as congested
    fill_share: float = 0.5
    #: an admitted vehicle counts towards this many segments of its route ahead of it
    lookahead: int = 2

    def __post_init__(self) -> None:
        for name, lo in (("utilisation", 0.0), ("burst", 1.0), ("fill_share", 0.0)):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= lo) or (lo == 0.0 and v == 0.0):
                raise ValueError(f"AdmissionParams.{name} = {v}: must be finite and "
                                 f"{'>= 1' if lo else '> 0'}")
        if self.lookahead < 1:
            raise ValueError(f"AdmissionParams.lookahead = {self.lookahead}: must be >= 1")


@dataclass
class AdmissionReport:
    """Vehicles held at their entry and how long [s] (arrival at the hold to admission)."""

    held_since_s: dict[int, float] = field(default_factory=dict)
    wait_s: dict[int, float] = field(default_factory=dict)
    refused_flow: int = 0  # vehicle-steps refused for want of a token
    refused_room: int = 0  # vehicle-steps refused for a congested segment
    queue_max: int = 0  # most vehicles waiting (not admitted) after one step

    def as_dict(self) -> dict[str, object]:
        """JSON-ready counters."""
        waits = [w for w in self.wait_s.values() if w > 0.0]
        return {
            "vehicles_admitted": len(self.wait_s),
            "vehicles_held": len(waits),
            "still_held": len(self.held_since_s) - len(self.wait_s),
            "hold_s_mean": round(float(np.mean(waits)), 3) if waits else None,
            "hold_s_max": round(float(np.max(waits)), 3) if waits else None,
            "refused_flow_steps": self.refused_flow,
            "refused_room_steps": self.refused_room,
            "queue_max_veh": self.queue_max,
        }


class EntryAdmission:
    """The entry admission (module docstring) over segments of lengths ``length_m``, design
    speeds ``speed_mps`` and wavelengths ``wavelength_m``; ``headway_m``: the standstill
    spacing front to front (the design's safety distance)."""

    def __init__(self, length_m: Sequence[float] | FloatArray,
                 speed_mps: Sequence[float] | FloatArray,
                 wavelength_m: Sequence[float] | FloatArray, headway_m: float,
                 params: AdmissionParams) -> None:
        length = np.asarray(length_m, dtype=np.float64)
        if headway_m <= 0.0:
            raise ValueError(f"headway_m = {headway_m}: must be > 0")
        self.p = params
        #: per segment: token refill rate [veh/s]
        self.rate_veh_s = params.utilisation * np.asarray(speed_mps, dtype=np.float64) / \
            np.asarray(wavelength_m, dtype=np.float64)
        #: per segment: vehicles on it (or admitted towards it) at which it is congested
        self.room = np.maximum(np.floor(params.fill_share * length / headway_m), 1.0)
        self.tokens = np.full(length.size, params.burst)
        self.admitted: set[int] = set()
        #: admitted vehicle -> the segments of its route it has not reached yet
        self._towards: dict[int, tuple[int, ...]] = {}
        #: admitted vehicles standing on a segment now (:meth:`reached`): counted there only
        self._standing: set[int] = set()
        self._t_s: float | None = None
        self.report = AdmissionReport()

    def forget(self, vehicle_id: int) -> None:
        """A vehicle left the network."""
        self._towards.pop(vehicle_id, None)
        self._standing.discard(vehicle_id)

    def step(self, t_s: float, occupancy: IntArray | Sequence[int],
             waiting: Sequence[tuple[int, int, Sequence[int]]],
             closed_entries: set[int] | None = None) -> set[int]:
        """This step's admissions among ``waiting`` (vehicle, its entry, the segments of its
        route the admission checks), in order of arrival; ``occupancy``: the vehicles on
        each segment now (those admitted towards a segment are added). ``closed_entries`` (a
        point queue before the network, None: none): entries that admit nobody now (the one
        admitted last has not entered yet), and each entry admits at most one vehicle per step.
        Returns the vehicles admitted now."""
        if self._t_s is not None:
            self.tokens = np.minimum(self.tokens + self.rate_veh_s * (t_s - self._t_s),
                                     self.p.burst)
        self._t_s = t_s
        load = np.asarray(occupancy, dtype=np.float64).copy()
        ahead = self.p.lookahead
        standing = self._standing
        for vid, towards in self._towards.items():
            if towards and vid not in standing:
                load[list(towards[:ahead])] += 1.0
        rep = self.report
        out: set[int] = set()
        blocked_entries: set[int] = set(closed_entries or ())
        for vid, entry, route in waiting:
            if vid in self.admitted:
                continue
            rep.held_since_s.setdefault(vid, t_s)
            segs = [int(s) for s in route]
            if entry in blocked_entries:
                continue  # behind a refused one (or the one admitted now) on its entry
            if segs and bool((self.tokens[segs] < 1.0).any()):
                rep.refused_flow += 1
                blocked_entries.add(entry)
                continue
            if segs and bool((load[segs] >= self.room[segs]).any()):
                rep.refused_room += 1
                blocked_entries.add(entry)
                continue
            if segs:
                self.tokens[segs] -= 1.0
                load[segs[:ahead]] += 1.0
            self.admitted.add(vid)
            self._towards[vid] = tuple(segs)
            rep.wait_s[vid] = t_s - rep.held_since_s[vid]
            out.add(vid)
            if closed_entries is not None:
                blocked_entries.add(entry)
        rep.queue_max = max(rep.queue_max, sum(
            1 for vid, _, _ in waiting if vid not in self.admitted))
        return out

    def reached(self, vehicle_id: int, segment: int, standing: bool = False) -> None:
        """An admitted vehicle is on ``segment``: it no longer counts towards it (nor towards
        the segments of its route before it). ``standing`` (it stands now): until it moves
        again it counts only on ``segment`` (the occupancy), not towards the segments ahead
        (module docstring, *room*)."""
        route = self._towards.get(vehicle_id)
        if route and segment in route:
            self._towards[vehicle_id] = route[route.index(segment) + 1:]
        if standing:
            self._standing.add(vehicle_id)
        else:
            self._standing.discard(vehicle_id)


__all__ = ["AdmissionParams", "AdmissionReport", "EntryAdmission"]
