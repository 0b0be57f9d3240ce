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
  flows: then the row is the paper's servicing equality).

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
from scipy.sparse import coo_matrix

from agent.coordination.phase import TWO_PI, wrap_2pi, wrap_pi
from agent.design.conflict_slots import slot_capacity_veh_h, slot_gap_s
from agent.design.milp import DesignOptError, WavelengthBand, wavelength_band
from infrastructure.roads.graph import RoadGraph
from infrastructure.roads.rows import (
    FALLBACK_REPHASE,
    FALLBACK_UNPHASED,
    Fallback,
    Row,
    RowResult,
    design_rows,
    movement_fallbacks,
    segment_demand,
)

#: Stage 1 holds a satisfied row to this [rad] (HiGHS' feasibility tolerance is 1e-7).
MILP_TOL_RAD = 1e-7
#: A wavenumber ratio this close to 1 is set to exactly 1 (lambda_p = lambda_0) after the MILP.
KAPPA_SNAP = 1e-6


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
    target_gap_s: float | None = None
    #: branch-and-bound nodes per MILP stage: the limit that ends a hard search, the same on a
    #: quiet or a loaded machine (so the same network gets the same design)
    node_limit: int = 10_000
    #: wall-clock backstop per stage (a limit that depends on the machine's load; reported)
    time_limit_s: float = 600.0
    anchor_rad: float = 0.0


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
        """``(lambda_p / 2 - S) / v_p`` [s]."""
        return (self.wavelengths_m / 2.0 - self.params.safety_distance_m) / self.speeds_mps

    @property
    def safety_gap_s(self) -> float:
        """The smallest gap: of every segment, and of every box's slots (``delta < pi``)."""
        gaps = [float(np.min(self.segment_gaps_s))] if len(self.wavelengths_m) else []
        for r in self.rows:
            if r.row.kind == "servicing":
                for seg in (r.row.seg_a, r.row.seg_b):
                    gaps.append(
                        slot_gap_s(
                            r.row.slot_rad, float(self.wavelengths_m[seg]),
                            self.params.safety_distance_m, float(self.speeds_mps[seg]),
                        )
                    )
        return min(gaps, default=math.nan)

    def max_residual_rad(self, kind: str, held_only: bool = False) -> float:
        """Largest |residual| of the rows of ``kind`` [rad]."""
        vals = [
            abs(r.residual_rad) for r in self.rows
            if r.row.kind == kind and (r.held or not held_only)
        ]
        return max(vals, default=0.0)


# ---------------------------------------------------------------------------- MILP
@dataclass
class _Layout:
    n: int
    r: int

    @property
    def kappa(self) -> int:
        return self.n

    @property
    def turns(self) -> int:
        return 2 * self.n

    @property
    def z(self) -> int:
        return 2 * self.n + self.r

    @property
    def t(self) -> int:
        return 2 * self.n + 2 * self.r

    @property
    def dev(self) -> int:
        return self.t + 1

    @property
    def e(self) -> int:
        return self.dev + self.n

    @property
    def size(self) -> int:
        return self.e + self.r


def _rows_matrix(
    rows: list[Row], lay: _Layout, lam0: float
) -> tuple[coo_matrix, np.ndarray, np.ndarray]:
    k = TWO_PI / lam0
    ri: list[int] = []
    ci: list[int] = []
    vi: list[float] = []
    lo: list[float] = []
    hi: list[float] = []

    def add(terms: list[tuple[int, float]], low: float, high: float) -> None:
        r = len(lo)
        for col, v in terms:
            if v != 0.0:
                ri.append(r)
                ci.append(col)
                vi.append(v)
        lo.append(low)
        hi.append(high)

    for q, row in enumerate(rows):
        expr = [
            (row.seg_b, 1.0), (row.seg_a, -1.0),
            (lay.kappa + row.seg_a, k * row.dist_a_m if row.kind == "servicing" else 0.0),
            (lay.kappa + row.seg_b, (1.0 if row.kind == "servicing" else -1.0) * k * row.dist_b_m),
            (lay.turns + q, -TWO_PI),
        ]
        z, e = lay.z + q, lay.e + q
        if row.kind == "continuity":
            # |expr| <= tol + pi z ; |expr| <= e
            add(expr + [(z, math.pi)], -MILP_TOL_RAD, math.inf)
            add(expr + [(z, -math.pi)], -math.inf, MILP_TOL_RAD)
            add(expr + [(e, 1.0)], 0.0, math.inf)
            add(expr + [(e, -1.0)], -math.inf, 0.0)
        else:
            d = row.slot_rad
            # delta - tol - delta z <= expr <= 2 pi - delta + tol + delta z ; e the shortfall
            add(expr + [(z, d)], d - MILP_TOL_RAD, math.inf)
            add(expr + [(z, -d)], -math.inf, TWO_PI - d + MILP_TOL_RAD)
            add(expr + [(e, 1.0)], d, math.inf)
            add(expr + [(e, -1.0)], -math.inf, TWO_PI - d)
        add([(e, 1.0), (lay.t, -1.0)], -math.inf, 0.0)
    for p in range(lay.n):
        add([(lay.dev + p, 1.0), (lay.kappa + p, -1.0)], -1.0, math.inf)
        add([(lay.dev + p, 1.0), (lay.kappa + p, 1.0)], 1.0, math.inf)
    a = coo_matrix((vi, (ri, ci)), shape=(len(lo), lay.size))
    return a, np.array(lo), np.array(hi)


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


def _polish(
    rows: list[Row], x: np.ndarray, lay: _Layout, lams: np.ndarray, held: np.ndarray,
    anchor: float, free: np.ndarray, lam0: float,
) -> tuple[np.ndarray, np.ndarray]:
    """Offsets (and the wavenumbers of the ``free`` segments, those off nominal) corrected by
    minimum-norm least squares to solve the held rows that are equalities at the MILP's
    solution (continuity; slots at their bound) with the MILP's integers held, segment 0
    anchored. Returns (offsets, wavelengths)."""
    n = lay.n
    k = TWO_PI / lam0
    kappa = lam0 / lams
    pos = {int(p): n + j for j, p in enumerate(np.flatnonzero(free))}
    width = n + len(pos)
    eq_rows: list[np.ndarray] = []
    rhs: list[float] = []
    anchor_row = np.zeros(width)
    anchor_row[0] = 1.0
    eq_rows.append(anchor_row)
    rhs.append(anchor)
    phi = x[:n]
    for q, r in enumerate(rows):
        if not held[q]:
            continue
        turns = round(float(x[lay.turns + q]))
        # expr = phi_b - phi_a + ca kappa_a + cb kappa_b - 2 pi n
        if r.kind == "continuity":
            ca, cb, target = 0.0, -k * r.dist_b_m, TWO_PI * turns
        else:
            ca, cb = k * r.dist_a_m, k * r.dist_b_m
            val = (phi[r.seg_b] - phi[r.seg_a] + ca * kappa[r.seg_a] + cb * kappa[r.seg_b]
                   - TWO_PI * turns)
            if abs(val - r.slot_rad) <= 1e-5:
                target = r.slot_rad + TWO_PI * turns
            elif abs(val - (TWO_PI - r.slot_rad)) <= 1e-5:
                target = TWO_PI - r.slot_rad + TWO_PI * turns
            else:
                continue
        row = np.zeros(width)
        row[r.seg_b] += 1.0
        row[r.seg_a] -= 1.0
        b = target
        for seg, c in ((r.seg_a, ca), (r.seg_b, cb)):
            if c == 0.0:
                continue
            if seg in pos:
                row[pos[seg]] += c
            else:
                b -= c * kappa[seg]
        eq_rows.append(row)
        rhs.append(b)
    a = np.array(eq_rows)
    z0 = np.concatenate([phi, kappa[free]])
    z = z0 + np.linalg.lstsq(a, np.array(rhs) - a @ z0, rcond=None)[0]
    kap = kappa.copy()
    kap[free] = z[n:]
    return np.asarray(z[:n], dtype=np.float64), np.asarray(lam0 / kap, dtype=np.float64)


def _solve(
    rows: list[Row], n_seg: int, lam0: float, kap_lo: np.ndarray, kap_hi: np.ndarray,
    anchor: float, node_limit: int, time_limit_s: float,
) -> tuple[np.ndarray, str, tuple[int, ...]]:
    from scipy.optimize import Bounds, LinearConstraint, milp

    lay = _Layout(n_seg, len(rows))
    k = TWO_PI / lam0
    nb = np.array(
        [
            math.ceil((3.0 * TWO_PI + k * (abs(r.dist_a_m) + abs(r.dist_b_m)) * float(kap_hi.max()))
                      / TWO_PI) + 1
            for r in rows
        ],
        dtype=np.float64,
    )
    lb = np.concatenate(
        [np.zeros(n_seg), kap_lo, -nb, np.zeros(len(rows)), [0.0], np.zeros(n_seg),
         np.zeros(len(rows))]
    )
    ub = np.concatenate(
        [np.full(n_seg, TWO_PI), kap_hi, nb, np.ones(len(rows)), [TWO_PI], np.full(n_seg, 10.0),
         np.full(len(rows), TWO_PI)]
    )
    lb[0] = ub[0] = anchor
    integ = np.zeros(lay.size)
    integ[lay.turns : lay.turns + 2 * len(rows)] = 1  # turns and the binaries z
    a, lo, hi = _rows_matrix(rows, lay, lam0)
    cons = LinearConstraint(a.tocsr(), lo, hi)
    opts = {"node_limit": node_limit, "time_limit": time_limit_s, "mip_rel_gap": 1e-9,
            "presolve": True}
    c1 = np.zeros(lay.size)
    c1[lay.z : lay.z + len(rows)] = 1.0
    c1[lay.dev : lay.dev + n_seg] = 1e-3 / max(n_seg, 1)
    s1 = milp(c1, integrality=integ, bounds=Bounds(lb, ub), constraints=cons, options=opts)
    if s1.x is None:
        raise DesignOptError(f"network design MILP (rows held) failed: {s1.message}")
    z = np.rint(s1.x[lay.z : lay.z + len(rows)])
    lb2, ub2 = lb.copy(), ub.copy()
    lb2[lay.z : lay.z + len(rows)] = z
    ub2[lay.z : lay.z + len(rows)] = z
    c2 = np.zeros(lay.size)
    c2[lay.t] = 1.0
    c2[lay.e : lay.e + len(rows)] = 1e-3
    c2[lay.dev : lay.dev + n_seg] = 1e-4
    s2 = milp(c2, integrality=integ, bounds=Bounds(lb2, ub2), constraints=cons, options=opts)
    x = s2.x if s2.x is not None else s1.x
    status = f"stage 1: {s1.message}; stage 2: {s2.message}"
    # scipy's milp status 1 is HiGHS's time or iteration limit; its node limit comes back as
    # status 4 with HiGHS status 16 ("Solution limit reached"): either is the best found,
    # not proven optimal
    limited = tuple(
        k for k, s in ((1, s1), (2, s2)) if s.status == 1 or "limit reached" in s.message
    )
    return np.asarray(x, dtype=np.float64), status, limited


def design_road_graph(graph: RoadGraph, params: RoadDesignParams) -> RoadDesign:
    """Design offsets and per-segment wavelengths of ``graph`` (see the module docstring).
    Raises :class:`DesignOptError` when the wavelength band is empty."""
    p = params
    lam0, v0 = p.wavelength_m, p.speed_mps
    omega = TWO_PI * v0 / lam0
    gap = p.target_gap_s if p.target_gap_s is not None else (lam0 / 2.0 - p.safety_distance_m) / v0
    if gap <= 0.0:
        raise DesignOptError(
            f"safety gap (lambda/2 - S)/v_d = ({lam0:g}/2 - {p.safety_distance_m:g})/{v0:g} "
            f"= {gap:.3f} s must be > 0"
        )
    band = wavelength_band(
        nominal_m=lam0, omega_rad_s=omega, safety_distance_m=p.safety_distance_m,
        speed_limit_mps=p.speed_limit_mps, gap_s=gap * (1.0 - 1e-12), band_ratio=p.band_ratio,
    )
    kap_lo, kap_hi = _kappa_bounds(graph, band, v0)
    rows, k_of = design_rows(graph)
    n_seg = len(graph.segments)
    anchor = float(wrap_2pi(p.anchor_rad))
    lay = _Layout(n_seg, len(rows))
    if rows:
        x, status, limited = _solve(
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
        phi_p, lams_p = _polish(rows, x, lay, lams, held, anchor, free, lam0)
        kap_p = lam0 / lams_p
        if not np.all((kap_p >= kap_lo - 1e-12) & (kap_p <= kap_hi + 1e-12)):
            # the corrected wavenumbers left the band: offsets only
            phi_p, lams_p = _polish(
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
    results = [
        RowResult(
            r, float(res[q]),
            float(res[q]) * float(lams[r.seg_b]) / TWO_PI, float(sep[q]), bool(held[q]),
        )
        for q, r in enumerate(rows)
    ]
    fallbacks = movement_fallbacks(graph, results)
    slots: dict[str, dict[str, float | int]] = {}
    for j, k in k_of.items():
        if k < 2:
            continue
        delta = TWO_PI / k
        slots[j] = {
            "k": k,
            "slot_rad": delta,
            "gap_s": slot_gap_s(delta, lam0, p.safety_distance_m, v0),
            # capacity at the shortest wavelength keeping the nominal gap with these slots
            "capacity_veh_h_at_nominal_gap": slot_capacity_veh_h(
                delta, p.safety_distance_m, v0, (lam0 / 2.0 - p.safety_distance_m) / v0
            ),
        }
    demand = segment_demand(graph, p.rate_veh_h, p.turn_share)
    return RoadDesign(
        graph, p, band, offsets, np.asarray(lams, dtype=np.float64), omega, results, fallbacks,
        slots, demand, status, int(np.sum(~held)), time_limited_stages=limited,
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
