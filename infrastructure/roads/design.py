"""Offsets and per-segment wavelengths for a general road network
(:mod:`infrastructure.roads.graph`),
with slots for every pair of conflicting phased flows (issue 14, ``kv2x design --net``).

The model of :mod:`agent.design.milp` on a network that is no grid. With one ``omega_n`` and
``kappa_p = lambda_0 / lambda_p`` per segment, and an integer number of turns per row:

* **continuity** of every phased movement ``a -> b`` (box path ``B``):
  ``phi_b - phi_a - 2 pi kappa_b (L_b + B) / lambda_0 = 2 pi n``;
* **servicing as slots** (:mod:`agent.design.conflict_slots`): every pair of conflicting phased
  movements ``(i, j)`` of a box passes its conflict point at service phases ``psi = phi_p + 2 pi
  kappa_p d / lambda_0`` (``d``: the approach's stop line to the conflict point, ``p``: the
  approach) separated on the circle by at least the box's slot ``delta = 2 pi / k``, ``k`` the
  largest set of mutually conflicting phased movements at that box (``pi`` for two crossing
  flows: then the row is the paper's servicing equality), and at least the separation that
  keeps the design's gap ``g`` (:func:`~infrastructure.roads.rows.gap_separation_rad`).

**The gap as the monitor measures it.** A crossing vehicle occupies a conflict zone over ``2 h
+ L`` of its path (``h = W``, :func:`infrastructure.roads.yield_rule.zone_extent_m`, the safety
monitor's zone), not over the safety distance ``S``: two vehicles on their slots a separation
``delta`` apart are ``delta / omega - (h + L) / v_lead - h / v_follow`` apart in time
(:func:`agent.design.conflict_slots.pair_gap_s`). The monitor samples the zones every step
``dt`` (``sample_s``), so it may read a gap up to a step short: the pairs keep ``g + dt`` in
continuous time (:attr:`RoadDesignParams.nominal_gap_s`) and the design states ``g`` (its
``safety_gap_s``: the least continuous gap less ``dt``). ``g`` is the scenario's
``target_gap_s``, or without one its own crossing gap ``(lambda / 2 - (2 h + L)) / v_d - dt``
(the paper's two flows half a wave apart); the band's shortest wave keeps ``g + dt`` on it at
``delta = pi``. After the solve every held servicing row's gap is computed so, on the final
offsets and wavelengths; a row below ``g + dt`` (to :data:`GAP_TOL_S`) is not held
(``below_gap``): its
yielding movement becomes a fallback movement (the yield rule or the fallback slots, which
keep ``g`` by their own book), never two phased flows closer than ``g``. At ``g = 1 s`` this
means that three mutually conflicting phased flows cannot all be served by phase (each pair
needs ``pi``): at least one row of every such triangle is violated.

On a network with cycles not every row can hold. Stage 1 (a MILP, :func:`scipy.optimize.milp`,
HiGHS) minimises the *number* of rows that do not hold (one binary per row, big-M = the row's
range, every row counted once); stage 2, with that set fixed, minimises the worst residual of
the violated rows, then (weighted 1e-3) their sum and (1e-4) the wavelength change. The rows
that hold are then polished (offsets by least squares on the satisfied equality rows, the
integers held; kept only if no worse). A violated row is never dropped silently: its
movement gets a stated fallback (:data:`FALLBACK_*`), as does every movement without a phase
(turns into an exit already served in phase, U-turns). Pure numpy/scipy, no I/O.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from agent.coordination.phase import TWO_PI, wrap_2pi, wrap_pi
from agent.design.conflict_slots import slot_capacity_veh_h, slot_gap_s
from agent.design.milp import DesignOptError, WavelengthBand, wavelength_band
from agent.design.operating_point import safety_gap_s as half_wave_gap_s
from infrastructure.roads.graph import RoadGraph
from infrastructure.roads.road_milp import Layout, polish, solve_rows
from infrastructure.roads.rows import (
    FALLBACK_REPHASE,
    FALLBACK_UNPHASED,
    Fallback,
    Row,
    RowResult,
    demote_below_gap,
    design_rows,
    gap_separation_rad,
    movement_fallbacks,
    row_gaps_s,
    segment_demand,
)
from infrastructure.roads.yield_rule import zone_extent_m

#: A wavenumber ratio this close to 1 is set to exactly 1 (lambda_p = lambda_0) after the MILP.
KAPPA_SNAP = 1e-6
#: A held servicing row's gap may fall below ``g`` by this much [s] (the MILP's and the
#: polish's tolerances, 1e-7 rad at omega ~ 2 rad/s, are far below it).
GAP_TOL_S = 1e-6


@dataclass(frozen=True)
class RoadDesignParams:
    """The operating point and limits of a design (from a scenario: see ``kv2x design``)."""

    wavelength_m: float
    speed_mps: float
    safety_distance_m: float
    speed_limit_mps: float
    band_ratio: float
    tolerance_rad: float
    rate_veh_h: float
    turn_share: float
    #: the vehicle's length and width [m]: its conflict zones (the safety monitor's)
    vehicle_length_m: float
    vehicle_width_m: float
    #: the safety monitor's sampling step (the simulation step) [s]: a zone interval it
    #: records begins and ends up to a step late, so a gap it reads can be a step short
    sample_s: float
    #: the gap g every pair served by phase keeps as the monitor measures it [s] (None: the
    #: scenario's own, :attr:`gap_s`)
    target_gap_s: float | None = None
    #: branch-and-bound nodes per MILP stage: the limit that ends a hard search, the same on a
    #: quiet or a loaded machine (so the same network gets the same design)
    node_limit: int = 10_000
    #: wall-clock backstop per stage (a limit that depends on the machine's load; reported)
    time_limit_s: float = 600.0
    anchor_rad: float = 0.0

    @property
    def zone_extent_m(self) -> tuple[float, float]:
        """``(entry, exit)``: the conflict zone's extent before and past the conflict point
        along a path [m] (:func:`infrastructure.roads.yield_rule.zone_extent_m`)."""
        return zone_extent_m(self.vehicle_width_m, self.vehicle_length_m)

    @property
    def zone_occupancy_m(self) -> float:
        """``2 h + L``: the length of path over which a vehicle occupies a conflict zone [m]."""
        entry, leave = self.zone_extent_m
        return entry + leave

    @property
    def nominal_gap_s(self) -> float:
        """The gap every pair served by phase keeps in continuous time [s]: ``g`` plus a
        sampling step, so that the monitor reads at least ``g``; without ``target_gap_s`` the
        scenario's own, ``(lambda / 2 - (2 h + L)) / v_d`` (two flows half a wave apart)."""
        if self.target_gap_s is not None:
            return self.target_gap_s + self.sample_s
        return half_wave_gap_s(self.wavelength_m, self.zone_occupancy_m, self.speed_mps)

    @property
    def gap_s(self) -> float:
        """``g``, the least gap the monitor reads of two vehicles on their slots [s]:
        ``target_gap_s``, or :attr:`nominal_gap_s` less a sampling step."""
        return self.nominal_gap_s - self.sample_s


@dataclass(frozen=True)
class RoadDesign:
    """Result of :func:`design_road_graph`."""

    graph: RoadGraph
    params: RoadDesignParams
    band: WavelengthBand
    offsets_rad: np.ndarray
    wavelengths_m: np.ndarray
    omega_rad_s: float
    rows: list[RowResult]
    fallbacks: list[Fallback]
    slots: dict[str, dict[str, float | int]]
    demand_veh_h: np.ndarray
    status: str
    violated_rows: int = 0
    notes: list[str] = field(default_factory=list)
    #: MILP stages (1: rows held, 2: worst residual) stopped by ``params.node_limit`` or
    #: ``params.time_limit_s``: their result is the best found, not proven optimal.
    time_limited_stages: tuple[int, ...] = ()

    @property
    def speeds_mps(self) -> np.ndarray:
        """``v_p = omega lambda_p / 2 pi`` [m/s]."""
        return np.asarray(self.omega_rad_s * self.wavelengths_m / TWO_PI, dtype=np.float64)

    @property
    def capacity_veh_h(self) -> float:
        """``3600 v_p / lambda_p = 3600 omega / 2 pi``, the same on every segment [veh/h]."""
        return 3600.0 * self.omega_rad_s / TWO_PI

    @property
    def segment_gaps_s(self) -> np.ndarray:
        """``(lambda_p / 2 - (2 h + L)) / v_p``: two crossing flows half a wave apart [s]."""
        occ = self.params.zone_occupancy_m
        return (self.wavelengths_m / 2.0 - occ) / self.speeds_mps

    @property
    def safety_gap_s(self) -> float:
        """The least gap the safety monitor reads of two vehicles on their slots: the
        smallest of every segment's at half a wave and of every servicing row held (its pair
        on their slots, :attr:`RowResult.gap_s`), less the monitor's sampling step; at least
        ``params.gap_s`` less :data:`GAP_TOL_S`."""
        gaps = [float(np.min(self.segment_gaps_s))] if len(self.wavelengths_m) else []
        gaps += [r.gap_s for r in self.rows if r.row.kind == "servicing" and r.held]
        return min(gaps, default=math.nan) - self.params.sample_s

    @property
    def booking_gap_s(self) -> float:
        """The gap that the crossings booked by time rather than by phase keep (the yield
        rule's, the fallback slots', AIM's on the network) [s]: the larger of
        :attr:`safety_gap_s` and the scenario's own gap, its ``target_gap_s`` or, without one,
        the paper's ``(lambda / 2 - S) / v_d`` (0.4 s for the paper's lambda = 20 m). A zone
        occupancy longer than ``S`` shrinks the gap of the pairs served by phase; it must not
        shrink the margin of the booked ones with it."""
        p = self.params
        own = (p.target_gap_s if p.target_gap_s is not None
               else half_wave_gap_s(p.wavelength_m, p.safety_distance_m, p.speed_mps))
        return max(self.safety_gap_s, own)

    @property
    def rows_below_gap(self) -> int:
        """Servicing rows whose separation reaches their slot but whose gap is below ``g``:
        not held (their yielder is a fallback movement)."""
        return sum(1 for r in self.rows if r.below_gap)

    def max_residual_rad(self, kind: str, held_only: bool = False) -> float:
        """Largest |residual| of the rows of ``kind`` [rad]."""
        vals = [
            abs(r.residual_rad) for r in self.rows
            if r.row.kind == kind and (r.held or not held_only)
        ]
        return max(vals, default=0.0)


# ---------------------------------------------------------------------------- helpers
def _kappa_bounds(
    graph: RoadGraph, band: WavelengthBand, speed_mps: float
) -> tuple[np.ndarray, np.ndarray]:
    lam0 = band.nominal_m
    lo = np.full(len(graph.segments), lam0 / band.max_m)
    hi = np.full(len(graph.segments), lam0 / band.min_m)
    for s in graph.segments:
        # v_p = v_0 / kappa_p <= the segment's own speed limit
        need = speed_mps / s.speed_limit_mps if s.speed_limit_mps > 0 else math.inf
        lo[s.index] = max(lo[s.index], need)
        if lo[s.index] > hi[s.index] * (1.0 + 1e-12):
            raise DesignOptError(
                f"segment {s.id}: its speed limit {s.speed_limit_mps:g} m/s needs lambda_p <= "
                f"{lam0 / lo[s.index]:.6g} m but {band.min_reason} needs lambda_p >= "
                f"{band.min_m:.6g} m"
            )
    return lo, hi


def _residuals(
    rows: list[Row], phi: np.ndarray, lams: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """(residual, separation) per row: continuity wrapped, servicing the slot shortfall."""
    res = np.zeros(len(rows))
    sep = np.full(len(rows), math.nan)
    for q, r in enumerate(rows):
        if r.kind == "continuity":
            val = TWO_PI * r.dist_b_m / lams[r.seg_b]
            res[q] = float(wrap_pi(phi[r.seg_b] - phi[r.seg_a] - val))
        else:
            psi_a = phi[r.seg_a] - TWO_PI * r.dist_a_m / lams[r.seg_a]
            psi_b = phi[r.seg_b] + TWO_PI * r.dist_b_m / lams[r.seg_b]
            sep[q] = abs(float(wrap_pi(psi_b - psi_a)))
            res[q] = max(0.0, r.slot_rad - sep[q])
    return res, sep


def _check_gap(p: RoadDesignParams) -> None:
    """DesignOptError unless the gap the monitor reads, ``p.gap_s``, is positive."""
    if p.gap_s <= 0.0:
        raise DesignOptError(
            f"crossing gap (lambda/2 - (2 W + L))/v_d - dt = ({p.wavelength_m:g}/2 - "
            f"{p.zone_occupancy_m:g})/{p.speed_mps:g} - {p.sample_s:g} = {p.gap_s:.3f} s must "
            f"be > 0 (a crossing vehicle occupies {p.zone_occupancy_m:g} m of the conflict "
            f"zone, the monitor samples every {p.sample_s:g} s: give design.target_gap_s or a "
            "longer design.wavelength_m)"
        )


def _slots(k_of: dict[str, int], p: RoadDesignParams, delta_g: float
           ) -> dict[str, dict[str, float | int]]:
    """Per junction with ``k >= 2`` mutually conflicting phased movements: ``k``, the slot
    each pair asks for (``max(2 pi / k, delta_g)``), the gap of two vehicles on slots that far
    apart at the nominal wave as the monitor reads it, and the capacity at the shortest
    wavelength keeping ``g + dt`` with ``k`` slots of ``2 pi / k``."""
    occ, v0 = p.zone_occupancy_m, p.speed_mps
    out: dict[str, dict[str, float | int]] = {}
    for j, k in k_of.items():
        if k < 2:
            continue
        delta = max(TWO_PI / k, delta_g)
        out[j] = {
            "k": k,
            "slot_rad": delta,
            "gap_s": slot_gap_s(delta, p.wavelength_m, occ, v0) - p.sample_s,
            "capacity_veh_h_at_gap": slot_capacity_veh_h(TWO_PI / k, occ, v0, p.nominal_gap_s),
        }
    return out


def design_road_graph(graph: RoadGraph, params: RoadDesignParams) -> RoadDesign:
    """Design offsets and per-segment wavelengths of ``graph`` (see the module docstring).
    Raises :class:`DesignOptError` when the wavelength band is empty."""
    p = params
    lam0, v0 = p.wavelength_m, p.speed_mps
    omega = TWO_PI * v0 / lam0
    # gap: what every pair served by phase keeps in continuous time (g + a sampling step)
    gap, occ = p.nominal_gap_s, p.zone_occupancy_m
    _check_gap(p)
    band = wavelength_band(
        nominal_m=lam0, omega_rad_s=omega, safety_distance_m=occ,
        speed_limit_mps=p.speed_limit_mps, gap_s=gap * (1.0 - 1e-12), band_ratio=p.band_ratio,
    )
    kap_lo, kap_hi = _kappa_bounds(graph, band, v0)
    rows, k_of = design_rows(graph, gap_separation_rad(omega, gap, occ, band.min_m))
    n_seg = len(graph.segments)
    anchor = float(wrap_2pi(p.anchor_rad))
    lay = Layout(n_seg, len(rows))
    if rows:
        x, status, limited = solve_rows(
            rows, n_seg, lam0, kap_lo, kap_hi, anchor, p.node_limit, p.time_limit_s
        )
        held = np.rint(x[lay.z : lay.z + len(rows)]) == 0
        # HiGHS holds bounds to its feasibility tolerance: back into the band, and within
        # KAPPA_SNAP of nominal onto it
        kappa = np.clip(x[n_seg : 2 * n_seg], kap_lo, kap_hi)
        near = np.abs(kappa - 1.0) <= KAPPA_SNAP
        lams = np.where(near, lam0, lam0 / np.where(near, 1.0, kappa))
        phi = x[:n_seg]
        res, sep = _residuals(rows, phi, lams)
        # free: off nominal and inside the band (a wavenumber at a bound stays there)
        free = ~near & (kappa > kap_lo + 1e-9) & (kappa < kap_hi - 1e-9)
        phi_p, lams_p = polish(rows, x, lay, lams, held, anchor, free, lam0)
        kap_p = lam0 / lams_p
        if not np.all((kap_p >= kap_lo - 1e-12) & (kap_p <= kap_hi + 1e-12)):
            # the corrected wavenumbers left the band: offsets only
            phi_p, lams_p = polish(
                rows, x, lay, lams, held, anchor, np.zeros(n_seg, dtype=bool), lam0
            )
        res_p, sep_p = _residuals(rows, phi_p, lams_p)
        worse = np.max(np.abs(res_p[held]), initial=0.0) > np.max(np.abs(res[held]), initial=0.0)
        if not worse and np.all(np.abs(res_p[~held]) <= np.abs(res[~held]) + 1e-6):
            phi, res, sep, lams = phi_p, res_p, sep_p, lams_p
    else:
        status, held, limited = "no constraint", np.zeros(0, dtype=bool), ()
        lams, phi = np.full(n_seg, lam0), np.full(n_seg, anchor)
        res, sep = np.zeros(0), np.zeros(0)
    offsets = wrap_2pi(phi)
    offsets[TWO_PI - offsets < 1e-12] = 0.0
    # every held pair's gap as the monitor measures it: below g, it is not served by phase
    gaps = row_gaps_s(rows, phi, lams, omega, *p.zone_extent_m)
    held, below, res = demote_below_gap(held, res, gaps, gap - GAP_TOL_S, omega)
    results = [
        RowResult(
            r, float(res[q]),
            float(res[q]) * float(lams[r.seg_b]) / TWO_PI, float(sep[q]), bool(held[q]),
            float(gaps[q]), bool(below[q]),
        )
        for q, r in enumerate(rows)
    ]
    fallbacks = movement_fallbacks(graph, results)
    slots = _slots(k_of, p, gap_separation_rad(omega, gap, occ, band.min_m))
    demand = segment_demand(graph, p.rate_veh_h, p.turn_share)
    return RoadDesign(
        graph, p, band, offsets, np.asarray(lams, dtype=np.float64), omega, results, fallbacks,
        slots, demand, status, int(np.sum(~held)), time_limited_stages=limited,
        notes=[f"{int(below.sum())} servicing row(s) reach their slot but keep less than "
               f"{gap:.3f} s (g + dt) on a zone of {occ:g} m: not held"] if below.any() else [],
    )


__all__ = [
    "FALLBACK_REPHASE",
    "FALLBACK_UNPHASED",
    "Fallback",
    "RoadDesign",
    "RoadDesignParams",
    "Row",
    "RowResult",
    "design_road_graph",
    "design_rows",
    "segment_demand",
]
