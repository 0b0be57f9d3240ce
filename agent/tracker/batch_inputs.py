"""The inputs of :meth:`agent.tracker.batch.BatchTracker.step`: the checks of a call
(:func:`step_input`, ``ValueError`` for a malformed one) and of each vehicle
(:func:`classify_inputs`, :class:`TrackerStatus` codes; :func:`validate_inputs` raises them)."""

from __future__ import annotations

import math
from enum import IntEnum
from typing import TYPE_CHECKING, NamedTuple

import numpy as np
from numpy.typing import ArrayLike

from agent.arrays import FloatArray, IntArray
from agent.tracker.dynamics import StateIndex

if TYPE_CHECKING:
    from agent.tracker.params import TrackerParams


__all__ = ["StepInput", "TrackerStatus", "classify_inputs", "step_input", "validate_inputs"]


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


class StepInput(NamedTuple):
    """One :meth:`BatchTracker.step` call's inputs, checked and as arrays (a tuple: built once
    per step, cheaper than a frozen dataclass)."""

    ids: IntArray
    x: FloatArray
    """States (N, 3), columns :class:`agent.tracker.dynamics.StateIndex`."""
    t_go: FloatArray
    v_d: float
    lead: FloatArray | None
    """Leader positions (N, H), None if none is finite."""
    n: int
    """Number of vehicles (rows)."""


def step_input(
    vehicle_ids: ArrayLike, state: ArrayLike, time_to_go_s: ArrayLike, v_d_mps: float,
    leader_s_m: ArrayLike | None, p: TrackerParams,
) -> StepInput:
    """The inputs of a step as arrays; ``ValueError`` for a malformed call (shapes, duplicate
    ids, ``v_d_mps``)."""
    h = p.horizon_steps
    x, t_go = _as_batch(state, time_to_go_s)
    ids = np.asarray(vehicle_ids, dtype=np.int64).reshape(-1)
    n = x.shape[0]
    if ids.shape != (n,):
        raise ValueError(f"vehicle_ids must have shape ({n},), got {ids.shape}")
    if n > 1 and len(set(ids.tolist())) != n:
        raise ValueError("vehicle_ids must be unique within a batch")
    _check_v_d(float(v_d_mps), p)
    lead: FloatArray | None = None
    if leader_s_m is not None:
        lead = np.asarray(leader_s_m, dtype=np.float64)
        if lead.shape != (n, h):
            raise ValueError(f"leader_s_m must have shape ({n}, {h}), got {lead.shape}")
        if not np.isfinite(lead).any():
            lead = None
    return StepInput(ids, x, t_go, float(v_d_mps), lead, n)
