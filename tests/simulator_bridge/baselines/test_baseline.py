"""The human-driver baseline (Gipps drivers under fixed-time lights) on a lone vehicle: it never
enters an intersection on red, never passes its stop line while stopped for a light, never
exceeds its own desired speed (the speed limit times its driver factor), and reaches the exit."""

from __future__ import annotations

import numpy as np

from agent.design.network_design import design
from agent.scenario.model import PAPER
from simulator_bridge.baselines.signalised import EMERGENCY_BRAKING_MPS2, STOP_MARGIN_M
from simulator_bridge.plant.demand import Demand, generate_demand
from simulator_bridge.plant.gipps import desired_speeds_mps
from simulator_bridge.plant.grid import Observation
from simulator_bridge.runs.simulate import baseline_controller, grid_plant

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


def _red_time_s(base, seg: int) -> float:  # type: ignore[no-untyped-def]
    """A time at which the light at the end of ``seg`` is red (searched over one cycle)."""
    down, axis = NET.segments[seg].downstream, int(NET.axis[seg])
    for t in np.arange(0.0, 2 * PAPER.baseline.cycle_s, 0.1):
        if base.light_states(float(t))[0][down, axis] == "red":
            return float(t)
    raise AssertionError("no red in two cycles")


def _alone_at(t_s: float, seg: int, s_m: float, v_mps: float) -> Observation:
    one = np.array([0])
    return Observation(
        t_s=t_s, ids=one, seg=np.array([seg]), move=np.array([-1]), s_m=np.array([s_m]),
        v_mps=np.array([v_mps]), a_mps2=np.zeros(1), entered=np.zeros(1, bool),
        leader=np.array([-1]), leader_s_m=np.array([np.inf]),
        leader_same_segment=np.zeros(1, bool), next_seg=np.array([NET.next_straight[seg]]),
    )


def test_a_red_the_driver_cannot_stop_for_is_run_not_braked_for_beyond_any_limit() -> None:
    # formerly the stop-line rule braked up to v/dt (here 100 m/s^2) and the follower, expecting
    # at most b_hat, ran into the vehicle: a collision of the bundled baseline
    dem = first_vehicle(0.0)
    base = baseline_controller(PAPER, DSG, dem)
    seg = int(dem.routes[0][0])
    t = _red_time_s(base, seg)
    # 10 m/s, 3 m before the line: an emergency stop needs 100 / 12 = 8.3 m
    acc = float(base.step(_alone_at(t, seg, -3.0, 10.0))[0])
    assert acc >= EMERGENCY_BRAKING_MPS2 - 1e-9
    assert acc > -1.0  # it goes on: no braking for a stop it cannot make
    # 20 m before the line the stop is possible and made, within the emergency limit
    base2 = baseline_controller(PAPER, DSG, dem)
    acc2 = float(base2.step(_alone_at(t, seg, -20.0, 10.0))[0])
    assert EMERGENCY_BRAKING_MPS2 - 1e-9 <= acc2 < -1.0
