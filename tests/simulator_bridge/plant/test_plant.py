"""The bundled grid plant (:class:`GridPlant`) against closed forms: a lone vehicle under
constant jerk follows the exact zero-order-hold solution of the triple integrator."""

from __future__ import annotations

import numpy as np
import pytest

from agent.design.network_design import design
from agent.scenario.model import PAPER
from simulator_bridge.plant.build import grid_plant
from simulator_bridge.plant.demand import Demand, generate_demand
from simulator_bridge.plant.grid import GridPlant

ATOL_M = 1e-9
"""Position/speed/acceleration tolerance of the exact integration (float rounding only)."""


def lone_demand(n: int = 1) -> Demand:
    """The first ``n`` vehicles of the paper's seeded demand."""
    net = design(PAPER).network
    dem = generate_demand(net, PAPER.demand)
    return Demand(
        dem.arrival_s[:n], dem.entry[:n], dem.routes[:n], dem.route_moves[:n],
        dem.route_length_m[:n],
    )


def admitted(plant: GridPlant) -> None:
    """Step with no vehicle until the first one is admitted."""
    for _ in range(100_000):
        if plant.observe().ids.size:
            return
        plant.apply(jerk_mps3=np.zeros(0))
    raise AssertionError("the vehicle was never admitted")


@pytest.mark.parametrize("jerk", [0.0, 0.7, -1.3])
def test_lone_vehicle_follows_the_exact_zoh_solution(jerk: float) -> None:
    dsg = design(PAPER)
    plant = grid_plant(PAPER, dsg, lone_demand())
    admitted(plant)
    obs0 = plant.observe()
    s0, v0, a0, t0 = float(obs0.s_m[0]), float(obs0.v_mps[0]), float(obs0.a_mps2[0]), obs0.t_s
    seg0 = int(obs0.seg[0])
    dt = plant.dt_s
    for k in range(1, 21):  # 2 s: still on the 200 m entry segment
        plant.apply(jerk_mps3=np.array([jerk]))
        obs = plant.observe()
        t = k * dt
        assert int(obs.seg[0]) == seg0
        assert obs.t_s == pytest.approx(t0 + t, abs=1e-9)
        assert obs.s_m[0] == pytest.approx(
            s0 + v0 * t + a0 * t**2 / 2 + jerk * t**3 / 6, abs=ATOL_M
        )
        assert obs.v_mps[0] == pytest.approx(v0 + a0 * t + jerk * t**2 / 2, abs=ATOL_M)
        assert obs.a_mps2[0] == pytest.approx(a0 + jerk * t, abs=ATOL_M)


def test_lone_vehicle_crosses_to_its_next_segment_with_the_remaining_distance() -> None:
    """At constant speed the vehicle keeps moving ``v dt`` a step across the stop line and the
    box: continuity of the signed position (the next segment starts at ``-(L + box path)``)."""
    dsg = design(PAPER)
    net = dsg.network
    plant = grid_plant(PAPER, dsg, lone_demand())
    admitted(plant)
    v = float(plant.observe().v_mps[0])
    assert v > 0
    seg_prev, s_prev = int(plant.observe().seg[0]), float(plant.observe().s_m[0])
    changed = 0
    for _ in range(1000):
        plant.apply(jerk_mps3=np.zeros(1))
        obs = plant.observe()
        if not obs.ids.size:
            break
        seg, s = int(obs.seg[0]), float(obs.s_m[0])
        assert obs.v_mps[0] == pytest.approx(v, abs=ATOL_M)
        if seg == seg_prev:
            assert s - s_prev == pytest.approx(v * plant.dt_s, abs=1e-9)
        else:
            changed += 1
            mv = int(obs.move[0])
            start = -(float(net.length_m[seg]) + float(net.move_length_m[mv]))
            assert (s - start) + (0.0 - s_prev) == pytest.approx(v * plant.dt_s, abs=1e-9)
        seg_prev, s_prev = seg, s
    assert changed >= 1
