"""Discretised, constrained minimum-jerk problem (eqs. optimalControlProblem, ineqConstraints).

One OSQP solver per vehicle, built once with a fixed sparsity pattern and then only updated
(``update(q=, l=, u=, Px=)`` and ``warm_start(x=)``) each control tick, following the lifecycle of
osqp-python's ``examples/update_vectors.py``. This module is used by :mod:`core.tracker`; it does
no I/O and imports numpy/scipy/osqp only.

Decision vector (``H`` = horizon steps, ``dt`` = control step)::

    z = [x_1, ..., x_H, u_0, ..., u_{H-1}]      x_k = (s_m, v_mps, a_mps2) at t + k dt

Cost (exact for a zero-order-hold jerk)::

    1/2 sum_k dt u_k^2                 integrated squared jerk, eq. optimalControlProblem
  + 1/2 (x_H - xi)' Q_tail (x_H - xi)  only if T > horizon (see below)
  + 1/2 (x_kT - r)' W (x_kT - r)       only when the terminal condition is relaxed

Constraints (rows of ``A``):

* dynamics ``x_{k+1} = A_d x_k + B_d u_k`` with the exact ZOH matrices of
  :func:`core.dynamics.discrete_matrices` (3H equality rows, ``x_0`` enters ``l = u`` only);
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
  rounded on a geometric grid of ratio ``1 + tail_curvature_step`` so that ``P`` changes, and OSQP
  refactors, only every few ticks.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import osqp
import scipy.sparse as spa
from numpy.typing import NDArray

from core.dynamics import discrete_matrices

if TYPE_CHECKING:
    from core.tracker_params import TrackerParams

FloatArray = NDArray[np.float64]

#: Status code used when OSQP raised instead of returning a status (never seen in practice).
SOLVER_EXCEPTION_STATUS = -10
_SOLVED = int(osqp.SolverStatus.OSQP_SOLVED)
_SOLVED_INACCURATE = int(osqp.SolverStatus.OSQP_SOLVED_INACCURATE)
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


@dataclass(frozen=True)
class QpStructure:
    """Fixed sparsity pattern and constant data shared by every vehicle's QP."""

    horizon_steps: int
    dt_s: float
    p_template: spa.csc_matrix
    a_matrix: spa.csc_matrix
    p_diag_pos: NDArray[np.int64]  # data index of P[j, j] for state variable j (0..3H-1)
    p_tail_pos: NDArray[np.int64]  # (3, 3) data index of P[x_H block], upper triangle, -1 below
    phi_stack: FloatArray  # (3H, 3): x_k = Phi_k x0 + Gamma_k u
    gamma_stack: FloatArray  # (3H, H)
    a_d: FloatArray
    n_var: int
    n_con: int

    @classmethod
    def build(cls, horizon_steps: int, dt_s: float) -> QpStructure:
        """Build ``P`` (upper triangle, explicit zeros kept) and ``A`` for ``H`` steps."""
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
        data = np.zeros(len(indices))
        data[-h:] = dt_s
        p_template = spa.csc_matrix(
            (data, np.asarray(indices, dtype=np.int64), np.asarray(indptr, dtype=np.int64)),
            shape=(n, n),
        )

        # ---- A: dynamics, state box, jerk box.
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
            p_template=p_template,
            a_matrix=a_matrix,
            p_diag_pos=diag_pos,
            p_tail_pos=tail_pos,
            phi_stack=phi.reshape(3 * h, 3),
            gamma_stack=gamma.reshape(3 * h, h),
            a_d=a_d,
            n_var=n,
            n_con=a_matrix.shape[0],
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


class VehicleQP:
    """The constrained minimum-jerk QP of one vehicle: one OSQP object, set up once, updated after.

    Warm start: the previous tick's accepted solution shifted by one step (primal and dual), which
    is the standard receding-horizon warm start; on the first solve, or after a rejected one, the
    analytic plan sampled on the grid (``warm_z``) is used, as the paper proposes.
    """

    def __init__(self, structure: QpStructure, params: TrackerParams) -> None:
        """Set up OSQP once with the fixed sparsity of ``structure``; data changes per tick."""
        self._st = structure
        self._p = params
        h = structure.horizon_steps
        self._h = h
        self._nx = 3 * h
        self._t_grid = structure.dt_s * np.arange(1, h + 1)
        self._l = np.zeros(structure.n_con)
        self._u = np.zeros(structure.n_con)
        self._l[3 * h : 6 * h] = -np.inf
        self._u[3 * h : 6 * h] = np.inf
        self._l[6 * h :] = params.jerk_min_mps3
        self._u[6 * h :] = params.jerk_max_mps3
        self._px = structure.p_template.data.copy()
        self._px_applied = self._px.copy()
        self._tail_pos = structure.p_tail_pos[np.triu_indices(3)]
        self._triu = np.triu_indices(3)
        self._relax_w = np.array(
            [params.relaxed_weight_s, params.relaxed_weight_v, params.relaxed_weight_a]
        )
        self._q = np.zeros(structure.n_var)
        self._last_z: FloatArray | None = None
        self._last_y: FloatArray | None = None
        self._last_tick = -10
        self._max_iter = params.qp_max_iter_cold
        self.last_iterations = 0
        self._solver = osqp.OSQP()
        self._solver.setup(
            structure.p_template,
            self._q,
            structure.a_matrix,
            self._l,
            self._u,
            verbose=False,
            eps_abs=params.qp_eps_abs,
            eps_rel=params.qp_eps_rel,
            max_iter=params.qp_max_iter_cold,
            polishing=params.qp_polish,
            warm_starting=True,
            adaptive_rho_interval=params.qp_adaptive_rho_interval,
            rho=params.qp_rho,
            check_termination=params.qp_check_termination,
        )
        self.n_solves = 0

    def _previous_solution(self, tick: int) -> tuple[FloatArray, FloatArray] | None:
        """Last accepted solution: as is if from this tick, advanced one step if from the previous
        tick (last step at zero jerk), else None."""
        if self._last_z is None or self._last_y is None:
            return None
        z, y = self._last_z, self._last_y
        if self._last_tick == tick:
            return z, y
        if self._last_tick != tick - 1:
            return None
        h, nx = self._h, self._nx
        zs = np.empty_like(z)
        zs[: nx - 3] = z[3:nx]
        zs[nx - 3 : nx] = self._st.a_d @ z[nx - 3 : nx]
        zs[nx:-1] = z[nx + 1 :]
        zs[-1] = 0.0
        ys = np.empty_like(y)
        for lo, hi, w in ((0, nx, 3), (nx, 2 * nx, 3), (2 * nx, 2 * nx + h, 1)):
            ys[lo : hi - w] = y[lo + w : hi]
            ys[hi - w : hi] = 0.0
        return zs, ys

    def solve(
        self,
        x0: FloatArray,
        time_to_go_s: float,
        v_d_mps: float,
        leader_s_m: FloatArray | None,
        warm_z: FloatArray | None,
        relaxed: bool,
        tick: int = 0,
        max_iter: int | None = None,
    ) -> QpSolution:
        """Solve the QP from ``x0`` (3,) for arrival in ``time_to_go_s``; never raises.

        ``leader_s_m`` (H,) is the leader's predicted position at ``t + k dt`` (``k = 1..H``) in
        this vehicle's frame, NaN entries unconstrained. ``warm_z`` (4H,) is the analytic plan on
        the grid, used as primal warm start when there is no previous solution. ``relaxed`` replaces
        the hard terminal condition by a quadratic penalty (only when ``time_to_go_s <= horizon``).
        ``tick`` is the caller's control-tick counter, used to decide whether the last accepted
        solution can warm-start this solve (same tick: as is; previous tick: shifted).
        ``max_iter`` lowers the iteration cap of this solve (e.g. ``qp_max_iter_hard``).
        """
        t0 = time.perf_counter()
        st, p = self._st, self._p
        h, dt, nx = self._h, st.dt_s, self._nx
        l_vec, u_vec, q, px = self._l, self._u, self._q, self._px

        # Dynamics: x_1 - B u_0 = A x_0.
        ax0 = st.a_d @ x0
        l_vec[0:3] = ax0
        u_vec[0:3] = ax0

        # State box with tightened bounds (the QP keeps a small margin from the true limits).
        box_l = l_vec[nx : 2 * nx].reshape(h, 3)
        box_u = u_vec[nx : 2 * nx].reshape(h, 3)
        box_l[:, 0] = -np.inf
        box_l[:, 1] = min(p.v_min_mps + p.margin_v_mps, v_d_mps)
        box_u[:, 1] = max(p.v_max_mps - p.margin_v_mps, v_d_mps)
        box_l[:, 2] = p.a_min_mps2 + p.margin_a_mps2
        box_u[:, 2] = p.a_max_mps2 - p.margin_a_mps2
        if leader_s_m is None:
            box_u[:, 0] = np.inf
        else:
            ub_s = leader_s_m - (p.headway_m + p.margin_headway_m)
            ub_s[np.isnan(ub_s)] = np.inf
            if not p.check_headway_after_arrival:
                ub_s[self._t_grid > time_to_go_s + 1e-9] = np.inf
            box_u[:, 0] = ub_s

        px[st.p_diag_pos] = 0.0
        px[self._tail_pos] = 0.0
        q[:] = 0.0
        k_t = -1
        target = np.zeros(3)
        horizon_s = h * dt
        if time_to_go_s <= horizon_s + 1e-9:
            k_t = min(h, max(1, math.ceil(time_to_go_s / dt - 1e-9)))
            target[0] = v_d_mps * (k_t * dt - time_to_go_s)
            target[1] = v_d_mps
            lo = 3 * (k_t - 1)
            if relaxed:
                px[st.p_diag_pos[lo : lo + 3]] = self._relax_w
                q[lo : lo + 3] = -self._relax_w * target
            else:
                l_vec[nx + lo : nx + lo + 3] = target
                u_vec[nx + lo : nx + lo + 3] = target
        else:
            # Tail cost 1/2 (x_H - xi)' Q (x_H - xi): xi = Phi^-1 (0, v_d, 0) = (-v_d T_r, v_d, 0)
            # exactly; Q = Phi' G^-1 Phi at T_r rounded on a geometric grid, so that P (and the
            # KKT factorisation) changes only every few ticks instead of every tick.
            t_r = max(time_to_go_s - horizon_s, p.tail_min_s)
            t_q = t_r
            if p.tail_curvature_step > 0.0:
                g = math.log1p(p.tail_curvature_step)
                t_q = max(math.exp(round(math.log(t_r) / g) * g), p.tail_min_s)
            phi = free_response_matrix(t_q)
            q_tail = phi.T @ inverse_gramian(t_q) @ phi
            px[self._tail_pos] = q_tail[self._triu]
            xi = np.array([-v_d_mps * t_r, v_d_mps, 0.0])
            q[nx - 3 : nx] = -(q_tail @ xi)

        jerk = np.full(h, np.nan)
        states = np.full((h, 3), np.nan)
        status = SOLVER_EXCEPTION_STATUS
        solver = self._solver
        try:
            if np.array_equal(px, self._px_applied):
                solver.update(q=q, l=l_vec, u=u_vec)
            else:  # new cost curvature: same sparsity, OSQP refactors the KKT matrix
                solver.update(q=q, l=l_vec, u=u_vec, Px=px)
                self._px_applied[:] = px
            previous = self._previous_solution(tick)
            cap = p.qp_max_iter if previous is not None else p.qp_max_iter_cold
            if max_iter is not None:
                cap = min(cap, max_iter)
            if cap != self._max_iter:
                solver.update_settings(max_iter=cap)
                self._max_iter = cap
            if previous is not None:
                solver.warm_start(x=previous[0], y=previous[1])
            elif warm_z is not None and np.all(np.isfinite(warm_z)):
                solver.warm_start(x=warm_z, y=np.zeros(st.n_con))
            res = solver.solve(raise_error=False)
            status = int(res.info.status_val)
            self.last_iterations = int(res.info.iter)
            self.n_solves += 1
            if status == _SOLVED or status == _SOLVED_INACCURATE:
                z = np.array(res.x, dtype=np.float64)
                jerk = np.clip(z[nx:], p.jerk_min_mps3, p.jerk_max_mps3)
                states = st.rollout(x0, jerk)
        except Exception:  # noqa: BLE001 - the control loop must never see a solver exception
            status = SOLVER_EXCEPTION_STATUS

        accepted = bool(np.isfinite(jerk[0])) and self._post_check(
            states, leader_s_m, time_to_go_s, v_d_mps
        )
        if accepted:
            self._last_z = z
            self._last_y = np.array(res.y, dtype=np.float64)
            self._last_tick = tick
        term_err = states[k_t - 1] - target if k_t > 0 else np.zeros(3)
        return QpSolution(
            status=status,
            accepted=accepted,
            jerk_mps3=jerk,
            states=states,
            terminal_error=term_err,
            solve_time_s=time.perf_counter() - t0,
        )

    def _post_check(
        self,
        states: FloatArray,
        leader_s_m: FloatArray | None,
        time_to_go_s: float,
        v_d_mps: float,
    ) -> bool:
        """Re-check the exact roll-out against the true (untightened) bounds."""
        p = self._p
        if not np.all(np.isfinite(states)):
            return False
        tol = POST_CHECK_TOL
        v, a = states[:, 1], states[:, 2]
        if v.min() < min(p.v_min_mps, v_d_mps) - tol or v.max() > max(p.v_max_mps, v_d_mps) + tol:
            return False
        if a.min() < p.a_min_mps2 - tol or a.max() > p.a_max_mps2 + tol:
            return False
        if leader_s_m is not None:
            gap = leader_s_m - states[:, 0] - p.headway_m
            if not p.check_headway_after_arrival:
                gap = np.where(self._t_grid <= time_to_go_s + 1e-9, gap, np.nan)
            if np.any(gap < -tol):
                return False
        return True
