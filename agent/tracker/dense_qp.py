"""The tracker's QP in condensed (jerk-only) form, solved by the dual active-set solver DAQP.

Same problem as :mod:`agent.tracker.osqp_qp` (cost, bounds, margins, terminal condition, tail cost),
with
the states eliminated through the exact roll-out ``x_k = Phi_k x_0 + Gamma_k u``
(:class:`agent.tracker.qp_problem.QpStructure`): ``H`` jerk variables with simple bounds, ``3H``
state rows (headway on ``s``, box on ``v`` and ``a``) and, for the hard terminal condition, three
equality rows ``Gamma_kT u = r - Phi_kT x_0``. The Hessian ``dt I (+ Gamma' W Gamma)`` takes one
value per problem kind and arrival step or tail grid point and is cached, so only vectors change per
solve.

An active-set solver returns the exact optimum of this small dense problem (no ADMM tolerance)
in a few dozen iterations, and proves infeasibility of a hard terminal condition quickly; OSQP
stays available (``TrackerParams.qp_solver = "osqp"``) and is the reference this solver is tested
against (``tests/agent/tracker/test_tracker_dense.py``).
"""

from __future__ import annotations

import time
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from agent.arrays import FloatArray
from agent.tracker.osqp_qp import VehicleQP
from agent.tracker.qp_problem import (
    SOLVER_EXCEPTION_STATUS,
    arrival_target,
    headway_upper_bound,
    tail_cost,
)

if TYPE_CHECKING:
    from agent.tracker.osqp_qp import QpSolverPool
    from agent.tracker.params import TrackerParams
    from agent.tracker.qp_problem import QpSolution, QpStructure

try:
    import daqp as _daqp
except ImportError:  # pragma: no cover - daqp is a declared dependency
    _daqp = None


#: Whether the DAQP backend can be used.
AVAILABLE = _daqp is not None
#: Bound magnitude DAQP treats as absent.
_INF = 1e30
#: DAQP exit flags mapped onto ``osqp.SolverStatus`` values (the tracker reports those).
_STATUS = {1: 1, 2: 1, -1: 3, -3: 5, -4: 7, -5: 9}
#: DAQP constraint types: inequality, active at its upper / lower bound, equality.
_INEQ, _ACTIVE_UPPER, _ACTIVE_LOWER, _EQ = 0, 1, 3, 5


def solve_cached(
    c: DenseQpCache, key: tuple[int, int], hess: FloatArray, f: FloatArray, a_mat: FloatArray,
    bu: FloatArray, bl: FloatArray, sense: NDArray[np.int32], warm: NDArray[np.int32] | None,
    cap: int,
) -> tuple[int, Any, Any]:
    """One DAQP solve on the model of ``key`` in ``c`` (set up on its first use; later only the
    vectors change), with at most ``cap`` active-set iterations: warm-started from the active
    set ``warm`` if given, and cold from ``sense`` if there is none or the warm start fails.
    Returns DAQP's exit flag, primal solution and info."""
    assert _daqp is not None
    model = c.models.get(key)
    if model is None:
        model = _daqp.Model()
        model.setup(hess, f, a_mat, bu.copy(), bl.copy(), sense.copy())
        c.models[key] = model
    if c.caps.get(key) != cap:
        model.settings = {"iter_limit": cap}
        c.caps[key] = cap
    flag, u, info = 0, None, None
    if warm is not None:
        model.update(f=f, bupper=bu, blower=bl, sense=warm)
        u, _, flag, info = model.solve()
    if warm is None or int(flag) not in (1, 2):
        model.update(f=f, bupper=bu, blower=bl, sense=sense)
        u, _, flag, info = model.solve()
    return int(flag), u, info


class DenseQpCache:
    """Matrices shared by every vehicle's condensed QP: roll-out rows and cached Hessians."""

    def __init__(self, structure: QpStructure, params: TrackerParams) -> None:
        """Precompute ``Gamma`` and ``Phi`` by state component and the constraint matrix."""
        h = structure.horizon_steps
        self.h = h
        self.gamma = structure.gamma_stack.reshape(h, 3, h)
        self.phi = structure.phi_stack.reshape(h, 3, 3)
        # rows: s_1..s_H, v_1..v_H, a_1..a_H, then 3 terminal rows (x_kT), set per arrival step
        self._a_base = np.vstack([self.gamma[:, 0, :], self.gamma[:, 1, :], self.gamma[:, 2, :]])
        self.phi_rows = np.vstack([self.phi[:, 0, :], self.phi[:, 1, :], self.phi[:, 2, :]])
        self._a: dict[int, FloatArray] = {}
        self._hess: dict[tuple[int, int], FloatArray] = {}
        self.models: dict[tuple[int, int], Any] = {}  # daqp.Model per Hessian and arrival step
        self.caps: dict[tuple[int, int], int] = {}
        self.dt_eye = structure.dt_s * np.eye(h)
        self.relax_w = np.array(
            [params.relaxed_weight_s, params.relaxed_weight_v, params.relaxed_weight_a]
        )

    def a_matrix(self, k_t: int) -> FloatArray:
        """Constraint rows with the terminal rows of arrival step ``k_t`` (1..H; H if none)."""
        a = self._a.get(k_t)
        if a is None:
            a = np.ascontiguousarray(np.vstack([self._a_base, self.gamma[k_t - 1]]))
            self._a[k_t] = a
        return a

    def hessian(self, key: tuple[int, int], q_state: FloatArray | None, k: int) -> FloatArray:
        """``dt I + Gamma_k' Q Gamma_k`` for the pool key (``q_state`` None: jerk cost only)."""
        hm = self._hess.get(key)
        if hm is None:
            hm = self.dt_eye.copy()
            if q_state is not None:
                g = self.gamma[k - 1]
                hm += g.T @ q_state @ g
            hm = np.ascontiguousarray(hm)
            self._hess[key] = hm
        return hm


class DenseVehicleQP(VehicleQP):
    """:class:`agent.tracker.osqp_qp.VehicleQP` with the condensed problem solved by DAQP."""

    def __init__(
        self,
        structure: QpStructure,
        params: TrackerParams,
        pool: QpSolverPool | None = None,
        cache: DenseQpCache | None = None,
    ) -> None:
        """Per-vehicle state; ``cache`` shares the matrices (a private one if None)."""
        super().__init__(structure, params, pool)
        if _daqp is None:
            raise RuntimeError("qp_solver='daqp' needs the daqp package (pip install daqp)")
        self._cache = cache if cache is not None else DenseQpCache(structure, params)
        h = structure.horizon_steps
        self._bu = np.empty(4 * h + 3)
        self._bl = np.empty(4 * h + 3)
        self._bu[:h] = params.jerk_max_mps3
        self._bl[:h] = params.jerk_min_mps3
        self._sense = np.zeros(4 * h + 3, dtype=np.int32)
        self._last_u: FloatArray | None = None

    def _warm_sense(
        self,
        tick: int,
        a_mat: FloatArray,
        bu: FloatArray,
        bl: FloatArray,
        sense: NDArray[np.int32],
    ) -> NDArray[np.int32] | None:
        """Constraint types with the constraints active at the vehicle's last plan (shifted one
        step) marked active: DAQP's warm start, a few iterations instead of dozens."""
        u = self._start(tick)
        if u is None:
            return None
        h = self._h
        val = np.empty(bu.size)
        val[:h] = u
        val[h:] = a_mat @ u
        tol = 1e-7
        out = sense.copy()
        free = out == _INEQ
        out[free & (val >= bu - tol)] = _ACTIVE_UPPER
        out[free & (val <= bl + tol)] = _ACTIVE_LOWER
        return out

    def _start(self, tick: int) -> FloatArray | None:
        """Last accepted jerk, shifted one step if from the previous tick (warm start)."""
        u = self._last_u
        if u is None or self._last_tick not in (tick, tick - 1):
            return None
        if self._last_tick == tick:
            return u
        out = np.empty_like(u)
        out[:-1] = u[1:]
        out[-1] = 0.0
        return out

    def solve(  # the signature of VehicleQP.solve
        self, x0: FloatArray, time_to_go_s: float, v_d_mps: float, leader_s_m: FloatArray | None,
        warm_z: FloatArray | None, relaxed: bool, tick: int = 0, max_iter: int | None = None,
    ) -> QpSolution:
        """Same contract as :meth:`agent.tracker.osqp_qp.VehicleQP.solve`. ``warm_z`` is not needed
        (the
        warm start is the active set of the vehicle's last plan); the iteration caps
        (``qp_max_iter*``, ``max_iter``) count active-set iterations."""
        t0 = time.perf_counter()
        p, c = self._p, self._cache
        h, dt = self._h, self._st.dt_s
        free = c.phi_rows @ x0  # (3H,) zero-jerk response: s rows, v rows, a rows
        bu, bl, sense = self._bu, self._bl, self._sense
        # headway on s (upper only), then the tightened v and a boxes
        if leader_s_m is None:
            bu[h : 2 * h] = _INF
        else:
            ub_s = headway_upper_bound(leader_s_m, time_to_go_s, self._t_grid, p, _INF)
            bu[h : 2 * h] = ub_s - free[:h]
        bl[h : 2 * h] = -_INF
        bl[2 * h : 3 * h] = min(p.v_min_mps + p.margin_v_mps, v_d_mps) - free[h : 2 * h]
        bu[2 * h : 3 * h] = max(p.v_max_mps - p.margin_v_mps, v_d_mps) - free[h : 2 * h]
        bl[3 * h : 4 * h] = p.a_min_mps2 + p.margin_a_mps2 - free[2 * h :]
        bu[3 * h : 4 * h] = p.a_max_mps2 - p.margin_a_mps2 - free[2 * h :]
        bu[4 * h :] = _INF
        bl[4 * h :] = -_INF
        sense[4 * h :] = _INEQ

        target = np.zeros(3)
        k_t = -1
        horizon_s = h * dt
        if time_to_go_s <= horizon_s + 1e-9:
            k_t, target = arrival_target(time_to_go_s, v_d_mps, h, dt)
            dev = c.phi[k_t - 1] @ x0 - target  # terminal state under zero jerk minus target
            if relaxed:
                hess = c.hessian((1, k_t), np.diag(c.relax_w), k_t)
                f = c.gamma[k_t - 1].T @ (c.relax_w * dev)
            else:
                hess = c.hessian((0, 0), None, h)
                f = np.zeros(h)
                # the terminal condition replaces the box at k_T (as in the OSQP form)
                for j in range(3):
                    row = h + j * h + (k_t - 1)
                    bu[row] = _INF
                    bl[row] = -_INF
                bu[4 * h :] = -dev
                bl[4 * h :] = -dev
                sense[4 * h :] = _EQ
            a_mat = c.a_matrix(k_t)
        else:
            grid_i, q_tail, xi = tail_cost(time_to_go_s, v_d_mps, horizon_s, p)
            hess = c.hessian((2, grid_i), q_tail, h)
            f = c.gamma[h - 1].T @ (q_tail @ (c.phi[h - 1] @ x0 - xi))
            a_mat = c.a_matrix(h)

        jerk = np.full(h, np.nan)
        states = np.full((h, 3), np.nan)
        status = SOLVER_EXCEPTION_STATUS
        try:
            warm = self._warm_sense(tick, a_mat, bu, bl, sense)
            # the tracker's iteration caps, counted in active-set iterations here
            cap = self._iteration_cap(warm is not None, max_iter)
            flag, u, info = solve_cached(c, (k_t, id(hess)), hess, f, a_mat, bu, bl, sense, warm,
                                         cap)
            status = _STATUS.get(flag, SOLVER_EXCEPTION_STATUS)
            self.last_iterations = int(info.get("iterations", 0)) if isinstance(info, dict) else 0
            self.n_solves += 1
            if status == 1:
                jerk = np.clip(np.asarray(u, dtype=np.float64), p.jerk_min_mps3, p.jerk_max_mps3)
                states = self._st.rollout(x0, jerk)
        except Exception:  # noqa: BLE001 - the control loop must never see a solver exception
            status = SOLVER_EXCEPTION_STATUS
        sol = self._result(status, jerk, states, leader_s_m, time_to_go_s, v_d_mps, k_t, target, t0)
        if sol.accepted:
            self._last_u = jerk
            self._last_tick = tick
        return sol
