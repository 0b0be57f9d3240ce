"""The condensed QPs of every QP-path vehicle of one tick, set up and checked as array operations.

Same problem and solver as :class:`agent.tracker.dense_qp.DenseVehicleQP` (the condensed jerk-only
QP,
solved by DAQP with the active set of the vehicle's last plan as warm start), for a batch: all
vehicles share the structure (triple integrator, horizon, bounds layout), so the zero-jerk
responses, the bound vectors, the linear costs, the warm-start active sets, the roll-outs and the
re-check against the true bounds are each one array operation over the batch. What stays per
vehicle is the native DAQP call on prebuilt matrices (cached per Hessian and arrival step, see
:class:`agent.tracker.dense_qp.DenseQpCache`) with vectors-only updates: a few microseconds each.

Why this and not a batched ADMM or a compiled active-set solver: DAQP's native solve of these
problems takes 3-10 us warm-started, about a twentieth of what the per-vehicle Python around it
cost; removing that Python keeps the exact optimum (no ADMM tolerance, the paths and results of the
per-vehicle form) at a per-vehicle cost an ADMM over the batch would need very few iterations to
match. OSQP (:mod:`agent.tracker.osqp_qp`) stays the reference it is tested against
(``tests/agent/tracker/test_tracker_qp_batch.py``).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from agent.arrays import FloatArray, IntArray
from agent.jit import compiled_for
from agent.tracker.dense_qp import (
    _ACTIVE_LOWER,
    _ACTIVE_UPPER,
    _EQ,
    _INEQ,
    _STATUS,
    _daqp,
    solve_cached,
)
from agent.tracker.qp_problem import POST_CHECK_TOL, SOLVER_EXCEPTION_STATUS, tail_cost

if TYPE_CHECKING:
    from agent.tracker.dense_qp import DenseQpCache
    from agent.tracker.params import TrackerParams
    from agent.tracker.qp_problem import QpStructure


_INF = 1e30


@dataclass
class DenseMemory:
    """Warm-start memory of one vehicle: its last accepted jerk and the tick it was planned."""

    last_u: FloatArray | None = None
    last_tick: int = -10
    n_solves: int = 0
    last_iterations: int = 0


@dataclass(frozen=True)
class BatchQpResult:
    """Solutions of one batched attempt (row order of the inputs)."""

    status: IntArray  # osqp.SolverStatus values (1 solved) or SOLVER_EXCEPTION_STATUS
    accepted: NDArray[np.bool_]
    jerk_mps3: FloatArray  # (m, H), NaN where not solved
    states: FloatArray  # (m, H, 3), NaN where not solved
    terminal_error: FloatArray  # (m, 3), zeros when T > horizon
    solve_time_s: FloatArray  # (m,)


@dataclass(frozen=True)
class _RowProblems:
    """The problem kind of every row of a batch: its DAQP model key and cached Hessian, and
    the tail cost's ``Q`` (m, 3, 3) and target ``xi`` (m, 3) (zero within the horizon)."""

    keys: list[tuple[int, int]]
    hess: list[FloatArray]
    tail_q: FloatArray
    tail_xi: FloatArray


def _warm_starts(
    memories: list[DenseMemory], tick: int, m: int, h: int
) -> tuple[FloatArray, NDArray[np.bool_]]:
    """Warm start of each row: the vehicle's last plan, shifted one step if from the
    previous tick (none if older); the plans (m, H) and which rows have one."""
    start = np.zeros((m, h))
    has_start = np.zeros(m, dtype=bool)
    for i, mem in enumerate(memories):
        u = mem.last_u
        if u is None or mem.last_tick not in (tick, tick - 1):
            continue
        has_start[i] = True
        if mem.last_tick == tick:
            start[i] = u
        else:
            start[i, :-1] = u[1:]
    return start, has_start


class BatchDenseQp:
    """Solves the condensed QP of many vehicles in one call (hard or relaxed terminal per row)."""

    def __init__(self, structure: QpStructure, params: TrackerParams, cache: DenseQpCache) -> None:
        """Shared matrices from ``cache``; bounds layout of ``params``."""
        if _daqp is None:
            raise RuntimeError("qp_solver='daqp' needs the daqp package (pip install daqp)")
        self._st = structure
        self._p = params
        self._c = cache
        h = structure.horizon_steps
        self._h = h
        self._t_grid = structure.dt_s * np.arange(1, h + 1)
        # Gamma rows by component and Phi, for batched roll-outs: x_k = Phi_k x0 + Gamma_k u
        self._gamma_t = np.ascontiguousarray(structure.gamma_stack.T)  # (H, 3H)
        self._phi_t = np.ascontiguousarray(structure.phi_stack.T)  # (3, 3H)
        self._phi_rows_t = np.ascontiguousarray(cache.phi_rows.T)  # (3, 3H), rows s.., v.., a..
        self._a_base_t = np.ascontiguousarray(cache.a_matrix(h)[: 3 * h].T)  # (H, 3H)
        self._gamma_k = cache.gamma  # (H, 3, H)
        self._phi_k = cache.phi  # (H, 3, 3)
        self._phi_stack = np.ascontiguousarray(structure.phi_stack)  # (3H, 3)
        self._gamma_stack = np.ascontiguousarray(structure.gamma_stack)  # (3H, H)
        self._relax_diag = np.diag(cache.relax_w)
        self._no_lead = np.empty((0, h))
        #: (relaxed, arrival step) -> (DAQP model key, Hessian) of a row arriving within the
        #: horizon (the cache's entries, looked up once per kind instead of once per row)
        self._inside_kinds: dict[tuple[bool, int], tuple[tuple[int, int], FloatArray]] = {}
        #: v_d -> the bound constants of the compiled set-up and check (one scenario, one v_d)
        self._cst: dict[tuple[str, float], FloatArray] = {}

    def solve(
        self,
        memories: list[DenseMemory],
        x0: FloatArray,
        time_to_go_s: FloatArray,
        v_d_mps: float,
        leader_s_m: FloatArray | None,
        relaxed: NDArray[np.bool_],
        max_iter: IntArray | None,
        tick: int,
        batch_n: int | None = None,
    ) -> BatchQpResult:
        """One attempt for ``m`` vehicles: ``x0`` (m, 3), ``time_to_go_s`` (m,), ``leader_s_m``
        (m, H) in each vehicle's frame (NaN: none) or None, ``relaxed`` (m,) which terminal form
        (only where ``T <= horizon``), ``max_iter`` (m,) a lower iteration cap (<= 0: none).
        Accepted solutions update the vehicles' ``memories``. Never raises for a bad solve.
        ``batch_n``: the size of the tracker batch these rows come from (default ``m``); a fleet
        (:func:`agent.jit.compiled_for`) sets up and checks with the compiled loops
        (:mod:`agent.tracker.qp_batch_kernel`), one vehicle with numpy (no numba import)."""
        t0 = time.perf_counter()
        m = x0.shape[0]
        rows = self._row_problems(time_to_go_s, v_d_mps, relaxed)
        start, has_start = _warm_starts(memories, tick, m, self._h)
        lead = leader_s_m
        compiled = compiled_for(m if batch_n is None else batch_n)
        prepare = self._prepare_compiled if compiled else self._prepare_numpy
        bu, bl, sense, warm_sense, f, k_t, target = prepare(
            x0, time_to_go_s, v_d_mps, lead, relaxed, start, has_start, rows.tail_q, rows.tail_xi
        )
        t_prep = time.perf_counter() - t0
        u_out, status, t_solve = self._solve_rows(
            rows, f, bu, bl, sense, warm_sense, has_start, k_t, memories, max_iter
        )

        t1 = time.perf_counter()
        ok = status == 1
        jerk, states, accepted, term = self._finish(
            compiled, x0, u_out, ok, time_to_go_s, v_d_mps, lead, k_t, target
        )
        for i in np.flatnonzero(accepted).tolist():
            memories[i].last_u = jerk[i]
            memories[i].last_tick = tick
        share = (t_prep + time.perf_counter() - t1) / max(m, 1)
        return BatchQpResult(
            status=status, accepted=accepted, jerk_mps3=jerk, states=states,
            terminal_error=term, solve_time_s=t_solve + share,
        )

    def _row_problems(
        self, time_to_go_s: FloatArray, v_d_mps: float, relaxed: NDArray[np.bool_]
    ) -> _RowProblems:
        """Per row: the cached Hessian (and DAQP model key) of its problem kind (hard or relaxed
        terminal within the horizon, tail cost beyond it) and the tail cost's data."""
        p, c, h = self._p, self._c, self._h
        m = time_to_go_s.shape[0]
        dt = self._st.dt_s
        horizon = h * dt + 1e-9
        keys: list[tuple[int, int]] = []
        hess: list[FloatArray] = []
        tail_q = np.zeros((m, 3, 3))
        tail_xi = np.zeros((m, 3))
        kinds = self._inside_kinds
        for i, (t_i, rel) in enumerate(zip(time_to_go_s.tolist(), relaxed.tolist(), strict=True)):
            if t_i <= horizon:
                # the arrival step, as np.clip(np.ceil(T / dt - 1e-9), 1, H) (finite T)
                kti = min(max(math.ceil(t_i / dt - 1e-9), 1), h)
                kind = kinds.get((rel, kti))
                if kind is None:
                    if rel:
                        hm = c.hessian((1, kti), self._relax_diag, kti)
                    else:
                        hm = c.hessian((0, 0), None, h)
                    kind = ((kti, id(hm)), hm)
                    kinds[(rel, kti)] = kind
                keys.append(kind[0])
                hess.append(kind[1])
            else:
                grid_i, tail_q[i], tail_xi[i] = tail_cost(t_i, v_d_mps, h * dt, p)
                hm = c.hessian((2, grid_i), tail_q[i], h)
                keys.append((-1, id(hm)))
                hess.append(hm)
        return _RowProblems(keys, hess, tail_q, tail_xi)

    def _solve_rows(
        self, rows: _RowProblems, f: FloatArray, bu: FloatArray, bl: FloatArray,
        sense: NDArray[np.int32], warm_sense: NDArray[np.int32], has_start: NDArray[np.bool_],
        k_t: IntArray, memories: list[DenseMemory], max_iter: IntArray | None,
    ) -> tuple[FloatArray, IntArray, FloatArray]:
        """One native DAQP solve per row on the cached model of its key (vectors only): jerks
        (NaN unless solved), statuses and solve times. A solver exception is a failed solve."""
        c, p, h = self._c, self._p, self._h
        m = f.shape[0]
        u_out = np.full((m, h), np.nan)
        status = np.full(m, SOLVER_EXCEPTION_STATUS, dtype=np.int64)
        t_solve = np.zeros(m)
        caps = [0] * m if max_iter is None else max_iter.tolist()
        warm_ok = has_start.tolist()
        perf = time.perf_counter
        for i, (k_ti, cap_i, warm_i, mem) in enumerate(
            zip(k_t.tolist(), caps, warm_ok, memories, strict=True)
        ):
            ts = perf()
            try:
                cap = p.qp_max_iter if warm_i else p.qp_max_iter_cold
                if cap_i > 0:
                    cap = min(cap, cap_i)
                flag, u, info = solve_cached(
                    c, rows.keys[i], rows.hess[i], f[i], c.a_matrix(k_ti if k_ti > 0 else h),
                    bu[i], bl[i], sense[i], warm_sense[i] if warm_i else None, cap,
                )
                mem.n_solves += 1
                mem.last_iterations = (
                    int(info.get("iterations", 0)) if isinstance(info, dict) else 0
                )
                st = _STATUS.get(flag, SOLVER_EXCEPTION_STATUS)
                if st == 1:
                    u_out[i] = np.asarray(u, dtype=np.float64)
                status[i] = st
            except Exception:  # noqa: BLE001 - the control loop must never see a solver exception
                status[i] = SOLVER_EXCEPTION_STATUS
            t_solve[i] = perf() - ts
        return u_out, status, t_solve

    def _prepare_compiled(
        self, x0: FloatArray, t_go: FloatArray, v_d: float, lead: FloatArray | None,
        relaxed: NDArray[np.bool_], start: FloatArray, has_start: NDArray[np.bool_],
        tail_q: FloatArray, tail_xi: FloatArray,
    ) -> tuple[FloatArray, FloatArray, NDArray[np.int32], NDArray[np.int32], FloatArray,
               IntArray, FloatArray]:
        """:meth:`_prepare_numpy` as one compiled loop (:mod:`agent.tracker.qp_batch_kernel`)."""
        from agent.tracker import qp_batch_kernel as kq

        p, h, m = self._p, self._h, x0.shape[0]
        nrow = 4 * h + 3
        bu, bl = np.empty((m, nrow)), np.empty((m, nrow))
        sense = np.empty((m, nrow), dtype=np.int32)
        warm = np.empty((m, nrow), dtype=np.int32)
        f = np.empty((m, h))
        k_t = np.full(m, -1, dtype=np.int64)
        target = np.zeros((m, 3))
        cst = self._cst.get(("prepare", v_d))
        if cst is None:
            cst = np.array([
                p.jerk_max_mps3, p.jerk_min_mps3, p.headway_m + p.margin_headway_m,
                min(p.v_min_mps + p.margin_v_mps, v_d), max(p.v_max_mps - p.margin_v_mps, v_d),
                p.a_min_mps2 + p.margin_a_mps2, p.a_max_mps2 - p.margin_a_mps2,
            ])
            self._cst[("prepare", v_d)] = cst
        kq.prepare(
            np.ascontiguousarray(x0), np.ascontiguousarray(t_go), float(v_d),
            self._no_lead if lead is None else np.ascontiguousarray(lead), lead is not None,
            np.ascontiguousarray(relaxed, dtype=np.bool_), start, has_start, tail_q, tail_xi,
            self._phi_rows_t, self._phi_k, self._gamma_k, self._a_base_t, self._c.relax_w, cst,
            bool(p.check_headway_after_arrival), self._t_grid, self._st.dt_s,
            bu, bl, sense, warm, f, k_t, target,
        )
        return bu, bl, sense, warm, f, k_t, target

    def _prepare_numpy(
        self, x0: FloatArray, time_to_go_s: FloatArray, v_d_mps: float,
        leader_s_m: FloatArray | None, relaxed: NDArray[np.bool_], start: FloatArray,
        has_start: NDArray[np.bool_], tail_q: FloatArray, tail_xi: FloatArray,
    ) -> tuple[FloatArray, FloatArray, NDArray[np.int32], NDArray[np.int32], FloatArray,
               IntArray, FloatArray]:
        """Bounds ``bu, bl`` (m, 4H+3), constraint types and their warm-start form, linear
        costs ``f`` (m, H), arrival steps ``k_t`` (-1: tail cost) and targets, as array ops."""
        p, c, h = self._p, self._c, self._h
        m = x0.shape[0]
        free = x0 @ self._phi_rows_t  # (m, 3H): zero-jerk s, v, a responses
        nrow = 4 * h + 3
        bu = np.empty((m, nrow))
        bl = np.empty((m, nrow))
        bu[:, :h] = p.jerk_max_mps3
        bl[:, :h] = p.jerk_min_mps3
        if leader_s_m is None:
            bu[:, h : 2 * h] = _INF
        else:
            ub_s = leader_s_m - (p.headway_m + p.margin_headway_m)
            ub_s[np.isnan(ub_s)] = _INF
            if not p.check_headway_after_arrival:
                ub_s[self._t_grid[None, :] > time_to_go_s[:, None] + 1e-9] = _INF
            bu[:, h : 2 * h] = np.minimum(ub_s, _INF) - free[:, :h]
        bl[:, h : 2 * h] = -_INF
        bl[:, 2 * h : 3 * h] = min(p.v_min_mps + p.margin_v_mps, v_d_mps) - free[:, h : 2 * h]
        bu[:, 2 * h : 3 * h] = max(p.v_max_mps - p.margin_v_mps, v_d_mps) - free[:, h : 2 * h]
        bl[:, 3 * h : 4 * h] = p.a_min_mps2 + p.margin_a_mps2 - free[:, 2 * h :]
        bu[:, 3 * h : 4 * h] = p.a_max_mps2 - p.margin_a_mps2 - free[:, 2 * h :]
        bu[:, 4 * h :] = _INF
        bl[:, 4 * h :] = -_INF
        sense = np.zeros((m, nrow), dtype=np.int32)
        f = np.zeros((m, h))

        dt = self._st.dt_s
        inside = time_to_go_s <= h * dt + 1e-9
        k_t = np.full(m, -1, dtype=np.int64)
        target = np.zeros((m, 3))
        ii = np.flatnonzero(inside)
        if ii.size:  # arrival step and target (agent.tracker.qp_problem.arrival_target)
            kt = np.clip(np.ceil(time_to_go_s[ii] / dt - 1e-9), 1, h).astype(np.int64)
            k_t[ii] = kt
            target[ii, 0] = v_d_mps * (kt * dt - time_to_go_s[ii])
            target[ii, 1] = v_d_mps
            dev = np.einsum("nij,nj->ni", self._phi_k[kt - 1], x0[ii]) - target[ii]
            rel = relaxed[ii]
            ri, hi_ = ii[rel], ii[~rel]
            if ri.size:
                f[ri] = np.einsum("nij,ni->nj", self._gamma_k[kt[rel] - 1], c.relax_w * dev[rel])
            if hi_.size:
                # the terminal condition replaces the box at k_T (as in the OSQP form)
                kh = kt[~rel] - 1
                for j in range(3):
                    bu[hi_, h + j * h + kh] = _INF
                    bl[hi_, h + j * h + kh] = -_INF
                bu[hi_, 4 * h :] = -dev[~rel]
                bl[hi_, 4 * h :] = -dev[~rel]
                sense[hi_, 4 * h :] = _EQ
        ti = np.flatnonzero(~inside)
        if ti.size:  # tail cost: f = Gamma_H' Q (Phi_H x0 - xi)
            d = np.einsum("ij,nj->ni", self._phi_k[h - 1], x0[ti]) - tail_xi[ti]
            f[ti] = np.einsum("nij,nj->ni", tail_q[ti], d) @ self._gamma_k[h - 1]

        # warm start: constraints active at the last plan (shifted one step) marked active
        warm_sense = sense.copy()
        wi = np.flatnonzero(has_start)
        if wi.size:
            us = start[wi]
            val = np.empty((wi.size, nrow))
            val[:, :h] = us
            val[:, h : 4 * h] = us @ self._a_base_t
            kk = np.where(k_t[wi] > 0, k_t[wi], h) - 1
            val[:, 4 * h :] = np.einsum("nij,nj->ni", self._gamma_k[kk], us)
            tol = 1e-7
            ws = warm_sense[wi]
            free_c = ws == _INEQ
            ws[free_c & (val >= bu[wi] - tol)] = _ACTIVE_UPPER
            ws[free_c & (val <= bl[wi] + tol)] = _ACTIVE_LOWER
            warm_sense[wi] = ws
        return bu, bl, sense, warm_sense, f, k_t, target

    def _finish(
        self, compiled: bool, x0: FloatArray, u_out: FloatArray, ok: NDArray[np.bool_],
        time_to_go_s: FloatArray, v_d_mps: float, leader_s_m: FloatArray | None, k_t: IntArray,
        target: FloatArray,
    ) -> tuple[FloatArray, FloatArray, NDArray[np.bool_], FloatArray]:
        """Clipped jerks, exact roll-outs (NaN where not solved), acceptance and terminal errors;
        as array ops, or with ``compiled`` as one compiled loop
        (:mod:`agent.tracker.qp_batch_kernel`, the same results)."""
        p, h, m = self._p, self._h, x0.shape[0]
        if compiled:
            from agent.tracker import qp_batch_kernel as kq

            cst = self._cst.get(("finish", v_d_mps))
            if cst is None:
                tol = POST_CHECK_TOL
                cst = np.array([
                    p.jerk_min_mps3, p.jerk_max_mps3, min(p.v_min_mps, v_d_mps) - tol,
                    max(p.v_max_mps, v_d_mps) + tol, p.a_min_mps2 - tol, p.a_max_mps2 + tol,
                    p.headway_m, tol,
                ])
                self._cst[("finish", v_d_mps)] = cst
            jerk, states = np.empty((m, h)), np.empty((m, h, 3))
            accepted, term = np.empty(m, dtype=np.bool_), np.empty((m, 3))
            kq.finish(
                np.ascontiguousarray(x0), u_out, ok, np.ascontiguousarray(time_to_go_s),
                self._no_lead if leader_s_m is None else np.ascontiguousarray(leader_s_m),
                leader_s_m is not None, k_t, target, self._phi_stack, self._gamma_stack, cst,
                bool(p.check_headway_after_arrival), self._t_grid, jerk, states, accepted, term,
            )
            return jerk, states, accepted, term
        jerk = np.where(ok[:, None], np.clip(u_out, p.jerk_min_mps3, p.jerk_max_mps3), np.nan)
        flat = x0 @ self._phi_t + np.nan_to_num(jerk) @ self._gamma_t
        states = flat.reshape(m, h, 3)
        states[~ok] = np.nan
        accepted = ok & self._post_check(states, leader_s_m, time_to_go_s, v_d_mps)
        term = np.zeros((m, 3))
        ii = np.flatnonzero(k_t > 0)
        if ii.size:
            term[ii] = states[ii, k_t[ii] - 1] - target[ii]
        return jerk, states, accepted, term

    def _post_check(
        self, states: FloatArray, leader_s_m: FloatArray | None, time_to_go_s: FloatArray,
        v_d_mps: float,
    ) -> NDArray[np.bool_]:
        """:meth:`agent.tracker.osqp_qp.VehicleQP._post_check` for every row: the exact roll-out
        against the true (untightened) bounds."""
        p, tol = self._p, POST_CHECK_TOL
        with np.errstate(invalid="ignore"):
            ok = np.all(np.isfinite(states), axis=(1, 2))
            v, a = states[:, :, 1], states[:, :, 2]
            ok &= v.min(axis=1) >= min(p.v_min_mps, v_d_mps) - tol
            ok &= v.max(axis=1) <= max(p.v_max_mps, v_d_mps) + tol
            ok &= a.min(axis=1) >= p.a_min_mps2 - tol
            ok &= a.max(axis=1) <= p.a_max_mps2 + tol
            if leader_s_m is not None:
                gap = leader_s_m - states[:, :, 0] - p.headway_m
                if not p.check_headway_after_arrival:
                    late = self._t_grid[None, :] > time_to_go_s[:, None] + 1e-9
                    gap = np.where(late, np.nan, gap)
                ok &= ~np.any(gap < -tol, axis=1)
        return ok
