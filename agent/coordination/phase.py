"""Kuramoto coordination core (paper Section II.A-B), pure numpy, batched over vehicles.

Phase conventions
-----------------
* Vehicle phases ``theta`` are **unwrapped** in the frame of the vehicle's current road
  segment: ``theta = phi_p + 2 pi s / lambda_p`` (eq. grDef inverted), where ``s`` [m] is the
  signed path position (negative before the stop line, 0 at it). The projection of the mean
  phase, ``Psi_i`` (eq. MeanPhaseProjection), lives in the same unwrapped frame.
* The mean phase ``Psi`` returned by :func:`order_parameter` is wrapped to ``(-pi, pi]``.
* :func:`wrap_2pi` wraps to ``[0, 2 pi)`` (used on the wire), :func:`wrap_pi` to ``(-pi, pi]``
  (used for residuals and phase differences).

Every function takes arrays of shape ``(N,)`` (a batch of one vehicle is a batch) and does no
I/O, so the in-process simulator and the per-vehicle agent call the same code.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from agent.arrays import BoolArray, FloatArray, IntArray

TWO_PI = 2.0 * math.pi
#: Margin ``epsilon`` of eq. resetting [rad]: a reset phase sits this far inside its new basin.
RESET_EPSILON_RAD = 1e-6


def wrap_2pi(x: ArrayLike) -> FloatArray:
    """Wrap angles [rad] to ``[0, 2 pi)``."""
    x = np.asarray(x, dtype=np.float64)
    # floor-based: ~5x faster than np.mod; rounding can leave the result one ulp outside.
    out = x - TWO_PI * np.floor(x / TWO_PI)
    out = np.where(out < 0.0, out + TWO_PI, out)  # a tiny negative x: x / 2pi underflows to -0
    return np.where(out >= TWO_PI, out - TWO_PI, out)


def wrap_pi(x: ArrayLike) -> FloatArray:
    """Wrap angles [rad] to ``(-pi, pi]``."""
    x = np.asarray(x, dtype=np.float64)
    out = x - TWO_PI * np.ceil((x - math.pi) / TWO_PI)
    out = np.where(out > math.pi, out - TWO_PI, out)
    return np.where(out <= -math.pi, out + TWO_PI, out)


def _wrap_pi_scalar(x: float) -> float:
    """:func:`wrap_pi` of one float, in plain Python (same formula, same result)."""
    out = x - TWO_PI * math.ceil((x - math.pi) / TWO_PI)
    if out > math.pi:
        out -= TWO_PI
    if out <= -math.pi:
        out += TWO_PI
    return out


# ---------------------------------------------------------------------------------------------
# Phase <-> position mapping (eqs. grDef, gr0, grLambda, vdDef, OmegaConstraint)
# ---------------------------------------------------------------------------------------------


def phase_to_position(
    theta_rad: ArrayLike, offset_rad: ArrayLike, wavelength_m: ArrayLike
) -> FloatArray:
    """Desired signed position ``s^d = g_p(theta) = (theta - phi_p) lambda_p / 2 pi`` [m]."""
    theta = np.asarray(theta_rad, dtype=np.float64)
    return (theta - np.asarray(offset_rad, dtype=np.float64)) * (
        np.asarray(wavelength_m, dtype=np.float64) / TWO_PI
    )


def position_to_phase(s_m: ArrayLike, offset_rad: ArrayLike, wavelength_m: ArrayLike) -> FloatArray:
    """Unwrapped phase of a vehicle at signed position ``s_m``: ``phi_p + 2 pi s / lambda_p``."""
    s = np.asarray(s_m, dtype=np.float64)
    return np.asarray(offset_rad, dtype=np.float64) + TWO_PI * s / np.asarray(
        wavelength_m, dtype=np.float64
    )


def speed_from_frequency(omega_rad_s: ArrayLike, wavelength_m: ArrayLike) -> FloatArray:
    """Desired speed ``v^d = dtheta/dt * lambda / 2 pi`` [m/s] (eq. vdDef)."""
    return (
        np.asarray(omega_rad_s, dtype=np.float64)
        * np.asarray(wavelength_m, dtype=np.float64)
        / TWO_PI
    )


def natural_frequency(speed_mps: ArrayLike, wavelength_m: ArrayLike) -> FloatArray:
    """Natural frequency ``omega_n = 2 pi v_n / lambda`` [rad/s] (eq. OmegaConstraint)."""
    return (
        TWO_PI
        * np.asarray(speed_mps, dtype=np.float64)
        / np.asarray(wavelength_m, dtype=np.float64)
    )


def omega_constraint_residual(
    omega_n_rad_s: float, speed_mps: ArrayLike, wavelength_m: ArrayLike
) -> FloatArray:
    """Residual ``2 pi v_p / lambda_p - omega_n`` [rad/s] of eq. OmegaConstraint per segment."""
    return natural_frequency(speed_mps, wavelength_m) - omega_n_rad_s


def continuity_separation_rad(path_m: ArrayLike, wavelength_m: ArrayLike) -> FloatArray:
    """Eq. continuity (our signed convention): the offset difference ``phi_d - phi_u`` that
    gives a vehicle the same phase at the upstream stop line in both mappings,
    ``2 pi (L_d + box path) / lambda``; ``path_m`` is ``L_d + box path`` [m]."""
    return TWO_PI * np.asarray(path_m, dtype=np.float64) / np.asarray(
        wavelength_m, dtype=np.float64
    )


def servicing_separation_rad(
    a1c_m: ArrayLike, b3c_m: ArrayLike, wavelength_m: ArrayLike
) -> FloatArray:
    """Eq. servicing: ``phi_3 - phi_1 = 2 pi (A1C / lambda - B3C / lambda) - pi``, the offset
    difference of two crossing approaches that puts their vehicles half a wave apart at the
    crossing point (``A1C``, ``B3C``: stop line to crossing point [m])."""
    lam = np.asarray(wavelength_m, dtype=np.float64)
    return TWO_PI * (np.asarray(a1c_m, dtype=np.float64) / lam - np.asarray(b3c_m) / lam) - math.pi


# ---------------------------------------------------------------------------------------------
# Order parameter and projection (eqs. r, MeanPhaseProjection)
# ---------------------------------------------------------------------------------------------


def order_parameter(theta_rad: ArrayLike, mask: ArrayLike | None = None) -> tuple[float, float]:
    """Coherence ``r`` in [0, 1] and mean phase ``Psi`` in (-pi, pi] of a set of phases (eq. r).

    ``mask`` (bool, same shape) selects a subset. An empty set gives ``(0.0, 0.0)``.
    """
    theta = np.asarray(theta_rad, dtype=np.float64)
    if mask is not None:
        theta = theta[np.asarray(mask, dtype=bool)]
    n = theta.size
    if n == 0:
        return 0.0, 0.0
    c = float(np.cos(theta).sum()) / n
    s = float(np.sin(theta).sum()) / n
    r = min(1.0, math.hypot(c, s))
    return r, math.atan2(s, c) if r > 0.0 else 0.0


def project_mean_phase(psi_rad: ArrayLike, theta_rad: ArrayLike) -> FloatArray:
    """Projection ``Psi_i = Psi + 2 pi k`` nearest to each ``theta_i`` (eq. MeanPhaseProjection).

    Result is in the (unwrapped) frame of ``theta``; ``|Psi_i - theta_i| <= pi``.
    """
    psi = np.asarray(psi_rad, dtype=np.float64)
    theta = np.asarray(theta_rad, dtype=np.float64)
    return theta + wrap_pi(psi - theta)


# ---------------------------------------------------------------------------------------------
# Kuramoto step (eq. KuramotoMeanWn)
# ---------------------------------------------------------------------------------------------


def kuramoto_rhs(
    theta_rad: ArrayLike,
    r: ArrayLike,
    psi_rad: ArrayLike,
    omega_n_rad_s: float,
    coupling_rad_s: float,
) -> FloatArray:
    """Right-hand side ``omega_n + r K sin(Psi_i - theta_i)`` of eq. KuramotoMeanWn [rad/s]."""
    theta = np.asarray(theta_rad, dtype=np.float64)
    return omega_n_rad_s + np.asarray(r) * coupling_rad_s * np.sin(np.asarray(psi_rad) - theta)


def kuramoto_step(
    theta_rad: ArrayLike,
    r: ArrayLike,
    psi_rad: ArrayLike,
    omega_n_rad_s: float,
    coupling_rad_s: float,
    dt_s: float,
    *,
    psi_projected: bool = False,
) -> FloatArray:
    """Advance phases by ``dt_s`` under eq. KuramotoMeanWn with the mean field held over the step.

    Integration scheme (exact for the frozen mean field): over one step the mean phase advances
    at ``omega_n`` (``dPsi/dt = omega_n``, paper Section II.C) and the coherence ``r`` is held.
    In the frame rotating with ``Psi_i`` the phase error ``delta = theta - Psi_i`` obeys
    ``d delta/dt = -r K sin(delta)``, whose solution is
    ``tan(delta(t)/2) = tan(delta_0/2) exp(-r K t)``. The update is therefore unconditionally
    stable, never overshoots the beacon, and reduces to explicit Euler as ``dt -> 0``.

    ``r`` and ``psi_rad`` may be scalars (all-to-all) or per-vehicle arrays (local mean fields).
    ``psi_rad`` may be wrapped; it is projected onto each ``theta`` first, unless
    ``psi_projected`` says it already is the projection ``Psi_i`` of eq. MeanPhaseProjection
    (as :func:`project_mean_phase` returns it; saves recomputing it).
    """
    if dt_s < 0.0 or not math.isfinite(dt_s):
        raise ValueError(f"dt_s must be finite and >= 0, got {dt_s!r}")
    theta = np.asarray(theta_rad, dtype=np.float64)
    if psi_projected:
        psi_i = np.asarray(psi_rad, dtype=np.float64)
    else:
        psi_i = project_mean_phase(psi_rad, theta)
    delta0 = theta - psi_i  # in [-pi, pi]
    decay = np.exp(-np.asarray(r, dtype=np.float64) * coupling_rad_s * dt_s)
    # delta0 = +-pi is an unstable equilibrium: it stays (tan(pi/2) = inf keeps its sign).
    delta1 = 2.0 * np.arctan(np.tan(0.5 * delta0) * decay)
    delta1 = np.where(np.abs(delta0) >= math.pi, delta0, delta1)
    return psi_i + omega_n_rad_s * dt_s + delta1


def kuramoto_step_euler(  # the arguments of kuramoto_step
    theta_rad: ArrayLike, r: ArrayLike, psi_rad: ArrayLike,
    omega_n_rad_s: float, coupling_rad_s: float, dt_s: float,
) -> FloatArray:
    """Reference explicit-Euler step of eq. KuramotoMeanWn (for tests and comparisons)."""
    theta = np.asarray(theta_rad, dtype=np.float64)
    return theta + dt_s * kuramoto_rhs(
        theta, r, project_mean_phase(psi_rad, theta), omega_n_rad_s, coupling_rad_s
    )


# ---------------------------------------------------------------------------------------------
# Spacing reset (eq. resetting, Summary step 3)
# ---------------------------------------------------------------------------------------------


def beacon_index(psi_rad: float, theta_rad: ArrayLike) -> IntArray:
    """Integer ``k`` of the beacon ``Psi + 2 pi k`` nearest to each phase."""
    theta = np.asarray(theta_rad, dtype=np.float64)
    return np.rint((theta - psi_rad) / TWO_PI).astype(np.int64)


def spacing_reset(
    theta_rad: ArrayLike,
    psi_rad: ArrayLike,
    group: ArrayLike,
    s_m: ArrayLike,
    epsilon_rad: float = RESET_EPSILON_RAD,
) -> tuple[FloatArray, BoolArray]:
    """Apply eq. resetting so no two vehicles of one segment track the same beacon.

    ``group`` (int, e.g. segment index) says which vehicles share a road segment, ``s_m`` orders
    them (larger ``s`` is further ahead). ``theta_rad`` must be in the segment frame and ``psi_rad``
    (scalar or per-vehicle local mean phase) is projected per vehicle. For each follower ``i`` of
    leader ``j``: ``theta_i = min(theta_i, Psi_j - pi - epsilon)``. Resets cascade from the front
    vehicle backwards; the cascade is computed in beacon-index space with one segmented cumulative
    minimum, so no Python loop runs per vehicle.

    Returns the new phases and a mask of the vehicles that were reset.
    """
    theta = np.asarray(theta_rad, dtype=np.float64).copy()
    psi = np.asarray(psi_rad, dtype=np.float64)
    reset = np.zeros(theta.size, dtype=bool)
    if theta.size >= 2:
        idx = _apply_reset(theta, project_mean_phase(psi, theta), psi, group, s_m, epsilon_rad)
        reset[idx] = True
    return theta, reset


def _apply_reset(
    theta: FloatArray,
    psi_i: FloatArray,
    psi: FloatArray,
    group: ArrayLike,
    s_m: ArrayLike,
    epsilon_rad: float,
) -> IntArray:
    """Reset ``theta`` in place (eq. resetting) given its projections ``psi_i``; return who moved.
    """
    grp = np.asarray(group, dtype=np.int64)
    s = np.asarray(s_m, dtype=np.float64)
    # Beacon index in a common reference: Psi_i = ref_i + 2 pi k_i with ref_i = wrap(Psi) per
    # vehicle; with a scalar Psi every vehicle shares the reference.
    ref = np.asarray(_wrap_pi_scalar(float(psi))) if psi.ndim == 0 else wrap_pi(psi)
    k = np.rint((psi_i - ref) / TWO_PI).astype(np.int64)
    # Sort front-to-back within each group: one argsort of the key ``grp * w + (s_max - s)``
    # (``w`` exceeds the spread of ``s``), about 5x faster than ``np.lexsort((-s, grp))``; the two
    # orders differ only for positions closer than the key's rounding (~1e-13 of the spread).
    s_max = float(s.max())
    w = 2.0 * (s_max - float(s.min())) + 1.0
    if math.isfinite(w):
        order = np.argsort(grp * w + (s_max - s))
    else:  # non-finite positions: the exact two-key sort
        order = np.lexsort((-s, grp))
    reset = _reset_numpy if theta.size > RESET_PYTHON_MAX_N else _reset_python
    return reset(theta, ref, grp, k, order, epsilon_rad)


#: Largest batch whose reset cascade :func:`_apply_reset` runs as a Python loop
#: (:func:`_reset_python`): the onboard agent's few rows (its own and its leader's, or the
#: vehicles on its segment), where each of the numpy form's dozen array calls costs more than
#: the loop; larger batches (the simulator's fleet) run :func:`_reset_numpy`. Both give the same
#: phases and indices (tests/agent/coordination/test_phase_reset_forms.py).
RESET_PYTHON_MAX_N = 8


def _reset_python(
    theta: FloatArray,
    ref: FloatArray,
    grp: IntArray,
    k: IntArray,
    order: IntArray,
    epsilon_rad: float,
) -> IntArray:
    """:func:`_reset_numpy` as one pass over the sorted vehicles (a few rows): within each
    group, front to back, the running minimum of ``k_m + rank_m`` bounds ``k_i + rank_i``."""
    order_l = order.tolist()
    grp_l = grp.tolist()
    k_l = k.tolist()
    moved: list[int] = []
    allowed_l: list[int] = []
    group = None
    rank = run_min = 0
    for i in order_l:
        if grp_l[i] != group:  # the group's front vehicle
            group, rank, run_min = grp_l[i], 0, k_l[i]
        else:
            rank += 1
            run_min = min(run_min, k_l[i] + rank)
        allowed = run_min - rank
        if allowed < k_l[i]:
            moved.append(i)
            allowed_l.append(allowed)
    idx = np.array(moved, dtype=np.int64)
    if moved:
        ref_idx = ref if ref.ndim == 0 else ref[idx]
        theta[idx] = (ref_idx + TWO_PI * (np.array(allowed_l, dtype=np.int64) + 1)
                      - math.pi - epsilon_rad)
    return idx


def _reset_numpy(
    theta: FloatArray,
    ref: FloatArray,
    grp: IntArray,
    k: IntArray,
    order: IntArray,
    epsilon_rad: float,
) -> IntArray:
    """The cumulative minimum of :func:`_apply_reset` as numpy array passes (reference form)."""
    n = theta.size
    g_sorted = grp[order]
    k_sorted = k[order]
    pos = np.arange(n)
    starts = np.empty(n, dtype=bool)
    starts[0] = True
    np.not_equal(g_sorted[1:], g_sorted[:-1], out=starts[1:])
    # rank within the group: position minus the position of the group's first vehicle.
    rank = pos - np.maximum.accumulate(np.where(starts, pos, 0))
    # allowed k_i = min over vehicles m at or ahead in the group of (k_m + rank_m) - rank_i: one
    # cumulative minimum over all groups, each group shifted below the one before (``big``
    # exceeds any in-group value).
    big = 4 * int(np.abs(k_sorted).max() + n + 1)
    shift = (np.cumsum(starts) - 1) * big
    allowed = np.minimum.accumulate((k_sorted + rank) - shift) + shift - rank
    changed = allowed < k_sorted
    idx = order[changed]
    if idx.size:
        # theta_i = Psi_j - pi - eps with Psi_j = ref + 2 pi (allowed + 1).
        ref_idx = ref if ref.ndim == 0 else ref[idx]
        theta[idx] = ref_idx + TWO_PI * (allowed[changed] + 1) - math.pi - epsilon_rad
    return idx


@dataclass(frozen=True)
class CoordinationStep:
    """What one coordination step gives each vehicle (:func:`coordination_step`)."""

    theta_rad: FloatArray
    """Phases after the Kuramoto update (the next step's phases)."""
    psi_i_rad: FloatArray
    """Projection ``Psi_i`` of the mean phase after the spacing reset (eq. MeanPhaseProjection)."""
    time_to_go_s: FloatArray
    """Arrival time ``T_i = (phi_p - Psi_i) / omega_n`` [s]."""
    reset: BoolArray
    """Vehicles whose phase the spacing reset moved."""


def coordination_step(
    theta_rad: ArrayLike,
    r: ArrayLike,
    psi_rad: ArrayLike,
    group: ArrayLike,
    s_m: ArrayLike,
    offset_rad: ArrayLike,
    omega_n_rad_s: float,
    coupling_rad_s: float,
    dt_s: float,
    epsilon_rad: float = RESET_EPSILON_RAD,
) -> CoordinationStep:
    """Summary steps 3, 4 and 7 for a batch given its mean field ``(r, Psi)``.

    The same as :func:`spacing_reset`, then :func:`project_mean_phase`, :func:`arrival_time` and
    :func:`kuramoto_step`, with each vehicle's projection computed once (the reset moves a
    vehicle by whole beacons plus ``pi + epsilon``, so only the moved vehicles are re-projected).
    numpy only: a compiled form of the all-to-all step saved ~40 us per tick at 150 vehicles for
    ~2-5 s of compile on a first run (bench/bench_kernels.py), so it was dropped.
    """
    theta = np.asarray(theta_rad, dtype=np.float64).copy()
    psi = np.asarray(psi_rad, dtype=np.float64)
    psi_i = project_mean_phase(psi, theta)
    reset = np.zeros(theta.size, dtype=bool)
    if theta.size >= 2:
        idx = _apply_reset(theta, psi_i, psi, group, s_m, epsilon_rad)
        if idx.size:
            reset[idx] = True
            psi_i[idx] = project_mean_phase(psi if psi.ndim == 0 else psi[idx], theta[idx])
    return CoordinationStep(
        theta_rad=kuramoto_step(
            theta, r, psi_i, omega_n_rad_s, coupling_rad_s, dt_s, psi_projected=True
        ),
        psi_i_rad=psi_i,
        time_to_go_s=arrival_time(offset_rad, psi_i, omega_n_rad_s),
        reset=reset,
    )


# ---------------------------------------------------------------------------------------------
# Arrival time and terminal conditions (Section II.C)
# ---------------------------------------------------------------------------------------------


def arrival_time(offset_rad: ArrayLike, psi_i_rad: ArrayLike, omega_n_rad_s: float) -> FloatArray:
    """Time to go ``T_i = (phi_p - Psi_i) / omega_n`` [s] (may be <= 0 at or past the stop line)."""
    return (
        np.asarray(offset_rad, dtype=np.float64) - np.asarray(psi_i_rad, dtype=np.float64)
    ) / omega_n_rad_s


def terminal_conditions(n: int, speed_mps: float) -> FloatArray:
    """Terminal state ``(s, v, a) = (0, v_d, 0)`` of eq. finalTimeCondition for ``n`` vehicles."""
    out = np.zeros((n, 3), dtype=np.float64)
    out[:, 1] = speed_mps
    return out


def select_phase_on_entry(
    theta_rad: ArrayLike,
    entered: ArrayLike,
    s_m: ArrayLike,
    offset_rad: ArrayLike,
    wavelength_m: ArrayLike,
) -> FloatArray:
    """Summary step 1: vehicles that just ``entered`` a segment take the phase of their position."""
    theta = np.asarray(theta_rad, dtype=np.float64)
    mapped = position_to_phase(s_m, offset_rad, wavelength_m)
    return np.where(np.asarray(entered, dtype=bool), mapped, theta)
