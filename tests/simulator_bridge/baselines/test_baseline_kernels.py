"""The compiled baseline (:mod:`simulator_bridge.baselines.kernels`) against its references, bit
for bit: the fixed-time plan's states and times (:func:`plan_signal_timing`) at random and
switching instants, Gipps' speed (:func:`gipps_speed`) on random inputs, and the whole driver
step (:meth:`BaselineController.step_reference`) on random states under random plans, with
random amber decisions already latched."""

from __future__ import annotations

import msgspec
import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from agent.design.network_design import design
from agent.scenario.model import PAPER
from simulator_bridge.baselines import kernels as bk
from simulator_bridge.baselines.lights import STATE_NAMES, state_codes
from simulator_bridge.baselines.signal_plan import FixedTimeLights, paper_plan, plan_signal_timing
from simulator_bridge.baselines.signalised import BaselineController
from simulator_bridge.plant.demand import generate_demand
from simulator_bridge.plant.gipps import desired_speeds_mps, gipps_speed, human_gipps
from simulator_bridge.plant.grid import Observation
from tests.simulator_bridge.plant.test_plant_kernels import loaded, random_state

DSG = design(PAPER)
NET = DSG.network
DEM = generate_demand(NET, PAPER.demand)
N_INTER = len(NET.intersections)


def plan_with(offsets: np.ndarray, green_h: float = 25.0) -> FixedTimeLights:
    base = paper_plan(NET, PAPER.baseline, offsets)
    other = base.cycle_s - 2.0 * (base.amber_s + base.all_red_s) - green_h
    plan = base.model_copy(update={"green_h_s": (green_h,) * N_INTER,
                                   "green_v_s": (other,) * N_INTER})
    return FixedTimeLights(plan)


@settings(max_examples=200, deadline=None)
@given(
    st.one_of(
        st.floats(-1e4, 1e5, allow_nan=False),
        st.integers(0, 100_000).map(lambda k: k * 0.1),  # plant times k * dt
        st.integers(0, 2000).map(lambda k: k * 0.5),  # on switching instants
    ),
    st.lists(st.floats(0.0, 60.0, allow_nan=False), min_size=N_INTER, max_size=N_INTER),
    st.floats(5.0, 40.0),
)
def test_plan_codes_equal_plan_signal_timing(t: float, offsets: list[float], gh: float) -> None:
    lights = plan_with(np.array(offsets), round(gh, 1))
    st_ref, rem_ref, cross_ref = plan_signal_timing(t, lights.plan)
    codes, rem, cross = lights.timing_codes(t)
    np.testing.assert_array_equal(STATE_NAMES[codes], st_ref)
    np.testing.assert_array_equal(state_codes(st_ref), codes)
    np.testing.assert_array_equal(rem, rem_ref)
    np.testing.assert_array_equal(cross, cross_ref)


speeds = st.floats(-1.0, 30.0, allow_nan=False)


@settings(max_examples=300, deadline=None)
@given(speeds, st.one_of(st.floats(-10.0, 300.0), st.just(np.inf)), speeds,
       st.floats(5.0, 25.0))
def test_gipps_speed_1_equals_gipps_speed(v: float, gap: float, v_lead: float,
                                         v_des: float) -> None:
    g = human_gipps(PAPER)
    ref = float(gipps_speed(np.array([v]), np.array([gap]), np.array([v_lead]), g,
                            np.array([v_des]))[0])
    got = bk.gipps_speed_1(v, gap, v_lead, v_des, g.max_accel_mps2, g.max_braking_mps2,
                           g.leader_braking_estimate_mps2, g.reaction_time_s, g.min_gap_m)
    assert got == ref or (np.isnan(got) and np.isnan(ref))


def controller(lights: FixedTimeLights, compiled: bool) -> BaselineController:
    ctrl = BaselineController(NET, human_gipps(PAPER), lights,
                              desired_speeds_mps(PAPER, DEM.n), PAPER.vehicle.width_m,
                              PAPER.sim.dt_s)
    ctrl.compiled = compiled
    return ctrl


def assert_same_step(ctrls: list[BaselineController], obs: Observation, latch_inter: np.ndarray,
                     latch_stop: np.ndarray, latch_t: np.ndarray) -> None:
    """The numpy controller ``ctrls[0]`` and the compiled ``ctrls[1]``, both given the same
    latched amber decisions, give the same commands and leave the same latches."""
    for c in ctrls:
        c._latch_inter[:] = latch_inter
        c._latch_stop[:] = latch_stop
        c._latch_t[:] = latch_t
    ref = ctrls[0].step(obs)
    got = ctrls[1].step(obs)
    np.testing.assert_array_equal(got, ref)
    for name in ("_latch_inter", "_latch_stop", "_latch_t"):
        np.testing.assert_array_equal(getattr(ctrls[1], name), getattr(ctrls[0], name))


@settings(max_examples=80, deadline=None)
@given(st.integers(0, 2**32 - 1), st.integers(0, 160), st.integers(0, 600))
def test_baseline_step_kernel_equals_the_reference(seed: int, n: int, k: int) -> None:
    rng = np.random.default_rng(seed)
    state = random_state(seed, n, True)
    state["x"][:, 1] *= rng.random()  # slow traffic too (queues, blocked boxes)
    obs = loaded(state, compiled=True).observe()
    # Evaluate at a plant time with random offsets: every state occurs, amber often.
    t = k * 0.1
    obs = msgspec.structs.replace(obs, t_s=t)
    lights = plan_with(rng.random(N_INTER) * 60.0)
    ctrls = [controller(lights, c) for c in (False, True)]
    # Random latched amber decisions: this intersection or another, seen last step or earlier.
    latch_inter = np.where(rng.random(DEM.n) < 0.5, rng.integers(-1, N_INTER, DEM.n), -1)
    latch_stop = rng.random(DEM.n) < 0.5
    latch_t = t - rng.choice([0.1, 0.1, 0.3], DEM.n)
    assert_same_step(ctrls, obs, latch_inter, latch_stop, latch_t)


@settings(max_examples=80, deadline=None)
@given(st.integers(0, 2**32 - 1), st.integers(1, 160), st.integers(0, 600))
def test_baseline_step_kernel_near_the_lines_in_the_clearance(seed: int, n: int, k: int) -> None:
    """The same at the decisive moments: every light in (or about to enter) amber or all-red,
    the vehicles within 40 m of their line (some standing at it), half of them with a decision
    latched for this very light (mostly at the previous step)."""
    rng = np.random.default_rng(seed)
    state = random_state(seed, n, True)
    down = np.array([s.downstream for s in NET.segments])[state["seg"]]
    approach = down >= 0
    dist = np.where(rng.random(n) < 0.2, rng.random(n) * 1.5, rng.random(n) * 40.0)
    state["x"][approach, 0] = -dist[approach]
    state["x"][:, 1] = rng.random(n) * rng.choice([2.0, 15.0], n)
    obs = loaded(state, compiled=True).observe()
    t = k * 0.1
    obs = msgspec.structs.replace(obs, t_s=t)
    base = plan_with(np.zeros(N_INTER))
    p = base.plan
    start_v = p.green_h_s[0] + p.amber_s + p.all_red_s
    # Local time per intersection in the horizontal or the vertical clearance (+-1 s).
    h_win = p.green_h_s[0] - 1.0 + rng.random(N_INTER) * (p.amber_s + p.all_red_s + 2.0)
    v_win = start_v + p.green_v_s[0] - 1.0 + rng.random(N_INTER) * (p.amber_s + p.all_red_s + 2)
    phase = np.where(rng.random(N_INTER) < 0.5, h_win, v_win)
    lights = plan_with(np.mod(t - phase, p.cycle_s))
    ctrls = [controller(lights, c) for c in (False, True)]
    mine = rng.random(n) < 0.5
    latch_inter = np.full(DEM.n, -1)
    latch_inter[obs.ids[mine]] = down[mine]
    latch_stop = rng.random(DEM.n) < 0.5
    latch_t = t - rng.choice([0.1, 0.1, 0.1, 0.3], DEM.n)  # 0.3 s: an older event
    assert_same_step(ctrls, obs, latch_inter, latch_stop, latch_t)


def test_latch_arrays_grow_to_the_vehicle_ids() -> None:
    """With one desired speed for all (no per-vehicle table) the latch arrays start at one
    entry and grow to the largest id seen, in both forms."""
    state = random_state(3, 120, True)
    obs = loaded(state, compiled=True).observe()
    lights = plan_with(np.zeros(N_INTER))
    ctrls = []
    for compiled in (False, True):
        c = BaselineController(NET, human_gipps(PAPER), lights, 13.9, PAPER.vehicle.width_m,
                               PAPER.sim.dt_s)
        c.compiled = compiled
        ctrls.append(c)
    for k in range(250, 300):  # through an amber
        o = msgspec.structs.replace(obs, t_s=k * 0.1)
        np.testing.assert_array_equal(ctrls[1].step(o), ctrls[0].step(o))
    assert ctrls[1]._latch_inter.size == ctrls[0]._latch_inter.size == obs.ids.max() + 1
    np.testing.assert_array_equal(ctrls[1]._latch_inter, ctrls[0]._latch_inter)
    assert (ctrls[1]._latch_inter >= 0).any()
