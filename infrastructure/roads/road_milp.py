"""The MILP of a road-network design (:mod:`infrastructure.roads.design`): its variable
layout, its rows, the two stages of the solve (HiGHS, :func:`scipy.optimize.milp`) and the
least-squares polish of the held rows. Pure numpy/scipy."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.sparse import coo_matrix

from agent.coordination.phase import TWO_PI
from agent.design.milp import DesignOptError
from infrastructure.roads.rows import Row

#: Stage 1 holds a satisfied row to this [rad] (HiGHS' feasibility tolerance is 1e-7).
MILP_TOL_RAD = 1e-7


@dataclass
class Layout:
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


def rows_matrix(
    rows: list[Row], lay: Layout, lam0: float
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


def polish(
    rows: list[Row], x: np.ndarray, lay: Layout, lams: np.ndarray, held: np.ndarray,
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


def solve_rows(
    rows: list[Row], n_seg: int, lam0: float, kap_lo: np.ndarray, kap_hi: np.ndarray,
    anchor: float, node_limit: int, time_limit_s: float,
) -> tuple[np.ndarray, str, tuple[int, ...]]:
    from scipy.optimize import Bounds, LinearConstraint, milp

    lay = Layout(n_seg, len(rows))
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
    a, lo, hi = rows_matrix(rows, lay, lam0)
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


__all__ = ["MILP_TOL_RAD", "Layout", "polish", "rows_matrix", "solve_rows"]
