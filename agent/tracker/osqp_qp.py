"""OSQP backend of the tracker's constrained minimum-jerk QP (:mod:`agent.tracker.qp_problem`).

OSQP solvers shared by all vehicles, one per value of the cost matrix ``P`` (:class:`QpSolverPool`),
each built once with a fixed sparsity pattern and then only updated (``update(q=, l=, u=)``, never
a matrix, and ``warm_start(x=, y=)`` from the vehicle's own last solution) each control tick,
following the lifecycle of osqp-python's ``examples/update_vectors.py``. This module is used by
:mod:`agent.tracker.batch`; it does no I/O and imports numpy/scipy and (when it sets up a solver)
osqp only.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from agent.arrays import FloatArray
from agent.tracker.qp_problem import (
    POST_CHECK_TOL,
    SOLVER_EXCEPTION_STATUS,
    QpSolution,
    QpStructure,
    arrival_target,
    headway_upper_bound,
    tail_cost,
)

if TYPE_CHECKING:
    import scipy.sparse as spa

    from agent.tracker.params import TrackerParams


#: ``osqp.SolverStatus.OSQP_SOLVED`` and ``OSQP_SOLVED_INACCURATE`` (osqp is imported when a
#: solver is first set up, not with this module: the DAQP path never needs it).
_SOLVED = 1
_SOLVED_INACCURATE = 2


#: OSQP's infinity: bounds beyond it are treated as absent (``osqp.constant("OSQP_INFTY")``).
OSQP_INFTY = 1e30


@dataclass(frozen=True)
class _Terminal:
    """How a solve ends: the pool key of its ``P``, the arrival step ``k_t`` (-1: tail cost)
    and its target state, the tail cost matrix (tail cost only)."""

    key: tuple[int, int]
    k_t: int
    target: FloatArray
    q_tail: FloatArray | None


class _OsqpHandle:
    """One OSQP object with a fixed ``P`` and ``A``: only vectors, warm starts and the iteration
    cap change after setup.

    The calls go to osqp-python's native solver object when it exposes one (``OSQP._solver``,
    osqp >= 1.0): its public ``solve`` builds a namespace of every info field on each call, which
    costs more than the native solve of these small problems. The public API is used otherwise.
    """

    def __init__(self, p_matrix: spa.csc_matrix, structure: QpStructure, params: TrackerParams):
        import osqp

        n_con = structure.n_con
        self.solver = osqp.OSQP()
        # P, q, A, l, u (all bounds absent until the first solve), then the settings
        self.solver.setup(
            p_matrix, np.zeros(structure.n_var), structure.a_matrix,
            np.full(n_con, -OSQP_INFTY), np.full(n_con, OSQP_INFTY),
            verbose=False, eps_abs=params.qp_eps_abs, eps_rel=params.qp_eps_rel,
            max_iter=params.qp_max_iter_cold, polishing=params.qp_polish, warm_starting=True,
            adaptive_rho_interval=params.qp_adaptive_rho_interval, rho=params.qp_rho,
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
        self._set_bounds(x0, time_to_go_s, v_d_mps, leader_s_m)
        term = self._terminal(time_to_go_s, v_d_mps, relaxed)
        status, jerk, states, z, y = self._run(term, x0, warm_z, tick, max_iter)
        sol = self._result(status, jerk, states, leader_s_m, time_to_go_s, v_d_mps, term.k_t,
                           term.target, t0)
        if sol.accepted:
            self._last_z, self._last_y, self._last_tick = z, y, tick
        return sol

    def _set_bounds(
        self, x0: FloatArray, time_to_go_s: float, v_d_mps: float, leader_s_m: FloatArray | None
    ) -> None:
        """The dynamics rows and the state box (tightened bounds, the headway to the leader)
        of ``l`` and ``u`` for a solve from ``x0``."""
        st, p = self._st, self._p
        h, nx = self._h, self._nx
        l_vec, u_vec = self._l, self._u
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
            self._box_u0[:, 0] = headway_upper_bound(
                leader_s_m, time_to_go_s, self._t_grid, p, OSQP_INFTY
            )
        box_l[:] = self._box_l0
        box_u[:] = self._box_u0

    def _terminal(self, time_to_go_s: float, v_d_mps: float, relaxed: bool) -> _Terminal:
        """The arrival condition: hard (its rows of ``l``, ``u`` pinned to the target) or
        relaxed (a penalty in ``q``) when arriving within the horizon, else the tail cost."""
        h, dt, nx = self._h, self._st.dt_s, self._nx
        q = self._q
        q[:] = 0.0
        horizon_s = h * dt
        if time_to_go_s <= horizon_s + 1e-9:
            k_t, target = arrival_target(time_to_go_s, v_d_mps, h, dt)
            lo = 3 * (k_t - 1)
            if relaxed:
                q[lo : lo + 3] = -self._relax_w * target
                return _Terminal((_KEY_RELAXED, k_t), k_t, target, None)
            self._l[nx + lo : nx + lo + 3] = target
            self._u[nx + lo : nx + lo + 3] = target
            return _Terminal((_KEY_HARD, 0), k_t, target, None)
        grid_i, q_tail, xi = tail_cost(time_to_go_s, v_d_mps, horizon_s, self._p)
        q[nx - 3 : nx] = -(q_tail @ xi)
        return _Terminal((_KEY_TAIL, grid_i), -1, np.zeros(3), q_tail)

    def _run(
        self, term: _Terminal, x0: FloatArray, warm_z: FloatArray | None, tick: int,
        max_iter: int | None,
    ) -> tuple[int, FloatArray, FloatArray, FloatArray | None, FloatArray | None]:
        """OSQP on the pooled solver of ``term.key``, warm-started from the last solution (or
        ``warm_z``): status, clipped jerk and its exact roll-out (NaN unless solved), the primal
        and dual solution. Never raises."""
        st, p, nx = self._st, self._p, self._nx
        jerk = np.full(self._h, np.nan)
        states = np.full((self._h, 3), np.nan)
        status = SOLVER_EXCEPTION_STATUS
        z = y = None
        try:
            handle = self._pool.get(term.key, self._p_data(term.key, term.k_t, term.q_tail))
            previous = self._previous_solution(tick)
            handle.set_max_iter(self._iteration_cap(previous is not None, max_iter))
            if previous is not None:
                wx, wy = previous
            elif warm_z is not None and np.all(np.isfinite(warm_z)):
                wx, wy = warm_z, self._y0
            else:
                wx, wy = np.zeros(st.n_var), self._y0
            status, iters, z, y = handle.solve(self._q, self._l, self._u, wx, wy)
            self.last_iterations = iters
            self.n_solves += 1
            if status == _SOLVED or status == _SOLVED_INACCURATE:
                jerk = np.clip(z[nx:], p.jerk_min_mps3, p.jerk_max_mps3)
                states = st.rollout(x0, jerk)
        except Exception:  # noqa: BLE001 - the control loop must never see a solver exception
            status = SOLVER_EXCEPTION_STATUS
        return status, jerk, states, z, y

    def _iteration_cap(self, warm: bool, max_iter: int | None) -> int:
        """Iteration cap of a solve: ``qp_max_iter`` warm-started from the last tick, else
        ``qp_max_iter_cold``; lowered to ``max_iter`` if given."""
        cap = self._p.qp_max_iter if warm else self._p.qp_max_iter_cold
        if max_iter is not None:
            cap = min(cap, max_iter)
        return cap

    def _result(
        self,
        status: int,
        jerk: FloatArray,
        states: FloatArray,
        leader_s_m: FloatArray | None,
        time_to_go_s: float,
        v_d_mps: float,
        k_t: int,
        target: FloatArray,
        t0: float,
    ) -> QpSolution:
        """The solution of a solve begun at ``t0``, accepted if its jerk is finite and its
        roll-out passes :meth:`_post_check`; terminal error against ``target`` at ``k_t`` (if
        ``k_t > 0``)."""
        accepted = bool(np.isfinite(jerk[0])) and self._post_check(
            states, leader_s_m, time_to_go_s, v_d_mps
        )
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
