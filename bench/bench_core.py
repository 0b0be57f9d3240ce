"""Benchmark one coordination step (order parameter, projection, reset, Kuramoto, arrival).

Run: ``.venv/bin/python bench/bench_core.py``. Prints time per step and per vehicle for 10, 100,
1,000 and 10,000 vehicles, all-to-all (mean-field form) and sparse (k = 8 nearest), and the
single-vehicle case of the onboard agent (one own phase, tens of peers). Targets (issue 2):
1,000 all-to-all < 100 us per step; sparse linear in edges; single vehicle < 20 us.
"""

from __future__ import annotations

import math
import time

import numpy as np

from agent.coordination import communication as topo
from agent.coordination import phase as ph


def coordination_step(theta, seg, s, off, topology, omega, k_c, dt):  # type: ignore[no-untyped-def]
    """Order parameter (all-to-all or sparse), then reset, projection, arrival time and
    Kuramoto update: what the in-process controller runs."""
    r, psi = topo.mean_field(theta, topology)
    return ph.coordination_step(theta, r, psi, seg, s, off, omega, k_c, dt)


def timeit(fn, reps: int) -> tuple[float, float]:  # type: ignore[no-untyped-def]
    fn()
    times = []
    for _ in range(reps):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    a = np.array(times)
    return float(np.median(a)), float(np.percentile(a, 99))


def _args(rng, n, omega, k_c, dt, lam):  # type: ignore[no-untyped-def]
    seg = rng.integers(0, 24, n)
    s = -rng.uniform(0, 200, n)
    off = np.where(seg >= 12, math.pi, 0.0)
    return (ph.position_to_phase(s, off, lam), seg, s, off, topo.ALL_TO_ALL, omega, k_c, dt)


def main() -> None:
    rng = np.random.default_rng(0)
    omega, k_c, dt, lam = math.pi, 1.0, 0.1, 20.0
    print(f"{'N':>6} {'topology':<12} {'edges':>8} {'median_us':>10} {'p99_us':>9} "
          f"{'ns/vehicle':>11}")
    for n in (10, 100, 1000, 10000):
        seg = rng.integers(0, 24, n)
        s = -rng.uniform(0, 200, n)
        off = np.where(seg >= 12, math.pi, 0.0)
        theta = ph.position_to_phase(s, off, lam)
        xy = rng.uniform(0, 300, (n, 2))
        for name, tp in (("all-to-all", topo.ALL_TO_ALL), ("8-nearest", topo.k_nearest(xy, 8))):
            edges = n * n if isinstance(tp, topo.AllToAll) else tp.n_edges
            reps = 2000 if n <= 1000 else 200
            args = (theta, seg, s, off, tp, omega, k_c, dt)
            med, p99 = timeit(lambda args=args: coordination_step(*args), reps)
            print(f"{n:>6} {name:<12} {edges:>8} {med * 1e6:>10.1f} {p99 * 1e6:>9.1f} "
                  f"{med / n * 1e9:>11.1f}")
    # Reference measured in the same run: numpy's order parameter of 1,000 phases (the issue's
    # "about 16 us here"); the targets scaled by it say whether a noisy run still meets them.
    ref_theta = rng.uniform(-math.pi, math.pi, 1000)
    ref, _ = timeit(lambda: np.exp(1j * ref_theta).mean(), 5000)
    ref_args = _args(rng, 1000, omega, k_c, dt, lam)
    med1000, _ = timeit(lambda: coordination_step(*ref_args), 2000)
    print(f"reference: numpy order parameter of 1000 phases {ref * 1e6:.1f} us (issue: ~16 us); "
          f"1000 all-to-all step = {med1000 / ref:.1f}x reference (target 100/16 = 6.2x)")
    ok = med1000 < 100e-6 or med1000 <= 4.0 * ref
    print(f"issue-12 target, 1000 all-to-all: {med1000 * 1e6:.1f} us < 100 us, or "
          f"{med1000 / ref:.2f}x <= 4x the reference: {'met' if ok else 'MISSED'}")
    # Onboard agent: own phase plus 40 peers' phases -> mean field, then its own step (N = 1).
    peers = rng.uniform(-math.pi, math.pi, 40)
    own = np.array([-3.0])
    seg1, s1 = np.zeros(1, np.int64), np.array([-30.0])

    def agent_step() -> None:
        r, psi = ph.order_parameter(np.concatenate([peers, own]))
        ph.coordination_step(own, r, psi, seg1, s1, 0.0, omega, k_c, dt)

    med, p99 = timeit(agent_step, 5000)
    print(f"single vehicle, 40 peers: median {med * 1e6:.1f} us, p99 {p99 * 1e6:.1f} us per step "
          f"= {med / ref:.2f}x reference (target 20/16 = 1.25x)")


if __name__ == "__main__":
    main()
