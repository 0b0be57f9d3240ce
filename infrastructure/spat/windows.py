"""Signal Phase and Timing (SPaT) derived from the Kuramoto mean phase.

Locked vehicles sit on the beacons ``Psi + 2 pi k`` of the network mean phase ``Psi`` (paper
Sec. II.A), which advances at ``omega_n`` [rad/s]. On approach ``p`` a vehicle is at the stop
line when its phase equals the road offset ``phi_p`` and at the conflict point C when it equals
the *service phase* ``sigma_p = phi_p + 2 pi A_pC / lambda`` (Sec. II.B). A traffic light that
shows this schedule to human drivers is therefore a pure function of ``Psi``: this module and
:mod:`infrastructure.spat.build` turn ``(Psi, r, t_now)`` into per-signal-group states and switch
times and pack them into a message whose fields follow the SAE J2735 / ETSI TS 103 301
(ISO TS 19091) SPaT structure.

Windowing rule
--------------
All windows are arcs of the mean phase ``Psi``, so a cycle lasts ``T = 2 pi / omega_n`` and the
light at wall time ``t`` shows the state of the arc containing ``Psi(t)``.

* Conflict-point ownership ``O_p``: the arc around ``sigma_p`` bounded by the midpoints to the
  nearest conflicting service phases behind (``2 b_p^-``) and ahead (``2 b_p^+``). With the
  servicing constraint (two crossing approaches ``pi`` apart) every group owns C for a half
  cycle, ``b^- = b^+ = pi/2``. Ownership arcs of conflicting groups never overlap.
* Display ownership ``D_p``: the same construction around the stop-line phases
  ``phi_p = sigma_p - 2 pi A_pC / lambda`` (half-widths ``d_p^-``, ``d_p^+``). Display arcs of
  conflicting groups never overlap, so no two conflicting groups are ever green/amber at the
  same instant, whatever the geometry.
* A vehicle crossing the stop line at speed ``v_d`` while ``Psi = psi`` occupies C for the
  phase interval ``psi + 2 pi A_pC/lambda +- eta`` with ``eta = pi S / lambda`` (half of the
  occupied wave portion ``S``, i.e. ``S / v_d`` seconds centred on the beacon). It clears C
  inside ``O_p`` iff ``psi`` lies in the entry arc ``[phi_p - b^- + eta, phi_p + b^+ - eta]``.
* Green + amber is the intersection of the entry arc and ``D_p``::

      start = phi_p - min(b^- - eta, d^-)        end = phi_p + min(b^+ - eta, d^+)

  amber is its last ``amber_s`` seconds, green the rest (``>= min_green_s``), red/all-red the
  rest of the cycle. Any vehicle entering on green *or amber* at ``v_d`` reaches and clears C
  before the crossing group's ownership begins. For two approaches ``pi`` apart with equal
  ``A_pC`` this gives green + amber = ``g = (lambda/2 - S)/v_d`` (the paper's safety gap),
  centred on the instant the locked vehicles cross the stop line, and an all-red of ``S / v_d``
  at each change-over. Groups without conflicts are permanently green.
* Timing uncertainty: with coherence ``r >= locked_coherence`` (or a phase error bound of 0)
  ``minEndTime = maxEndTime = likelyTime``. Otherwise a phase band ``delta`` (the given bound,
  or ``uncertainty_sigmas * sqrt(-2 ln r)``, the circular standard deviation implied by ``r``;
  capped at ``pi``) widens them to ``likely -+ delta / omega_n`` (``min`` never before now).
  Below ``min_coherence`` :func:`build_spat` returns the flashing-red failsafe instead.

This module holds the windows and schedules: signal-group inputs, timing, the green/amber/red
arcs of each group (:func:`derive_windows`), states and the scheduled events of an
intersection. The message model is :mod:`agent.wire.spat_model`, the message builder
:mod:`infrastructure.spat.build` and the conflicting-green check
:mod:`infrastructure.spat.check`. All functions are pure: no I/O, no clock reads, no zenoh.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Self

import numpy as np
from numpy.typing import ArrayLike, NDArray
from pydantic import Field, model_validator

from agent.wire.spat_model import (
    _PHASE_EPS,
    GREEN,
    STATE_BY_CODE,
    STATE_CODE_AMBER,
    STATE_CODE_GREEN,
    STATE_CODE_RED,
    TWO_PI,
    MovementPhaseState,
    _Frozen,
)


def wrap_2pi(x: ArrayLike) -> NDArray[np.float64]:
    """Wrap phases [rad] to [0, 2 pi)."""
    out = np.mod(np.asarray(x, dtype=np.float64), TWO_PI)
    return np.where(out >= TWO_PI, 0.0, out)


def service_phase_rad(
    offset_rad: float, stop_line_to_conflict_m: float, wavelength_m: float
) -> float:
    """Service phase ``phi_p + 2 pi A_pC / lambda`` [rad], wrapped to [0, 2 pi)."""
    return float(wrap_2pi(offset_rad + TWO_PI * stop_line_to_conflict_m / wavelength_m))


# --------------------------------------------------------------------------- inputs


class SignalGroupSpec(_Frozen):
    """One signal group = the movement of one approach road through the conflict point C."""

    signal_group_id: int = Field(ge=1, le=255, description="J2735 SignalGroupID")
    approach: str = Field(min_length=1, description="Approach / road segment name")
    service_phase_rad: float = Field(
        allow_inf_nan=False,
        description="Mean phase at which this approach's locked vehicles are at C [rad]",
    )
    stop_line_to_conflict_m: float = Field(
        ge=0.0, allow_inf_nan=False, description="Distance A_pC from the stop line to C [m]"
    )
    conflicting_groups: tuple[int, ...] = Field(
        description="Signal groups that must never be green/amber together with this one"
    )


class IntersectionSignalSpec(_Frozen):
    """Signal groups of one intersection. Conflicts must be listed symmetrically."""

    intersection_id: str = Field(min_length=1)
    j2735_id: int = Field(ge=0, le=65535, description="IntersectionReferenceID.id")
    region: int | None = Field(default=None, ge=0, le=65535)
    signal_groups: tuple[SignalGroupSpec, ...] = Field(min_length=1)

    @model_validator(mode="after")
    def _check_groups(self) -> Self:
        ids = [g.signal_group_id for g in self.signal_groups]
        if len(set(ids)) != len(ids):
            raise ValueError(f"signal_groups: duplicate signal_group_id in {ids}")
        by_id = {g.signal_group_id: g for g in self.signal_groups}
        for g in self.signal_groups:
            for c in g.conflicting_groups:
                if c == g.signal_group_id:
                    raise ValueError(f"signal group {c}: conflicting_groups lists itself")
                if c not in by_id:
                    raise ValueError(
                        f"signal group {g.signal_group_id}: conflicting group {c} not in {ids}"
                    )
                if g.signal_group_id not in by_id[c].conflicting_groups:
                    raise ValueError(
                        f"conflicting_groups not symmetric: {g.signal_group_id} lists {c} "
                        f"but {c} does not list {g.signal_group_id}"
                    )
                sep = abs(_signed_arc(by_id[c].service_phase_rad - g.service_phase_rad))
                if sep < 1e-6:
                    raise ValueError(
                        f"signal groups {g.signal_group_id} and {c} conflict but share "
                        f"service_phase_rad (separation {sep:.3g} rad, limit 1e-06)"
                    )
        return self

    def group(self, signal_group_id: int) -> SignalGroupSpec:
        for g in self.signal_groups:
            if g.signal_group_id == signal_group_id:
                return g
        raise KeyError(f"{self.intersection_id}: no signal group {signal_group_id}")


class SpatTimingParams(_Frozen):
    """Network-wide timing parameters (one instance shared by every intersection)."""

    omega_rad_s: float = Field(gt=0.0, allow_inf_nan=False, description="omega_n [rad/s]")
    wavelength_m: float = Field(gt=0.0, allow_inf_nan=False, description="lambda [m]")
    speed_mps: float = Field(gt=0.0, allow_inf_nan=False, description="v_d [m/s]")
    safety_distance_m: float = Field(gt=0.0, allow_inf_nan=False, description="S [m]")
    vehicle_length_m: float = Field(gt=0.0, allow_inf_nan=False, description="L [m]")
    vehicle_width_m: float = Field(gt=0.0, allow_inf_nan=False, description="W [m]")
    amber_s: float = Field(gt=0.0, allow_inf_nan=False, description="Amber duration [s]")
    min_green_s: float = Field(ge=0.0, allow_inf_nan=False, description="Minimum green [s]")
    locked_coherence: float = Field(
        gt=0.0, le=1.0, description="r at/above which min = max = likely end time"
    )
    min_coherence: float = Field(
        ge=0.0, lt=1.0, description="r below which build_spat falls back to the failsafe"
    )
    uncertainty_sigmas: float = Field(
        ge=0.0, allow_inf_nan=False, description="Band = this many circular std devs of r"
    )

    @model_validator(mode="after")
    def _check_consistency(self) -> Self:
        omega = TWO_PI * self.speed_mps / self.wavelength_m
        if not math.isclose(self.omega_rad_s, omega, rel_tol=1e-9):
            raise ValueError(
                f"omega_rad_s={self.omega_rad_s} != 2 pi speed_mps / wavelength_m = {omega} "
                "(rel_tol 1e-09)"
            )
        occupied = self.vehicle_length_m + self.vehicle_width_m
        if self.safety_distance_m < occupied:
            raise ValueError(
                f"safety_distance_m={self.safety_distance_m} < vehicle_length_m + "
                f"vehicle_width_m = {occupied}"
            )
        if self.safety_distance_m >= self.wavelength_m / 2.0:
            raise ValueError(
                f"safety_distance_m={self.safety_distance_m} must be < wavelength_m / 2 = "
                f"{self.wavelength_m / 2.0} (safety gap would be <= 0)"
            )
        if self.min_coherence >= self.locked_coherence:
            raise ValueError(
                f"min_coherence={self.min_coherence} must be < locked_coherence="
                f"{self.locked_coherence}"
            )
        return self

    @property
    def cycle_s(self) -> float:
        """Cycle ``T = 2 pi / omega_n`` [s]."""
        return TWO_PI / self.omega_rad_s

    @property
    def safety_gap_s(self) -> float:
        """Paper's gap ``g = (lambda/2 - S) / v_d`` [s]."""
        return (self.wavelength_m / 2.0 - self.safety_distance_m) / self.speed_mps

    @property
    def occupancy_half_rad(self) -> float:
        """``eta = pi S / lambda`` [rad]: half the phase span during which a vehicle holds C."""
        return math.pi * self.safety_distance_m / self.wavelength_m


# --------------------------------------------------------------------------- windows


def _signed_arc(x: float) -> float:
    """Wrap to (-pi, pi]."""
    y = math.remainder(x, TWO_PI)
    return math.pi if y == -math.pi else y


def _half_widths(own: float, others: Sequence[float]) -> tuple[float, float]:
    """Half the arc to the nearest other phase behind and ahead of ``own`` [rad]."""
    behind = min(float(wrap_2pi(own - o)) or TWO_PI for o in others)
    ahead = min(float(wrap_2pi(o - own)) or TWO_PI for o in others)
    return behind / 2.0, ahead / 2.0


class GroupWindow(_Frozen):
    """One signal group's cycle as arcs of the mean phase.

    Green for ``Psi`` in ``[green_start_rad, +green_rad)``, then amber for ``amber_rad``, then
    red for ``red_rad``; the three sum to ``2 pi``. ``green_start_rad`` is wrapped to
    [0, 2 pi). ``always_green`` groups have no conflicts and never change."""

    signal_group_id: int
    green_start_rad: float
    green_rad: float
    amber_rad: float
    red_rad: float
    always_green: bool

    @property
    def amber_start_rad(self) -> float:
        return self.green_start_rad + self.green_rad

    @property
    def red_start_rad(self) -> float:
        return self.green_start_rad + self.green_rad + self.amber_rad


def derive_windows(
    spec: IntersectionSignalSpec, timing: SpatTimingParams
) -> tuple[GroupWindow, ...]:
    """Green/amber/red arcs of every signal group (rule in the module docstring).

    Raises ValueError, naming the group, the value and the limit, when a vehicle cannot fit
    in its C ownership arc or the green would be shorter than ``min_green_s``."""
    eta = timing.occupancy_half_rad
    omega = timing.omega_rad_s
    by_id = {g.signal_group_id: g for g in spec.signal_groups}

    def stop_line_phase(g: SignalGroupSpec) -> float:
        return g.service_phase_rad - TWO_PI * g.stop_line_to_conflict_m / timing.wavelength_m

    out: list[GroupWindow] = []
    for g in spec.signal_groups:
        if not g.conflicting_groups:
            out.append(
                GroupWindow(
                    signal_group_id=g.signal_group_id,
                    green_start_rad=0.0,
                    green_rad=TWO_PI,
                    amber_rad=0.0,
                    red_rad=0.0,
                    always_green=True,
                )
            )
            continue
        conflicts = [by_id[c] for c in g.conflicting_groups]
        b_behind, b_ahead = _half_widths(
            g.service_phase_rad, [c.service_phase_rad for c in conflicts]
        )
        phi = stop_line_phase(g)
        d_behind, d_ahead = _half_widths(phi, [stop_line_phase(c) for c in conflicts])
        for name, b in (("behind", b_behind), ("ahead", b_ahead)):
            if b <= eta + _PHASE_EPS:
                raise ValueError(
                    f"{spec.intersection_id} signal group {g.signal_group_id}: C ownership "
                    f"half-arc {name} = {b:.6g} rad <= occupancy half-span pi S / lambda = "
                    f"{eta:.6g} rad; separate the conflicting service phases further"
                )
        lead = min(b_behind - eta, d_behind)
        lag = min(b_ahead - eta, d_ahead)
        total = lead + lag
        amber = timing.amber_s * omega
        green = total - amber
        if green < timing.min_green_s * omega - _PHASE_EPS or green <= 0.0:
            raise ValueError(
                f"{spec.intersection_id} signal group {g.signal_group_id}: green+amber window "
                f"{total / omega:.6g} s minus amber_s={timing.amber_s} leaves green "
                f"{green / omega:.6g} s < min_green_s={timing.min_green_s}"
            )
        out.append(
            GroupWindow(
                signal_group_id=g.signal_group_id,
                green_start_rad=float(wrap_2pi(phi - lead)),
                green_rad=green,
                amber_rad=amber,
                red_rad=TWO_PI - total,
                always_green=False,
            )
        )
    return tuple(out)


def _position_in_cycle(window: GroupWindow, psi_rad: ArrayLike) -> NDArray[np.float64]:
    return wrap_2pi(np.asarray(psi_rad, dtype=np.float64) - window.green_start_rad)


def state_codes(window: GroupWindow, psi_rad: ArrayLike) -> NDArray[np.int8]:
    """Vectorised state of one group for mean phases ``psi_rad`` (wrapped or unwrapped).

    Codes index :data:`STATE_BY_CODE`: 0 green, 1 amber, 2 red. Arcs are half-open, so a
    phase exactly on a boundary already shows the next state."""
    x = _position_in_cycle(window, psi_rad)
    if window.always_green:
        return np.zeros(x.shape, dtype=np.int8)
    codes = np.full(x.shape, STATE_CODE_RED, dtype=np.int8)
    codes[x < window.green_rad + window.amber_rad] = STATE_CODE_AMBER
    codes[x < window.green_rad] = STATE_CODE_GREEN
    return codes


def state_at(window: GroupWindow, psi_rad: float) -> MovementPhaseState:
    """State of one group at mean phase ``psi_rad``."""
    return STATE_BY_CODE[int(state_codes(window, psi_rad))]


class ScheduledEvent(_Frozen):
    """One state interval of one group in UTC epoch seconds.

    ``end_s`` is the likely end; ``end_min_s`` / ``end_max_s`` the uncertainty band
    (``math.inf`` for a group that never changes)."""

    signal_group_id: int
    state: MovementPhaseState
    start_s: float
    end_s: float
    end_min_s: float
    end_max_s: float


def group_events(
    window: GroupWindow,
    timing: SpatTimingParams,
    psi_rad: float,
    now_s: float,
    *,
    horizon_s: float | None = None,
    band_s: float = 0.0,
) -> tuple[ScheduledEvent, ...]:
    """Current state and the following ones until at least ``now_s + horizon_s``.

    ``psi_rad`` is the mean phase at ``now_s``; ``horizon_s`` defaults to one cycle. The first
    event starts when the current state began (before ``now_s``)."""
    if not math.isfinite(psi_rad) or not math.isfinite(now_s):
        raise ValueError(f"psi_rad={psi_rad!r} and now_s={now_s!r} must be finite")
    if window.always_green:
        return (
            ScheduledEvent(
                signal_group_id=window.signal_group_id,
                state=GREEN,
                start_s=-math.inf,
                end_s=math.inf,
                end_min_s=math.inf,
                end_max_s=math.inf,
            ),
        )
    omega = timing.omega_rad_s
    horizon = timing.cycle_s if horizon_s is None else horizon_s
    bounds = (window.green_rad, window.green_rad + window.amber_rad, TWO_PI)
    x = float(_position_in_cycle(window, psi_rad))
    code = int(state_codes(window, psi_rad))
    start = now_s - (x - (0.0, bounds[0], bounds[1])[code]) / omega
    end = now_s + (bounds[code] - x) / omega
    durations = (window.green_rad / omega, window.amber_rad / omega, window.red_rad / omega)
    events: list[ScheduledEvent] = []
    while True:
        events.append(
            ScheduledEvent(
                signal_group_id=window.signal_group_id,
                state=STATE_BY_CODE[code],
                start_s=start,
                end_s=end,
                end_min_s=max(now_s, end - band_s),
                end_max_s=end + band_s,
            )
        )
        if end >= now_s + horizon:
            return tuple(events)
        code = (code + 1) % 3
        start, end = end, end + durations[code]


def phase_uncertainty_rad(r: float, timing: SpatTimingParams) -> float:
    """Phase band [rad] implied by coherence ``r``: 0 when locked, else
    ``uncertainty_sigmas * sqrt(-2 ln r)`` (circular std dev), capped at ``pi``."""
    if not 0.0 <= r <= 1.0:
        raise ValueError(f"coherence r={r!r} outside [0, 1]")
    if r >= timing.locked_coherence:
        return 0.0
    if r == 0.0:
        return math.pi
    return min(math.pi, timing.uncertainty_sigmas * math.sqrt(-2.0 * math.log(r)))


def intersection_schedule(  # the arguments of group_events, for a whole intersection
    spec: IntersectionSignalSpec, timing: SpatTimingParams, psi_rad: float, now_s: float,
    *, horizon_s: float | None = None, band_s: float = 0.0,
) -> dict[int, tuple[ScheduledEvent, ...]]:
    """:func:`group_events` for every group of one intersection, keyed by signal group id."""
    return {
        w.signal_group_id: group_events(
            w, timing, psi_rad, now_s, horizon_s=horizon_s, band_s=band_s
        )
        for w in derive_windows(spec, timing)
    }
