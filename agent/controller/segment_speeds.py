"""Per-segment wavelengths in the controller (paper eqs. grDef, OmegaConstraint).

A design with per-segment wavelengths ``lambda_p`` (agent.design.milp) keeps one natural
frequency ``omega_n`` for the network, so each segment has its own desired speed
``v_p = omega_n lambda_p / 2 pi``: the phase mapping uses ``lambda_p`` and the tracker's
terminal speed (eq. finalTimeCondition) is ``v_p``. :class:`agent.tracker.batch.BatchTracker` takes
one
terminal speed per call; :func:`track_by_speed` calls it once per distinct speed of the batch
(a handful on any network) and puts the rows back in input order. Pure numpy.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from agent.coordination.phase import FloatArray, IntArray
from agent.tracker.batch import BatchTracker, TrackerBatchResult


def track_by_speed(
    tracker: BatchTracker,
    ids: IntArray,
    state: FloatArray,
    time_to_go_s: FloatArray,
    speed_mps: FloatArray,
    leader_s_m: FloatArray | None,
    context: NDArray[np.bool_] | None = None,
) -> TrackerBatchResult:
    """:meth:`BatchTracker.step` with a terminal speed per vehicle ``speed_mps`` (N,)
    (``context``: its rows not rolled out on falling back, see there)."""
    speeds, group = np.unique(np.asarray(speed_mps, dtype=np.float64), return_inverse=True)
    if speeds.size == 1:
        return tracker.step(ids, state, time_to_go_s, float(speeds[0]), leader_s_m, context)
    n = ids.size
    h = tracker.params.horizon_steps
    jerk = np.zeros(n)
    path = np.zeros(n, dtype=np.int64)
    status = np.zeros(n, dtype=np.int64)
    solve = np.zeros(n)
    traj = np.zeros((n, h, 3))
    term = np.zeros((n, 3))
    for g, v in enumerate(speeds.tolist()):
        rows = np.flatnonzero(group == g)
        res = tracker.step(
            ids[rows],
            state[rows],
            time_to_go_s[rows],
            v,
            None if leader_s_m is None else leader_s_m[rows],
            None if context is None else context[rows],
        )
        jerk[rows] = res.jerk_mps3
        path[rows] = res.path
        status[rows] = res.solver_status
        solve[rows] = res.solve_time_s
        traj[rows] = res.trajectory
        term[rows] = res.terminal_error
    return TrackerBatchResult(
        vehicle_ids=np.asarray(ids, dtype=np.int64),
        jerk_mps3=jerk,
        path=path,
        solver_status=status,
        solve_time_s=solve,
        trajectory=traj,
        terminal_error=term,
    )
