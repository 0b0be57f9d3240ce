"""One vehicle driven to its stop line by the arrival tracker as the controller drives it (a
test helper, shared by tests/agent/tracker and tests/agent/safety/test_wave_slot_box.py).

Each tick the tracker gets the *true* time to go ``T = t_arrive - t``, as
:meth:`agent.controller.kuramoto.KuramotoController.step` passes the arrival time of its phase;
once ``T`` is under ``min_time_to_go_s`` the tracker itself answers with its fallback law
(``TIME_TO_GO_TOO_SHORT``). Between ticks the plant holds the jerk (the triple integrator of
:mod:`agent.tracker.dynamics`), and the crossing of ``s = 0`` is the exact root of that
cubic. A loop that held ``T`` at ``min_time_to_go_s`` instead asked the last three ticks for an
arrival up to 0.24 s later than the slot, and the tracker, obeying, braked at its jerk bound
into the line (docs/results/wave_slots.md, "Session 12 (u17)").
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from agent.tracker.batch import BatchTracker
from agent.tracker.dynamics import triple_integrator_step
from agent.tracker.plan import predict_leader_constant_accel

#: ``shape(x, jerk) -> jerk``: a change of the tracker's jerk before the plant applies it
#: (the box hold of agent.safety.wave_slot_box), given the state (1, 3) of the tick.
Shape = Callable[[np.ndarray, np.ndarray], np.ndarray]


@dataclass(frozen=True)
class LineCrossing:
    """A closed-loop run to the stop line (NaN crossing: it did not cross)."""

    t_cross_s: float
    v_cross_mps: float
    a_cross_mps2: float
    states: np.ndarray
    """(K + 1, 3) the state at every tick, the start included."""
    jerk: np.ndarray
    """(K,) the jerk applied at every tick."""
    paths: list[int]
    gaps_m: np.ndarray
    """The realised gap to a constant-speed leader after every tick (``[inf]``: none)."""


def drive_to_line(
    bt: BatchTracker,
    x0: np.ndarray,
    t_arrive_s: float,
    v_d_mps: float,
    lead_state0: np.ndarray | None = None,
    extra_s: float = 5.0,
    shape: Shape | None = None,
) -> LineCrossing:
    """Drive one vehicle from ``x0 = (s, v, a)`` at ``t = 0`` towards its line at
    ``t_arrive_s`` (module docstring) until it crosses ``s = 0`` or ``t_arrive_s + extra_s``
    has passed; ``lead_state0`` a leader at constant speed, predicted at constant
    acceleration."""
    p = bt.params
    x = x0[None, :].astype(float)
    lead = None if lead_state0 is None else lead_state0[None, :].astype(float)
    xs, us, paths, gaps = [x[0].copy()], [], [], []
    t = 0.0
    for _ in range(int((t_arrive_s + extra_s) / p.dt_s)):
        pred = None if lead is None else predict_leader_constant_accel(lead, p)
        res = bt.step([0], x, [t_arrive_s - t], v_d_mps, pred)
        u = res.jerk_mps3 if shape is None else shape(x, res.jerk_mps3)
        paths.append(int(res.path[0]))
        x_new = triple_integrator_step(x, u, p.dt_s)
        us.append(float(u[0]))
        if lead is not None:
            lead = triple_integrator_step(lead, np.zeros(1), p.dt_s)
            gaps.append(float(lead[0, 0] - x_new[0, 0]))
        xs.append(x_new[0].copy())
        if x[0, 0] <= 0.0 < x_new[0, 0]:
            # Crossing inside the step: the root of the constant-jerk cubic.
            s0, v0, a0, j = x[0, 0], x[0, 1], x[0, 2], u[0]
            roots = np.roots([j / 6, a0 / 2, v0, s0])
            real = roots[np.isreal(roots)].real
            tau = float(real[(real >= -1e-12) & (real <= p.dt_s + 1e-12)].min())
            bt.forget(0)
            return LineCrossing(t + tau, v0 + a0 * tau + j * tau**2 / 2, a0 + j * tau,
                                np.array(xs), np.array(us), paths,
                                np.array(gaps) if gaps else np.array([np.inf]))
        x = x_new
        t += p.dt_s
    return LineCrossing(np.nan, np.nan, np.nan, np.array(xs), np.array(us), paths,
                        np.array(gaps) if gaps else np.array([np.inf]))
