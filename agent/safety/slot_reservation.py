"""Route slot reservation at the entries (pure numpy): a vehicle enters the coordinated network
only on a wave crest whose slots along its whole route are free.

Why: at 81 % of a road's capacity (``paper-safe``), a right turn that merges into a wave already
taken pushes the vehicle of that wave one wave back (spacing reset), which pushes its follower
back, and so on: a platoon slowing to about 3 m/s in mid-link, growing back into the box behind
it (vehicles stopped in a box: crossing conflicts) and merges in the slow platoon (collisions).
Measured on seed 11: every vehicle entering segment 21 behind a turner that merged 13 m behind
a through vehicle slowed to 3-4 m/s 30-45 m into the link.

Slots. With identical oscillators the mean phase ``Psi`` advances at ``omega_n``; a vehicle on
its slot crosses the stop line of segment ``p`` when ``Psi = phi_p + 2 pi k``, and ``k`` (an
integer, counted on the unwrapped ``Psi``) is its slot on ``p``. Two vehicles with different
slots on a segment are a wave apart there; the servicing offsets keep the crossing flows of a box
half a wave apart, so vehicles on their slots keep the design gap at every crossing and a merge
lands in a free wave.

Slots along a route follow from the controller's own rules (:mod:`agent.coordination.phase`): a
vehicle that
crosses the stop line of ``p`` in slot ``k_p`` enters ``r`` (by a movement of length ``l_m``,
``r`` of length ``L_r``) with the phase ``phi_r - 2 pi d / lambda`` (``d = l_m + L_r``, eq.
grDef), takes the projection of ``Psi`` nearest to it and arrives when ``Psi`` reaches
``phi_r``::

    k_r = k_p - round((phi_r - phi_p) / 2 pi - d / lambda)

(straight on the paper grid: ``+3``; a right turn from a 0 to a pi road: ``+2``, i.e. it catches
up half a wave). With a wavelength ``lambda_r`` per segment (``design.optimise``) the distance
counts in the waves of the segment it is on: ``d / lambda_r`` (eq. continuity, ``kappa_r (L_r +
B) / lambda_0``), and the entry's ``L_e / lambda_e``. A vehicle admitted on a crest at the
entry start (``-L_e``) crosses the entry's stop line ``L_e / lambda_e`` waves later. What it
does not cover: a vehicle pushed off its slot on the way (a slot-check hold) keeps its old
reservation.

Measured on ``paper-safe`` (development seeds 11-14, 600 s of 750 veh/h per entry): 0
collisions, conflicts and headway violations, minimum conflict gap 1.0 s on every seed (without:
6/0/3/0 collisions, 22/0/7/0 conflicts, minimum gap -24.5/0.1/-2.9/0.5 s), no slot miss and no
intervention of the car-following rule, fuel 13.5-16.2 g; the price is the wait outside: delay
116-186 s/km (without 27-44), mean entry wait 46-82 s, since a refused crest holds its whole
entry queue for a period. Entering anyway and falling back on the entry road
(``max_defer_waves = 2``) was worse on seeds 11-12: delay 174-192 s/km, fuel 20.6 g (the
slowed vehicles block the entry road), so the default is 0.
"""

from __future__ import annotations

import math

import numpy as np

from agent.arrays import FloatArray, IntArray
from agent.coordination.phase import TWO_PI
from agent.coordination.phase import (
    _wrap_pi_scalar as wrap_pi_scalar,  # wrap_pi of one float, same result
)


def next_slot(k_p: int, phi_p_rad: float, phi_r_rad: float, dist_m: float,
              wavelength_m: float) -> int:
    """Slot on the next segment ``r`` of a vehicle that crossed ``p``'s stop line in slot ``k_p``
    (``dist_m`` from that stop line to ``r``'s, along the movement and ``r``; module docstring)."""
    return int(k_p - round((phi_r_rad - phi_p_rad) / TWO_PI - dist_m / wavelength_m))


def route_slots(
    entry_slot: int,
    route: IntArray,
    route_moves: IntArray,
    offsets_rad: FloatArray,
    wavelength_m: float | FloatArray,
    segment_length_m: FloatArray,
    move_length_m: FloatArray,
) -> list[tuple[int, int]]:
    """``(segment, slot)`` of every segment of ``route`` (padded with -1) for a vehicle whose slot
    on the entry segment ``route[0]`` is ``entry_slot``; ``wavelength_m`` one for every segment
    or one per segment [m]."""
    lam = np.broadcast_to(np.asarray(wavelength_m, dtype=np.float64), np.shape(segment_length_m))
    out = [(int(route[0]), int(entry_slot))]
    k = int(entry_slot)
    for h in range(1, route.size):
        r = int(route[h])
        if r < 0:
            break
        p = int(route[h - 1])
        d = float(move_length_m[int(route_moves[h])]) + float(segment_length_m[r])
        k = next_slot(k, float(offsets_rad[p]), float(offsets_rad[r]), d, float(lam[r]))
        out.append((r, k))
    return out


class SlotReservation:
    """The entry gate: a crest at the entry start and a free slot on every segment of the route.

    ``observe`` takes the mean phase the controller used at each step (it is unwrapped here by
    continuity: between two steps it moves by about ``omega_n dt``, far less than ``pi``);
    ``admit`` is asked for the vehicle at the head of an entry queue and, when it says yes, the
    slots are taken (the plant admits it in the same step, after its own clearance check).
    """

    def __init__(
        self,
        offsets_rad: FloatArray,
        wavelength_m: float | FloatArray,
        segment_length_m: FloatArray,
        move_length_m: FloatArray,
        omega_rad_s: float,
        dt_s: float,
        max_defer_waves: int = 0,
    ) -> None:
        if not (math.isfinite(omega_rad_s) and omega_rad_s > 0):
            raise ValueError(f"omega_rad_s must be finite and > 0, got {omega_rad_s!r}")
        if max_defer_waves < 0:
            raise ValueError(f"max_defer_waves must be >= 0, got {max_defer_waves!r}")
        self.max_defer_waves = int(max_defer_waves)
        self._deferral: dict[int, int] = {}
        self.deferred = 0
        if not (math.isfinite(dt_s) and dt_s > 0) or omega_rad_s * dt_s >= math.pi:
            raise ValueError(f"dt_s must be > 0 with omega_rad_s * dt_s < pi, got {dt_s!r}")
        self.offsets_rad = np.asarray(offsets_rad, dtype=np.float64)
        self.segment_length_m = np.asarray(segment_length_m, dtype=np.float64)
        #: Per segment [m] (one wavelength for every segment, or ``design.optimise``'s own).
        self.wavelengths_m = np.broadcast_to(
            np.asarray(wavelength_m, dtype=np.float64), self.segment_length_m.shape
        ).copy()
        self.move_length_m = np.asarray(move_length_m, dtype=np.float64)
        self.omega_rad_s = float(omega_rad_s)
        self.dt_s = float(dt_s)
        #: Per segment, as floats for :meth:`entry_slot`'s scalar arithmetic (asked at every
        #: entry head, every step): the offset [rad] and the phase of a crest at the segment's
        #: start, ``phi - 2 pi L / lambda`` [rad] (the same operations elementwise: the same
        #: bits); half a step of the mean phase [rad].
        self._phi = self.offsets_rad.tolist()
        self._phase_at_start = (
            self.offsets_rad - TWO_PI * self.segment_length_m / self.wavelengths_m
        ).tolist()
        self._half_step_rad = 0.5 * self.omega_rad_s * self.dt_s
        self._psi: float | None = None  # unwrapped
        self._t_psi = 0.0
        self.taken: set[tuple[int, int]] = set()
        #: Entry-steps refused: no crest passing / a slot of the route taken.
        self.no_crest = 0
        self.slot_taken = 0
        self.admitted = 0

    def observe(self, t_s: float, psi_rad: float) -> None:
        """The (wrapped) mean phase the controller used at ``t_s``."""
        if not math.isfinite(psi_rad):
            return
        if self._psi is None:
            self._psi = float(psi_rad)
        else:
            pred = self._psi + self.omega_rad_s * (t_s - self._t_psi)
            self._psi = pred + wrap_pi_scalar(float(psi_rad) - pred)
        self._t_psi = float(t_s)

    def psi_at(self, t_s: float) -> float | None:
        """Predicted unwrapped mean phase at ``t_s`` (None before the first observation)."""
        if self._psi is None:
            return None
        return self._psi + self.omega_rad_s * (t_s - self._t_psi)

    def entry_slot(self, entry_seg: int, t_s: float) -> int | None:
        """The slot on ``entry_seg`` of a vehicle entering at its start now, if a crest passes
        within half a step of now (else None)."""
        psi = self.psi_at(t_s)
        if psi is None:
            return None
        phi = self._phi[entry_seg]
        theta = self._phase_at_start[entry_seg]
        x = wrap_pi_scalar(psi - theta)
        half = self._half_step_rad
        if not (-half <= x < half):
            return None
        psi_i = theta + x  # the projection nearest to its phase
        psi_cross = psi + (phi - psi_i)
        return int(round((psi_cross - phi) / TWO_PI))

    def crest_slots(
        self, route: IntArray, route_moves: IntArray, t_s: float
    ) -> tuple[int, list[tuple[int, int]]] | None:
        """The entry slot of a crest passing the start of ``route[0]`` now and the route's slots
        from it (:func:`route_slots`), or None (counted in ``no_crest``) when none passes. Before
        the controller has seen any vehicle, the first one sets the wave: its own phase is the
        mean."""
        entry = int(route[0])
        if self._psi is None:
            self._psi = self._phase_at_start[entry]
            self._t_psi = float(t_s)
        k = self.entry_slot(entry, t_s)
        if k is None:
            self.no_crest += 1
            return None
        return k, route_slots(
            k, route, route_moves, self.offsets_rad, self.wavelengths_m,
            self.segment_length_m, self.move_length_m,
        )

    def admit(self, vehicle_id: int, route: IntArray, route_moves: IntArray, t_s: float) -> bool:
        """Whether the vehicle of ``route`` may enter now; if so its slots are taken. Before the
        controller has seen any vehicle, the first one enters at once (its phase sets the wave).

        When the slots of this crest are taken, the same slots shifted by ``d = 1 ..
        max_defer_waves`` waves are tried: the vehicle enters now with its phase ``d`` waves back
        (:meth:`take_deferral`, applied by the caller after the controller selected its phase),
        losing ``d`` periods on its entry road instead of waiting outside."""
        crest = self.crest_slots(route, route_moves, t_s)
        if crest is None:
            return False
        _k, slots = crest
        for d in range(self.max_defer_waves + 1):
            cand = [(seg, kk + d) for seg, kk in slots]
            if not any(sl in self.taken for sl in cand):
                self.taken.update(cand)
                self.admitted += 1
                if d:
                    self._deferral[int(vehicle_id)] = d
                    self.deferred += 1
                return True
        self.slot_taken += 1
        return False

    def report(self) -> dict[str, int]:
        """The counters of the summary's ``slot_reservation`` block."""
        return {
            "admitted": self.admitted, "refused_no_crest": self.no_crest,
            "refused_slot_taken": self.slot_taken, "deferred": self.deferred,
        }

    def take_deferral(self, vehicle_id: int) -> int:
        """Waves the just admitted vehicle must fall back (0: none), once."""
        return self._deferral.pop(int(vehicle_id), 0)


__all__ = ["SlotReservation", "next_slot", "route_slots"]
