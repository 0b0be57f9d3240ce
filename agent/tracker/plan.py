"""Analytic minimum-jerk plan of the arrival tracker (eq. unconstrainedSol), its sampling on
the prediction grid, the constraint check of a plan and the leader prediction.

Used by :class:`agent.tracker.batch.BatchTracker`; arrays over the whole batch, no loop per vehicle.
Times on the prediction grid are ``t + k dt`` for ``k = 1..H`` (states) and ``k = 0..H-1``
(jerk).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike, NDArray

from agent.arrays import FloatArray
from agent.tracker.dynamics import StateIndex

if TYPE_CHECKING:
    from agent.tracker.params import TrackerParams


# Scaled inverse of the 3x3 system that maps a jerk polynomial u = alpha + beta t + gamma t^2 to the
# terminal-state deficit (see solve_min_jerk). Exact integers.
_MIN_JERK_INV = np.array(
    [[3.0, -24.0, 60.0], [-24.0, 168.0, -360.0], [30.0, -180.0, 360.0]], dtype=np.float64
)
_MIN_JERK_INV_T = _MIN_JERK_INV.T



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
    short = (plan.time_to_go_s < t_state_s[-1]).nonzero()[0]  # flatnonzero without wrappers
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
    are not validated here (see :func:`agent.tracker.batch.validate_inputs`).
    """
    s0 = state[:, StateIndex.S]
    v0 = state[:, StateIndex.V]
    a0 = state[:, StateIndex.A]
    t = time_to_go_s
    # Deficit between the required final state and the zero-jerk free response at T.
    d_a = -a0
    d_v = v_d_mps - (v0 + a0 * t)
    d_s = -(s0 + v0 * t + 0.5 * a0 * t * t)
    t2 = t**2
    rhs = np.empty((state.shape[0], 3))  # np.stack's columns, without its cost for a few rows
    np.divide(d_a, t, out=rhs[:, 0])
    np.divide(d_v, t2, out=rhs[:, 1])
    np.divide(d_s, t**3, out=rhs[:, 2])
    sol = rhs @ _MIN_JERK_INV_T  # (alpha, beta T, gamma T^2)
    coeffs = np.empty((state.shape[0], 6))
    np.divide(-2.0 * sol[:, 2], t2, out=coeffs[:, 0])  # c1 = -2 gamma
    np.divide(sol[:, 1], t, out=coeffs[:, 1])  # c2 = beta
    np.negative(sol[:, 0], out=coeffs[:, 2])  # c3 = -alpha
    coeffs[:, 3:] = state[:, ::-1]  # c4, c5, c6 = a0, v0, s0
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
    # the bounds of (speed, acceleration, jerk) below and above: one comparison per side for
    # the three (a batch is one or two vehicles onboard: each numpy call counts)
    lo_bound = np.array((min(p.v_min_mps + p.margin_v_mps, v_d_mps),
                         p.a_min_mps2 + p.margin_a_mps2, p.jerk_min_mps3))
    hi_bound = np.array((max(p.v_max_mps - p.margin_v_mps, v_d_mps),
                         p.a_max_mps2 - p.margin_a_mps2, p.jerk_max_mps3))
    n = states.shape[0]
    lo = np.empty((n, 3))
    hi = np.empty((n, 3))
    np.minimum.reduce(states[:, :, 1:], axis=1, out=lo[:, :2])  # speed, acceleration
    np.maximum.reduce(states[:, :, 1:], axis=1, out=hi[:, :2])
    np.minimum.reduce(jerk, axis=1, out=lo[:, 2])
    np.maximum.reduce(jerk, axis=1, out=hi[:, 2])
    ok = np.logical_and.reduce((lo >= lo_bound) & (hi <= hi_bound), axis=1)
    if leader_s_m is not None:
        # a comparison with NaN (no leader) is False and raises no floating-point warning
        short = (leader_s_m - states[:, :, 0]) < p.headway_m + p.margin_headway_m
        if not p.check_headway_after_arrival:
            t_state, _ = time_grid(p)
            short &= t_state[None, :] <= time_to_go_s[:, None] + 1e-9
        ok &= ~np.logical_or.reduce(short, axis=1)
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

