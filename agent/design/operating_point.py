"""Designed operating point (paper Section III): choose ``lambda`` and ``v_d`` for a target gap.

The paper's trade-off between speed, wavelength, flow and gap is two closed forms:

* capacity of one road ``q = 3600 v_d / lambda`` [veh/h] (one vehicle per wave),
* safety gap at a crossing ``g = (lambda/2 - S) / v_d`` [s] (half a wave per approach, less the
  occupied portion ``S``).

:func:`choose_operating_point` searches the wavelengths the network admits (those for which the
servicing and continuity constraints hold; for the paper grid with 0/pi offsets the 100 m between
mapping origins must be a multiple of ``lambda``, i.e. ``lambda = 100/n``) and picks, among the
pairs with ``g >= G`` and ``q >= margin x`` the busiest segment's expected demand, the fastest
``v_d <= speed limit / (1 + headroom)``; for a wavelength the fastest admissible speed is
``min(speed limit / (1 + headroom), (lambda/2 - S)/G)``. Speeds within :data:`SPEED_TIE_RATIO`
of the fastest are ties, won by the larger capacity. A demand above every admissible pair's
capacity gets the pair of the largest capacity, marked ``over_capacity`` (the run goes on and the
entry admission holds the excess back, counted as entry queue); no pair meeting the gap on an
admissible wavelength raises :class:`OperatingPointError` with the numbers.

The headroom keeps the tracker's ``v_max`` (the speed limit) above ``v_d``: a vehicle behind its
slot must be able to catch up. Without it (``v_d`` = the speed limit) ``paper-safe``'s own
design at 250 and 500 veh/h per entry (lambda = 50 m, v_d = 13.89 m/s) had conflicts on every
seed and gridlocked at 500 veh/h (220-470 s/km; ``kv2x sweep --scenario paper-safe --demands
250 500 750 --seeds 5``).
Pure functions, no I/O.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

#: Design speeds this close to the fastest admissible one (relative) count as ties, and the tie
#: goes to the larger capacity: 1 % of v_d is about 1 % of a vehicle's travel time, while the
#: capacity can differ by a third. With 30 % headroom ``paper-safe`` at 500 veh/h per entry had the
#: choice of lambda = 50 m at 10.685 m/s (q = 769 veh/h, 81 % of it used by the busiest segment)
#: and lambda = 33.3 m at 10.667 m/s (q = 1152, 54 %); over seeds 1-5 the first had conflicts on
#: every seed and congested three (124-246 s/km), the second none and 24-25 s/km.
SPEED_TIE_RATIO = 0.01


class OperatingPointError(ValueError):
    """No wavelength / speed pair meets the target gap and the demand."""


def capacity_veh_h(speed_mps: float, wavelength_m: float) -> float:
    """Capacity of one road, one vehicle per wave: ``q = 3600 v_d / lambda`` [veh/h]."""
    return 3600.0 * speed_mps / wavelength_m


def safety_gap_s(wavelength_m: float, safety_distance_m: float, speed_mps: float) -> float:
    """Design gap at a crossing ``g = (lambda/2 - S) / v_d`` [s]."""
    return (wavelength_m / 2.0 - safety_distance_m) / speed_mps


def max_speed_for_gap(wavelength_m: float, safety_distance_m: float, gap_s: float) -> float:
    """Largest ``v_d`` with ``g >= gap_s``: ``(lambda/2 - S) / G`` [m/s] (<= 0: none)."""
    return (wavelength_m / 2.0 - safety_distance_m) / gap_s


def candidate_wavelengths(
    base_length_m: float, min_m: float, max_m: float, *, max_divisor: int = 200
) -> list[float]:
    """Wavelengths ``base/n`` (n = 1, 2, ...) inside ``[min_m, max_m]``, longest first."""
    out = []
    for n in range(1, max_divisor + 1):
        lam = base_length_m / n
        if lam < min_m - 1e-12:
            break
        if lam <= max_m + 1e-12:
            out.append(lam)
    return out


@dataclass(frozen=True)
class Candidate:
    """One wavelength of the search with its fastest admissible speed and why it was kept/left."""

    wavelength_m: float
    speed_mps: float
    capacity_veh_h: float
    gap_s: float
    ok: bool
    reason: str


@dataclass(frozen=True)
class OperatingPoint:
    """The chosen design and the table of every wavelength considered."""

    wavelength_m: float
    speed_mps: float
    capacity_veh_h: float
    gap_s: float
    target_gap_s: float
    demand_veh_h: float
    capacity_margin: float
    candidates: tuple[Candidate, ...]
    #: No admissible pair has ``capacity_margin x demand``: this is the largest capacity.
    over_capacity: bool = False


def choose_operating_point(
    wavelengths_m: Sequence[float],
    *,
    safety_distance_m: float,
    speed_limit_mps: float,
    target_gap_s: float,
    demand_veh_h: float,
    capacity_margin: float,
    speed_headroom_ratio: float = 0.0,
    admissible: Callable[[float], bool] | None = None,
) -> OperatingPoint:
    """The fastest ``v_d <= speed_limit_mps / (1 + speed_headroom_ratio)`` over ``wavelengths_m``
    with ``g >= target_gap_s`` and ``q >= capacity_margin * demand_veh_h`` (none: the largest
    capacity, ``over_capacity``); ``admissible(lambda)`` filters wavelengths that break a
    network constraint. Raises :class:`OperatingPointError`
    listing every candidate."""
    if target_gap_s <= 0:
        raise OperatingPointError(f"target gap G must be > 0 s, got {target_gap_s}")
    if not (math.isfinite(speed_headroom_ratio) and speed_headroom_ratio >= 0):
        raise OperatingPointError(
            f"speed_headroom_ratio must be finite and >= 0, got {speed_headroom_ratio}"
        )
    need = capacity_margin * demand_veh_h
    v_top = speed_limit_mps / (1.0 + speed_headroom_ratio)
    cands: list[Candidate] = []
    for lam in wavelengths_m:
        v = min(v_top, max_speed_for_gap(lam, safety_distance_m, target_gap_s))
        if v <= 0:
            cands.append(Candidate(lam, 0.0, 0.0, -math.inf, False, "lambda/2 <= S"))
            continue
        q, g = capacity_veh_h(v, lam), safety_gap_s(lam, safety_distance_m, v)
        if admissible is not None and not admissible(lam):
            cands.append(Candidate(lam, v, q, g, False, "breaks servicing/continuity"))
        elif q < need - 1e-9:
            cands.append(Candidate(lam, v, q, g, False, f"capacity {q:.0f} < {need:.0f} veh/h"))
        else:
            cands.append(Candidate(lam, v, q, g, True, "ok"))
    ok = [c for c in cands if c.ok]
    over = not ok
    if over:  # the demand exceeds every admissible capacity: the largest capacity, then speed
        short = [c for c in cands if c.reason.startswith("capacity")]
        if short:
            ok = [max(short, key=lambda c: (round(c.capacity_veh_h, 6), c.speed_mps))]
    if not ok:
        rows = "; ".join(
            f"lambda={c.wavelength_m:.3g} m: v_d={c.speed_mps:.2f} m/s, q={c.capacity_veh_h:.0f}"
            f" veh/h, g={c.gap_s:.2f} s ({c.reason})"
            for c in cands[:8]
        )
        raise OperatingPointError(
            f"no operating point with gap >= {target_gap_s} s and capacity >= {capacity_margin} x "
            f"{demand_veh_h:.0f} = {need:.0f} veh/h at v_d <= {v_top:.2f} m/s (speed limit "
            f"{speed_limit_mps} m/s / (1 + headroom {speed_headroom_ratio})) and "
            f"S = {safety_distance_m} m; candidates: {rows or 'none'}"
        )
    # Speeds within SPEED_TIE_RATIO of the fastest are ties, won by the larger capacity.
    v_best = max(c.speed_mps for c in ok)
    near = [c for c in ok if c.speed_mps >= v_best * (1.0 - SPEED_TIE_RATIO) - 1e-9]
    best = max(near, key=lambda c: (round(c.capacity_veh_h, 6), -c.wavelength_m))
    return OperatingPoint(
        wavelength_m=best.wavelength_m,
        speed_mps=best.speed_mps,
        capacity_veh_h=best.capacity_veh_h,
        gap_s=best.gap_s,
        target_gap_s=target_gap_s,
        demand_veh_h=demand_veh_h,
        capacity_margin=capacity_margin,
        candidates=tuple(cands),
        over_capacity=over,
    )
