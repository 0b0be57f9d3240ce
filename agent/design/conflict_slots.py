"""Servicing for more than two conflicting flows: slots on the phase circle (issue 14).

The paper's servicing constraint (eq. servicing) puts the two crossing flows of a box half a wave
apart: the mean phase at which an approach's vehicles pass the collision point, its *service
phase* ``psi_i = phi_i + 2 pi d_i / lambda_i`` (``d_i``: stop line to the conflict point), is
``pi`` from the other's. With more flows ("partitioning the wavelength into however many flows
are necessary", Section II.B) every pair ``(i, j)`` of conflicting approaches needs a circular
separation of at least ``delta``::

    delta <= psi_j - psi_i - 2 pi n_ij <= 2 pi - delta      (n_ij integer)

:func:`max_slot_separation` maximises ``delta`` with the continuity constraints held exactly (a
MILP, :func:`scipy.optimize.milp`). For ``k`` mutually conflicting approaches the optimum is
``2 pi / k`` (``pi`` for the paper's two flows, which makes the pair constraint the paper's
equality). The price is gap or capacity (Section III): crossing vehicles are ``delta lambda /
2 pi`` apart, so the gap is ``(delta lambda / 2 pi - S) / v_d`` (:func:`slot_gap_s`), and a target
gap ``G`` needs ``lambda >= 2 pi (S + G v_d) / delta``, capacity ``3600 v_d / lambda``
(:func:`slot_capacity_veh_h`).

Scope: this is the maths on a given conflict list; the grid model (``agent.design.network``) has
one-way
two-road boxes only, so ``agent.design.network_design`` does not build such lists.
``infrastructure.roads.design`` (SUMO
networks, ``kv2x design --net``) solves the same slot rows with per-segment wavenumbers and uses
:func:`slot_gap_s` / :func:`slot_capacity_veh_h` for its per-box report.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.optimize import Bounds, LinearConstraint, milp
from scipy.sparse import coo_matrix

from agent.arrays import FloatArray
from agent.coordination.phase import TWO_PI, wrap_2pi, wrap_pi
from agent.design.milp import PhaseConstraint


@dataclass(frozen=True)
class ConflictPair:
    """Approaches ``seg_a`` and ``seg_b`` whose movements meet at one conflict point, at
    ``dist_a_m`` / ``dist_b_m`` past their stop lines."""

    intersection: str
    seg_a: int
    dist_a_m: float
    seg_b: int
    dist_b_m: float


@dataclass(frozen=True)
class SlotDesign:
    """Result of :func:`max_slot_separation`."""

    offsets_rad: FloatArray  # per segment, [0, 2 pi)
    separation_rad: float  # delta: the smallest circular separation of any conflicting pair
    pair_separation_rad: FloatArray  # circular separation of every pair, [0, pi]
    status: str


def service_phase_rad(offset_rad: float, dist_m: float, wavelength_m: float) -> float:
    """Mean phase at which an approach's vehicles pass a point ``dist_m`` past the stop line."""
    return offset_rad + TWO_PI * dist_m / wavelength_m


def max_slot_separation(
    n_segments: int,
    pairs: list[ConflictPair],
    continuity: list[PhaseConstraint],
    wavelengths_m: FloatArray,
    *,
    anchor_rad: float = 0.0,
    time_limit_s: float = 20.0,
) -> SlotDesign:
    """Offsets maximising the smallest circular separation of conflicting service phases,
    with every ``continuity`` constraint exact; segment 0 is anchored at ``anchor_rad``.
    Raises ``ValueError`` naming the continuity constraint set if HiGHS finds it infeasible."""
    lam = np.asarray(wavelengths_m, dtype=np.float64)
    n, p, c = n_segments, len(pairs), len(continuity)
    nvar = n + p + c + 1  # phi, n_ij, m_c, delta
    idx_d = n + p + c
    rows: list[int] = []
    cols: list[int] = []
    vals: list[float] = []
    lo: list[float] = []
    hi: list[float] = []
    for k, pr in enumerate(pairs):
        # psi_b - psi_a - 2 pi n = phi_b - phi_a - 2 pi n + (const) in [delta, 2 pi - delta]
        const = TWO_PI * (pr.dist_b_m / lam[pr.seg_b] - pr.dist_a_m / lam[pr.seg_a])
        for sign in (-1.0, 1.0):
            r = len(lo)
            rows += [r, r, r, r]
            cols += [pr.seg_b, pr.seg_a, n + k, idx_d]
            vals += [1.0, -1.0, -TWO_PI, sign]
            if sign < 0:  # expr - delta >= -const
                lo.append(-const)
                hi.append(math.inf)
            else:  # expr + delta <= 2 pi - const
                lo.append(-math.inf)
                hi.append(TWO_PI - const)
    for k, cn in enumerate(continuity):
        r = len(lo)
        rows += [r, r, r]
        cols += [cn.seg_b, cn.seg_a, n + p + k]
        vals += [1.0, -1.0, -TWO_PI]
        lo.append(cn.value_rad(lam))
        hi.append(cn.value_rad(lam))
    a = coo_matrix((vals, (rows, cols)), shape=(len(lo), nvar)).tocsr()
    reach = 2.0 + max([abs(x) for x in lo + hi if math.isfinite(x)] or [0.0]) / TWO_PI
    lb = np.concatenate([np.zeros(n), np.full(p + c, -math.ceil(reach)), [0.0]])
    ub = np.concatenate([np.full(n, TWO_PI), np.full(p + c, math.ceil(reach)), [math.pi]])
    if n:
        lb[0] = ub[0] = float(wrap_2pi(anchor_rad))
    integrality = np.zeros(nvar)
    integrality[n : n + p + c] = 1
    cost = np.zeros(nvar)
    cost[idx_d] = -1.0
    sol = milp(
        cost, integrality=integrality, bounds=Bounds(lb, ub),
        constraints=LinearConstraint(a, np.array(lo), np.array(hi)),
        options={"time_limit": time_limit_s, "mip_rel_gap": 1e-9},
    )
    if sol.x is None:
        raise ValueError(
            f"slot design infeasible: the {c} continuity constraint(s) cannot hold together "
            f"({sol.message})"
        )
    offsets = wrap_2pi(sol.x[:n])
    sep = np.array(
        [
            abs(
                float(
                    wrap_pi(
                        service_phase_rad(offsets[pr.seg_b], pr.dist_b_m, lam[pr.seg_b])
                        - service_phase_rad(offsets[pr.seg_a], pr.dist_a_m, lam[pr.seg_a])
                    )
                )
            )
            for pr in pairs
        ]
    )
    delta = float(sep.min()) if p else math.pi
    return SlotDesign(offsets, delta, sep, str(sol.message))


def slot_gap_s(
    separation_rad: float, wavelength_m: float, safety_distance_m: float, speed_mps: float
) -> float:
    """Gap between conflicting vehicles ``(delta lambda / 2 pi - S) / v_d`` [s] (Section III
    with ``delta = pi``: ``(lambda/2 - S)/v_d``)."""
    return (separation_rad * wavelength_m / TWO_PI - safety_distance_m) / speed_mps


def crossing_gap_s(
    lag_rad: float, omega_rad_s: float, lead_speed_mps: float, follow_speed_mps: float,
    entry_m: float, exit_m: float,
) -> float:
    """Post-encroachment time [s] at a conflict zone between a vehicle of one flow and the
    next of the crossing flow, whose service phase (its front at the conflict point) comes
    ``lag_rad`` later on the mean phase: ``lag / omega - exit / v_lead - entry / v_follow``.
    The zone is occupied from the front ``entry_m`` before the point until the front is
    ``exit_m`` past it (the rear has left); with ``entry = h``, ``exit = h + L`` and equal
    speeds this is ``(lag lambda / 2 pi - (2 h + L)) / v``, :func:`slot_gap_s` with ``S = 2 h
    + L``."""
    return (lag_rad / omega_rad_s - exit_m / lead_speed_mps - entry_m / follow_speed_mps)


def pair_gap_s(
    separation_rad: float, omega_rad_s: float, speed_a_mps: float, speed_b_mps: float,
    entry_m: float, exit_m: float,
) -> float:
    """The smaller :func:`crossing_gap_s` of the two orders of a pair whose service phases
    are ``separation_rad = psi_b - psi_a`` apart (any turn): ``b`` follows ``a`` after
    ``sep mod 2 pi``, ``a`` follows ``b`` after the rest of the turn."""
    lag = float(separation_rad) % TWO_PI
    return min(
        crossing_gap_s(lag, omega_rad_s, speed_a_mps, speed_b_mps, entry_m, exit_m),
        crossing_gap_s(TWO_PI - lag, omega_rad_s, speed_b_mps, speed_a_mps, entry_m, exit_m),
    )


def slot_capacity_veh_h(
    separation_rad: float, safety_distance_m: float, speed_mps: float, gap_s: float
) -> float:
    """Capacity ``3600 v_d / lambda`` [veh/h] at the shortest wavelength that keeps gap
    ``gap_s`` with slots ``separation_rad`` apart: ``lambda = 2 pi (S + G v_d) / delta``."""
    lam = TWO_PI * (safety_distance_m + gap_s * speed_mps) / separation_rad
    return 3600.0 * speed_mps / lam
