"""Offsets and per-segment wavelengths for a general road network (:mod:`infrastructure.roads.graph`),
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
from infrastructure.roads.graph import RoadConflict, RoadGraph, RoadMovement

#: Stage 1 holds a satisfied row to this [rad] (HiGHS' feasibility tolerance is 1e-7).
MILP_TOL_RAD = 1e-7
#: A wavenumber ratio this close to 1 is set to exactly 1 (lambda_p = lambda_0) after the MILP.
KAPPA_SNAP = 1e-6
#: Not served by phase: yields at its stop line to every conflicting movement
#: (:class:`infrastructure.roads.yield_rule.FallbackYield`; SUMO's own right of way for SUMO's drivers).
FALLBACK_UNPHASED = "yield"
#: Phased movement whose continuity does not hold: re-phased on its exit.
FALLBACK_REPHASE = "rephase"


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
    time_limit_s: float = 30.0
    anchor_rad: float = 0.0


@dataclass(frozen=True)
class Row:
    """One design constraint: continuity of ``movement`` or the slot of a conflict pair."""

    kind: str  # "continuity" | "servicing"
    junction: str
    seg_a: int
    seg_b: int
    dist_a_m: float  # along seg_a's wavelength (kappa_a)
    dist_b_m: float  # along seg_b's wavelength (kappa_b)
    slot_rad: float  # servicing: the required separation delta; continuity: 0
    movement: int  # continuity: the movement; servicing: movement a
    movement_b: int = -1  # servicing: movement b
    conflict: RoadConflict | None = None


@dataclass(frozen=True)
class RowResult:
    """A row's residual: continuity wrapped to (-pi, pi]; servicing the shortfall of the
    separation below the slot (>= 0). ``held``: the MILP kept it."""

    row: Row
    residual_rad: float
    residual_m: float
    separation_rad: float  # servicing: circular separation in [0, pi]; continuity: nan
    held: bool


@dataclass(frozen=True)
class Fallback:
    """How a movement that is not served by phase crosses."""

    junction: str
    movement: str  # "from->to"
    direction: str
    fallback: str  # FALLBACK_UNPHASED | FALLBACK_REPHASE
    reason: str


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
    #: MILP stages (1: rows held, 2: worst residual) stopped by ``params.time_limit_s``: their
    #: result is the best found, not proven optimal.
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


# ---------------------------------------------------------------------------- rows
def _max_clique(nodes: list[int], edges: set[frozenset[int]]) -> int:
    """Size of the largest set of mutually conflicting movements (Bron-Kerbosch)."""
    adj = {v: {u for u in nodes if frozenset((u, v)) in edges} for v in nodes}
    best = 1 if nodes else 0

    def grow(r: int, p: set[int], x: set[int]) -> None:
        nonlocal best
        if not p and not x:
            best = max(best, r)
            return
        for v in list(p):
            grow(r + 1, p & adj[v], x & adj[v])
            p.discard(v)
            x.add(v)

    grow(0, set(nodes), set())
    return best


def design_rows(graph: RoadGraph) -> tuple[list[Row], dict[str, int]]:
    """Continuity of every phased movement and a slot row for every conflicting pair of phased
    movements; with ``k`` per junction (the largest mutually conflicting set)."""
    segs = graph.segments
    rows: list[Row] = []
    for m in graph.movements:
        if m.phased:
            to = segs[m.to_segment]
            rows.append(
                Row("continuity", m.junction, m.from_segment, m.to_segment, 0.0,
                    to.length_m + m.length_m, 0.0, m.index)
            )
    phased_conf = [
        c for c in graph.conflicts
        if graph.movements[c.move_a].phased and graph.movements[c.move_b].phased
    ]
    k_of: dict[str, int] = {}
    for j in graph.junctions:
        cs = [c for c in phased_conf if c.junction == j]
        nodes = sorted({c.move_a for c in cs} | {c.move_b for c in cs})
        k_of[j] = _max_clique(nodes, {frozenset((c.move_a, c.move_b)) for c in cs}) if cs else 0
    for c in phased_conf:
        ma, mb = graph.movements[c.move_a], graph.movements[c.move_b]
        delta = TWO_PI / k_of[c.junction]
        # psi_b - psi_a = phi_b - phi_a + 2 pi (kappa_b d_b - kappa_a d_a) / lambda_0
        rows.append(
            Row("servicing", c.junction, ma.from_segment, mb.from_segment, -c.dist_a_m,
                c.dist_b_m, delta, ma.index, mb.index, c)
        )
    return rows, k_of


# ---------------------------------------------------------------------------- demand
def segment_demand(graph: RoadGraph, rate_veh_h: float, turn_share: float) -> np.ndarray:
    """Expected flow of every segment [veh/h]: ``rate_veh_h`` into every entry; at a box the
    phased movement takes ``1 - turn_share`` and the other movements share the rest (all
    equally when none is phased). Propagated until what still circulates is below 1e-9 of the
    total (networks with cycles), at most 1000 passes."""
    n = len(graph.segments)
    outs: list[list[RoadMovement]] = [[] for _ in range(n)]
    for m in graph.movements:
        outs[m.from_segment].append(m)
    inflow = np.array([rate_veh_h if s.kind == "entry" else 0.0 for s in graph.segments])
    total = np.zeros(n)
    for _ in range(1000):
        total += inflow
        nxt = np.zeros(n)
        for s in np.flatnonzero(inflow):
            ms = outs[s]
            if not ms:
                continue
            ph = [m for m in ms if m.phased]
            rest = [m for m in ms if not m.phased]
            if ph and rest:
                nxt[ph[0].to_segment] += inflow[s] * (1.0 - turn_share)
                for m in rest:
                    nxt[m.to_segment] += inflow[s] * turn_share / len(rest)
            else:
                for m in ms:
                    nxt[m.to_segment] += inflow[s] / len(ms)
        inflow = nxt
        if inflow.sum() <= 1e-9 * max(total.sum(), 1.0):
            break
    return total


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
    anchor: float, time_limit_s: float,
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
    opts = {"time_limit": time_limit_s, "mip_rel_gap": 1e-9, "presolve": True}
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
    # scipy's milp status 1: the iteration or time limit stopped HiGHS (best found, not proven)
    limited = tuple(k for k, s in ((1, s1), (2, s2)) if s.status == 1)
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
        x, status, limited = _solve(rows, n_seg, lam0, kap_lo, kap_hi, anchor, p.time_limit_s)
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
    fallbacks = _fallbacks(graph, results)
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


def movement_name(graph: RoadGraph, m: RoadMovement) -> str:
    """``from->to`` edge ids."""
    return f"{graph.segments[m.from_segment].id}->{graph.segments[m.to_segment].id}"


def _fallbacks(graph: RoadGraph, results: list[RowResult]) -> list[Fallback]:
    out: list[Fallback] = []
    mv = graph.movements
    phased_foes: dict[int, list[str]] = {m.index: [] for m in mv}
    for c in graph.conflicts:
        a, b = mv[c.move_a], mv[c.move_b]
        if a.phased and not b.phased:
            phased_foes[b.index].append(movement_name(graph, a))
        if b.phased and not a.phased:
            phased_foes[a.index].append(movement_name(graph, b))
    for m in mv:
        if m.phased:
            continue
        approach = graph.segments[m.from_segment].id
        foes = sorted(phased_foes[m.index])
        why = (
            "U-turn" if m.direction in ("t", "T") else
            "its exit is served in phase by another movement"
            if any(o.phased and o.to_segment == m.to_segment for o in mv) else
            "its approach continues in phase by another movement"
        )
        out.append(
            Fallback(
                m.junction, movement_name(graph, m), m.direction, FALLBACK_UNPHASED,
                f"no phase ({why}): yields at its stop line on {approach} to every conflicting "
                "movement (infrastructure.roads.yield_rule)"
                + (f" to the phased flows {foes}" if foes else "")
                + "; takes its exit's phase by the spacing reset",
            )
        )
    for r in results:
        if r.held:
            continue
        row = r.row
        if row.kind == "continuity":
            m = mv[row.movement]
            out.append(
                Fallback(
                    m.junction, movement_name(graph, m), m.direction, FALLBACK_REPHASE,
                    f"continuity residual {r.residual_rad:+.6f} rad ({r.residual_m:+.4f} m): "
                    f"re-phased on {graph.segments[m.to_segment].id} by the spacing reset",
                )
            )
        else:
            assert row.conflict is not None
            ya = row.conflict.yielder
            y = mv[ya] if ya >= 0 else mv[row.movement_b]
            other = mv[row.movement] if y.index == row.movement_b else mv[row.movement_b]
            out.append(
                Fallback(
                    y.junction, movement_name(graph, y), y.direction, FALLBACK_UNPHASED,
                    f"slot separation {r.separation_rad:.6f} rad < {row.slot_rad:.6f} rad "
                    f"(shortfall {r.residual_m:.4f} m) with {movement_name(graph, other)}: "
                    f"yields at its stop line on {graph.segments[y.from_segment].id} to every "
                    "conflicting movement (infrastructure.roads.yield_rule)",
                )
            )
    return out


def road_design_report(d: RoadDesign) -> dict[str, object]:
    """JSON-ready report (``kv2x design --net --json``): the keys of ``kv2x design --json``
    plus the rows, the slots per box and the fallbacks."""
    g = d.graph
    segs = []
    for s, off, lam, v, gap, q in zip(
        g.segments, d.offsets_rad, d.wavelengths_m, d.speeds_mps, d.segment_gaps_s,
        d.demand_veh_h, strict=True,
    ):
        segs.append(
            {
                "id": s.id, "lane": s.lane_id, "kind": s.kind, "length_m": s.length_m,
                "speed_limit_mps": s.speed_limit_mps, "from": s.from_node, "to": s.to_node,
                "offset_rad": float(off), "wavelength_m": float(lam), "speed_mps": float(v),
                "capacity_veh_h": 3600.0 * float(v) / float(lam), "gap_s": float(gap),
                "demand_veh_h": float(q),
            }
        )
    inters = []
    for j in g.junctions:
        inters.append(
            {
                "id": j,
                "approaches": sorted(
                    {g.segments[m.from_segment].id for m in g.movements if m.junction == j}
                ),
                "movements": [
                    {
                        "from": g.segments[m.from_segment].id, "to": g.segments[m.to_segment].id,
                        "direction": m.direction, "turn_deg": m.turn_deg,
                        "length_m": round(m.length_m, 6), "phased": m.phased,
                        "link_index": m.link_index,
                    }
                    for m in g.movements if m.junction == j
                ],
                "conflicts": sum(1 for c in g.conflicts if c.junction == j),
                "slots": d.slots.get(j),
            }
        )
    rows = []
    for r in d.rows:
        row = r.row
        m = g.movements[row.movement]
        rows.append(
            {
                "kind": row.kind, "intersection": row.junction,
                "seg_a": g.segments[row.seg_a].id, "seg_b": g.segments[row.seg_b].id,
                "movement": movement_name(g, m),
                "movement_b": movement_name(g, g.movements[row.movement_b])
                if row.movement_b >= 0 else None,
                "slot_rad": row.slot_rad if row.kind == "servicing" else None,
                "separation_rad": None if math.isnan(r.separation_rad) else r.separation_rad,
                "residual_rad": r.residual_rad, "residual_m": r.residual_m, "held": r.held,
            }
        )
    b = d.band
    max_q = float(np.max(d.demand_veh_h)) if len(d.demand_veh_h) else 0.0
    return {
        "source": g.source,
        "lane_policy": g.lane_policy,
        "intersections": inters,
        "segments": segs,
        "wavelength_m": d.params.wavelength_m,
        "segment_wavelengths_m": [float(x) for x in d.wavelengths_m],
        "wavelength_band_m": [b.min_m, b.max_m],
        "speed_mps": d.params.speed_mps,
        "omega_rad_s": d.omega_rad_s,
        "max_servicing_residual_rad": d.max_residual_rad("servicing"),
        "max_continuity_residual_rad": d.max_residual_rad("continuity"),
        "max_held_residual_rad": max(
            d.max_residual_rad("servicing", True), d.max_residual_rad("continuity", True)
        ),
        "tolerance_rad": d.params.tolerance_rad,
        # rows the MILP held (to HiGHS' 1e-7) whose polished residual is still above tolerance
        "held_rows_above_tolerance": sum(
            1 for r in d.rows if r.held and abs(r.residual_rad) > d.params.tolerance_rad
        ),
        "capacity_veh_h": d.capacity_veh_h,
        "safety_gap_s": d.safety_gap_s,
        "max_segment_demand_veh_h": max_q,
        "demand_exceeds_capacity": [
            s["id"] for s in segs if float(s["demand_veh_h"]) > d.capacity_veh_h
        ],
        "residuals": rows,
        "violated_constraints": d.violated_rows,
        "fallback_movements": [f.__dict__ for f in d.fallbacks],
        "links_not_modelled": list(g.links_not_modelled),
        "design_method": "milp",
        "milp_status": d.status,
        "milp_time_limit_s": d.params.time_limit_s,
        "milp_time_limit_hit_stages": list(d.time_limited_stages),
    }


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
    "road_design_report",
    "segment_demand",
]
