"""Measure every numba kernel against its numpy twin: compile, cache load, runtime, episode share.

Run: ``.venv/bin/python bench/bench_kernels.py [--repeat R] [--episode-s S] [--no-episode]``.

1. **Compile and load** (every kernel): a child process with a fresh ``NUMBA_CACHE_DIR``
   (a temp dir) calls each operation's compiled form once at n=1 and once at n=150; the time of
   those first calls is the compile (plus numba's own first import); a second child on the same
   cache dir gives the cache-load time. numba's ``numba:compile`` events give the compile seconds
   per dispatcher (top-level only), so the simulator kernels are covered by the episode child.
2. **Runtime**: per operation, the compiled and the numpy form on the same input at n=1 and
   n=150, the minimum over ``R`` repeats of the mean per call (the host is shared: minima).
3. **Share**: a paper episode of ``S`` seconds (fresh cache again) under the compile recorder and
   cProfile: each operation's Python caller's cumulative time as a share of the episode.

The choice made from it (2026-12-24, this loaded 2-core host; the dropped kernels were measured by
this script on main 43081f8, before they went): compile seconds on a first run against the time
saved per paper episode (~7,200 ticks). Kept, chosen by batch size (agent.jit.compiled_for): the
fallback roll-out (2,000 calls, numpy ~1.3-1.7 ms vs ~5 us: saves ~2.6 s for ~0.9 s of compile),
the supervisor's filter (6,900 calls, numpy ~0.9 ms vs ~60 us: saves ~6 s for ~0.8 s), the QP
set-up and checks (saves ~0.7 s warm for ~1.5-2 s) and the analytic plan (~0.4 s for ~0.6 s):
the last two do not pay on the first run alone and are kept for the warm runs (dropping both costs
a warm run +1.07 s CPU, +15%). Dropped, numpy being the one form: the coordination step with the
spacing reset (~40 us a tick saved for ~2-5 s of compile, np.argsort compiled inside), the
leaders' shifted plans (~16 us at 150 vehicles, slower than numpy at n=1) and the jerk guard
(~5 us). NUMBA_OPT=0 compiles slower (12.1 s vs 10.3 s for these kernels) and cannot cache some.

The simulator's kernels (2026-12-24, same host, CPU seconds of compile in one process of the
paper run): all kept, their numpy forms costing 2-100x more per call at 150 vehicles (observe
~205 vs ~26 us, the step ~108 vs ~11, rearmost ~240 vs ~2.5, the zone scan ~47 vs ~12, fuel ~54
vs ~8, stops ~24 vs ~1). Their compile was cut from ~7.9 s to ~2.3 s of CPU instead: the
observation's two mergesort argsorts moved out of the kernel (np.lexsort by the caller) and its
outputs written into caller-allocated rows (5.4 s -> 0.7 s), the step's parts inlined (0.8 ->
0.35 s), the safety and zone scans writing into caller arrays (0.6 -> 0.3-0.45 s each).
"""

from __future__ import annotations

import argparse
import cProfile
import json
import os
import pstats
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any
from unittest.mock import patch

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
SIZES = (1, 150)


# ---------------------------------------------------------------------------------------------
# The operations, each as (compiled form, numpy form) on one input of n vehicles
# ---------------------------------------------------------------------------------------------


def _ops(n: int) -> dict[str, tuple[Callable[[], Any], Callable[[], Any]]]:
    from agent.safety import safe_following as sf
    from agent.tracker import dense_qp as td
    from agent.tracker import fallback as fb
    from agent.tracker import plan as tp
    from agent.tracker.batch import BatchTracker, TrackerParams
    from agent.tracker.qp_batch import BatchDenseQp
    from agent.tracker.qp_problem import QpStructure

    rng = np.random.default_rng(7)
    p_c = TrackerParams()
    ops: dict[str, tuple[Callable[[], Any], Callable[[], Any]]] = {}

    # tracker.plan_kernel: analytic min-jerk plan, samples, admissibility
    bt = BatchTracker(p_c)
    t = rng.uniform(0.3, 12.0, n)
    x = np.column_stack([-t * 10.0 + rng.uniform(-6, 6, n), 10.0 + rng.uniform(-4, 4, n),
                         rng.uniform(-1.5, 1.5, n)])
    lead = x[:, :1] + rng.uniform(5.0, 25.0, (n, 1)) + 9.0 * bt._t_state[None, :]
    from agent.tracker import plan_kernel as tk

    def plan_numpy() -> Any:
        plan = tp.solve_min_jerk(x, t, 10.0)
        st, u = tp.sample_plan(plan, bt._basis, bt._t_state, bt._t_jerk)
        return tp.check_plan_constraints(st, u, t, 10.0, lead, p_c)

    ops["tracker.plan"] = (
        lambda: tk.analytic_path(x, t, 10.0, lead, bt._basis, bt._t_state, bt._t_jerk, p_c),
        plan_numpy,
    )

    # tracker.fallback_kernel: the fallback law rolled out over the horizon
    h = p_c.horizon_steps
    state = np.column_stack([rng.uniform(-150, 0, n), rng.uniform(0, 14, n),
                             rng.uniform(-3, 2, n)])
    leader = state[:, 0] + rng.uniform(5.0, 50.0, n)
    leader_path = leader[:, None] + 8.0 * p_c.dt_s * np.arange(1, h + 1)[None, :]
    ops["tracker.fallback"] = (
        lambda: fb.fallback_rollout(state, 10.0, leader_path, p_c, batch_n=100),
        lambda: fb.fallback_rollout_numpy(state, 10.0, leader_path, p_c),
    )

    # tracker.qp_batch_kernel: set-up of the batched dense QPs
    sys.path.insert(0, str(ROOT))
    from tests.agent.tracker.qp_problems import V_D, qp_problems

    st = QpStructure.build(p_c.horizon_steps, p_c.dt_s)
    probs = [(x0, tt, ld, rel) for x0, tt, ld, rel in qp_problems(p_c, max(n, 45))][:n]
    b_c = b_n = BatchDenseQp(st, p_c, td.DenseQpCache(st, p_c))
    x0 = np.array([pr[0] for pr in probs])
    tq_go = np.array([pr[1] for pr in probs])
    leads = np.array([np.full(h, np.nan) if pr[2] is None else pr[2] for pr in probs])
    rel = np.array([pr[3] for pr in probs])
    start = rng.uniform(-2, 2, (len(probs), h))
    has = rng.random(len(probs)) < 0.6
    tq = np.array([np.eye(3) * (k + 1.0) for k in range(len(probs))])
    xi = rng.uniform(-50, 10, (len(probs), 3))
    ops["tracker.qp_batch(prepare)"] = (
        lambda: b_c._prepare_compiled(x0, tq_go, V_D, leads, rel, start, has, tq, xi),
        lambda: b_n._prepare_numpy(x0, tq_go, V_D, leads, rel, start, has, tq, xi),
    )

    # safety.safe_following_kernel: the supervisor's car-following filter
    sp = sf.SupervisorParams()
    jerk = rng.uniform(-2, 2, n)
    obst = state[:, 0] + rng.uniform(2.0, 30.0, n)
    from agent.safety.safe_following_kernel import filter_jerk_rows

    inf = np.full(n, np.inf)

    def filter_numpy() -> Any:
        with patch("agent.safety.safe_following.compiled_for", lambda _n: False):
            return sf.filter_jerk(state, jerk, obst, 0.1, sp)

    ops["safety.filter"] = (
        lambda: filter_jerk_rows(state, jerk.copy(), obst, inf, 0.1, 1e-3, sp.emergency_decel_mps2,
                                 sp.emergency_jerk_mps3, sf.FILTER_ITERATIONS),
        filter_numpy,
    )
    ops.update(_sim_ops(n))
    return ops


def _sim_ops(n: int) -> dict[str, tuple[Callable[[], Any], Callable[[], Any]]]:
    """The simulator's kernels (plant step and observation, the episode's bookkeeping), each
    against the numpy form the plant or monitor runs without numba, on a random state of ``n``
    active vehicles on the paper network (tests/simulator_bridge/plant/test_plant_kernels.py).
    The safety check includes the zone scan and the monitor's Python counting of the random
    state's (many) violations, the same in both forms."""
    sys.path.insert(0, str(ROOT))
    from agent.scenario.model import PAPER
    from simulator_bridge.evaluation.episode import EnergyLosses
    from simulator_bridge.evaluation.metrics import StopAndHopAccumulator
    from simulator_bridge.plant.fuel import SMALL_CAR_1L2_GASOLINE_LINE, SMALL_HATCHBACK_1L2
    from simulator_bridge.runs.simulate import safety_monitor
    from tests.simulator_bridge.plant.test_plant_kernels import DSG, loaded, random_state

    state = random_state(7, n, False)
    ops: dict[str, tuple[Callable[[], Any], Callable[[], Any]]] = {}
    plants = [loaded(state, compiled=c) for c in (True, False)]

    def observe(p: Any) -> Callable[[], Any]:
        def f() -> Any:
            p._obs = None
            return p.observe() if p.compiled else p.observe_reference()
        return f

    ops["plant.observe_state"] = (observe(plants[0]), observe(plants[1]))
    ops["plant.rearmost"] = (plants[0].rearmost, plants[1].rearmost)

    def apply(compiled: bool) -> Callable[[], Any]:
        """One jerk step (the state restored before it: ~5 us in both forms; admission off)."""
        p = loaded(state, compiled=compiled)
        p._admit = lambda: None  # type: ignore[method-assign]
        names = ("x", "seg", "move", "hop", "status", "entered", "t_exit")
        snap = {k: getattr(p, k).copy() for k in names}
        act, step = p._active_idx.copy(), p.step_index
        u = np.random.default_rng(3).normal(0.0, 2.0, n)

        def f() -> None:
            for k, v in snap.items():
                np.copyto(getattr(p, k), v)
            p._active_idx, p.step_index = act, step
            p.apply(jerk_mps3=u)
        return f

    ops["plant.advance_and_move"] = (apply(True), apply(False))
    obs = loaded(state, compiled=False).observe_reference()  # the same as the kernel's
    zc = [safety_monitor(PAPER, DSG).crossings for _ in range(2)]
    zc[1].compiled = False
    ops["evaluation.zone_scan"] = (lambda: zc[0].add(obs), lambda: zc[1].add(obs))
    mons = [safety_monitor(PAPER, DSG) for _ in range(2)]
    mons[1].compiled = False
    ops["evaluation.safety_scan(+zone)"] = (lambda: mons[0].check(obs),
                                               lambda: mons[1].check(obs))
    el = EnergyLosses(plants[0].demand.n, 0.1, SMALL_HATCHBACK_1L2,
                      SMALL_CAR_1L2_GASOLINE_LINE)
    ops["evaluation.fuel_accumulate"] = (lambda: el.add(obs), lambda: el.add_reference(obs))
    sh = StopAndHopAccumulator(plants[0].demand.n, 8, 0.1)
    hop = np.zeros(n, dtype=np.int64)
    ops["evaluation.stop_hop_accumulate"] = (lambda: sh.add(obs.ids, obs.v_mps, hop),
                                             lambda: sh.add_reference(obs.ids, obs.v_mps, hop))
    return ops


def _time(fn: Callable[[], Any], repeat: int, budget_s: float = 0.05) -> float:
    """Minimum over ``repeat`` rounds of the mean seconds per call (rounds of ~budget_s)."""
    fn()
    t0 = time.perf_counter()
    fn()
    one = max(time.perf_counter() - t0, 1e-7)
    k = max(1, min(2000, int(budget_s / one)))
    best = np.inf
    for _ in range(repeat):
        t0 = time.perf_counter()
        for _ in range(k):
            fn()
        best = min(best, (time.perf_counter() - t0) / k)
    return float(best)


# ---------------------------------------------------------------------------------------------
# Children
# ---------------------------------------------------------------------------------------------


def _recorder() -> Any:
    from numba.core import event

    return event.install_recorder("numba:compile")


def _compile_seconds(buffer: list[Any]) -> dict[str, float]:
    """Top-level compile seconds per dispatcher (nested compiles counted in their caller)."""
    out: dict[str, float] = {}
    counts: dict[str, int] = {}
    stack: list[tuple[str, float]] = []
    for ts, ev in buffer:
        disp = ev.data["dispatcher"]
        name = f"{disp.py_func.__module__}.{disp.py_func.__name__}"
        if ev.is_start:
            stack.append((name, ts))
        else:
            nm, t0 = stack.pop()
            if not stack:
                out[nm] = out.get(nm, 0.0) + (ts - t0)
                counts[nm] = counts.get(nm, 0) + 1
    return {f"{k} (x{counts[k]})": v for k, v in out.items()}


def child_compile() -> None:
    t0 = time.perf_counter()
    import numba  # noqa: F401

    t_numba = time.perf_counter() - t0
    first: dict[str, float] = {}
    with _recorder() as rec:
        for n in SIZES:
            ops = _ops(n)
            for name, (comp, _) in ops.items():
                t0 = time.perf_counter()
                comp()
                first[name] = first.get(name, 0.0) + time.perf_counter() - t0
    print(json.dumps({"import_numba_s": t_numba, "first_call_s": first,
                      "compile_s": _compile_seconds(rec.buffer)}))


def child_episode(duration_s: float, prof_path: str) -> None:
    """One paper episode of ``duration_s`` demand under the compile recorder and cProfile."""
    from agent.scenario.model import PAPER
    from simulator_bridge.runs.simulate import run

    dem = PAPER.demand.model_copy(update={"duration_s": duration_s})
    scen = PAPER.model_copy(update={"demand": dem})
    prof = cProfile.Profile()
    t0 = time.perf_counter()
    with _recorder() as rec:
        prof.enable()
        run(scen, "kuramoto", record=False)
        prof.disable()
    wall = time.perf_counter() - t0
    prof.dump_stats(prof_path)
    print(json.dumps({"wall_s": wall, "compile_s": _compile_seconds(rec.buffer)}))


def _child(args: list[str], cache: str) -> dict[str, Any]:
    env = dict(os.environ, NUMBA_CACHE_DIR=cache)
    out = subprocess.run([sys.executable, __file__, *args], env=env, check=True,
                         capture_output=True, text=True, cwd=ROOT).stdout
    return json.loads(out.strip().splitlines()[-1])


#: Python callers of each operation (their cumulative time in the episode's profile)
CALLERS = {
    "tracker.plan": ("batch.py", "_analytic"),
    "tracker.fallback": ("fallback.py", "fallback_rollout"),
    "tracker.qp_batch(prepare)": ("qp_batch.py", "_prepare_compiled"),
    "tracker.qp_batch(finish)": ("qp_batch.py", "_finish"),
    "tracker.guard (numpy)": ("fallback.py", "guard_jerk"),
    "coordination.step (numpy)": ("phase.py", "coordination_step"),
    "coordination.reset (numpy)": ("phase.py", "_apply_reset"),
    "controller.leader (numpy)": ("kuramoto.py", "_predict_leaders"),
    "safety.supervisor step": ("supervisor.py", "step"),
    "tracker step (all)": ("batch.py", "step"),
    "controller step (all)": ("kuramoto.py", "step"),
    "plant.observe_state": ("grid.py", "observe"),
    "plant.advance_and_move": ("grid.py", "apply"),
    "plant.rearmost": ("grid.py", "rearmost"),
    "evaluation.safety_scan(+zone)": ("safety.py", "check"),
    "evaluation.zone_scan": ("zone_crossings.py", "add"),
    "evaluation.fuel_accumulate": ("episode.py", "add"),
    "evaluation.stop_hop_accumulate": ("metrics.py", "add"),
}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=7)
    ap.add_argument("--episode-s", type=float, default=300.0)
    ap.add_argument("--no-episode", action="store_true")
    ap.add_argument("--_child", choices=("compile", "episode"), help=argparse.SUPPRESS)
    ap.add_argument("--_prof", default="", help=argparse.SUPPRESS)
    a = ap.parse_args()
    if a._child == "compile":
        return child_compile()
    if a._child == "episode":
        return child_episode(a.episode_s, a._prof)

    with tempfile.TemporaryDirectory() as cache:
        fresh = _child(["--_child", "compile"], cache)
        warm = _child(["--_child", "compile"], cache)
    print(f"numba import: {fresh['import_numba_s']:.2f} s (fresh) {warm['import_numba_s']:.2f} s")
    print("\n== kernels: first calls at n=1 and n=150 (fresh cache = compile; warm = load)")
    print(f"{'operation':28s} {'fresh s':>8s} {'warm s':>8s}")
    for k, v in fresh["first_call_s"].items():
        print(f"{k:28s} {v:8.2f} {warm['first_call_s'][k]:8.3f}")
    print("compile seconds per dispatcher (numba events):")
    for k, v in sorted(fresh["compile_s"].items(), key=lambda kv: -kv[1]):
        print(f"  {k:60s} {v:6.2f}")

    print(f"\n== runtime per call, min over {a.repeat} rounds (us)")
    print(f"{'operation':28s} " + " ".join(f"{'jit n=' + str(n):>11s} {'np n=' + str(n):>11s}"
                                            for n in SIZES))
    rows: dict[str, list[float]] = {}
    for n in SIZES:
        for k, (comp, nump) in _ops(n).items():
            rows.setdefault(k, []).extend([_time(comp, a.repeat), _time(nump, a.repeat)])
    for k, r in rows.items():
        print(f"{k:28s} " + " ".join(f"{x * 1e6:11.1f}" for x in r))

    if a.no_episode:
        return
    with tempfile.TemporaryDirectory() as cache:
        prof = str(Path(cache) / "ep.prof")
        args = ["--_child", "episode", "--episode-s", str(a.episode_s), "--_prof", prof]
        ep = _child(args, cache)
        warm_ep = _child(args, cache)
        stats = pstats.Stats(prof)
    print(f"\n== paper episode of {a.episode_s:.0f} s demand: {ep['wall_s']:.1f} s wall with a "
          f"fresh cache (compile {sum(ep['compile_s'].values()):.1f} s), "
          f"{warm_ep['wall_s']:.1f} s warm (compile {sum(warm_ep['compile_s'].values()):.1f} s)")
    for k, v in sorted(ep["compile_s"].items(), key=lambda kv: -kv[1]):
        print(f"  compile {k:60s} {v:6.2f}")
    total = max(st[3] for st in stats.stats.values())  # type: ignore[attr-defined]
    print(f"share of the warm episode ({total:.1f} s cumulative under cProfile):")
    for op, (fname, func) in CALLERS.items():
        cum = sum(v[3] for (f, _, fn), v in stats.stats.items()  # type: ignore[attr-defined]
                  if f.endswith(fname) and fn == func)
        print(f"  {op:28s} {cum:7.2f} s {100 * cum / total:5.1f} %")


if __name__ == "__main__":
    main()
