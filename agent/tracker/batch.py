"""Minimum-jerk arrival tracker (paper section "Optimal mean-phase tracking").

Vehicle ``i`` must reach the stop line ``s = 0`` after ``T`` seconds (time to go) with speed ``v_d``
and zero acceleration (eq. finalTimeCondition), with the triple integrator of eq. stateEquations
(:mod:`agent.tracker.dynamics`), minimising ``1/2 int u^2`` (eq. optimalControlProblem) subject to
headway, speed and acceleration bounds (eq. ineqConstraints; the paper prints the headway as
``s_j - s_i - S <= 0`` for a distance-to-go coordinate; in our signed coordinate it reads
``s_leader - s_i >= S``) and, here, jerk bounds.

Method, per control tick and for a whole batch of vehicles at once:

1. the unconstrained optimum (eq. unconstrainedSol) in closed form for all vehicles
   (:func:`agent.tracker.plan.solve_min_jerk`, no loop per vehicle);
2. its trajectory is checked on the control grid over ``min(T, horizon)``
   (:func:`agent.tracker.plan.check_plan_constraints`);
3. vehicles whose plan is admissible apply its first jerk (path ``ANALYTIC``); the others solve
   the discretised QP (:mod:`agent.tracker.osqp_qp`) warm-started from the analytic plan (``QP``),
   with
   the terminal condition softened if it cannot be met (``RELAXED``); if that fails too, or the
   inputs are outside the tracker's domain, an explicit safe law is used (``FALLBACK``,
   :mod:`agent.tracker.fallback`).

Sign conventions: ``s_m`` is negative before the stop line and increases with travel; the state
columns follow :class:`agent.tracker.dynamics.StateIndex`. Times on the prediction grid are
``t + k dt`` for ``k = 1..H`` (states) and ``t + k dt`` for ``k = 0..H-1`` (jerk, zero-order hold).
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass, replace
from enum import IntEnum

import numpy as np
from numpy.typing import ArrayLike, NDArray

from agent.jit import compiled_for
from agent.tracker import plan as tracker_plan
from agent.tracker.dense_qp import DenseQpCache, DenseVehicleQP
from agent.tracker.dynamics import StateIndex
from agent.tracker.fallback import fallback_rollout, guard_jerk
from agent.tracker.osqp_qp import QpSolverPool, VehicleQP
from agent.tracker.params import COMFORT_TRACKER_PARAMS, TrackerParams
from agent.tracker.qp_batch import BatchDenseQp, DenseMemory
from agent.tracker.qp_problem import QpSolution, QpStructure

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]


class TrackerPath(IntEnum):
    """Which computation produced a vehicle's command."""

    ANALYTIC = 0  # unconstrained optimum, eq. unconstrainedSol, admissible
    QP = 1  # constrained QP with the hard terminal condition (or tail cost if T > horizon)
    RELAXED = 2  # constrained QP with the terminal condition as a penalty (slot cannot be met)
    FALLBACK = 3  # explicit safe law: invalid input, outside the domain, or QP failure


_ANALYTIC = int(TrackerPath.ANALYTIC)  # a plain int: an array compare with the enum is slow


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
# Batch tracker
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class TrackerBatchResult:
    """Output of :meth:`BatchTracker.step` for ``N`` vehicles (row order of the inputs).

    ``trajectory`` (N, H, 3) is the applied plan at ``t + k dt``, ``k = 1..H`` (cruise after
    arrival); pass ``trajectory[..., 0]`` (shifted with :func:`agent.tracker.plan.shift_plan` next
    tick, and moved to the follower's frame) as the follower's ``leader_s_m``. ``solver_status``
    holds :class:`TrackerStatus` codes (<= 0) or ``osqp.SolverStatus`` values (>= 1, last solve
    made).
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

    Keeps one :class:`agent.tracker.osqp_qp.VehicleQP` (its QP data and warm-start memory) per
    vehicle
    id, created the first time that vehicle needs the QP and reused afterwards; :meth:`forget`
    drops it when the vehicle leaves. The OSQP objects are shared by all vehicles
    (:class:`agent.tracker.osqp_qp.QpSolverPool`, one per cost matrix) and only see vector updates.
    """

    def __init__(self, params: TrackerParams) -> None:
        """Precompute the shared QP structure and the prediction grid for ``params``."""
        self.params = params
        self._structure = QpStructure.build(params.horizon_steps, params.dt_s)
        self._pool = QpSolverPool(self._structure, params)
        self._dense = DenseQpCache(self._structure, params) if params.qp_solver == "daqp" else None
        self._batch = (
            None if self._dense is None else BatchDenseQp(self._structure, params, self._dense)
        )
        self._t_state, self._t_jerk = tracker_plan.time_grid(params)
        self._basis = tracker_plan.plan_basis(self._t_state, self._t_jerk)
        self._qp: dict[int, VehicleQP | DenseMemory] = {}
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
        if len(set(ids.tolist())) != n:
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

        # every input valid (the usual case): skip the per-reason classification
        all_good = n > 0 and bool(
            np.isfinite(x).all() and np.isfinite(t_go).all()
            and t_go.min() >= p.min_time_to_go_s and x[:, 0].max() <= 0.0
        )
        code = np.zeros(n, dtype=np.int64) if all_good else classify_inputs(x, t_go, p)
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
        st_g, u_g, ok = self._analytic(xg, tg, v_d, lg, n)
        if all_good:
            traj = st_g  # the analytic samples themselves, no copy
            jerk[:] = u_g[:, 0]
        else:
            traj = np.empty((n, h, 3))
            traj[gi] = st_g
            jerk[gi] = u_g[:, 0]
        t_analytic = time.perf_counter() - t_start

        good_idx = np.flatnonzero(good)
        need_qp = good_idx[~ok]
        fb_mask = ~good
        if need_qp.size and self._batch is not None:
            self._solve_qp_batch(
                need_qp, ids, x, t_go, v_d, lead, path, jerk, traj, status, solve_time,
                term_err, fb_mask,
            )
        for j_local in np.flatnonzero(~ok) if self._batch is None else ():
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
            u_fb, traj_fb = fallback_rollout(
                x[fi], v_d, None if lead is None else lead[fi], p, batch_n=n
            )
            jerk[fi] = u_fb
            traj[fi] = traj_fb
            path[fi] = TrackerPath.FALLBACK
            term_err[fi] = np.nan

        a_now = x[:, 2] if all_good else np.where(np.isfinite(x[:, 2]), x[:, 2], 0.0)
        jerk = guard_jerk(jerk, a_now, p)
        if n and need_qp.size == 0 and all_good:
            solve_time[:] = t_analytic / n
        elif n - need_qp.size - (n - good_idx.size) > 0:
            solve_time[path == _ANALYTIC] = t_analytic / max(n, 1)
        return TrackerBatchResult(
            vehicle_ids=ids,
            jerk_mps3=jerk,
            path=path,
            solver_status=status,
            solve_time_s=solve_time,
            trajectory=traj,
            terminal_error=term_err,
        )

    def _analytic(
        self, x: FloatArray, t_go: FloatArray, v_d: float, lead: FloatArray | None, batch_n: int
    ) -> tuple[FloatArray, FloatArray, NDArray[np.bool_]]:
        """Analytic plans sampled on the grid and their admissibility: for a fleet of
        ``batch_n`` (:func:`agent.jit.compiled_for`) one compiled loop
        (:mod:`agent.tracker.plan_kernel`), for one vehicle numpy (no numba import)."""
        if compiled_for(batch_n):
            from agent.tracker import plan_kernel as tk  # numba is imported only here

            return tk.analytic_path(
                x, t_go, v_d, lead, self._basis, self._t_state, self._t_jerk, self.params
            )
        plan = tracker_plan.solve_min_jerk(x, t_go, v_d)
        st, u = tracker_plan.sample_plan(plan, self._basis, self._t_state, self._t_jerk)
        return st, u, tracker_plan.check_plan_constraints(st, u, t_go, v_d, lead, self.params)

    def _solve_qp_batch(
        self, rows: IntArray, ids: IntArray, x: FloatArray, t_go: FloatArray, v_d: float,
        lead: FloatArray | None, path: IntArray, jerk: FloatArray, traj: FloatArray,
        status: IntArray, solve_time: FloatArray, term_err: FloatArray, fb_mask: NDArray[np.bool_],
    ) -> None:
        """The DAQP vehicles ``rows`` of this tick as one batch (:mod:`agent.tracker.qp_batch`):
        hard terminal first, relaxed if that fails (or first if it failed last tick), as
        :meth:`_solve_qp`; the outputs are written into the step's arrays at ``rows``."""
        assert self._batch is not None
        p = self.params
        mems: list[DenseMemory] = []
        first_relaxed = np.zeros(rows.size, dtype=bool)
        can_relax = t_go[rows] <= p.horizon_s + 1e-9
        for j, i in enumerate(rows):
            vid = int(ids[i])
            mem = self._qp.get(vid)
            if not isinstance(mem, DenseMemory):
                mem = DenseMemory()
                self._qp[vid] = mem
            mems.append(mem)
            first_relaxed[j] = bool(can_relax[j]) and self._prefer_relaxed.get(vid, False)
        pending = np.arange(rows.size)
        relaxed = first_relaxed
        total = np.zeros(rows.size)
        for attempt in range(2):
            r = rows[pending]
            cap = np.where(can_relax[pending] & ~relaxed, p.qp_max_iter_hard, 0)
            res = self._batch.solve(
                [mems[j] for j in pending], x[r], t_go[r], v_d, None if lead is None else lead[r],
                relaxed, cap, self._tick, batch_n=x.shape[0],
            )
            total[pending] += res.solve_time_s
            status[r] = res.status
            acc = res.accepted
            a_rows = r[acc]
            path[a_rows] = np.where(relaxed[acc], TrackerPath.RELAXED, TrackerPath.QP)
            jerk[a_rows] = res.jerk_mps3[acc, 0]
            traj[a_rows] = res.states[acc]
            term_err[a_rows] = res.terminal_error[acc]
            big = np.any(np.abs(res.terminal_error) > _RELAX_RECOVERY_TOL, axis=1)
            for j in np.flatnonzero(acc).tolist():
                self._prefer_relaxed[int(ids[r[j]])] = bool(relaxed[j] and big[j])
            retry = ~acc & can_relax[pending] if attempt == 0 else np.zeros(acc.size, bool)
            failed = ~acc & ~retry
            f_rows = r[failed]
            status[f_rows[np.isin(res.status[failed], (1, 2))]] = TrackerStatus.QP_REJECTED
            fb_mask[f_rows] = True
            if not retry.any():
                break
            pending = pending[retry]
            relaxed = ~relaxed[retry]
        solve_time[rows] = total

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
        if not isinstance(qp, VehicleQP):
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
        return replace(sol, solve_time_s=total), bool(sol.accepted and relaxed)


#: Terminal error below which a relaxed vehicle tries the hard terminal condition again.
_RELAX_RECOVERY_TOL = 1e-3


def _is_solved(status: int) -> bool:
    return status in (1, 2)


__all__: Sequence[str] = (
    "COMFORT_TRACKER_PARAMS",
    "BatchTracker",
    "TrackerBatchResult",
    "TrackerParams",
    "TrackerPath",
    "TrackerStatus",
    "classify_inputs",
    "validate_inputs",
)
