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

import time
from collections.abc import Sequence
from dataclasses import dataclass, replace
from enum import IntEnum
from typing import TYPE_CHECKING, Any, NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

from agent.arrays import FloatArray, IntArray
from agent.jit import compiled_for
from agent.tracker import plan as tracker_plan
from agent.tracker.batch_inputs import (
    StepInput,
    TrackerStatus,
    classify_inputs,
    step_input,
    validate_inputs,
)
from agent.tracker.dense_qp import DenseQpCache, DenseVehicleQP
from agent.tracker.fallback import fallback_rollout, guard_jerk
from agent.tracker.osqp_qp import QpSolverPool, VehicleQP
from agent.tracker.qp_batch import BatchDenseQp, BatchQpResult, DenseMemory
from agent.tracker.qp_problem import QpSolution, QpStructure

if TYPE_CHECKING:
    from agent.tracker.params import COMFORT_TRACKER_PARAMS, TrackerParams


class TrackerPath(IntEnum):
    """Which computation produced a vehicle's command."""

    ANALYTIC = 0  # unconstrained optimum, eq. unconstrainedSol, admissible
    QP = 1  # constrained QP with the hard terminal condition (or tail cost if T > horizon)
    RELAXED = 2  # constrained QP with the terminal condition as a penalty (slot cannot be met)
    FALLBACK = 3  # explicit safe law: invalid input, outside the domain, or QP failure


_ANALYTIC = int(TrackerPath.ANALYTIC)  # a plain int: an array compare with the enum is slow
_QP_PATH = int(TrackerPath.QP)
_RELAXED_PATH = int(TrackerPath.RELAXED)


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


class _AnalyticPlans(NamedTuple):
    """The analytic plans of the valid vehicles (rows ``good_idx`` of the batch)."""

    states: FloatArray
    jerk: FloatArray
    ok: NDArray[np.bool_]
    """Admissible (the vehicle applies its plan's first jerk)."""
    good_idx: IntArray
    """The batch rows with valid inputs."""
    all_good: bool


class _StepOutput(NamedTuple):
    """The step's per-vehicle outputs (row order of the inputs), written path by path (the
    arrays in place)."""

    jerk: FloatArray
    path: IntArray
    status: IntArray
    solve_time: FloatArray
    term_err: FloatArray
    traj: FloatArray
    fb_mask: NDArray[np.bool_]
    """Rows that take the fallback law."""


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
        context: NDArray[np.bool_] | None = None,
    ) -> TrackerBatchResult:
        """Plan all vehicles for one control tick and return the jerk to apply now.

        Raises ``ValueError`` only for malformed calls (shapes, duplicate ids, ``v_d_mps`` not
        finite or outside the speed bounds). A bad vehicle (non-finite state or ``T``,
        ``T < min_time_to_go_s``, ``s > 0``) is marked ``FALLBACK`` with the reason in
        ``solver_status``; call :func:`validate_inputs` beforehand to get an exception instead.

        ``context`` (N,) marks rows whose command nobody applies (the onboard agent's leader
        ghost row, :meth:`agent.controller.kuramoto.KuramotoController.step` ``tracked``): they
        are planned with the others (analytic plans and QP in the same batch, so the other
        rows' arithmetic is the batch's), but a context row that falls back is not rolled out
        (the fallback law runs row by row): its jerk, trajectory and terminal error are NaN.
        """
        t_start = time.perf_counter()
        self._tick += 1
        inp = step_input(vehicle_ids, state, time_to_go_s, v_d_mps, leader_s_m, self.params)
        out, plans = self._analytic_step(inp)
        t_analytic = time.perf_counter() - t_start
        need_qp = plans.good_idx[~plans.ok]
        if need_qp.size and self._batch is not None:
            self._solve_qp_batch(need_qp, inp, out)
        if self._batch is None:
            self._solve_qp_each(inp, plans, out)
        self._fallback(inp, out, context)
        return self._finish(inp, out, plans, need_qp.size, t_analytic)

    def _analytic_step(self, inp: StepInput) -> tuple[_StepOutput, _AnalyticPlans]:
        """Screen the inputs (:func:`classify_inputs`, skipped when every input is valid) and
        plan the valid vehicles analytically: the outputs as if every plan were admissible
        (path ``ANALYTIC``, invalid rows to fall back), and the plans with their admissibility."""
        p, x, t_go, n = self.params, inp.x, inp.t_go, inp.n
        # every input valid (the usual case): skip the per-reason classification
        all_valid = n > 0 and bool(
            np.isfinite(x).all() and np.isfinite(t_go).all()
            and t_go.min() >= p.min_time_to_go_s and x[:, 0].max() <= 0.0
        )
        if all_valid:
            code = np.zeros(n, dtype=np.int64)
            all_good, good_idx, fb_mask = True, np.arange(n), np.zeros(n, dtype=bool)
        else:
            code = classify_inputs(x, t_go, p)
            good = code == 0
            all_good, good_idx, fb_mask = bool(good.all()), np.flatnonzero(good), ~good
        gi = slice(None) if all_good else good_idx
        lg = None if inp.lead is None else inp.lead[gi]
        st_g, u_g, ok = self._analytic(x[gi], t_go[gi], inp.v_d, lg, n)
        jerk = np.zeros(n)
        if all_good:
            traj = st_g  # the analytic samples themselves, no copy
            jerk[:] = u_g[:, 0]
        else:
            traj = np.empty((n, p.horizon_steps, 3))
            traj[gi] = st_g
            jerk[gi] = u_g[:, 0]
        out = _StepOutput(
            jerk=jerk,
            path=np.zeros(n, dtype=np.int64),  # TrackerPath.ANALYTIC
            status=code,
            solve_time=np.zeros(n),
            term_err=np.zeros((n, 3)),
            traj=traj,
            fb_mask=fb_mask,
        )
        return out, _AnalyticPlans(st_g, u_g, ok, good_idx, all_good)

    def _solve_qp_each(self, inp: StepInput, plans: _AnalyticPlans, out: _StepOutput) -> None:
        """The OSQP vehicles whose analytic plan is not admissible, one :meth:`_solve_qp` each
        (warm-started from the plan); a rejected solve falls back."""
        x, lead = inp.x, inp.lead
        for j_local in np.flatnonzero(~plans.ok):
            i = int(plans.good_idx[j_local])
            warm = np.concatenate([plans.states[j_local].ravel(), plans.jerk[j_local]])
            sol, relaxed = self._solve_qp(
                int(inp.ids[i]), x[i], float(inp.t_go[i]), inp.v_d,
                None if lead is None else lead[i], warm,
            )
            out.solve_time[i] = sol.solve_time_s
            out.status[i] = sol.status
            if sol.accepted:
                out.path[i] = TrackerPath.RELAXED if relaxed else TrackerPath.QP
                out.jerk[i] = sol.jerk_mps3[0]
                out.traj[i] = sol.states
                out.term_err[i] = sol.terminal_error
            else:
                if _is_solved(sol.status):
                    out.status[i] = TrackerStatus.QP_REJECTED
                out.fb_mask[i] = True

    def _fallback(
        self, inp: StepInput, out: _StepOutput, context: NDArray[np.bool_] | None = None
    ) -> None:
        """The explicit safe law (:func:`agent.tracker.fallback.fallback_rollout`) for every
        vehicle marked to fall back, but the ``context`` rows (NaN outputs, see :meth:`step`)."""
        fb = out.fb_mask
        if not fb.any():
            return
        if context is not None and (fb & context).any():
            skip = fb & context
            out.jerk[skip] = np.nan
            out.traj[skip] = np.nan
            out.term_err[skip] = np.nan
            out.path[skip] = TrackerPath.FALLBACK
            fb = fb & ~context
            if not fb.any():
                return
        fi = np.flatnonzero(fb)
        u_fb, traj_fb = fallback_rollout(
            inp.x[fi], inp.v_d, None if inp.lead is None else inp.lead[fi], self.params,
            batch_n=inp.n,
        )
        out.jerk[fi] = u_fb
        out.traj[fi] = traj_fb
        out.path[fi] = TrackerPath.FALLBACK
        out.term_err[fi] = np.nan

    def _finish(
        self, inp: StepInput, out: _StepOutput, plans: _AnalyticPlans, n_qp: int,
        t_analytic: float,
    ) -> TrackerBatchResult:
        """The jerk guarded against the acceleration bounds, the analytic time shared by the
        analytic vehicles, the result."""
        x, n = inp.x, inp.n
        a_now = x[:, 2] if plans.all_good else np.where(np.isfinite(x[:, 2]), x[:, 2], 0.0)
        jerk = guard_jerk(out.jerk, a_now, self.params)
        solve_time = out.solve_time
        if n and n_qp == 0 and plans.all_good:
            solve_time[:] = t_analytic / n
        elif n - n_qp - (n - plans.good_idx.size) > 0:
            solve_time[out.path == _ANALYTIC] = t_analytic / max(n, 1)
        return TrackerBatchResult(
            vehicle_ids=inp.ids,
            jerk_mps3=jerk,
            path=out.path,
            solver_status=out.status,
            solve_time_s=solve_time,
            trajectory=out.traj,
            terminal_error=out.term_err,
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

    def _solve_qp_batch(self, rows: IntArray, inp: StepInput, out: _StepOutput) -> None:
        """The DAQP vehicles ``rows`` of this tick as one batch (:mod:`agent.tracker.qp_batch`):
        hard terminal first, relaxed if that fails (or first if it failed last tick), as
        :meth:`_solve_qp`; the outputs are written into the step's arrays at ``rows``."""
        assert self._batch is not None
        p = self.params
        ids, x, t_go, v_d, lead = inp.ids, inp.x, inp.t_go, inp.v_d, inp.lead
        status, fb_mask = out.status, out.fb_mask
        qp, prefer = self._qp, self._prefer_relaxed
        mems: list[DenseMemory] = []
        first: list[bool] = []
        can_relax = t_go[rows] <= p.horizon_s + 1e-9
        for vid, relax_ok in zip(ids[rows].tolist(), can_relax.tolist(), strict=True):
            mem = qp.get(vid)
            if not isinstance(mem, DenseMemory):
                mem = DenseMemory()
                qp[vid] = mem
            mems.append(mem)
            first.append(relax_ok and prefer.get(vid, False))
        relaxed = np.array(first, dtype=bool)
        pending = np.arange(rows.size)
        total = np.zeros(rows.size)
        for attempt in range(2):
            whole = pending.size == rows.size  # the first attempt: every row, in order
            r = rows if whole else rows[pending]
            cr = can_relax if whole else can_relax[pending]
            cap = np.where(cr & ~relaxed, p.qp_max_iter_hard, 0)
            res = self._batch.solve(
                mems if whole else [mems[j] for j in pending.tolist()], x[r], t_go[r], v_d,
                None if lead is None else lead[r], relaxed, cap, self._tick, batch_n=x.shape[0],
            )
            total[pending] += res.solve_time_s
            status[r] = res.status
            acc = res.accepted
            all_acc = bool(acc.all())
            self._accept(ids, r if all_acc else r[acc], res, None if all_acc else acc, relaxed, out)
            if all_acc:
                break
            retry = ~acc & cr if attempt == 0 else np.zeros(acc.size, bool)
            failed = ~acc & ~retry
            if failed.any():
                f_rows = r[failed]
                f_status = res.status[failed]
                status[f_rows[(f_status == 1) | (f_status == 2)]] = TrackerStatus.QP_REJECTED
                fb_mask[f_rows] = True
            if not retry.any():
                break
            pending = pending[retry]
            relaxed = ~relaxed[retry]
        out.solve_time[rows] = total

    def _accept(
        self, ids: IntArray, a_rows: IntArray, res: BatchQpResult, acc: NDArray[np.bool_] | None,
        relaxed: NDArray[np.bool_], out: _StepOutput,
    ) -> None:
        """Write the accepted solutions of one QP attempt (``acc`` of its rows; None: all) into
        the step's arrays at the batch rows ``a_rows``, and whether each vehicle starts relaxed
        next tick (relaxed with a terminal error beyond :data:`_RELAX_RECOVERY_TOL`)."""
        if acc is None:
            rel, jerk0, states, term = relaxed, res.jerk_mps3[:, 0], res.states, res.terminal_error
        else:
            rel, jerk0 = relaxed[acc], res.jerk_mps3[acc, 0]
            states, term = res.states[acc], res.terminal_error[acc]
        if not a_rows.size:
            return
        out.path[a_rows] = np.where(rel, _RELAXED_PATH, _QP_PATH)
        out.jerk[a_rows] = jerk0
        out.traj[a_rows] = states
        out.term_err[a_rows] = term
        big = np.any(np.abs(term) > _RELAX_RECOVERY_TOL, axis=1)
        self._prefer_relaxed.update(zip(ids[a_rows].tolist(), (rel & big).tolist(), strict=True))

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


def __getattr__(name: str) -> Any:
    """``TrackerParams`` and ``COMFORT_TRACKER_PARAMS`` (re-exported from
    :mod:`agent.tracker.params`), imported on first use: the tracker itself runs on any settings
    object with their fields (the pydantic model or its msgspec twin), so importing it does not
    import pydantic."""
    if name in ("TrackerParams", "COMFORT_TRACKER_PARAMS"):
        from agent.tracker import params

        return getattr(params, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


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
