"""The fallback slots of ``kv2x sumo run --net`` under ``kuramoto`` (issue 22, "fallback
movements reserve too"): the thin adapter between :class:`~simulator_bridge.sumo.net_kuramoto.
NetKuramotoControl`'s observation and the pure book
:class:`infrastructure.roads.fallback_slots.FallbackSlots` (its module docstring states the
rule).

Each step it keeps the network's clock (the controller's mean phase, unwrapped), turns the
yield rule's approaches into the foe windows of the book (the phased vehicles on their slot
at their crest, the others by their worst-case bounds) and, at every junction, longest held
first, lets each held vehicle (a fallback or off-slot one at its stop line) confirm a grant
whose instant has come, or ask for one. A vehicle granted a later slot stands where it is
until then; at most one vehicle per junction starts its crossing per step (one queued behind
it counts as held until then, :meth:`NetKuramotoControl._others`)."""

from __future__ import annotations

import math

import numpy as np

from agent.safety.noncooperative import NonCooperating, occupancy_bounds
from infrastructure.roads.design import RoadDesign
from infrastructure.roads.fallback_slots import (
    MAX_SLOTS_AHEAD,
    FallbackSlots,
    Window,
    bound_windows,
    crest_windows,
    slot_launches,
)
from infrastructure.roads.yield_rule import Approach, Candidate, FallbackYield, YieldParams
from simulator_bridge.plant.grid import Observation

__all__ = ["CREST_TOL_S", "CREST_TOL_MPS", "STANDING_MPS", "NetFallbackSlots",
           "crest_or_bounds", "earliest_reach_s", "latest_accel_mps2"]

#: A phased vehicle on its slot crosses its stop line within this of its crest [s] (the
#: controller's slot tolerance, 0.1 s, plus a step each side).
CREST_TOL_S = 0.3
#: ... at the wave speeds of its two segments, give or take this [m/s].
CREST_TOL_MPS = 1.5
#: A held vehicle this slow stands: it may be granted a later slot [m/s].
STANDING_MPS = 0.05


class NetFallbackSlots:
    """The clock, the foe windows and the grants of the fallback slots (module docstring)."""

    def __init__(self, d: RoadDesign, gate: FallbackYield, yp: YieldParams) -> None:
        self.d, self.gate, self.yp = d, gate, yp
        self.book = FallbackSlots(d.graph, yp)
        self.omega = float(d.omega_rad_s)
        self.speeds = np.asarray(d.speeds_mps, dtype=np.float64)
        self._psi: float | None = None  # the last wrapped mean phase
        self.psi_unwrapped = 0.0

    def clock(self, psi_rad: float) -> None:
        """Advance the unwrapped mean phase by this step's change of the wrapped one."""
        if self._psi is not None:
            self.psi_unwrapped += math.remainder(psi_rad - self._psi, 2.0 * math.pi)
        self._psi = psi_rad

    def forget(self, vid: int) -> None:
        """A vehicle left."""
        self.book.forget(vid)

    def pending(self, vid: int, t_s: float) -> bool:
        """The vehicle holds a grant of a later slot than now."""
        b = self.book.book.get(vid)
        return b is not None and b.start_s > t_s + 1e-9 and vid not in self.gate.released

    def foes(self, others: list[Approach], crest: dict[tuple[int, int], tuple[float, float, float]],
             t_s: float) -> list[tuple[int, Window]]:
        """The foe windows of every vehicle not held and not booked: a phased one on its slot
        before its stop line by its crest (entering no earlier than its bound), the others by
        their bounds."""
        out: list[tuple[int, Window]] = []
        book, yp = self.book, self.yp
        for o in others:
            b = book.book.get(o.vehicle_id)
            if o.held or (b is not None and b.move == o.move):
                continue
            zones = book.zones_of(o.move)
            if not zones:
                continue
            bounds = bound_windows(zones, o, yp, t_s)
            c = crest.get((o.vehicle_id, o.move))
            if c is not None and o.prog_m < 0.0:
                bounds = crest_or_bounds(bounds, crest_windows(zones, *c, CREST_TOL_S),
                                         t_s + earliest_reach_s(o, yp), c[0])
            out.extend((o.move, w) for w in bounds)
        return out

    def crest(self, obs: Observation, t_go_s: np.ndarray, phased_rows: np.ndarray,
              next_move: list[int]) -> dict[tuple[int, int], tuple[float, float, float]]:
        """(vehicle, next movement) -> (crest instant, least and largest box speed) of the
        rows ``phased_rows`` (ours, on their slot, before a phased movement)."""
        out: dict[tuple[int, int], tuple[float, float, float]] = {}
        g = self.d.graph
        for k in np.flatnonzero(phased_rows).tolist():
            tg = float(t_go_s[k])
            mn = next_move[k]
            if not math.isfinite(tg) or mn < 0 or obs.s_m[k] >= 0.0:
                continue
            m = g.movements[mn]
            v1, v2 = self.speeds[m.from_segment], self.speeds[m.to_segment]
            lo = max(min(v1, v2) - CREST_TOL_MPS, 1.0)
            out[(int(obs.ids[k]), mn)] = (obs.t_s + max(tg, 0.0), lo, max(v1, v2) + CREST_TOL_MPS)
        return out

    def releases(self, obs: Observation, mine: np.ndarray, nxt: list[int], t_go_s: np.ndarray,
                 skip: tuple[set[int], dict[int, int], dict[int, int]],
                 by_junction: dict[str, list[Candidate]], others: list[Approach]) -> set[int]:
        """This step's starts (:meth:`step`) of ``by_junction``'s candidates among the
        ``others``: the rows ``mine`` before a movement (``nxt``) that is not a fallback one,
        neither off their slot nor committed (``skip``), are foes by their crest (their time to
        go ``t_go_s``)."""
        self.track(obs)
        fallback, off_slot, committed = skip
        on = mine & np.array([m >= 0 and m not in fallback and vid not in off_slot
                              and vid not in committed
                              for vid, m in zip(obs.ids.tolist(), nxt, strict=True)], dtype=bool)
        crest = self.crest(obs, t_go_s, on, nxt)
        return self.step(obs.t_s, by_junction, self.foes(others, crest, obs.t_s))

    def track(self, obs: Observation) -> None:
        """Every started crossing's booking from its state now (:meth:`FallbackSlots.track`):
        box progress along its movement, on its approach or (in the box and beyond) on the
        segment it entered by that movement."""
        rows = {vid: k for k, vid in enumerate(obs.ids.tolist())}
        g = self.d.graph
        for vid, mv in self.gate.released.items():
            k = rows.get(vid)
            if k is None:
                continue
            s = float(obs.s_m[k])
            if int(obs.move[k]) == mv:
                s += g.segments[int(obs.seg[k])].length_m + g.movements[mv].length_m
            self.book.track(vid, (s, float(obs.v_mps[k]), float(obs.a_mps2[k])), obs.t_s)

    def step(self, t_s: float, by_junction: dict[str, list[Candidate]],
             foes: list[tuple[int, Window]]) -> set[int]:
        """Every junction's candidates, longest held first: confirm a grant due now, or ask
        (a standing vehicle for the earliest of this step and the next half-wave instants, a
        moving one only for this step); the vehicles that start their crossing now (at most
        one per junction)."""
        book, gate = self.book, self.gate
        book.expire(t_s)
        rep = gate.report
        started: set[int] = set()
        now = slot_launches(t_s, self.psi_unwrapped, self.omega, self.yp.dt_s, MAX_SLOTS_AHEAD)
        for cs in by_junction.values():
            one = False
            for c in cs:
                vid = c.vehicle_id
                rep.hold(vid, c.move, t_s)
                b = book.book.get(vid)
                if b is not None and b.move != c.move:
                    book.revoke(vid)
                    b = None
                room = gate.room(c)
                if b is not None and b.start_s > t_s + 1e-9:
                    if not room:
                        book.revoke(vid)
                    continue
                state = (c.prog_m, c.v_mps, c.a_mps2)
                if b is None and room:
                    standing = c.v_mps <= STANDING_MPS and c.a_mps2 <= STANDING_MPS
                    # the current step, then the half-wave instants (a moving vehicle: only
                    # now; made to wait for an instant it would stop and start slowly)
                    launches = ([t_s] + [x for x in now if x > t_s + 1e-9]) if standing else [t_s]
                    if one:  # this junction's start of the step is taken
                        launches = [x for x in launches if x > t_s + 1e-9]
                    if standing:
                        state = (c.prog_m, 0.0, 0.0)
                    b = book.request(vid, c.move, state, launches, foes)
                    if b is None or b.start_s > t_s + 1e-9:
                        continue
                elif b is None:
                    continue
                if one:
                    book.revoke(vid)  # its instant has come, but another starts here now
                    continue
                if not room or not book.confirm(vid, (c.prog_m, c.v_mps, c.a_mps2), t_s, foes):
                    book.revoke(vid)
                    continue
                one = True
                started.add(vid)
                gate.released[vid] = c.move
                rep.release(vid, c.move, t_s)
        return started


def crest_or_bounds(bounds: list[Window], crest: list[Window], reach_s: float,
                    t_cross_s: float) -> list[Window]:
    """A phased vehicle's zones by its crest (``crest``, zone for zone with its worst-case
    ``bounds``; entering no earlier than the bound) if the crest is still within its reach:
    its earliest crossing of the stop line (``reach_s``, at its hardest acceleration) no later
    than the latest the crest allows (``t_cross_s + CREST_TOL_S``). Otherwise it is late for
    its crest (a stale time to go, held up by its leader): the crest's end says nothing, and
    the bounds stand (the crest window cut off by the later entry would end before it begins,
    or just after, and let a grant through the vehicle's real crossing)."""
    if reach_s > t_cross_s + CREST_TOL_S:
        return bounds
    return [(ci, max(b0, w0), w1) for (ci, b0, _), (_, w0, w1) in zip(bounds, crest, strict=True)]


def earliest_reach_s(o: Approach, p: YieldParams) -> float:
    """The earliest ``o`` can reach its stop line (box progress 0) from now, accelerating at
    ``a_max`` up to ``v_max`` (the yield rule's bound) [s]; 0 if it is there."""
    if o.prog_m >= 0.0:
        return 0.0
    bound = NonCooperating(str(o.vehicle_id), o.move, o.prog_m, o.v_mps, p.a_max_mps2)
    return occupancy_bounds(bound, 0.0, 1.0, p.dt_s, p.v_max_mps)[0]


def latest_accel_mps2(a_mps2: float, sumo_decel_mps2: float | None) -> float:
    """The acceleration an :class:`Approach` carries for the yield rule, whose latest exit
    from a zone holds ``min(a, 0)`` (never, if the vehicle could stop before leaving it):
    one of ours (``sumo_decel_mps2`` None) its own; one of SUMO's drivers ``-decel`` of its
    type or its own if that is harder (it may brake at any time: with the lights off its
    link has no priority, and SUMO's driver slows down on the approach to such a link, or
    for a foe it sees; a bound that held its speed let one of ours be released behind a
    15 m lorry that then braked, and drive into its path: RiLSA 1, 288.9 s)."""
    if sumo_decel_mps2 is None:
        return a_mps2
    return min(a_mps2, -abs(sumo_decel_mps2))
