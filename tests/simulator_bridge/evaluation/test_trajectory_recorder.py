"""The trajectory recorder's columns: every step's observation in order, its time repeated per
vehicle, and the plane position of a vehicle on a road (start + heading * distance)."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np

from agent.design.network import HEADINGS
from agent.design.network_design import design
from agent.scenario.model import PAPER
from simulator_bridge.evaluation.episode import TrajectoryRecorder


def _obs(t_s: float, ids: list[int], seg: list[int], s_m: list[float]) -> SimpleNamespace:
    n = len(ids)
    return SimpleNamespace(
        t_s=t_s, ids=np.array(ids), seg=np.array(seg), move=np.full(n, -1),
        s_m=np.array(s_m), v_mps=np.linspace(1.0, 2.0, n), a_mps2=np.linspace(-1.0, 1.0, n),
    )


def test_columns_are_the_steps_in_order_with_their_times() -> None:
    dsg = design(PAPER)
    net = dsg.network
    rec = TrajectoryRecorder()
    assert rec.arrays(dsg) == {}
    steps = [
        _obs(0.0, [0, 3], [0, 1], [-150.0, -20.0]),
        _obs(0.1, [], [], []),  # no vehicle active: nothing recorded
        _obs(0.2, [3], [1], [-19.0]),
        _obs(0.30000000000000004, [0, 3, 5], [0, 1, 2], [-149.0, -18.0, -0.5]),
    ]
    for obs in steps:
        rec.add(obs)  # type: ignore[arg-type]
    out = rec.arrays(dsg)
    assert out["t_s"].tolist() == [0.0, 0.0, 0.2, 0.30000000000000004] + [0.30000000000000004] * 2
    assert out["t_s"].dtype == np.float64
    assert out["vehicle"].tolist() == [0, 3, 3, 0, 3, 5]
    assert out["segment"].tolist() == [0, 1, 1, 0, 1, 2]
    assert out["s_m"].tolist() == [-150.0, -20.0, -19.0, -149.0, -18.0, -0.5]
    assert out["speed_mps"].tolist() == [1.0, 2.0, 1.0, 1.0, 1.5, 2.0]
    # on a road (s >= -L): the stop line's position plus the heading times s, exactly
    for k, (seg, s) in enumerate(zip(out["segment"], out["s_m"], strict=True)):
        sg = net.segments[int(seg)]
        assert -sg.length_m <= s <= 0.0
        hx, hy = HEADINGS[sg.heading]
        assert out["x_m"][k] == sg.stop_xy[0] + hx * s
        assert out["y_m"][k] == sg.stop_xy[1] + hy * s
