"""Bound-active QP problems of the tracker shared by the solver tests (hard, relaxed, tail)."""

from __future__ import annotations

import numpy as np

from agent.tracker.batch import TrackerParams

V_D = 10.0


Problem = tuple[np.ndarray, float, np.ndarray | None, bool]


def qp_problems(p: TrackerParams, n: int) -> list[Problem]:
    """Bound-active problems of all three kinds: hard terminal, relaxed terminal, tail cost."""
    rng = np.random.default_rng(11)
    h = p.horizon_steps
    out: list[Problem] = []
    for k in range(n):
        kind = k % 3
        if kind == 0:  # speed cap binds: arrive early from far away (hard terminal)
            t_go = rng.uniform(3.0, 5.0)
            x0 = np.array([-(V_D + 3.5) * t_go, V_D + rng.uniform(-1, 1), 0.0])
            out.append((x0, t_go, None, False))
        elif kind == 1:  # slot out of reach: relaxed terminal condition
            t_go = rng.uniform(1.0, 4.5)
            x0 = np.array([-V_D * t_go - rng.uniform(8, 15), V_D, 0.0])
            out.append((x0, t_go, None, True))
        else:  # T beyond the horizon behind a slower leader (tail cost, headway binds)
            t_go = rng.uniform(6.0, 12.0)
            x0 = np.array([-V_D * t_go, V_D, 0.0])
            lead = x0[0] + rng.uniform(12, 20) + 7.0 * p.dt_s * np.arange(1, h + 1)
            out.append((x0, t_go, lead, False))
    return out
