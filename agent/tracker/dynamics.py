"""Longitudinal vehicle dynamics: the triple integrator of eq. stateEquations.

State columns (see :class:`StateIndex`): position along the path ``s_m`` [m]
(signed, negative before the stop line, zero at it, increasing in the direction
of travel), speed ``v_mps`` [m/s], acceleration ``a_mps2`` [m/s^2]. The input is
jerk ``u`` [m/s^3], held constant over a step (zero-order hold).
"""

from __future__ import annotations

from enum import IntEnum

import numpy as np

from agent.arrays import FloatArray


class StateIndex(IntEnum):
    """Column index of each state variable in an ``(N, 3)`` state array."""

    S = 0  # position relative to the stop line [m]
    V = 1  # speed [m/s]
    A = 2  # acceleration [m/s^2]


def triple_integrator_rhs(x: FloatArray, u: FloatArray) -> FloatArray:
    """Continuous dynamics ``dx/dt`` for states ``x`` (N, 3) under jerk ``u`` (N,)."""
    dx = np.empty_like(x)
    dx[:, 0] = x[:, 1]
    dx[:, 1] = x[:, 2]
    dx[:, 2] = u
    return dx


def discrete_matrices(dt_s: float) -> tuple[FloatArray, FloatArray]:
    """Exact zero-order-hold discretisation ``x+ = A x + B u`` of the triple integrator."""
    a = np.array([[1.0, dt_s, dt_s**2 / 2.0], [0.0, 1.0, dt_s], [0.0, 0.0, 1.0]], dtype=np.float64)
    b = np.array([dt_s**3 / 6.0, dt_s**2 / 2.0, dt_s], dtype=np.float64)
    return a, b


def triple_integrator_step(x: FloatArray, u: FloatArray, dt_s: float) -> FloatArray:
    """Advance states ``x`` (N, 3) by ``dt_s`` under constant jerk ``u`` (N,), exactly."""
    s, v, a = x[:, 0], x[:, 1], x[:, 2]
    out = np.empty_like(x)
    out[:, 0] = s + v * dt_s + a * (dt_s**2 / 2.0) + u * (dt_s**3 / 6.0)
    out[:, 1] = v + a * dt_s + u * (dt_s**2 / 2.0)
    out[:, 2] = a + u * dt_s
    return out
