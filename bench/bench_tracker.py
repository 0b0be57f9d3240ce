"""Benchmark of the minimum-jerk arrival tracker: ``python bench/bench_tracker.py``.

Prints, per vehicle per control step:

* the analytic path batched over 1, 100 and 1000 vehicles (target < 1 us/vehicle at 1000);
* the QP path for a 5 s horizon at 0.1 s (50 steps): cold (new OSQP object: setup + first solve)
  and warm (receding-horizon closed loop, solver updated and warm-started every tick), median
  and p99 (targets: warm median < 200 us, p99 < 1 ms);
* a batched QP-path step: one ``BatchTracker.step`` of 100 vehicles that all need the QP,
  closed loop, time per QP-path vehicle (issue 12 target: at most 50 us).

The last lines print each issue-12 target with the value measured in this run, met or missed.

BLAS is pinned to one thread unless ``OPENBLAS_NUM_THREADS`` is set: the batch matmul is tiny
(N x 6 times 6 x 200) and a multi-threaded BLAS only adds hand-off cost, badly so on a loaded host.
Timings are printed, never asserted.
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # before numpy is imported

import argparse  # noqa: E402
import time  # noqa: E402
from collections.abc import Sequence  # noqa: E402

import numpy as np  # noqa: E402

from agent.tracker.batch import BatchTracker, TrackerParams, TrackerPath  # noqa: E402
from agent.tracker.dynamics import triple_integrator_step  # noqa: E402
from agent.tracker.osqp_qp import VehicleQP  # noqa: E402
from agent.tracker.plan import predict_leader_constant_accel, solve_min_jerk, time_grid  # noqa: E402
from agent.tracker.qp_problem import QpStructure  # noqa: E402

V_D = 10.0


def bench_analytic(params: TrackerParams, n: int, repeats: int, rng: np.random.Generator) -> None:
    """Per-vehicle time of one ``BatchTracker.step`` where every vehicle takes the analytic path."""
    t_go = rng.uniform(6.0, 12.0, n)
    x = np.stack([-t_go * V_D + rng.uniform(-2, 2, n), V_D + rng.uniform(-0.3, 0.3, n),
                  np.zeros(n)], axis=1)
    ids = np.arange(n)
    bt = BatchTracker(params)
    res = bt.step(ids, x, t_go, V_D)
    assert np.all(res.path == TrackerPath.ANALYTIC), "benchmark batch must be all-analytic"
    times = np.empty(repeats)
    for r in range(repeats):
        t0 = time.perf_counter()
        bt.step(ids, x, t_go, V_D)
        times[r] = time.perf_counter() - t0
    per = times / n * 1e6
    print(f"analytic  N={n:5d}: median {np.median(per):8.3f} us/vehicle   "
          f"p99 {np.percentile(per, 99):8.3f} us/vehicle   (step median "
          f"{np.median(times) * 1e6:9.1f} us)")


def bench_qp_cold(params: TrackerParams, repeats: int) -> None:
    """New solver per solve: OSQP setup plus first solve, warm-started from the analytic plan."""
    st = QpStructure.build(params.horizon_steps, params.dt_s)
    ts, tj = time_grid(params)
    x0 = np.array([-110.0, 10.0, 0.0])
    plan = solve_min_jerk(x0[None, :], np.array([8.5]), V_D)
    warm = np.concatenate([plan.states(ts)[0].ravel(), plan.jerk(tj)[0]])
    setup_and_solve = np.empty(repeats)
    solve_only = np.empty(repeats)
    for r in range(repeats):
        t0 = time.perf_counter()
        qp = VehicleQP(st, params)
        sol = qp.solve(x0, 8.5, V_D, None, warm, relaxed=False, tick=1)
        setup_and_solve[r] = time.perf_counter() - t0
        solve_only[r] = sol.solve_time_s
    _print_stats("QP cold (setup + 1st solve)", setup_and_solve)
    _print_stats("QP cold (1st solve only)   ", solve_only)


def bench_qp_batch(params: TrackerParams, n: int, ticks: int) -> float:
    """Closed loop of ``n`` vehicles in one batch whose slots are out of reach (each needs the
    relaxed QP every tick): median time per QP-path vehicle of the ticks where at least 90 % of
    the batch took a QP path [s]."""
    rng = np.random.default_rng(3)
    t_go0 = rng.uniform(2.5, 4.5, n)
    x = np.column_stack([-V_D * t_go0 - rng.uniform(8, 15, n), np.full(n, V_D), np.zeros(n)])
    ids = np.arange(n)
    bt = BatchTracker(params)
    per: list[float] = []
    for k in range(ticks):
        t0 = time.perf_counter()
        res = bt.step(ids, x, t_go0 - k * params.dt_s, V_D)
        dt = time.perf_counter() - t0
        on_qp = int(np.isin(res.path, (TrackerPath.QP, TrackerPath.RELAXED)).sum())
        if k > 0 and on_qp >= 0.9 * n:
            per.append(dt / on_qp)
        x = triple_integrator_step(x, res.jerk_mps3, params.dt_s)
    if not per:
        print(f"QP batch N={n}: no tick had 90 % of the batch on the QP path")
        return float("nan")
    med = float(np.median(per))
    print(f"QP batch  N={n:5d}: median {med * 1e6:8.1f} us per QP-path vehicle "
          f"(p99 {np.percentile(per, 99) * 1e6:.1f} us, {len(per)} ticks, "
          f"{bt.n_pooled_solvers} pooled OSQP objects for {bt.n_solvers} vehicles)")
    return med


def bench_qp_warm(params: TrackerParams, episodes: int) -> tuple[float, float]:
    """Closed loop: a speed-cap-bound vehicle and a vehicle behind a slower leader, re-planned every
    tick; statistics over the QP ticks after the first one of each episode."""
    warm: list[float] = []
    first: list[float] = []
    counts = np.zeros(4, dtype=int)
    rng = np.random.default_rng(7)
    for ep in range(episodes):
        for scenario in ("speed-cap", "headway"):
            bt = BatchTracker(params)
            if scenario == "speed-cap":
                x = np.array([[-110.0 + rng.uniform(-2, 2), 10.0, 0.0]])
                t_go0, lead = 8.5, None
            else:
                x = np.array([[-80.0 + rng.uniform(-2, 2), 10.0, 0.0]])
                t_go0 = 9.0
                lead = np.array([[-55.0, 8.0, 0.0]])
            seen_qp = False
            for k in range(int(t_go0 / params.dt_s)):
                pred = None if lead is None else predict_leader_constant_accel(lead, params)
                res = bt.step([ep], x, [t_go0 - k * params.dt_s], V_D, pred)
                counts[res.path[0]] += 1
                if res.path[0] in (TrackerPath.QP, TrackerPath.RELAXED):
                    (warm if seen_qp else first).append(float(res.solve_time_s[0]))
                    seen_qp = True
                x = triple_integrator_step(x, res.jerk_mps3, params.dt_s)
                if lead is not None:
                    lead = triple_integrator_step(lead, np.zeros(1), params.dt_s)
    print(f"closed-loop ticks by path: ANALYTIC {counts[0]}, QP {counts[1]}, "
          f"RELAXED {counts[2]}, FALLBACK {counts[3]}")
    _print_stats("QP first solve of episode  ", np.asarray(first))
    _print_stats("QP warm (receding horizon) ", np.asarray(warm))
    return float(np.median(warm)), float(np.percentile(warm, 99))


def _print_stats(label: str, t_s: np.ndarray) -> None:
    us = t_s * 1e6
    print(f"{label}: median {np.median(us):8.1f} us   p99 {np.percentile(us, 99):8.1f} us   "
          f"max {us.max():8.1f} us   (n={us.size})")


def main(argv: Sequence[str] | None = None) -> int:
    """Run all benchmarks and print the measured numbers."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=300, help="repetitions per measurement")
    parser.add_argument("--episodes", type=int, default=10, help="closed-loop QP episodes")
    parser.add_argument(
        "--solvers", nargs="+", default=["osqp", "daqp"], choices=["osqp", "daqp"],
        help="QP backends to time (TrackerParams.qp_solver)",
    )
    args = parser.parse_args(argv)
    params = TrackerParams()
    rng = np.random.default_rng(0)
    print(f"horizon {params.horizon_s} s at dt {params.dt_s} s ({params.horizon_steps} steps), "
          f"OPENBLAS_NUM_THREADS={os.environ.get('OPENBLAS_NUM_THREADS')}")
    for n in (1, 100, 1000):
        bench_analytic(params, n, args.repeats, rng)
    bench_qp_cold(params, max(20, args.repeats // 5))

    def verdict(ok: bool) -> str:
        return "met" if ok else "MISSED"

    for solver in args.solvers:
        p_s = params.model_copy(update={"qp_solver": solver})
        print(f"--- QP backend {solver}")
        med, p99 = bench_qp_warm(p_s, args.episodes)
        batch = bench_qp_batch(p_s, 100, 20)
        print(f"[{solver}] target batched QP-path step, 100 vehicles: {batch * 1e6:.1f} us/vehicle"
              f" <= 50 us: {verdict(batch <= 50e-6)}")
        print(f"[{solver}] target single-vehicle warm median: {med * 1e6:.1f} us < 200 us: "
              f"{verdict(med < 200e-6)}")
        print(f"[{solver}] target single-vehicle warm p99: {p99 * 1e6:.1f} us < 1000 us: "
              f"{verdict(p99 < 1e-3)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
