"""Discretised, constrained minimum-jerk problem (eqs. optimalControlProblem, ineqConstraints).

OSQP solvers shared by all vehicles, one per value of the cost matrix ``P`` (:class:`QpSolverPool`),
each built once with a fixed sparsity pattern and then only updated (``update(q=, l=, u=)``, never
a matrix, and ``warm_start(x=, y=)`` from the vehicle's own last solution) each control tick,
following the lifecycle of osqp-python's ``examples/update_vectors.py``. This module is used by
:mod:`core.tracker`; it does no I/O and imports numpy/scipy/osqp only.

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
  rounded on a geometric grid of ratio ``1 + tail_curvature_step`` so that ``P`` takes one value
  per grid point (one pooled solver each).
"""

from __future__ import annotations

import functools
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


#: OSQP's infinity: bounds beyond it are treated as absent (``osqp.constant("OSQP_INFTY")``).
OSQP_INFTY = 1e30


class _OsqpHandle:
    """One OSQP object with a fixed ``P`` and ``A``: only vectors, warm starts and the iteration
    cap change after setup.

    The calls go to osqp-python's native solver object when it exposes one (``OSQP._solver``,
    osqp >= 1.0): its public ``solve`` builds a namespace of every info field on each call, which
    costs more than the native solve of these small problems. The public API is used otherwise.
    """

    def __init__(self, p_matrix: spa.csc_matrix, structure: QpStructure, params: TrackerParams):
        n_con = structure.n_con
        self.solver = osqp.OSQP()
        self.solver.setup(
            p_matrix,
            np.zeros(structure.n_var),
            structure.a_matrix,
            np.full(n_con, -OSQP_INFTY),
            np.full(n_con, OSQP_INFTY),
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
        self.max_iter = params.qp_max_iter_cold
        native = getattr(self.solver, "_solver", None)
        self._native = native if hasattr(native, "update_data_vec") else None

    def set_max_iter(self, cap: int) -> None:
        if cap != self.max_iter:
            self.solver.update_settings(max_iter=cap)
            self.max_iter = cap

    def solve(
        self, q: FloatArray, l_vec: FloatArray, u_vec: FloatArray, x: FloatArray, y: FloatArray
    ) -> tuple[int, int, FloatArray, FloatArray]:
        """Set the vectors (bounds within ``+-OSQP_INFTY``) and the warm start, then solve.

        Returns the status, the iteration count and copies of the primal and dual solutions.
        """
        nat = self._native
        if nat is None:
            self.solver.update(q=q, l=l_vec, u=u_vec)
            self.solver.warm_start(x=x, y=y)
            res = self.solver.solve(raise_error=False)
            info = res.info
            return int(info.status_val), int(info.iter), np.array(res.x), np.array(res.y)
        nat.update_data_vec(q=q, l=l_vec, u=u_vec)
        nat.warm_start(x, y)
        nat.solve()
        info = nat.info
        sol = nat.solution
        return int(info.status_val), int(info.iter), np.array(sol.x), np.array(sol.y)


class QpSolverPool:
    """OSQP objects shared by every vehicle, one per cost matrix ``P`` (vectors-only updates).

    ``P`` takes few values: the hard terminal condition enters only the bounds (one ``P``), the
    relaxed terminal penalty sits on the arrival step ``k_T`` (one ``P`` per ``k_T <= H``), and the
    tail cost of ``T > horizon`` is evaluated on a geometric grid of remaining times (one ``P`` per
    grid point). Each is set up (and its KKT matrix factorised) the first time it is needed, and
    from then on each solve only updates ``q, l, u`` and warm-starts from the vehicle's own last
    solution, so no solve refactors for a change of ``P``. (OSQP still refactors when its adaptive
    ``rho`` moves.)
    """

    def __init__(self, structure: QpStructure, params: TrackerParams) -> None:
        """An empty pool for ``structure`` and the OSQP settings of ``params``."""
        self._st = structure
        self._p = params
        self._handles: dict[tuple[int, int], _OsqpHandle] = {}

    def __len__(self) -> int:
        """Number of OSQP objects set up so far."""
        return len(self._handles)

    def get(self, key: tuple[int, int], px: FloatArray) -> _OsqpHandle:
        """The solver for ``key`` (``px`` is its ``P`` data, used only on first set-up)."""
        h = self._handles.get(key)
        if h is None:
            pm = self._st.p_template.copy()
            pm.data = px.copy()
            h = _OsqpHandle(pm, self._st, self._p)
            self._handles[key] = h
        return h


#: Pool keys: (kind, index). Kind 0 hard terminal (index 0), 1 relaxed at k_T, 2 tail grid point.
_KEY_HARD, _KEY_RELAXED, _KEY_TAIL = 0, 1, 2


class VehicleQP:
    """The constrained minimum-jerk QP of one vehicle: its data and warm-start memory.

    The OSQP objects come from a :class:`QpSolverPool` (the tracker shares one among all its
    vehicles; without one the vehicle gets a private pool). Each solve only updates the vectors
    ``q, l, u`` of the pool's solver for this problem's ``P``.

    Warm start: the previous tick's accepted solution shifted by one step (primal and dual), which
    is the standard receding-horizon warm start; on the first solve, or after a rejected one, the
    analytic plan sampled on the grid (``warm_z``) is used, as the paper proposes.
    """

    def __init__(
        self, structure: QpStructure, params: TrackerParams, pool: QpSolverPool | None = None
    ) -> None:
        """Per-vehicle data for the fixed sparsity of ``structure``; solvers from ``pool``."""
        self._st = structure
        self._p = params
        self._pool = pool if pool is not None else QpSolverPool(structure, params)
        h = structure.horizon_steps
        self._h = h
        self._nx = 3 * h
        self._t_grid = structure.dt_s * np.arange(1, h + 1)
        self._l = np.zeros(structure.n_con)
        self._u = np.zeros(structure.n_con)
        self._l[6 * h :] = params.jerk_min_mps3
        self._u[6 * h :] = params.jerk_max_mps3
        # Constant parts of the state box (tightened bounds), written into l/u per solve.
        self._box_l0 = np.empty((h, 3))
        self._box_u0 = np.empty((h, 3))
        self._box_l0[:, 0] = -OSQP_INFTY
        self._box_l0[:, 2] = params.a_min_mps2 + params.margin_a_mps2
        self._box_u0[:, 2] = params.a_max_mps2 - params.margin_a_mps2
        self._px = structure.p_template.data.copy()
        self._tail_pos = structure.p_tail_pos[np.triu_indices(3)]
        self._triu = np.triu_indices(3)
        self._relax_w = np.array(
            [params.relaxed_weight_s, params.relaxed_weight_v, params.relaxed_weight_a]
        )
        self._q = np.zeros(structure.n_var)
        self._y0 = np.zeros(structure.n_con)
        self._last_z: FloatArray | None = None
        self._last_y: FloatArray | None = None
        self._last_tick = -10
        self.last_iterations = 0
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
        ys[: nx - 3] = y[3:nx]
        ys[nx + 0 : 2 * nx - 3] = y[nx + 3 : 2 * nx]
        ys[2 * nx : 2 * nx + h - 1] = y[2 * nx + 1 :]
        ys[nx - 3 : nx] = 0.0
        ys[2 * nx - 3 : 2 * nx] = 0.0
        ys[-1] = 0.0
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
        l_vec, u_vec, q = self._l, self._u, self._q

        # Dynamics: x_1 - B u_0 = A x_0.
        ax0 = st.a_d @ x0
        l_vec[0:3] = ax0
        u_vec[0:3] = ax0

        # State box with tightened bounds (the QP keeps a small margin from the true limits).
        box_l = l_vec[nx : 2 * nx].reshape(h, 3)
        box_u = u_vec[nx : 2 * nx].reshape(h, 3)
        self._box_l0[:, 1] = min(p.v_min_mps + p.margin_v_mps, v_d_mps)
        self._box_u0[:, 1] = max(p.v_max_mps - p.margin_v_mps, v_d_mps)
        if leader_s_m is None:
            self._box_u0[:, 0] = OSQP_INFTY
        else:
            ub_s = leader_s_m - (p.headway_m + p.margin_headway_m)
            ub_s[np.isnan(ub_s)] = OSQP_INFTY
            if not p.check_headway_after_arrival:
                ub_s[self._t_grid > time_to_go_s + 1e-9] = OSQP_INFTY
            self._box_u0[:, 0] = np.minimum(ub_s, OSQP_INFTY)
        box_l[:] = self._box_l0
        box_u[:] = self._box_u0

        q[:] = 0.0
        k_t = -1
        q_tail: FloatArray | None = None
        target = np.zeros(3)
        horizon_s = h * dt
        if time_to_go_s <= horizon_s + 1e-9:
            k_t = min(h, max(1, math.ceil(time_to_go_s / dt - 1e-9)))
            target[0] = v_d_mps * (k_t * dt - time_to_go_s)
            target[1] = v_d_mps
            lo = 3 * (k_t - 1)
            if relaxed:
                key = (_KEY_RELAXED, k_t)
                q[lo : lo + 3] = -self._relax_w * target
            else:
                key = (_KEY_HARD, 0)
                l_vec[nx + lo : nx + lo + 3] = target
                u_vec[nx + lo : nx + lo + 3] = target
        else:
            # Tail cost 1/2 (x_H - xi)' Q (x_H - xi): xi = Phi^-1 (0, v_d, 0) = (-v_d T_r, v_d, 0)
            # exactly; Q = Phi' G^-1 Phi at T_r rounded on a geometric grid, so that P (and the
            # KKT factorisation) takes one value per grid point, each with its own pooled solver.
            t_r = max(time_to_go_s - horizon_s, p.tail_min_s)
            t_q = t_r
            grid_i = 0
            if p.tail_curvature_step > 0.0:
                g = math.log1p(p.tail_curvature_step)
                grid_i = round(math.log(t_r) / g)
                t_q = max(math.exp(grid_i * g), p.tail_min_s)
            else:
                grid_i = int(np.float64(t_r).view(np.int64))  # exact curvature: one P per T_r
            q_tail = tail_curvature(t_q)
            key = (_KEY_TAIL, grid_i)
            xi = np.array([-v_d_mps * t_r, v_d_mps, 0.0])
            q[nx - 3 : nx] = -(q_tail @ xi)

        jerk = np.full(h, np.nan)
        states = np.full((h, 3), np.nan)
        status = SOLVER_EXCEPTION_STATUS
        z = y = None
        try:
            handle = self._pool.get(key, self._p_data(key, k_t, q_tail))
            previous = self._previous_solution(tick)
            cap = p.qp_max_iter if previous is not None else p.qp_max_iter_cold
            if max_iter is not None:
                cap = min(cap, max_iter)
            handle.set_max_iter(cap)
            if previous is not None:
                wx, wy = previous
            elif warm_z is not None and np.all(np.isfinite(warm_z)):
                wx, wy = warm_z, self._y0
            else:
                wx, wy = np.zeros(st.n_var), self._y0
            status, iters, z, y = handle.solve(q, l_vec, u_vec, wx, wy)
            self.last_iterations = iters
            self.n_solves += 1
            if status == _SOLVED or status == _SOLVED_INACCURATE:
                jerk = np.clip(z[nx:], p.jerk_min_mps3, p.jerk_max_mps3)
                states = st.rollout(x0, jerk)
        except Exception:  # noqa: BLE001 - the control loop must never see a solver exception
            status = SOLVER_EXCEPTION_STATUS

        accepted = bool(np.isfinite(jerk[0])) and self._post_check(
            states, leader_s_m, time_to_go_s, v_d_mps
        )
        if accepted:
            self._last_z = z
            self._last_y = y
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

    def _p_data(self, key: tuple[int, int], k_t: int, q_tail: FloatArray | None) -> FloatArray:
        """``P`` data of a pool key: jerk cost, plus the relaxed penalty at ``k_T`` or the tail."""
        px = self._px
        px[self._st.p_diag_pos] = 0.0
        px[self._tail_pos] = 0.0
        if key[0] == _KEY_RELAXED:
            lo = 3 * (k_t - 1)
            px[self._st.p_diag_pos[lo : lo + 3]] = self._relax_w
        elif key[0] == _KEY_TAIL and q_tail is not None:
            px[self._tail_pos] = q_tail[self._triu]
        return px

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
