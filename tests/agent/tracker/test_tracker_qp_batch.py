"""The batched DAQP path (agent.tracker.qp_batch) against the per-vehicle DAQP form
(agent.tracker.dense_qp) and the OSQP reference (agent.tracker.osqp_qp), on recorded and built
problems."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from agent.tracker import dense_qp as td
from agent.tracker.batch import BatchTracker, TrackerParams
from agent.tracker.dense_qp import DenseVehicleQP
from agent.tracker.dynamics import triple_integrator_step
from agent.tracker.osqp_qp import VehicleQP
from agent.tracker.qp_batch import BatchDenseQp, DenseMemory
from agent.tracker.qp_problem import QpStructure
from tests.agent.tracker.qp_problems import V_D, qp_problems
from tests.agent.tracker.test_tracker_dense import COST_RTOL, JERK_ATOL, _cost

#: Real problems of a development-seed paper run (tests/agent/tracker/record_qp_problems.py, seed
#: 11).
RECORDED = Path(__file__).parent / "data" / "qp_recorded_seed11.npz"
#: Batched and per-vehicle DAQP run the same active-set method on the same data; only the order
#: of floating-point sums in the set-up differs, so their jerks agree to rounding.
SAME_SOLVER_ATOL = 1e-7


def _recorded() -> list[tuple[np.ndarray, float, float, np.ndarray, bool]]:
    d = np.load(RECORDED)
    return [
        (d["x0"][k], float(d["t_go"][k]), float(d["v_d"][k]), d["lead"][k], bool(d["relaxed"][k]))
        for k in range(d["x0"].shape[0])
    ]


def _batch_solve(
    probs: list[tuple[np.ndarray, float, float, np.ndarray | None, bool]], v_d: float,
    batch: BatchDenseQp, mems: list[DenseMemory], tick: int, batch_n: int | None = None,
) -> object:
    h = TrackerParams().horizon_steps
    lead = np.array([np.full(h, np.nan) if pr[3] is None else pr[3] for pr in probs])
    return batch.solve(
        mems, np.array([pr[0] for pr in probs]), np.array([pr[1] for pr in probs]), v_d, lead,
        np.array([pr[4] for pr in probs]), None, tick, batch_n=batch_n,
    )


def test_batch_equals_per_vehicle_daqp_on_built_problems() -> None:
    """All problem kinds in one batch, two ticks (cold, then warm from each vehicle's own plan):
    the same acceptance and jerk as one DenseVehicleQP per vehicle."""
    p = TrackerParams()
    st = QpStructure.build(p.horizon_steps, p.dt_s)
    probs = [(x0, t, V_D, lead, rel) for x0, t, lead, rel in qp_problems(p, 45)]
    batch = BatchDenseQp(st, p, td.DenseQpCache(st, p))
    mems = [DenseMemory() for _ in probs]
    singles = [DenseVehicleQP(st, p, cache=td.DenseQpCache(st, p)) for _ in probs]
    n_acc = 0
    for tick in (1, 2):
        res = _batch_solve(probs, V_D, batch, mems, tick)
        for k, (x0, t, _, lead, rel) in enumerate(probs):
            ref = singles[k].solve(x0, t, V_D, lead, None, rel, tick)
            assert bool(res.accepted[k]) == ref.accepted, k  # type: ignore[attr-defined]
            if ref.accepted:
                n_acc += 1
                got = res.jerk_mps3[k]  # type: ignore[attr-defined]
                np.testing.assert_allclose(got, ref.jerk_mps3, atol=SAME_SOLVER_ATOL)
                np.testing.assert_allclose(
                    res.terminal_error[k], ref.terminal_error, atol=1e-6  # type: ignore[attr-defined]
                )
    assert n_acc >= 50


#: OSQP solved to eps_abs = eps_rel = 1e-9 and polished is the reference on recorded problems:
#: the batch (an exact active-set optimum) matches its jerks to 1e-6 m/s^3 and its cost to 1e-6
#: relative (largest seen: 4e-7 m/s^3 and 1e-9). OSQP at the tracker's eps 1e-4 is 5-30 % above
#: the optimum on these near-arrival problems, so it is not the yardstick here.
REF_PARAMS = TrackerParams(
    qp_eps_abs=1e-9, qp_eps_rel=1e-9, qp_polish=True, qp_max_iter=100000,
    qp_max_iter_cold=100000,
)
REF_JERK_ATOL = 1e-6
REF_COST_RTOL = 1e-6


@pytest.mark.parametrize("form", ["recorded", "hard"])
def test_batch_matches_osqp_on_recorded_problems(form: str) -> None:
    """Problems recorded from a seed-11 paper run, in their recorded terminal form (mostly
    relaxed) and all in the hard form, solved as one batch: wherever the OSQP reference accepts a
    solution the batch does too, with the same jerk and cost to the stated tolerances."""
    p = TrackerParams()
    st = QpStructure.build(p.horizon_steps, p.dt_s)
    probs = _recorded()
    if form == "hard":
        probs = [(x0, t, v, lead, False) for x0, t, v, lead, _ in probs]
    assert len({pr[2] for pr in probs}) == 1
    v_d = probs[0][2]
    batch = BatchDenseQp(st, p, td.DenseQpCache(st, p))
    res = _batch_solve(probs, v_d, batch, [DenseMemory() for _ in probs], 1)
    n_cmp = 0
    for k, (x0, t, _, lead, rel) in enumerate(probs):
        lead_k = lead if np.isfinite(lead).any() else None
        ref = VehicleQP(st, REF_PARAMS).solve(x0, t, v_d, lead_k, None, rel, 1)
        if not ref.accepted:
            continue
        assert res.accepted[k], k  # type: ignore[attr-defined]
        n_cmp += 1
        got = res.jerk_mps3[k]  # type: ignore[attr-defined]
        np.testing.assert_allclose(got, ref.jerk_mps3, atol=REF_JERK_ATOL)

        class _Sol:
            jerk_mps3 = got
            terminal_error = res.terminal_error[k]  # type: ignore[attr-defined]

        c_ref, c_got = _cost(ref, rel, p), _cost(_Sol, rel, p)
        assert abs(c_got - c_ref) <= REF_COST_RTOL * c_ref, k
    assert n_cmp >= (20 if form == "recorded" else 1)


def test_tracker_default_osqp_tolerance_stays_within_the_dense_test_bounds() -> None:
    """The built problems of test_tracker_dense at the tracker's own OSQP settings, solved as one
    batch: the first jerk within JERK_ATOL and the cost within COST_RTOL of OSQP's."""
    p = TrackerParams()
    st = QpStructure.build(p.horizon_steps, p.dt_s)
    probs = [(x0, t, V_D, lead, rel) for x0, t, lead, rel in qp_problems(p, 45)]
    res = _batch_solve(probs, V_D, BatchDenseQp(st, p, td.DenseQpCache(st, p)),
                       [DenseMemory() for _ in probs], 1)
    n_cmp = 0
    for k, (x0, t, _, lead, rel) in enumerate(probs):
        ref = VehicleQP(st, p).solve(x0, t, V_D, lead, None, rel, 1)
        assert bool(res.accepted[k]) == ref.accepted, k  # type: ignore[attr-defined]
        if not ref.accepted:
            continue
        n_cmp += 1
        got = res.jerk_mps3[k]  # type: ignore[attr-defined]
        assert abs(got[0] - ref.jerk_mps3[0]) < JERK_ATOL, k

        class _Sol:
            jerk_mps3 = got
            terminal_error = res.terminal_error[k]  # type: ignore[attr-defined]

        c_ref, c_got = _cost(ref, rel, p), _cost(_Sol, rel, p)
        assert abs(c_got - c_ref) <= COST_RTOL * c_ref + 1e-6, k
    assert n_cmp >= 25


def test_tracker_batch_and_per_vehicle_paths_agree_in_closed_loop() -> None:
    """BatchTracker with the batched DAQP path and with the per-vehicle one: the same paths every
    tick and the same states to rounding, for a batch that needs the relaxed QP."""
    rng = np.random.default_rng(3)
    n = 12
    t0 = rng.uniform(2.0, 4.5, n)
    x_init = np.column_stack([-V_D * t0 - rng.uniform(8, 15, n), np.full(n, V_D), np.zeros(n)])
    out = []
    for batched in (True, False):
        bt = BatchTracker(TrackerParams())
        if not batched:
            bt._batch = None  # the per-vehicle DenseVehicleQP loop
        x = x_init.copy()
        paths = []
        for k in range(20):
            res = bt.step(np.arange(n), x, np.maximum(t0 - k * 0.1, 0.05), V_D)
            paths.append(res.path.copy())
            x = triple_integrator_step(x, res.jerk_mps3, 0.1)
        out.append((x, np.array(paths)))
    np.testing.assert_array_equal(out[0][1], out[1][1])
    np.testing.assert_allclose(out[0][0], out[1][0], atol=1e-7)


def test_compiled_and_numpy_set_up_agree() -> None:
    """The compiled set-up and check (agent.tracker.qp_batch_kernel) against the numpy form: the
    same bounds, types, warm starts and costs, then the same solutions, over three ticks of the
    built problems (leaders, tail costs, hard and relaxed terminals)."""
    p_c = p_n = TrackerParams()
    st = QpStructure.build(p_c.horizon_steps, p_c.dt_s)
    probs = [(x0, t, V_D, lead, rel) for x0, t, lead, rel in qp_problems(p_c, 45)]
    b_c = BatchDenseQp(st, p_c, td.DenseQpCache(st, p_c))
    b_n = BatchDenseQp(st, p_n, td.DenseQpCache(st, p_n))
    m_c = [DenseMemory() for _ in probs]
    m_n = [DenseMemory() for _ in probs]
    h = p_c.horizon_steps
    x0 = np.array([pr[0] for pr in probs])
    t = np.array([pr[1] for pr in probs])
    lead = np.array([np.full(h, np.nan) if pr[3] is None else pr[3] for pr in probs])
    rel = np.array([pr[4] for pr in probs])
    rng = np.random.default_rng(4)
    start = rng.uniform(-2, 2, (len(probs), h))
    has = rng.random(len(probs)) < 0.6
    tq = np.array([np.eye(3) * (k + 1.0) for k in range(len(probs))])
    xi = rng.uniform(-50, 10, (len(probs), 3))
    for leaders in (lead, None):
        a = b_c._prepare_compiled(x0, t, V_D, leaders, rel, start, has, tq, xi)
        b = b_n._prepare_numpy(x0, t, V_D, leaders, rel, start, has, tq, xi)
        for got, ref in zip(a, b, strict=True):
            np.testing.assert_allclose(got, ref, rtol=1e-12, atol=1e-9)
    for tick in (1, 2, 3):
        r_c = _batch_solve(probs, V_D, b_c, m_c, tick)  # 45 rows: a fleet, compiled
        r_n = _batch_solve(probs, V_D, b_n, m_n, tick, batch_n=1)  # as for one vehicle: numpy
        np.testing.assert_array_equal(r_c.accepted, r_n.accepted)  # type: ignore[attr-defined]
        np.testing.assert_array_equal(r_c.status, r_n.status)  # type: ignore[attr-defined]
        for name in ("jerk_mps3", "states", "terminal_error"):
            np.testing.assert_allclose(
                getattr(r_c, name), getattr(r_n, name), rtol=1e-9, atol=1e-7, equal_nan=True
            )
