"""The human-driver baseline (Gipps drivers under fixed-time lights) on a lone vehicle: it never
enters an intersection on red, never passes its stop line while stopped for a light, never
exceeds its own desired speed (the speed limit times its driver factor), and reaches the exit."""

from __future__ import annotations

import numpy as np

from core.design import design
from core.scenario import PAPER
from simulator_bridge.baseline import STOP_MARGIN_M
from simulator_bridge.demand import Demand, generate_demand
from simulator_bridge.human_drivers import desired_speeds_mps
from simulator_bridge.simulate import baseline_controller, grid_plant

DSG = design(PAPER)
NET = DSG.network


def first_vehicle(shift_s: float) -> Demand:
    """The paper demand's first vehicle, arriving ``shift_s`` later."""
    dem = generate_demand(NET, PAPER.demand)
    return Demand(dem.arrival_s[:1] + shift_s, dem.entry[:1], dem.routes[:1],
                  dem.route_moves[:1], dem.route_length_m[:1])


def drive_alone(shift_s: float) -> int:
    """Drive the lone vehicle to the exit, checking every step; the steps it stood at a line."""
    dem = first_vehicle(shift_s)
    plant = grid_plant(PAPER, DSG, dem)
    base = baseline_controller(PAPER, DSG, dem)
    v_max = float(desired_speeds_mps(PAPER, dem.n)[0])
    crossings = stops = 0
    for _ in range(20_000):
        if plant.finished:
            break
        obs = plant.observe()
        if not obs.ids.size:
            plant.apply(jerk_mps3=np.zeros(0))
            continue
        seg, s, v = int(obs.seg[0]), float(obs.s_m[0]), float(obs.v_mps[0])
        assert v <= v_max + 1e-9
        on_road = NET.segments[seg].downstream >= 0 and s >= -float(NET.length_m[seg])
        states, _ = base.light_states(obs.t_s)
        light = states[NET.segments[seg].downstream, int(NET.axis[seg])] if on_road else None
        if on_road and v < 1e-3:
            stops += 1
            assert -s >= 0.0 and -s <= STOP_MARGIN_M + 1.0  # stopped at, not over, the line
        plant.apply(accel_mps2=base.step(obs))
        after = plant.observe()
        if after.ids.size and int(after.seg[0]) != seg and on_road:
            crossings += 1
            assert light != "red", f"entered the box on red at t={obs.t_s:.1f} s"
    assert plant.finished
    route = [int(x) for x in dem.routes[0] if x >= 0]
    assert crossings == len(route) - 1 >= 1  # one stop line per intersection on the route
    return stops


def test_lone_driver_obeys_the_lights_and_the_speed() -> None:
    cycle = PAPER.baseline.cycle_s
    stops = [drive_alone(k * cycle / 4) for k in range(4)]
    assert max(stops) > 0  # a quarter-cycle shift meets a red light: the stop is checked
