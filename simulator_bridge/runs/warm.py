"""Compile the kernels of a process pool's runs once, in the process that starts the pool.

A run compiles the numba kernels it calls on their first call and caches them on disk
(:mod:`agent.jit`). On a first run (nothing cached) the workers of a pool that start runs
together each compile the kernels their runs share (the plant's, the monitors', the
supervisor's) at the same time and each save them: on the README's main job (``kv2x simulate
--out out``, 2 workers, ``aim`` and ``kuramoto`` starting together) 8-13 of its 28 kernels were
compiled and saved twice (2026-12-25, a loaded 2-core host; ~6-7 s of CPU by
``bench/bench_kernels.py``'s compile seconds). Warmed, each is compiled once: a 2-job first run of
``aim`` and ``kuramoto`` on 20 s of demand took 12.7-17.8 s of CPU against 18.4-23.7 s.

:func:`warm_kernels` therefore runs a short copy of each of the first runs (:func:`warm_scenario`:
the same scenario but a few seconds of demand, no drain) in this process before the pool starts.
Its kernels are then compiled here, once; forked workers inherit them compiled (whether or not
numba could write its cache) and spawned ones load them from the cache written here. Which runs
to warm: :func:`runs_to_warm`. The short copy runs the same code as the full run (the same
network, design, plant, controllers and monitors), so its kernels are compiled for the same
argument types; its results are discarded and change nothing of the runs that follow.
"""

from __future__ import annotations

import warnings
from collections.abc import Sequence

from agent.jit import AVAILABLE
from agent.scenario.model import Scenario

#: Injection period of the warm-up's copy of a scenario [s]: a few vehicles per entry, enough
#: for every kernel of a run to be called (the copy simulates its entry links' free time too,
#: about 100 s on the paper's 1 km links, 0.3 s of CPU).
WARM_DEMAND_S = 5.0


def warm_scenario(scenario: Scenario) -> Scenario:
    """``scenario`` with at most :data:`WARM_DEMAND_S` of demand and no drain; everything else
    (network, design, vehicles, controllers' settings, entry links, time step) as given."""
    duration_s = min(scenario.demand.duration_s, WARM_DEMAND_S)
    return scenario.model_copy(
        update={
            "demand": scenario.demand.model_copy(update={"duration_s": duration_s}),
            "sim": scenario.sim.model_copy(update={"drain_s": 0.0}),
        }
    )


def runs_to_warm(started: Sequence[str], jobs: int) -> list[int]:
    """Of the runs a pool of ``jobs`` workers starts in the order ``started`` (their
    controllers), the positions of those to warm: the first ``min(jobs, len(started)) - 1``,
    one per controller.

    The first ``jobs`` runs start together; a kernel that two of them call is then warm, as at
    most one of them (the last) is not. The last compiles what only it calls, alone, while the
    others run. A later run starts when an earlier one ends, its kernels compiled by then."""
    seen: set[str] = set()
    out: list[int] = []
    for i, c in enumerate(started[: max(min(jobs, len(started)) - 1, 0)]):
        if c not in seen:
            seen.add(c)
            out.append(i)
    return out


def warm_kernels(scenario: Scenario, controller: str, *, record: bool) -> None:
    """Run :func:`warm_scenario` of ``scenario`` under ``controller`` here (its result
    discarded), compiling or loading the kernels that run calls; nothing where numba is not
    installed (the runs use numpy). ``baseline`` runs Webster's plan of the short copy with
    zero offsets (its kernels are those of any plan; no plan is tuned or cached). numpy's
    runtime warnings of the discarded run are not shown."""
    if not AVAILABLE:  # pragma: no cover - exercised only where numba is absent
        return
    from simulator_bridge.runs.simulate import run
    from simulator_bridge.runs.tune_baseline import baseline_signal_plan

    short = warm_scenario(scenario)
    plan = baseline_signal_plan(short, tune=False) if controller == "baseline" else None
    with warnings.catch_warnings():  # numpy's on the short copy's few vehicles (a mean of none)
        warnings.simplefilter("ignore", RuntimeWarning)
        run(short, controller, record=record, plan=plan)
