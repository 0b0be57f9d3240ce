"""Discretised, constrained minimum-jerk problem (eqs. optimalControlProblem, ineqConstraints).

The problem both QP backends solve (:mod:`agent.tracker.osqp_qp` with OSQP,
:mod:`agent.tracker.dense_qp`
with DAQP): its fixed sparsity pattern and roll-out matrices (:class:`QpStructure`), the closed-form
tail cost, the terminal target, and the solution type. No solver is imported here.

Decision vector (``H`` = horizon steps, ``dt`` = control step)::

    z = [x_1, ..., x_H, u_0, ..., u_{H-1}]      x_k = (s_m, v_mps, a_mps2) at t + k dt

Cost (exact for a zero-order-hold jerk)::

    1/2 sum_k dt u_k^2                 integrated squared jerk, eq. optimalControlProblem
  + 1/2 (x_H - xi)' Q_tail (x_H - xi)  only if T > horizon (see below)
  + 1/2 (x_kT - r)' W (x_kT - r)       only when the terminal condition is relaxed

Constraints (rows of ``A``):

* dynamics ``x_{k+1} = A_d x_k + B_d u_k`` with the exact ZOH matrices of
  :func:`agent.tracker.dynamics.discrete_matrices` (3H equality rows, ``x_0`` enters ``l = u``
  only);
* state box on every ``x_k`` (3H rows): ``s_k <= s_leader_k - S`` (headway), ``v`` and ``a`` bounds;
  at the arrival step ``k_T`` the box collapses to the terminal condition ``l = u = r`` (hard mode);
* jerk box on every ``u_k`` (H rows).

Horizon handling:

* ``T <= horizon``: arrival step ``k_T = ceil(T / dt)``; the target ``r`` is the arrival state
  ``(0, v_d, 0)`` of eq. finalTimeCondition carried forward at cruise to the grid point,
  ``r = (v_d (k_T dt - T), v_d, 0)``. After ``k_T`` only the jerk cost acts, so the vehicle cruises
  at ``v_d`` unless a constraint (headway) makes it brake.
* ``T > horizon``: no terminal equality inside the horizon. The tail ``[t_H, t + T]`` is replaced by
  its exact unconstrained minimum-jerk cost-to-go, ``1/2 d' G(T_r)^-1 d`` with
  ``d = (0, v_d, 0) - Phi(T_r) x_H`` and ``G`` the controllability Gramian over the remaining time
  ``T_r = T - horizon``. Without active constraints the QP optimum is then the analytic plan
  (up to the ZOH discretisation): it tracks the plan's state at the horizon end softly, with the
  curvature of the true problem. ``T_r`` is floored at ``tail_min_s`` to keep the weights bounded
  when ``T`` is just above the horizon, and the curvature (not the centre) is evaluated at ``T_r``
  rounded on a geometric grid of ratio ``1 + tail_curvature_step`` so that ``P`` takes one value
  per grid point (one pooled solver each).
"""


from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from agent.arrays import FloatArray
from agent.tracker.dynamics import discrete_matrices

if TYPE_CHECKING:
    import scipy.sparse as spa

    from agent.tracker.params import TrackerParams


#: Status code used when the solver raised instead of returning a status (never seen in practice).
SOLVER_EXCEPTION_STATUS = -10
#: Absolute tolerance used when a QP solution is re-checked against the true (untightened) bounds.
POST_CHECK_TOL = 1e-7


def inverse_gramian(t_s: float) -> FloatArray:
    """Inverse controllability Gramian of the triple integrator over ``t_s`` [s] (closed form).

    ``d' G^-1 d`` is the minimum of ``int u^2`` that moves the free response by ``d``.
    """
    t = t_s
    return np.array(
        [
            [720.0 / t**5, -360.0 / t**4, 60.0 / t**3],
            [-360.0 / t**4, 192.0 / t**3, -36.0 / t**2],
            [60.0 / t**3, -36.0 / t**2, 9.0 / t],
        ]
    )


def free_response_matrix(t_s: float) -> FloatArray:
    """State transition ``Phi(t)`` of the triple integrator under zero jerk."""
    return np.array([[1.0, t_s, t_s**2 / 2.0], [0.0, 1.0, t_s], [0.0, 0.0, 1.0]])


@functools.lru_cache(maxsize=512)
def _tail_curvature_cached(t_s: float) -> FloatArray:
    phi = free_response_matrix(t_s)
    out = phi.T @ inverse_gramian(t_s) @ phi
    out.setflags(write=False)
    return out


def tail_curvature(t_s: float) -> FloatArray:
    """Tail cost curvature ``Phi(T)' G(T)^-1 Phi(T)`` (3, 3) over the remaining time ``t_s``."""
    return _tail_curvature_cached(float(t_s))


@dataclass(frozen=True)
class QpStructure:
    """Fixed sparsity pattern and constant data shared by every vehicle's QP.

    The sparse ``P`` and ``A`` of the OSQP path (:attr:`p_template`, :attr:`a_matrix`) are
    built on first use, so that the DAQP path (and the onboard agent) never imports scipy."""

    horizon_steps: int
    dt_s: float
    p_indices: NDArray[np.int64]  # CSC row indices of P's pattern
    p_indptr: NDArray[np.int64]  # CSC column pointers of P's pattern
    p_diag_pos: NDArray[np.int64]  # data index of P[j, j] for state variable j (0..3H-1)
    p_tail_pos: NDArray[np.int64]  # (3, 3) data index of P[x_H block], upper triangle, -1 below
    phi_stack: FloatArray  # (3H, 3): x_k = Phi_k x0 + Gamma_k u
    gamma_stack: FloatArray  # (3H, H)
    a_d: FloatArray
    n_var: int
    n_con: int

    @functools.cached_property
    def p_template(self) -> spa.csc_matrix:
        """``P`` (upper triangle, explicit zeros kept): diagonal on every state (zero unless
        relaxed), dense 3x3 on ``x_H``, ``dt`` on the jerks."""
        import scipy.sparse as spa

        n = self.n_var
        data = np.zeros(self.p_indices.size)
        data[-self.horizon_steps:] = self.dt_s
        return spa.csc_matrix((data, self.p_indices, self.p_indptr), shape=(n, n))

    @functools.cached_property
    def a_matrix(self) -> spa.csc_matrix:
        """``A``: dynamics, state box, jerk box (``7 H`` rows)."""
        import scipy.sparse as spa

        h = self.horizon_steps
        nx = 3 * h
        a_d, b_d = discrete_matrices(self.dt_s)
        eye_h = spa.identity(h, format="csc")
        shift = spa.diags([np.ones(h - 1)], [-1], shape=(h, h), format="csc")
        dyn_x = spa.kron(eye_h, spa.identity(3)) - spa.kron(shift, spa.csc_matrix(a_d))
        dyn_u = -spa.kron(eye_h, spa.csc_matrix(b_d.reshape(3, 1)))
        a_matrix = spa.vstack(
            [
                spa.hstack([dyn_x, dyn_u]),
                spa.hstack([spa.identity(nx), spa.csc_matrix((nx, h))]),
                spa.hstack([spa.csc_matrix((h, nx)), eye_h]),
            ],
            format="csc",
        )
        a_matrix.sort_indices()
        assert a_matrix.shape == (self.n_con, self.n_var)
        return a_matrix

    @classmethod
    def build(cls, horizon_steps: int, dt_s: float) -> QpStructure:
        """The pattern of ``P`` and the roll-out matrices for ``H`` steps (``P`` and ``A``
        themselves on first use)."""
        h = horizon_steps
        nx = 3 * h
        n = nx + h
        a_d, b_d = discrete_matrices(dt_s)

        # ---- P: diagonal on every state (zero unless relaxed), dense 3x3 on x_H, dt on jerks.
        indptr = [0]
        indices: list[int] = []
        diag_pos = np.empty(nx, dtype=np.int64)
        tail_pos = -np.ones((3, 3), dtype=np.int64)
        for col in range(n):
            if col < nx - 3 or col >= nx:
                if col < nx:
                    diag_pos[col] = len(indices)
                indices.append(col)
            else:
                c = col - (nx - 3)
                for r in range(c + 1):
                    if r == c:
                        diag_pos[col] = len(indices)
                    tail_pos[r, c] = len(indices)
                    indices.append(nx - 3 + r)
            indptr.append(len(indices))

        # ---- Exact roll-out x_k = A^k x0 + sum_j A^{k-1-j} B u_j, for re-checking a solution.
        phi = np.zeros((h, 3, 3))
        gamma = np.zeros((h, 3, h))
        ak = np.eye(3)
        for k in range(h):
            ak = a_d @ ak
            phi[k] = ak
        powers = [np.eye(3)]
        for _ in range(h):
            powers.append(a_d @ powers[-1])
        for k in range(h):  # state x_{k+1}
            for j in range(k + 1):
                gamma[k, :, j] = powers[k - j] @ b_d
        return cls(
            horizon_steps=h,
            dt_s=dt_s,
            p_indices=np.asarray(indices, dtype=np.int64),
            p_indptr=np.asarray(indptr, dtype=np.int64),
            p_diag_pos=diag_pos,
            p_tail_pos=tail_pos,
            phi_stack=phi.reshape(3 * h, 3),
            gamma_stack=gamma.reshape(3 * h, h),
            a_d=a_d,
            n_var=n,
            n_con=7 * h,  # dynamics (3H), state box (3H), jerk box (H): a_matrix's rows
        )

    def rollout(self, x0: FloatArray, jerk: FloatArray) -> FloatArray:
        """Exact states ``(H, 3)`` at ``t + k dt`` (k = 1..H) from ``x0`` (3,) under ``jerk``."""
        return (self.phi_stack @ x0 + self.gamma_stack @ jerk).reshape(self.horizon_steps, 3)


@dataclass(frozen=True)
class QpSolution:
    """Result of one QP solve for one vehicle."""

    status: int  # osqp.SolverStatus value, or SOLVER_EXCEPTION_STATUS
    accepted: bool  # solved and re-checked against the true bounds
    jerk_mps3: FloatArray  # (H,)
    states: FloatArray  # (H, 3) exact roll-out of ``jerk_mps3``
    terminal_error: FloatArray  # (3,) x(k_T) - r, zeros when T > horizon
    solve_time_s: float



def arrival_target(
    time_to_go_s: float, v_d_mps: float, horizon_steps: int, dt_s: float
) -> tuple[int, FloatArray]:
    """Arrival step ``k_T = ceil(T / dt)`` (1..H) and its target ``r = (v_d (k_T dt - T), v_d, 0)``
    (the arrival state carried forward at cruise to the grid point), for ``T <= horizon``."""
    k_t = min(horizon_steps, max(1, math.ceil(time_to_go_s / dt_s - 1e-9)))
    target = np.zeros(3)
    target[0] = v_d_mps * (k_t * dt_s - time_to_go_s)
    target[1] = v_d_mps
    return k_t, target


def tail_cost(
    time_to_go_s: float, v_d_mps: float, horizon_s: float, params: TrackerParams
) -> tuple[int, FloatArray, FloatArray]:
    """Tail cost ``1/2 (x_H - xi)' Q (x_H - xi)`` of ``T > horizon``: its grid index, ``Q`` and
    ``xi``.

    ``xi = Phi^-1 (0, v_d, 0) = (-v_d T_r, v_d, 0)`` exactly; ``Q = Phi' G^-1 Phi`` at ``T_r``
    rounded on a geometric grid, so that ``P`` (and the KKT factorisation) takes one value per grid
    point (the index: one pooled solver or cached Hessian each; the bits of ``T_r`` when the
    curvature is exact).
    """
    p = params
    t_r = max(time_to_go_s - horizon_s, p.tail_min_s)
    t_q = t_r
    if p.tail_curvature_step > 0.0:
        g = math.log1p(p.tail_curvature_step)
        grid_i = round(math.log(t_r) / g)
        t_q = max(math.exp(grid_i * g), p.tail_min_s)
    else:
        grid_i = int(np.float64(t_r).view(np.int64))  # exact curvature: one P per T_r
    xi = np.array([-v_d_mps * t_r, v_d_mps, 0.0])
    return grid_i, tail_curvature(t_q), xi


def headway_upper_bound(
    leader_s_m: FloatArray,
    time_to_go_s: float,
    t_grid_s: NDArray[np.floating[Any]],
    params: TrackerParams,
    absent: float,
) -> FloatArray:
    """Tightened headway bound ``s_k <= s_leader_k - S - margin`` (H,) on the state grid
    ``t_grid_s``: ``absent`` (a solver's infinity, also the cap) where the leader prediction is NaN
    or, without ``check_headway_after_arrival``, after ``t + T``."""
    p = params
    ub_s = leader_s_m - (p.headway_m + p.margin_headway_m)
    ub_s[np.isnan(ub_s)] = absent
    if not p.check_headway_after_arrival:
        ub_s[t_grid_s > time_to_go_s + 1e-9] = absent
    return np.minimum(ub_s, absent)
