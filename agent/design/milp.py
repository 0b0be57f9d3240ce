"""Offset and wavelength design as a mixed-integer program (paper Sections II.B and III).

The paper lets every segment ``p`` have its own wavelength ``lambda_p`` and offset ``phi_p``
(eq. grDef). With one natural frequency ``omega_n`` for the whole network (eq. OmegaConstraint)
a segment's desired speed is ``v_p = omega_n lambda_p / 2 pi``. Both design constraints are
linear in the offsets and in the wavenumbers ``1 / lambda_p`` once a whole number of turns
``n_c`` is chosen for each constraint ``c`` (the "mod 2 pi"):

* continuity (eq. continuity, our signed convention, straight movement ``a -> b`` with box path
  ``B``): ``phi_b - phi_a - 2 pi (L_b + B) / lambda_b = 2 pi n_c``;
* servicing (eq. servicing, approaches ``h`` and ``v`` of a box, collision point at ``A1C`` and
  ``B3C``): ``phi_v - phi_h - 2 pi (A1C / lambda_h - B3C / lambda_v) + sep = 2 pi n_c`` with the
  slot separation ``sep = pi`` of two conflicting flows (``2 pi j / k`` for ``k`` flows).

Written with ``kappa_p = lambda_0 / lambda_p`` (``lambda_0``: the nominal wavelength) the
residual ``r_c`` of every constraint is affine in ``(phi, kappa, n)``. :func:`optimise_offsets`
solves two MILPs with :func:`scipy.optimize.milp` (HiGHS): first the smallest worst residual
``t = max_c |r_c|``, then, with ``t`` held, the smallest ``sum_c |r_c| + w sum_p |kappa_p -
1|`` (constraints off the binding cycles are met exactly, and a segment keeps ``lambda_0``
unless the network needs otherwise: a change of ``lambda_p`` is a change of desired speed,
paper Section II.B). A feasible solution is then polished: wavenumbers within ``1e-9`` of
nominal snap to it, the rest are corrected to the exact solution of the constraint equations
with the integers held, and the offsets are laid out along a spanning tree (exact on the tree
edges). The band of admissible wavelengths comes from Section III (:func:`wavelength_band`).
Pure numpy/scipy, no I/O.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from agent.arrays import FloatArray
from agent.coordination.phase import TWO_PI, wrap_2pi, wrap_pi
from agent.design.network import MovementKind, Network

if TYPE_CHECKING:
    from scipy.sparse import coo_matrix

    from agent.design.constraints import Constraint

#: Wavenumbers this close (relative) to nominal are set to nominal exactly after the MILP.
SNAP_REL = 1e-9
#: Stage 2 weight of the wavelength change against the sum of |residuals| [rad]: with the
#: worst residual held, residuals off the binding cycles go to zero first.
DEVIATION_WEIGHT = 1e-2
#: A MILP worst residual below this [rad] counts as exactly solvable and is polished.
POLISH_BELOW_RAD = 1e-5


class DesignOptError(ValueError):
    """No design exists: the message names the constraint that fails, its value and limit."""


@dataclass(frozen=True)
class PhaseConstraint:
    """``phi_b - phi_a == 2 pi (dist_a_m / lambda_a + dist_b_m / lambda_b) + separation_rad``
    (mod 2 pi) between segments ``seg_a`` and ``seg_b``."""

    kind: str  # "continuity" | "servicing"
    intersection: str
    seg_a: int
    seg_b: int
    dist_a_m: float
    dist_b_m: float
    separation_rad: float

    def value_rad(self, wavelengths_m: FloatArray) -> float:
        """Right-hand side [rad] for per-segment wavelengths [m]."""
        return (
            TWO_PI
            * (
                self.dist_a_m / float(wavelengths_m[self.seg_a])
                + self.dist_b_m / float(wavelengths_m[self.seg_b])
            )
            + self.separation_rad
        )


def phase_constraints(net: Network) -> list[PhaseConstraint]:
    """Continuity for every straight movement and servicing for every box (two one-way roads:
    ``k = 2`` conflicting straight flows, slots ``pi`` apart), in the order of
    :func:`agent.design.network_design.constraints`."""
    out: list[PhaseConstraint] = []
    for inter in net.intersections:
        for m, down in net.straight_movements(inter):
            out.append(
                PhaseConstraint(
                    "continuity", inter.id, m.from_segment, m.to_segment,
                    0.0, down.length_m + m.length_m, 0.0,
                )
            )
        a1c = b3c = inter.box_m / 2.0
        out.append(
            PhaseConstraint(
                "servicing", inter.id, inter.approach_h, inter.approach_v, a1c, -b3c, -math.pi
            )
        )
    return out


def constraint_residuals(
    cons: list[PhaseConstraint], offsets_rad: FloatArray, wavelengths_m: FloatArray
) -> FloatArray:
    """Residual of every constraint [rad], wrapped to ``(-pi, pi]``."""
    phi = np.asarray(offsets_rad, dtype=np.float64)
    return wrap_pi(
        np.array(
            [phi[c.seg_b] - phi[c.seg_a] - c.value_rad(wavelengths_m) for c in cons],
            dtype=np.float64,
        )
    )


@dataclass(frozen=True)
class Residual:
    """Residual of one constraint for a given set of offsets."""

    kind: str
    intersection: str
    seg_a: str
    seg_b: str
    residual_rad: float
    residual_m: float

    @classmethod
    def of(
        cls, net: Network, c: Constraint | PhaseConstraint, res_rad: float, wavelength_m: float
    ) -> Residual:
        """The residual ``res_rad`` of constraint ``c``, also in m on ``wavelength_m``."""
        return cls(
            c.kind,
            c.intersection,
            net.segments[c.seg_a].id,
            net.segments[c.seg_b].id,
            res_rad,
            res_rad * wavelength_m / TWO_PI,
        )


@dataclass(frozen=True)
class WavelengthBand:
    """Admissible wavelengths ``[min_m, max_m]`` around ``nominal_m`` and what bounds them."""

    nominal_m: float
    min_m: float
    max_m: float
    min_reason: str
    max_reason: str


def wavelength_band(
    *,
    nominal_m: float,
    omega_rad_s: float,
    safety_distance_m: float,
    speed_limit_mps: float,
    gap_s: float,
    band_ratio: float,
) -> WavelengthBand:
    """Section III band at a fixed ``omega_n``: ``v_p = omega lambda_p / 2 pi`` must stay
    <= the speed limit, the gap ``(lambda_p/2 - S) / v_p = pi/omega - 2 pi S/(omega lambda_p)``
    (increasing in ``lambda_p``) must be >= ``gap_s``, and ``|lambda_p / lambda_0 - 1| <=
    band_ratio``. (The capacity ``3600 v_p / lambda_p = 3600 omega / 2 pi`` is the same on
    every segment, so it bounds ``omega``, not ``lambda_p``.) Raises :class:`DesignOptError`
    naming the bound when the band is empty."""
    lo, lo_why = nominal_m * (1.0 - band_ratio), f"design.wavelength_band_ratio = {band_ratio}"
    hi, hi_why = nominal_m * (1.0 + band_ratio), lo_why
    lam_speed = TWO_PI * speed_limit_mps / omega_rad_s
    if lam_speed < hi:
        hi = lam_speed
        hi_why = f"v_p = omega lambda_p / 2 pi <= speed_limit_mps = {speed_limit_mps}"
    denom = 0.5 - gap_s * omega_rad_s / TWO_PI
    lam_gap = safety_distance_m / denom if denom > 0 else math.inf
    if lam_gap > lo:
        lo, lo_why = lam_gap, (f"gap (lambda_p/2 - S)/v_p >= {gap_s:g} s with S = "
                           f"{safety_distance_m:g} m of the box occupied")
    if lo > hi * (1.0 + 1e-12):
        raise DesignOptError(
            f"no admissible wavelength: {lo_why} needs lambda_p >= {lo:.6g} m but {hi_why} "
            f"needs lambda_p <= {hi:.6g} m (omega_n = {omega_rad_s:.6g} rad/s)"
        )
    hi = max(hi, lo)
    return WavelengthBand(nominal_m, lo, hi, lo_why, hi_why)


@dataclass(frozen=True)
class OffsetDesign:
    """Result of :func:`optimise_offsets`."""

    offsets_rad: FloatArray  # per segment, [0, 2 pi)
    wavelengths_m: FloatArray  # per segment
    residuals_rad: FloatArray  # per constraint, (-pi, pi]
    turns: tuple[int, ...]  # integer n_c per constraint (whole turns of the mod 2 pi)
    worst_residual_rad: float
    status: str  # the MILP's message


def _milp_matrices(
    cons: list[PhaseConstraint], n_seg: int, lam0: float
) -> tuple[coo_matrix, FloatArray, FloatArray]:
    """Rows ``|expr_c - sep_c| <= t`` and ``|expr_c - sep_c| <= e_c`` with
    ``expr_c = phi_b - phi_a - (2 pi / lam0)(d_a kappa_a + d_b kappa_b) - 2 pi n_c`` and the
    deviation rows ``d_p >= |kappa_p - 1|``. Variables: phi (N), kappa (N), n (M), t, d (N),
    e (M)."""
    from scipy.sparse import coo_matrix

    m = len(cons)
    it = 2 * n_seg + m
    rows: list[int] = []
    cols: list[int] = []
    vals: list[float] = []
    lo: list[float] = []
    hi: list[float] = []
    k = TWO_PI / lam0
    e0 = it + 1 + n_seg
    for ci, c in enumerate(cons):
        for bound_col, sign in ((it, -1.0), (it, 1.0), (e0 + ci, -1.0), (e0 + ci, 1.0)):
            r = len(lo)
            terms = [
                (c.seg_b, 1.0),
                (c.seg_a, -1.0),
                (n_seg + c.seg_a, -k * c.dist_a_m),
                (n_seg + c.seg_b, -k * c.dist_b_m),
                (2 * n_seg + ci, -TWO_PI),
                (bound_col, sign),
            ]
            for col, v in terms:
                if v != 0.0:
                    rows.append(r)
                    cols.append(col)
                    vals.append(v)
            if sign < 0:
                lo.append(-math.inf)
                hi.append(c.separation_rad)
            else:
                lo.append(c.separation_rad)
                hi.append(math.inf)
    for p in range(n_seg):
        for sign in (-1.0, 1.0):
            r = len(lo)
            rows += [r, r]
            cols += [it + 1 + p, n_seg + p]
            vals += [1.0, sign]
            lo.append(sign)
            hi.append(math.inf)
    a = coo_matrix((vals, (rows, cols)), shape=(len(lo), e0 + m))
    return a, np.array(lo), np.array(hi)


def _turn_bounds(cons: list[PhaseConstraint], lam0: float, kappa_max: float) -> FloatArray:
    reach = np.array(
        [
            TWO_PI + TWO_PI * (abs(c.dist_a_m) + abs(c.dist_b_m)) * kappa_max / lam0
            + abs(c.separation_rad)
            for c in cons
        ]
    )
    return np.ceil(reach / TWO_PI) + 1.0


def tree_offsets(n_seg: int, edges: list[tuple[int, int, float]], anchor_rad: float) -> FloatArray:
    """Offsets exact on a BFS spanning tree of the constraint graph: each edge ``(a, b, d)``
    asks ``phi_b - phi_a = d`` (mod 2 pi); every component is anchored at ``anchor_rad``."""
    adj: list[list[tuple[int, float]]] = [[] for _ in range(n_seg)]
    for a, b, val in edges:
        adj[a].append((b, val))
        adj[b].append((a, -val))
    phi = np.full(n_seg, np.nan)
    for root in range(n_seg):
        if not np.isnan(phi[root]):
            continue
        phi[root] = anchor_rad
        queue = deque([root])
        while queue:
            a = queue.popleft()
            for b, val in adj[a]:
                if np.isnan(phi[b]):
                    phi[b] = phi[a] + val
                    queue.append(b)
    return wrap_2pi(phi)


def _tree_offsets(
    n_seg: int, cons: list[PhaseConstraint], lams: FloatArray, anchor_rad: float
) -> FloatArray:
    """Offsets exact on a BFS spanning tree from segment 0 (every component anchored)."""
    return tree_offsets(n_seg, [(c.seg_a, c.seg_b, c.value_rad(lams)) for c in cons], anchor_rad)


def _polish_kappa(
    cons: list[PhaseConstraint], x: FloatArray, n_seg: int, lam0: float
) -> FloatArray:
    """Wavenumbers ``kappa`` corrected (minimum norm) to solve the equations with the MILP's
    integers held; those within :data:`SNAP_REL` of nominal are held at exactly 1."""
    kappa = x[n_seg : 2 * n_seg].copy()
    near = np.abs(kappa - 1.0) <= SNAP_REL
    kappa[near] = 1.0
    free = np.flatnonzero(~near)
    if free.size == 0:
        return kappa
    turns = np.rint(x[2 * n_seg : 2 * n_seg + len(cons)])
    k = TWO_PI / lam0
    a = np.zeros((len(cons), n_seg + free.size))
    b = np.zeros(len(cons))
    pos = {int(p): n_seg + j for j, p in enumerate(free)}
    for ci, c in enumerate(cons):
        a[ci, c.seg_b] += 1.0
        a[ci, c.seg_a] -= 1.0
        b[ci] = c.separation_rad + TWO_PI * turns[ci]
        for seg, dist in ((c.seg_a, c.dist_a_m), (c.seg_b, c.dist_b_m)):
            if seg in pos:
                a[ci, pos[seg]] -= k * dist
            else:
                b[ci] += k * dist * kappa[seg]
    z0 = np.concatenate([x[:n_seg], kappa[free]])
    dz = np.linalg.lstsq(a, b - a @ z0, rcond=None)[0]
    z = z0 + dz
    kappa[free] = z[n_seg:]
    return kappa


def optimise_offsets(
    net: Network,
    band: WavelengthBand,
    *,
    anchor_rad: float = 0.0,
    time_limit_s: float = 20.0,
) -> OffsetDesign:
    """Offsets and per-segment wavelengths minimising the worst residual, then (worst held) the
    sum of residuals and the wavelength change (see the module docstring). Raises
    :class:`DesignOptError` if HiGHS finds no solution at all (it always should: ``t <= pi`` is
    feasible)."""
    cons = phase_constraints(net)
    n_seg, m = len(net.segments), len(cons)
    lam0 = band.nominal_m
    kap_lo, kap_hi = lam0 / band.max_m, lam0 / band.min_m
    nb = _turn_bounds(cons, lam0, kap_hi)
    nvar = 3 * n_seg + 2 * m + 1
    it = 2 * n_seg + m
    lb = np.concatenate(
        [np.zeros(n_seg), np.full(n_seg, kap_lo), -nb, [0.0], np.zeros(n_seg), np.zeros(m)]
    )
    ub = np.concatenate(
        [
            np.full(n_seg, TWO_PI), np.full(n_seg, kap_hi), nb, [math.pi], np.full(n_seg, 10.0),
            np.full(m, math.pi),
        ]
    )
    anchor = float(wrap_2pi(anchor_rad))
    if n_seg:
        lb[0] = ub[0] = anchor
    integrality = np.zeros(nvar)
    integrality[2 * n_seg : 2 * n_seg + m] = 1
    # scipy.optimize costs half a second of import: only a design that optimises loads it
    from scipy.optimize import Bounds, LinearConstraint, milp

    a, lo, hi = _milp_matrices(cons, n_seg, lam0)
    rows = LinearConstraint(a.tocsr(), lo, hi)
    opts = {"time_limit": time_limit_s, "mip_rel_gap": 1e-9, "presolve": True}
    c1 = np.zeros(nvar)
    c1[it] = 1.0
    s1 = milp(c1, integrality=integrality, bounds=Bounds(lb, ub), constraints=rows, options=opts)
    if s1.x is None:
        raise DesignOptError(f"offset design MILP (worst residual) failed: {s1.message}")
    t_star = float(s1.x[it])
    ub2 = ub.copy()
    ub2[it] = max(t_star * (1.0 + 1e-9), t_star + 1e-7)
    c2 = np.zeros(nvar)
    c2[it + 1 : it + 1 + n_seg] = DEVIATION_WEIGHT
    c2[it + 1 + n_seg :] = 1.0
    s2 = milp(c2, integrality=integrality, bounds=Bounds(lb, ub2), constraints=rows, options=opts)
    x = s2.x if s2.x is not None else s1.x
    status = str(s2.message if s2.x is not None else s1.message)
    if t_star <= POLISH_BELOW_RAD:
        kappa = _polish_kappa(cons, x, n_seg, lam0)
        nominal = kappa == 1.0  # snapped: exactly lambda_0 (even if rounding put the band edge
        kappa = np.where(nominal, 1.0, np.clip(kappa, kap_lo, kap_hi))  # an ulp inside it)
        lams = np.where(nominal, lam0, lam0 / kappa)
        offsets = _tree_offsets(n_seg, cons, lams, anchor)
        offsets[TWO_PI - offsets < 1e-12] = 0.0  # 2 pi - ulp: the same offset as 0
    else:
        kappa = x[n_seg : 2 * n_seg]
        lams = lam0 / kappa
        offsets = wrap_2pi(x[:n_seg])
    res = constraint_residuals(cons, offsets, lams)
    turns = tuple(int(v) for v in np.rint(x[2 * n_seg : 2 * n_seg + m]))
    worst = float(np.max(np.abs(res))) if m else 0.0
    return OffsetDesign(offsets, lams, res, turns, worst, status)


def milp_residuals(net: Network, od: OffsetDesign) -> list[Residual]:
    """The residuals of an :class:`OffsetDesign`, in rad and in m (on ``seg_b``'s wavelength:
    the downstream segment of a continuity, the vertical approach of a servicing)."""
    out = []
    for c, r in zip(phase_constraints(net), od.residuals_rad, strict=True):
        out.append(Residual.of(net, c, float(r), float(od.wavelengths_m[c.seg_b])))
    return out


#: How a movement without its own phase constraint is served (paper Section II.B).
RIGHT_TURN_FALLBACK = (
    "no continuity (its exit is pi out of phase with its approach): it crosses in its "
    "approach's servicing slot, takes the phase of its position on the exit (eq. grDef) and is "
    "spaced there by the spacing reset (eq. resetting) and the tracker's headway"
)


def unphased_movements(net: Network) -> list[dict[str, str]]:
    """Movements no servicing/continuity constraint covers (the right turns), with their
    fallback."""
    out = []
    for m in net.movements:
        if m.kind == MovementKind.STRAIGHT:
            continue
        out.append(
            {
                "intersection": net.intersections[m.intersection].id,
                "kind": m.kind.name.lower(),
                "from": net.segments[m.from_segment].id,
                "to": net.segments[m.to_segment].id,
                "fallback": RIGHT_TURN_FALLBACK,
            }
        )
    return out


__all__ = [
    "DesignOptError",
    "OffsetDesign",
    "PhaseConstraint",
    "Residual",
    "WavelengthBand",
    "constraint_residuals",
    "milp_residuals",
    "optimise_offsets",
    "phase_constraints",
    "unphased_movements",
    "wavelength_band",
]
