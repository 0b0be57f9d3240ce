"""The batched Kuramoto controller on closed-form cases: a lone vehicle is its own mean field
(r = 1, its phase advances at exactly omega_n) and arrives at its slot (stop line at the time to
go of its first tick, at the design speed); identical vehicles on one beacon stay locked."""

from __future__ import annotations

import math

import numpy as np
import pytest

from agent.controller.factory import tracker_params as factory_tracker_params
from agent.controller.kuramoto import CoordinationParams, KuramotoController
from agent.coordination.phase import order_parameter
from agent.design.network_design import design
from agent.scenario.model import PAPER
from simulator_bridge.plant.build import grid_plant
from simulator_bridge.plant.demand import Demand, generate_demand

DSG = design(PAPER)
DT = PAPER.sim.dt_s


def controller() -> KuramotoController:
    return KuramotoController(
        CoordinationParams.from_design(DSG, DT), factory_tracker_params(PAPER), DSG.offsets_rad
    )


def lone_demand() -> Demand:
    dem = generate_demand(DSG.network, PAPER.demand)
    return Demand(dem.arrival_s[:1], dem.entry[:1], dem.routes[:1], dem.route_moves[:1],
                  dem.route_length_m[:1])


def test_lone_vehicle_phase_locks_to_itself_and_arrives_at_its_slot() -> None:
    plant = grid_plant(PAPER, DSG, lone_demand())
    kur = controller()
    omega = CoordinationParams.from_design(DSG, DT).omega_rad_s
    while not plant.observe().ids.size:
        plant.apply(jerk_mps3=np.zeros(0))
    entry_seg = int(plant.observe().seg[0])
    t_first: float | None = None
    t_go0 = math.nan
    theta_prev = math.nan
    crossed: tuple[float, float] | None = None
    for _ in range(int(60 / DT)):
        obs = plant.observe()
        if int(obs.seg[0]) != entry_seg:
            break
        out = kur.step(obs.ids, obs.seg, np.column_stack([obs.s_m, obs.v_mps, obs.a_mps2]),
                       obs.entered, obs.leader, obs.leader_s_m, obs.leader_same_segment)
        assert out.r[0] == pytest.approx(1.0, abs=1e-12)  # one oscillator: r = 1
        if t_first is None:
            t_first, t_go0 = obs.t_s, float(out.time_to_go_s[0])
        else:  # d theta = omega dt exactly (sin(Psi - theta) = 0)
            assert out.theta_rad[0] - theta_prev == pytest.approx(omega * DT, abs=1e-9)
            # the slot does not move: time to go falls by dt per tick
            assert out.time_to_go_s[0] == pytest.approx(t_go0 - (obs.t_s - t_first), abs=1e-6)
        theta_prev = float(out.theta_rad[0])
        s_prev, v_prev = float(obs.s_m[0]), float(obs.v_mps[0])
        plant.apply(jerk_mps3=out.jerk_mps3)
        after = plant.observe()
        if int(after.seg[0]) != entry_seg:
            s_new = s_prev + v_prev * DT  # crossing time by linear interpolation
            crossed = (obs.t_s + DT * (0.0 - s_prev) / (s_new - s_prev), float(after.v_mps[0]))
    assert t_first is not None and crossed is not None, "never reached the stop line"
    t_cross, v_cross = crossed
    assert t_cross == pytest.approx(t_first + t_go0, abs=DT)  # at its slot, within one tick
    assert v_cross == pytest.approx(DSG.speed_mps, abs=0.05)  # at the design speed


def test_identical_vehicles_on_one_beacon_stay_locked() -> None:
    """Two vehicles one wavelength apart on one segment share a beacon phase: r = 1 and both
    advance at omega_n (the coupling term vanishes for equal phases)."""
    kur = controller()
    omega = CoordinationParams.from_design(DSG, DT).omega_rad_s
    seg = DSG.network.entries[0]
    lam = DSG.wavelength_m
    s0 = np.array([-100.0, -100.0 - lam])
    ids = np.array([0, 1])
    state = np.column_stack([s0, np.full(2, DSG.speed_mps), np.zeros(2)])
    entered = np.array([True, True])
    leader = np.array([-1, 0])
    theta_prev = np.full(2, np.nan)
    for k in range(30):
        leader_s = np.array([np.inf, state[0, 0]])  # the leader's position, same frame
        out = kur.step(ids, np.full(2, seg), state, entered, leader, leader_s,
                       np.array([False, True]))
        assert order_parameter(out.theta_rad)[0] == pytest.approx(1.0, abs=1e-9)
        if k:
            assert out.theta_rad - theta_prev == pytest.approx(np.full(2, omega * DT), abs=1e-9)
        theta_prev = out.theta_rad.copy()
        # cruise at v_d: the positions of the next tick
        state = state + np.column_stack([np.full(2, DSG.speed_mps * DT), np.zeros(2), np.zeros(2)])
        entered = np.array([False, False])


def test_tracked_rows_get_the_untracked_batch_commands_and_context_rows_no_rollout() -> None:
    """``step(tracked=1)`` (the onboard agent's own row and its leader's ghost row): the own
    row's command, phase and plan are those of the same step without ``tracked``, to the bit;
    the ghost row, past its stop line in the follower's frame (the leader across the box), is
    not rolled out (NaN jerk). ``tracked`` outside 1..N is refused."""
    seg = DSG.network.entries[0]
    ids, segs = np.array([0, 1]), np.full(2, seg)
    state = np.array([[-80.0, 9.0, 0.0], [3.0, 10.0, 0.0]])
    args = (ids, segs, state, np.array([True, True]), np.array([1, -1]),
            np.array([3.0, np.inf]), np.array([False, False]))
    ref_kur, kur = controller(), controller()
    ref = ref_kur.step(*args)
    got = kur.step(*args, tracked=1)
    assert np.isfinite(ref.jerk_mps3[1]) and np.isnan(got.jerk_mps3[1])
    for name in ("jerk_mps3", "theta_rad", "time_to_go_s", "path"):
        assert getattr(got, name)[0] == getattr(ref, name)[0], name
    np.testing.assert_array_equal(kur.plan_of(0), ref_kur.plan_of(0))
    for bad in (0, 3):
        with pytest.raises(ValueError, match="tracked"):
            controller().step(*args, tracked=bad)
