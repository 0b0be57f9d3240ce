"""Minimum-jerk arrival tracker (paper section "Optimal mean-phase tracking").

Vehicle ``i`` must reach the stop line ``s = 0`` after ``T`` seconds (time to go) with speed ``v_d``
and zero acceleration (eq. finalTimeCondition), with the triple integrator of eq. stateEquations
(:mod:`core.dynamics`), minimising ``1/2 int u^2`` (eq. optimalControlProblem) subject to
headway, speed and acceleration bounds (eq. ineqConstraints; the paper prints the headway as
``s_j - s_i - S <= 0`` for a distance-to-go coordinate; in our signed coordinate it reads
``s_leader - s_i >= S``) and, here, jerk bounds.

Method, per control tick and for a whole batch of vehicles at once:

1. the unconstrained optimum (eq. unconstrainedSol) in closed form for all vehicles
   (:func:`solve_min_jerk`, no loop per vehicle);
2. its trajectory is checked on the control grid over ``min(T, horizon)``
   (:func:`check_plan_constraints`);
3. vehicles whose plan is admissible apply its first jerk (path ``ANALYTIC``); the others solve
   the discretised QP (:mod:`core.tracker_qp`) warm-started from the analytic plan (``QP``), with
   the terminal condition softened if it cannot be met (``RELAXED``); if that fails too, or the
   inputs are outside the tracker's domain, an explicit safe law is used (``FALLBACK``).

Sign conventions: ``s_m`` is negative before the stop line and increases with travel; the state
columns follow :class:`core.dynamics.StateIndex`. Times on the prediction grid are
``t + k dt`` for ``k = 1..H`` (states) and ``t + k dt`` for ``k = 0..H-1`` (jerk, zero-order hold).
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass
from enum import IntEnum

import numpy as np
from numpy.typing import ArrayLike, NDArray

from core.dynamics import StateIndex, triple_integrator_step
from core.tracker_dense import DenseQpCache, DenseVehicleQP
from core.tracker_params import COMFORT_TRACKER_PARAMS, TrackerParams
from core.tracker_qp import QpSolution, QpSolverPool, QpStructure, VehicleQP

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

# Scaled inverse of the 3x3 system that maps a jerk polynomial u = alpha + beta t + gamma t^2 to the
# terminal-state deficit (see solve_min_jerk). Exact integers.
_MIN_JERK_INV = np.array(
    [[3.0, -24.0, 60.0], [-24.0, 168.0, -360.0], [30.0, -180.0, 360.0]], dtype=np.float64
)




class TrackerPath(IntEnum):
    """Which computation produced a vehicle's command."""

    ANALYTIC = 0  # unconstrained optimum, eq. unconstrainedSol, admissible
    QP = 1  # constrained QP with the hard terminal condition (or tail cost if T > horizon)
    RELAXED = 2  # constrained QP with the terminal condition as a penalty (slot cannot be met)
    FALLBACK = 3  # explicit safe law: invalid input, outside the domain, or QP failure


class TrackerStatus(IntEnum):
    """Non-OSQP status codes. QP paths report the ``osqp.SolverStatus`` value (1..11) instead."""

    ANALYTIC_OK = 0
    NONFINITE_STATE = -1
    NONFINITE_TIME_TO_GO = -2
    TIME_TO_GO_TOO_SHORT = -3  # includes negative time to go
    PAST_STOP_LINE = -4
    QP_REJECTED = -5  # OSQP "solved" but the exact roll-out broke a bound
    SOLVER_EXCEPTION = -10


# --------------------------------------------------------------------------------------------
# Input validation
# --------------------------------------------------------------------------------------------


def classify_inputs(
    state: FloatArray, time_to_go_s: FloatArray, params: TrackerParams
) -> IntArray:
    """Per-vehicle input check, vectorised, never raises: ``TrackerStatus`` codes (0 = valid)."""
    code = np.zeros(state.shape[0], dtype=np.int64)
    code[time_to_go_s < params.min_time_to_go_s] = TrackerStatus.TIME_TO_GO_TOO_SHORT
    code[state[:, StateIndex.S] > 0.0] = TrackerStatus.PAST_STOP_LINE
    code[~np.isfinite(time_to_go_s)] = TrackerStatus.NONFINITE_TIME_TO_GO
    code[~np.all(np.isfinite(state), axis=1)] = TrackerStatus.NONFINITE_STATE
    return code


def validate_inputs(
    state: ArrayLike, time_to_go_s: ArrayLike, params: TrackerParams
) -> None:
    """Raise ``ValueError`` naming every vehicle index and value the tracker cannot plan for.

    Checks shapes, finiteness of the state and of ``T``, ``T >= min_time_to_go_s`` (so also
    ``T > 0``) and ``s <= 0`` (not past the stop line). Meant for the control loop before
    :meth:`BatchTracker.step`; ``step`` itself never raises for a bad vehicle, it marks it
    ``FALLBACK`` with the matching :class:`TrackerStatus`.
    """
    x, t = _as_batch(state, time_to_go_s)
    code = classify_inputs(x, t, params)
    bad = np.flatnonzero(code != 0)
    if bad.size == 0:
        return
    msgs = []
    for i in bad[:10]:
        c = TrackerStatus(int(code[i]))
        if c is TrackerStatus.NONFINITE_STATE:
            msgs.append(f"vehicle {i}: non-finite state (s_m, v_mps, a_mps2)={tuple(x[i])}")
        elif c is TrackerStatus.NONFINITE_TIME_TO_GO:
            msgs.append(f"vehicle {i}: non-finite time_to_go_s={t[i]}")
        elif c is TrackerStatus.PAST_STOP_LINE:
            msgs.append(f"vehicle {i}: s_m={x[i, 0]} > 0, already past the stop line")
        else:
            msgs.append(
                f"vehicle {i}: time_to_go_s={t[i]} < min_time_to_go_s={params.min_time_to_go_s}"
            )
    more = f" (and {bad.size - 10} more)" if bad.size > 10 else ""
    raise ValueError("invalid tracker input: " + "; ".join(msgs) + more)


def _as_batch(state: ArrayLike, time_to_go_s: ArrayLike) -> tuple[FloatArray, FloatArray]:
    x = np.asarray(state, dtype=np.float64)
    t = np.asarray(time_to_go_s, dtype=np.float64)
    if x.ndim != 2 or x.shape[1] != 3:
        raise ValueError(f"state must have shape (N, 3), got {x.shape}")
    if t.shape != (x.shape[0],):
        raise ValueError(f"time_to_go_s must have shape ({x.shape[0]},), got {t.shape}")
    return x, t


def _check_v_d(v_d_mps: float, params: TrackerParams) -> None:
    if not (math.isfinite(v_d_mps) and params.v_min_mps <= v_d_mps <= params.v_max_mps):
        raise ValueError(
            f"v_d_mps={v_d_mps} must be finite and within "
            f"[v_min_mps={params.v_min_mps}, v_max_mps={params.v_max_mps}]"
        )


# --------------------------------------------------------------------------------------------
# Analytic solution, eq. unconstrainedSol
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class MinJerkPlan:
    """Unconstrained minimum-jerk plans of ``N`` vehicles, in local time ``t`` [s] from now.

    ``coeffs`` (N, 6) are the paper's ``c_1..c_6``::

        u(t) = -c1 t^2/2 + c2 t - c3
        a(t) = -c1 t^3/6 + c2 t^2/2 - c3 t + c4
        v(t) = -c1 t^4/24 + c2 t^3/6 - c3 t^2/2 + c4 t + c5
        s(t) = -c1 t^5/120 + c2 t^4/24 - c3 t^3/6 + c4 t^2/2 + c5 t + c6

    so ``(c6, c5, c4)`` is the current state. After ``t = T`` the plan continues at cruise,
    ``(v_d (t - T), v_d, 0)``.
    """

    coeffs: FloatArray
    time_to_go_s: FloatArray
    v_d_mps: float

    def _grid(self, t_s: ArrayLike) -> FloatArray:
        t = np.asarray(t_s, dtype=np.float64)
        return np.broadcast_to(t, (self.coeffs.shape[0], t.shape[-1]))

    @property
    def jerk_now_mps3(self) -> FloatArray:
        """Jerk to apply now, ``u(0) = -c3`` (N,)."""
        return -self.coeffs[:, 2]

    def states(self, t_s: ArrayLike, cruise_after_arrival: bool = True) -> FloatArray:
        """Planned states ``(N, H, 3)`` at times ``t_s`` of shape (H,) or (N, H)."""
        t = self._grid(t_s)
        c1, c2, c3, c4, c5, c6 = (self.coeffs[:, j : j + 1] for j in range(6))
        out = np.empty(t.shape + (3,))
        out[..., 2] = ((-c1 / 6.0 * t + c2 / 2.0) * t - c3) * t + c4
        out[..., 1] = (((-c1 / 24.0 * t + c2 / 6.0) * t - c3 / 2.0) * t + c4) * t + c5
        out[..., 0] = (
            (((-c1 / 120.0 * t + c2 / 24.0) * t - c3 / 6.0) * t + c4 / 2.0) * t + c5
        ) * t + c6
        if cruise_after_arrival:
            tt = self.time_to_go_s[:, None]
            after = t > tt
            out[..., 0] = np.where(after, self.v_d_mps * (t - tt), out[..., 0])
            out[..., 1] = np.where(after, self.v_d_mps, out[..., 1])
            out[..., 2] = np.where(after, 0.0, out[..., 2])
        return out

    def jerk(self, t_s: ArrayLike, cruise_after_arrival: bool = True) -> FloatArray:
        """Planned jerk ``(N, H)`` at times ``t_s`` of shape (H,) or (N, H)."""
        t = self._grid(t_s)
        c1, c2, c3 = (self.coeffs[:, j : j + 1] for j in range(3))
        u = (-c1 / 2.0 * t + c2) * t - c3
        if cruise_after_arrival:
            u = np.where(t >= self.time_to_go_s[:, None], 0.0, u)
        return u


def plan_basis(t_state_s: FloatArray, t_jerk_s: FloatArray) -> FloatArray:
    """Matrix ``(6, 4H)`` mapping ``coeffs`` to samples ``[s_1, v_1, a_1, ..., s_H, v_H, a_H,
    u_0..u_{H-1}]`` of eq. unconstrainedSol (no cruise extension), so a batch is one matmul."""
    h = t_state_s.size
    t = t_state_s
    b = np.zeros((6, 4 * h))
    bs = b[:, : 3 * h].reshape(6, h, 3)
    bs[:, :, 0] = np.stack([-(t**5) / 120.0, t**4 / 24.0, -(t**3) / 6.0, t**2 / 2.0, t, 1 + 0 * t])
    bs[:, :, 1] = np.stack([-(t**4) / 24.0, t**3 / 6.0, -(t**2) / 2.0, t, 1 + 0 * t, 0 * t])
    bs[:, :, 2] = np.stack([-(t**3) / 6.0, t**2 / 2.0, -t, 1 + 0 * t, 0 * t, 0 * t])
    tj = t_jerk_s
    b[:, 3 * h :] = np.stack([-(tj**2) / 2.0, tj, -1 + 0 * tj, 0 * tj, 0 * tj, 0 * tj])
    return b


def sample_plan(
    plan: MinJerkPlan, basis: FloatArray, t_state_s: FloatArray, t_jerk_s: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """Fast grid sampling: states ``(N, H, 3)`` and jerk ``(N, H)`` with cruise after arrival.

    Same values as :meth:`MinJerkPlan.states` / :meth:`MinJerkPlan.jerk` on the grid the
    ``basis`` (from :func:`plan_basis`) was built for; both outputs are views of one array.
    """
    n = plan.coeffs.shape[0]
    h = t_state_s.size
    y = plan.coeffs @ basis
    states = y[:, : 3 * h].reshape(n, h, 3)
    jerk = y[:, 3 * h :]
    short = np.flatnonzero(plan.time_to_go_s < t_state_s[-1])
    if short.size:
        tt = plan.time_to_go_s[short, None]
        after = t_state_s[None, :] > tt
        sub = states[short]
        sub[..., 0] = np.where(after, plan.v_d_mps * (t_state_s[None, :] - tt), sub[..., 0])
        sub[..., 1][after] = plan.v_d_mps
        sub[..., 2][after] = 0.0
        states[short] = sub
        ju = jerk[short]
        ju[t_jerk_s[None, :] >= tt] = 0.0
        jerk[short] = ju
    return states, jerk


def solve_min_jerk(state: FloatArray, time_to_go_s: FloatArray, v_d_mps: float) -> MinJerkPlan:
    """Closed-form unconstrained minimum-jerk plan (eq. unconstrainedSol) for a batch.

    With ``u(t) = alpha + beta t + gamma t^2`` the final conditions of eq. finalTimeCondition are
    linear in ``(alpha, beta T, gamma T^2)`` with a constant 3x3 matrix whose inverse is the exact
    integer matrix ``_MIN_JERK_INV``; the initial conditions give ``c4, c5, c6`` directly. This is
    the paper's 6x6 solve, reduced and done once for all vehicles. ``T`` must be positive; inputs
    are not validated here (see :func:`validate_inputs`).
    """
    s0 = state[:, StateIndex.S]
    v0 = state[:, StateIndex.V]
    a0 = state[:, StateIndex.A]
    t = time_to_go_s
    # Deficit between the required final state and the zero-jerk free response at T.
    d_a = -a0
    d_v = v_d_mps - (v0 + a0 * t)
    d_s = -(s0 + v0 * t + 0.5 * a0 * t * t)
    rhs = np.stack([d_a / t, d_v / t**2, d_s / t**3], axis=1)
    sol = rhs @ _MIN_JERK_INV.T  # (alpha, beta T, gamma T^2)
    coeffs = np.empty((state.shape[0], 6))
    coeffs[:, 0] = -2.0 * sol[:, 2] / t**2  # c1 = -2 gamma
    coeffs[:, 1] = sol[:, 1] / t  # c2 = beta
    coeffs[:, 2] = -sol[:, 0]  # c3 = -alpha
    coeffs[:, 3] = a0
    coeffs[:, 4] = v0
    coeffs[:, 5] = s0
    return MinJerkPlan(coeffs=coeffs, time_to_go_s=np.asarray(t, dtype=np.float64), v_d_mps=v_d_mps)


# --------------------------------------------------------------------------------------------
# Constraint check and leader prediction
# --------------------------------------------------------------------------------------------


def time_grid(params: TrackerParams) -> tuple[FloatArray, FloatArray]:
    """Prediction grid: state times ``k dt`` (k = 1..H) and jerk times ``k dt`` (k = 0..H-1) [s]."""
    h = params.horizon_steps
    k = np.arange(h + 1, dtype=np.float64) * params.dt_s
    return k[1:], k[:-1]


def check_plan_constraints(
    states: FloatArray,
    jerk: FloatArray,
    time_to_go_s: FloatArray,
    v_d_mps: float,
    leader_s_m: FloatArray | None,
    params: TrackerParams,
) -> NDArray[np.bool_]:
    """Whether each plan (N,) respects all constraints on the grid of :func:`time_grid`.

    ``states`` (N, H, 3) and ``jerk`` (N, H) are sampled on that grid with cruise after arrival (so
    bounds beyond ``T`` hold whenever ``v_d`` is admissible); the headway
    ``s_leader(t_k) - s_i(t_k) >= S`` is checked for ``t_k <= min(T, horizon)`` (all ``t_k`` if
    ``check_headway_after_arrival``). ``leader_s_m`` (N, H) is the leader prediction in the
    follower's frame, NaN = no leader (per row or per entry). Bounds are tightened by the
    ``margin_*`` parameters, as in the QP.
    """
    p = params
    v_lo = min(p.v_min_mps + p.margin_v_mps, v_d_mps)
    v_hi = max(p.v_max_mps - p.margin_v_mps, v_d_mps)
    v = states[:, :, 1]
    a = states[:, :, 2]
    ok = (v.min(axis=1) >= v_lo) & (v.max(axis=1) <= v_hi)
    ok &= (a.min(axis=1) >= p.a_min_mps2 + p.margin_a_mps2)
    ok &= (a.max(axis=1) <= p.a_max_mps2 - p.margin_a_mps2)
    ok &= (jerk.min(axis=1) >= p.jerk_min_mps3) & (jerk.max(axis=1) <= p.jerk_max_mps3)
    if leader_s_m is not None:
        gap = leader_s_m - states[:, :, 0]
        if not p.check_headway_after_arrival:
            t_state, _ = time_grid(p)
            gap = np.where(t_state[None, :] <= time_to_go_s[:, None] + 1e-9, gap, np.inf)
        with np.errstate(invalid="ignore"):
            ok &= ~np.any(gap < p.headway_m + p.margin_headway_m, axis=1)
    return ok


def predict_leader_constant_accel(leader_state: ArrayLike, params: TrackerParams) -> FloatArray:
    """Leader positions (N, H) at ``t + k dt``, ``k = 1..H``, at constant acceleration.

    The speed ``v0 + a0 t`` is clipped to ``[v_min_mps, v_max_mps]`` (a braking leader stops and
    stays stopped; an accelerating one cruises at the limit), and the position is its exact
    integral. ``leader_state`` (N, 3) must already be in the follower's frame; a row with any
    non-finite entry (no leader) gives a NaN row. The simulator may instead pass the leader's own
    planned trajectory (``TrackerBatchResult.trajectory[..., 0]`` of the leader, shifted one step
    with :func:`shift_plan`), which is exact when the leader runs this tracker.
    """
    x = np.asarray(leader_state, dtype=np.float64)
    if x.ndim != 2 or x.shape[1] != 3:
        raise ValueError(f"leader_state must have shape (N, 3), got {x.shape}")
    t, _ = time_grid(params)
    s0, a0 = x[:, 0:1], x[:, 2:3]
    v0 = np.clip(x[:, 1:2], params.v_min_mps, params.v_max_mps)
    with np.errstate(divide="ignore", invalid="ignore"):
        t_up = (params.v_max_mps - v0) / a0
        t_down = (params.v_min_mps - v0) / a0
        t_c = np.where(a0 > 0, t_up, np.where(a0 < 0, t_down, np.inf))
    v_b = np.where(a0 > 0, params.v_max_mps, np.where(a0 < 0, params.v_min_mps, v0))
    t_e = np.minimum(t[None, :], t_c)
    out = s0 + v0 * t_e + 0.5 * a0 * t_e**2 + v_b * (t[None, :] - t_e)
    out[~np.all(np.isfinite(x), axis=1)] = np.nan
    return np.asarray(out, dtype=np.float64)


def shift_plan(planned_s_m: FloatArray) -> FloatArray:
    """Shift planned positions (N, H) by one control step (drop ``k = 1``, extrapolate the end).

    Use it to turn last tick's plan of a leader into this tick's leader prediction.
    """
    out = np.empty_like(planned_s_m)
    out[:, :-1] = planned_s_m[:, 1:]
    if planned_s_m.shape[1] >= 2:
        out[:, -1] = 2.0 * planned_s_m[:, -1] - planned_s_m[:, -2]
    else:
        out[:, -1] = planned_s_m[:, -1]
    return out


# --------------------------------------------------------------------------------------------
# Explicit fallback law
# --------------------------------------------------------------------------------------------


def fallback_jerk(
    state: FloatArray,
    v_d_mps: float,
    leader_s_m: FloatArray | None,
    params: TrackerParams,
) -> FloatArray:
    """Explicit, conservative jerk (N,) for vehicles the optimiser cannot serve.

    Desired acceleration: track ``v_d`` (gain ``fallback_gain_v_per_s``), but brake (down to
    ``a_min``) when the predicted gap to the leader falls short of ``headway + v * time_gap``;
    never decelerate below ``v_min``. The jerk then tracks that acceleration (gain
    ``fallback_gain_a_per_s``), saturated so that the next acceleration stays in bounds and the
    jerk in its bounds. Non-finite states get zero jerk (hold the current acceleration). It does
    not plan, so it cannot guarantee the headway if the situation is already unrecoverable.
    """
    p = params
    s, v, a = state[:, 0], state[:, 1], state[:, 2]
    s_l1 = v_l = None
    if leader_s_m is not None:
        s_l1 = leader_s_m[:, 0]
        v_l = (leader_s_m[:, 1] - leader_s_m[:, 0]) / p.dt_s if leader_s_m.shape[1] > 1 else v
    with np.errstate(invalid="ignore"):
        u = _fallback_law(s, v, a, v_d_mps, s_l1, v_l, p)
    return np.where(np.all(np.isfinite(state), axis=1), u, 0.0)


def _fallback_law(
    s: FloatArray,
    v: FloatArray,
    a: FloatArray,
    v_d_mps: float,
    s_l1: FloatArray | None,
    v_l: FloatArray | None,
    p: TrackerParams,
) -> FloatArray:
    """The law of :func:`fallback_jerk` given the leader's next position and speed (call it
    under ``np.errstate(invalid="ignore")``: a leader without a prediction is NaN)."""
    a_des = p.fallback_gain_v_per_s * (v_d_mps - v)
    if s_l1 is not None and v_l is not None:
        gap = s_l1 - (s + v * p.dt_s) - p.headway_m
        a_gap = 0.5 * (gap - v * p.fallback_time_gap_s) + (v_l - v)
        # Braking needed to stop within the remaining gap, relative to the leader speed.
        closing = np.maximum(v - v_l, 0.0)
        a_stop = -(closing**2) / (2.0 * np.maximum(gap, 1e-3))
        a_gap = np.minimum(a_gap, a_stop)
        a_gap = np.where(gap <= 0.0, p.a_min_mps2, a_gap)
        a_des = np.where(np.isfinite(a_gap), np.minimum(a_des, a_gap), a_des)
    a_des = np.clip(a_des, p.a_min_mps2, p.a_max_mps2)
    a_des = np.maximum(a_des, -p.fallback_gain_v_per_s * 4.0 * (v - p.v_min_mps))
    u = p.fallback_gain_a_per_s * (a_des - a)
    return _guard_jerk(u, a, p)


def _guard_jerk(u: FloatArray, a: FloatArray, p: TrackerParams) -> FloatArray:
    """Saturate jerk so that ``a + u dt`` stays in the acceleration bounds, then to jerk bounds."""
    u = np.minimum(u, (p.a_max_mps2 - a) / p.dt_s)
    u = np.maximum(u, (p.a_min_mps2 - a) / p.dt_s)
    return np.clip(u, p.jerk_min_mps3, p.jerk_max_mps3)


def _fallback_rollout(
    state: FloatArray, v_d_mps: float, leader_s_m: FloatArray | None, params: TrackerParams
) -> tuple[FloatArray, FloatArray]:
    """Jerk now (N,) and predicted states (N, H, 3) of the fallback law rolled out over H.

    One compiled loop over all fallback vehicles and steps (:mod:`core.tracker_fallback`) when
    numba is installed, else :func:`fallback_rollout_numpy`; the two agree to rounding.
    """
    if not params.compiled_kernels:
        return fallback_rollout_numpy(state, v_d_mps, leader_s_m, params)
    from core import tracker_fallback as tf  # numba is imported only once a vehicle falls back

    if not tf.AVAILABLE:
        return fallback_rollout_numpy(state, v_d_mps, leader_s_m, params)
    p = params
    prm = tf.law_params(
        v_d_mps,
        p.dt_s,
        p.headway_m,
        p.fallback_time_gap_s,
        p.fallback_gain_v_per_s,
        p.fallback_gain_a_per_s,
        p.a_min_mps2,
        p.a_max_mps2,
        p.jerk_min_mps3,
        p.jerk_max_mps3,
        p.v_min_mps,
    )
    return tf.fallback_rollout_compiled(state, leader_s_m, prm, p.horizon_steps)


def fallback_rollout_numpy(
    state: FloatArray, v_d_mps: float, leader_s_m: FloatArray | None, params: TrackerParams
) -> tuple[FloatArray, FloatArray]:
    """Reference roll-out of the fallback law with numpy (one batch of array calls per step).

    The same as calling :func:`fallback_jerk` at every step of the roll-out with the leader's
    remaining prediction, with the leader's positions and speeds sliced once for all steps.
    """
    p = params
    h = p.horizon_steps
    dt = p.dt_s
    traj = np.empty((state.shape[0], h, 3))
    finite = np.all(np.isfinite(state), axis=1)
    u0 = fallback_jerk(state, v_d_mps, leader_s_m, p)
    v_lead = None
    if leader_s_m is not None:
        v_lead = np.empty_like(leader_s_m)
        v_lead[:, :-1] = np.diff(leader_s_m, axis=1) / dt
    x, u = state, u0
    with np.errstate(invalid="ignore"):  # a leader without a prediction is NaN
        for k in range(h):
            x = triple_integrator_step(x, u, dt)
            traj[:, k] = x
            if k + 1 < h:
                s, v, a = x[:, 0], x[:, 1], x[:, 2]
                if leader_s_m is None or v_lead is None:
                    u = _fallback_law(s, v, a, v_d_mps, None, None, p)
                else:
                    # the leader window from step k + 1 (one column left: own speed as its speed)
                    v_l = v_lead[:, k + 1] if k + 2 < h else v
                    u = _fallback_law(s, v, a, v_d_mps, leader_s_m[:, k + 1], v_l, p)
                u = np.where(finite, u, 0.0)
    traj[~finite] = np.nan
    return u0, traj


# --------------------------------------------------------------------------------------------
# Batch tracker
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class TrackerBatchResult:
    """Output of :meth:`BatchTracker.step` for ``N`` vehicles (row order of the inputs).

    ``trajectory`` (N, H, 3) is the applied plan at ``t + k dt``, ``k = 1..H`` (cruise after
    arrival); pass ``trajectory[..., 0]`` (shifted with :func:`shift_plan` next tick, and moved to
    the follower's frame) as the follower's ``leader_s_m``. ``solver_status`` holds
    :class:`TrackerStatus` codes (<= 0) or ``osqp.SolverStatus`` values (>= 1, last solve made).
    ``solve_time_s`` is the OSQP wall time for QP vehicles and the batch time shared equally for
    analytic ones. ``terminal_error`` (N, 3) is the planned ``x(t_kT) - target`` for QP/RELAXED
    vehicles with ``T <= horizon`` (how much of the slot is missed), else 0 (NaN for FALLBACK).
    """

    vehicle_ids: IntArray
    jerk_mps3: FloatArray
    path: IntArray
    solver_status: IntArray
    solve_time_s: FloatArray
    trajectory: FloatArray
    terminal_error: FloatArray


class BatchTracker:
    """Minimum-jerk arrival tracker for a batch of vehicles (a batch of one is a batch).

    Keeps one :class:`core.tracker_qp.VehicleQP` (its QP data and warm-start memory) per vehicle
    id, created the first time that vehicle needs the QP and reused afterwards; :meth:`forget`
    drops it when the vehicle leaves. The OSQP objects are shared by all vehicles
    (:class:`core.tracker_qp.QpSolverPool`, one per cost matrix) and only see vector updates.
    """

    def __init__(self, params: TrackerParams) -> None:
        """Precompute the shared QP structure and the prediction grid for ``params``."""
        self.params = params
        self._structure = QpStructure.build(params.horizon_steps, params.dt_s)
        self._pool = QpSolverPool(self._structure, params)
        self._dense = DenseQpCache(self._structure, params) if params.qp_solver == "daqp" else None
        self._t_state, self._t_jerk = time_grid(params)
        self._basis = plan_basis(self._t_state, self._t_jerk)
        self._qp: dict[int, VehicleQP] = {}
        self._prefer_relaxed: dict[int, bool] = {}
        self._tick = 0

    @property
    def n_solvers(self) -> int:
        """Number of live per-vehicle QP states (data and warm start of each vehicle)."""
        return len(self._qp)

    @property
    def n_pooled_solvers(self) -> int:
        """Number of OSQP objects set up in the shared pool (one per cost matrix used)."""
        return len(self._pool)

    def forget(self, vehicle_id: int) -> None:
        """Drop the solver and memory of a vehicle that left (no error if unknown)."""
        self._qp.pop(int(vehicle_id), None)
        self._prefer_relaxed.pop(int(vehicle_id), None)

    def step(
        self,
        vehicle_ids: ArrayLike,
        state: ArrayLike,
        time_to_go_s: ArrayLike,
        v_d_mps: float,
        leader_s_m: ArrayLike | None = None,
    ) -> TrackerBatchResult:
        """Plan all vehicles for one control tick and return the jerk to apply now.

        Raises ``ValueError`` only for malformed calls (shapes, duplicate ids, ``v_d_mps`` not
        finite or outside the speed bounds). A bad vehicle (non-finite state or ``T``,
        ``T < min_time_to_go_s``, ``s > 0``) is marked ``FALLBACK`` with the reason in
        ``solver_status``; call :func:`validate_inputs` beforehand to get an exception instead.
        """
        t_start = time.perf_counter()
        self._tick += 1
        p = self.params
        h = p.horizon_steps
        x, t_go = _as_batch(state, time_to_go_s)
        ids = np.asarray(vehicle_ids, dtype=np.int64).reshape(-1)
        n = x.shape[0]
        if ids.shape != (n,):
            raise ValueError(f"vehicle_ids must have shape ({n},), got {ids.shape}")
        if np.unique(ids).size != n:
            raise ValueError("vehicle_ids must be unique within a batch")
        _check_v_d(float(v_d_mps), p)
        v_d = float(v_d_mps)
        lead: FloatArray | None = None
        if leader_s_m is not None:
            lead = np.asarray(leader_s_m, dtype=np.float64)
            if lead.shape != (n, h):
                raise ValueError(f"leader_s_m must have shape ({n}, {h}), got {lead.shape}")
            if not np.any(np.isfinite(lead)):
                lead = None

        code = classify_inputs(x, t_go, p)
        jerk = np.zeros(n)
        path = np.zeros(n, dtype=np.int64)  # TrackerPath.ANALYTIC
        status = code.copy()
        solve_time = np.zeros(n)
        term_err = np.zeros((n, 3))

        good = code == 0
        all_good = bool(good.all())
        gi = slice(None) if all_good else np.flatnonzero(good)
        xg = x[gi]
        tg = t_go[gi]
        lg = None if lead is None else lead[gi]
        plan = solve_min_jerk(xg, tg, v_d)
        st_g, u_g = sample_plan(plan, self._basis, self._t_state, self._t_jerk)
        ok = check_plan_constraints(st_g, u_g, tg, v_d, lg, p)
        if all_good:
            traj = st_g  # a view of the batch matmul, no copy
            jerk[:] = u_g[:, 0]
        else:
            traj = np.empty((n, h, 3))
            traj[gi] = st_g
            jerk[gi] = u_g[:, 0]
        t_analytic = time.perf_counter() - t_start

        good_idx = np.flatnonzero(good)
        need_qp = good_idx[~ok]
        fb_mask = ~good
        for j_local in np.flatnonzero(~ok):
            i = int(good_idx[j_local])
            warm = np.concatenate([st_g[j_local].ravel(), u_g[j_local]])
            sol, relaxed = self._solve_qp(
                int(ids[i]), x[i], float(t_go[i]), v_d, None if lead is None else lead[i], warm
            )
            solve_time[i] = sol.solve_time_s
            status[i] = sol.status
            if sol.accepted:
                path[i] = TrackerPath.RELAXED if relaxed else TrackerPath.QP
                jerk[i] = sol.jerk_mps3[0]
                traj[i] = sol.states
                term_err[i] = sol.terminal_error
            else:
                if _is_solved(sol.status):
                    status[i] = TrackerStatus.QP_REJECTED
                fb_mask[i] = True

        if fb_mask.any():
            fi = np.flatnonzero(fb_mask)
            u_fb, traj_fb = _fallback_rollout(
                x[fi], v_d, None if lead is None else lead[fi], p
            )
            jerk[fi] = u_fb
            traj[fi] = traj_fb
            path[fi] = TrackerPath.FALLBACK
            term_err[fi] = np.nan

        jerk = _guard_jerk(jerk, np.where(np.isfinite(x[:, 2]), x[:, 2], 0.0), p)
        n_an = n - need_qp.size - int((~good).sum())
        if n_an > 0:
            solve_time[path == TrackerPath.ANALYTIC] = t_analytic / max(n, 1)
        return TrackerBatchResult(
            vehicle_ids=ids,
            jerk_mps3=jerk,
            path=path,
            solver_status=status,
            solve_time_s=solve_time,
            trajectory=traj,
            terminal_error=term_err,
        )

    def _solve_qp(
        self,
        vid: int,
        x0: FloatArray,
        t_go: float,
        v_d: float,
        lead: FloatArray | None,
        warm: FloatArray,
    ) -> tuple[QpSolution, bool]:
        """Hard terminal first, relaxed if that fails (or first if it failed last tick)."""
        qp = self._qp.get(vid)
        if qp is None:
            if self.params.qp_solver == "daqp":
                qp = DenseVehicleQP(self._structure, self.params, self._pool, self._dense)
            else:
                qp = VehicleQP(self._structure, self.params, self._pool)
            self._qp[vid] = qp
        if lead is not None and not np.any(np.isfinite(lead)):
            lead = None
        can_relax = t_go <= self.params.horizon_s + 1e-9
        order = [False, True] if can_relax else [False]
        if can_relax and self._prefer_relaxed.get(vid, False):
            order = [True, False]
        sol: QpSolution | None = None
        total = 0.0
        for relaxed in order:
            # A hard attempt with the relaxed problem behind it fails fast (its iteration cap).
            cap = self.params.qp_max_iter_hard if can_relax and not relaxed else None
            sol = qp.solve(x0, t_go, v_d, lead, warm, relaxed, self._tick, max_iter=cap)
            total += sol.solve_time_s
            if sol.accepted:
                self._prefer_relaxed[vid] = relaxed and bool(
                    np.any(np.abs(sol.terminal_error) > _RELAX_RECOVERY_TOL)
                )
                break
        assert sol is not None
        return _with_time(sol, total), bool(sol.accepted and relaxed)


#: Terminal error below which a relaxed vehicle tries the hard terminal condition again.
_RELAX_RECOVERY_TOL = 1e-3


def _with_time(sol: QpSolution, total: float) -> QpSolution:
    return QpSolution(
        status=sol.status,
        accepted=sol.accepted,
        jerk_mps3=sol.jerk_mps3,
        states=sol.states,
        terminal_error=sol.terminal_error,
        solve_time_s=total,
    )


def _is_solved(status: int) -> bool:
    return status in (1, 2)


__all__: Sequence[str] = (
    "COMFORT_TRACKER_PARAMS",
    "BatchTracker",
    "MinJerkPlan",
    "TrackerBatchResult",
    "TrackerParams",
    "TrackerPath",
    "TrackerStatus",
    "check_plan_constraints",
    "classify_inputs",
    "fallback_jerk",
    "fallback_rollout_numpy",
    "plan_basis",
    "predict_leader_constant_accel",
    "sample_plan",
    "shift_plan",
    "solve_min_jerk",
    "time_grid",
    "validate_inputs",
)
