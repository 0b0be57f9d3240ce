"""The plant node runs the in-process plant's entry links
(:mod:`simulator_bridge.plant.entry_link`):
vehicles queue on the road before the network, the entry gate asks for the head of each link
(reach admission; ``kuramoto-slots``: from where its driver would brake, as
:func:`simulator_bridge.runs.kuramoto_episode.widen_entry_zone`), a vehicle admitted slower than
the crests gets its entry phase lag on its first state (``StateMsg.entry_phase_lag_rad``) and the
roadside checks its claim against the crest the lag gives it; the run is measured at the same
boundary as ``kv2x simulate`` (:func:`simulator_bridge.plant_process.plant_run.plant_result`).

Without the network: the plant's run is the in-process scenario cut to the run's vehicles and
nothing else; the lag rides the first state only; an in-memory lockstep (plant node outbox +
one :class:`~agent.onboard.control.AgentRun` per vehicle, the agents' own code) drives the
in-process trajectories. Over Zenoh: ``kv2x up --scenario paper-safe --controller
kuramoto-slots`` (lockstep clock, loopback) equals ``simulate.run`` on the same vehicles."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from agent import wire
from agent.coordination.phase import TWO_PI, order_parameter, position_to_phase
from agent.onboard.control import AgentRun
from agent.onboard.peers import next_intersection_id
from agent.runtime.process_config import AgentConfig, PlantConfig
from agent.scenario.model import PAPER, PAPER_SAFE, Scenario
from simulator_bridge.plant_process.lockstep import StateOutbox
from simulator_bridge.plant_process.plant_run import PlantRun, plant_run, small_scenario
from simulator_bridge.plant_process.roadside_monitor import EntryLags, RoadsideMonitor
from simulator_bridge.plant_process.settings import misbehaviour_params
from simulator_bridge.runs.kuramoto_episode import wave_slot_design, widen_entry_zone
from simulator_bridge.runs.simulate import grid_plant, run, summarize
from tests.helpers import GENEROUS_WAITS, assert_same_trajectories, pid_alive

CONNECT = ("tcp/127.0.0.1:7447",)  # never dialled: no session is opened without the network
SEED = 3
"""A development seed (agent/scenario/seed_sets.py)."""


def _seeded(sc: Scenario, seed: int = SEED) -> Scenario:
    return sc.model_copy(update={"demand": sc.demand.model_copy(update={"seed": seed})})


def _run(controller: str, n: int, base: Scenario) -> PlantRun:
    opts = PlantConfig.model_validate({"vehicles": n, "connect": CONNECT,
                                       "controller": controller})
    return plant_run(opts, scenario=base)


def test_the_plant_runs_the_scenario_cut_to_its_vehicles_and_nothing_else() -> None:
    base = _seeded(PAPER_SAFE)
    sc, dem = small_scenario(8, 150.0, base)
    assert sc.demand.entry_link_length_m == base.demand.entry_link_length_m > 0
    # only the cut differs: demand horizon, drain and the metrics window
    assert sc.demand.model_copy(update={"duration_s": base.demand.duration_s}) == base.demand
    assert sc.sim.model_copy(update={"drain_s": base.sim.drain_s}) == base.sim
    assert sc.model_copy(update={"demand": base.demand, "sim": base.sim,
                                 "metrics": base.metrics}) == base
    assert (sc.metrics.first_vehicle, sc.metrics.last_vehicle) == (1, dem.n) == (1, 8)
    for controller in ("kuramoto", "kuramoto-slots"):
        pr = _run(controller, 8, base)
        link = pr.plant.entry_link
        assert link is not None and link.length_m == base.demand.entry_link_length_m
        # the in-process plant of the same controller: the same links and gate zones
        ref = grid_plant(pr.scenario, pr.clock_design, pr.demand, entry_link=True).entry_link
        assert ref is not None
        if controller == "kuramoto-slots":
            widen_entry_zone(ref, pr.scenario.sim.dt_s)
            assert min(link.gate_zone_m.values()) > 0.5 * float(
                np.min(pr.clock_design.wavelengths_m))  # widened beyond the half wave
        assert link.gate_zone_m == ref.gate_zone_m
        assert link.crest_speed_mps == ref.crest_speed_mps
        # the drain counts from the last vehicle's arrival at the network, as in-process
        link_s = link.length_m / link.v_in
        psc = pr.scenario
        t_end = psc.demand.duration_s + psc.sim.drain_s + link_s
        assert pr.episode.n_steps == math.ceil(t_end / psc.sim.dt_s)


def test_the_lag_rides_the_first_state_and_names_the_crest() -> None:
    pr = _run("kuramoto", 2, PAPER)
    dsg = pr.clock_design
    net = dsg.network
    lags = {0: 3.5}
    taken: list[int] = []

    def take(vid: int) -> float:
        taken.append(vid)
        return lags.pop(vid, 0.0)

    entry_lags = EntryLags(take, dsg)
    outbox = StateOutbox(net, pr.vids, "plant", 4.5)
    outbox.entry_phase_lag = entry_lags.take
    obs = pr.plant.observe()
    while obs.ids.size < 1:
        pr.plant.apply(jerk_mps3=np.zeros(0))
        obs = pr.plant.observe()
    first = outbox.states(obs, 0, (), {})
    assert [m.entered_network for _v, m in first] == [True]
    assert first[0][1].entry_phase_lag_rad == 3.5
    again = outbox.states(obs, 1, (), {})
    assert again[0][1].entry_phase_lag_rad is None and taken == [0]  # taken once
    # the crest's phase: its position's at first sight, less the lag, at omega_n since
    seg, s0, t0 = int(obs.seg[0]), float(obs.s_m[0]), float(obs.t_s)
    theta0 = float(position_to_phase(np.array([s0]), dsg.offsets_rad[seg],
                                     dsg.wavelengths_m[seg])[0])
    want = theta0 - 3.5 + dsg.omega_rad_s * 2.0
    assert entry_lags.expected_phase(0, seg, t0 + 2.0) == pytest.approx(want, abs=1e-12)
    assert entry_lags.expected_phase(1, seg, t0) is None  # no lag: its position
    other = int(net.next_straight[seg])
    assert entry_lags.expected_phase(0, other, t0 + 9.0) is None  # a new segment
    assert entry_lags.expected_phase(0, seg, t0 + 9.0) is None  # and forgotten
    # the roadside checks a lagged vehicle against that crest or the one behind it
    crest = {0: want}
    mon = RoadsideMonitor(dsg, pr.vids, misbehaviour_params(
        PlantConfig.model_validate({"connect": CONNECT}), pr.scenario), 0.1, "plant",
        entry_crest=lambda v, sg, t: crest.get(v) if sg == seg else None)
    for k, claim in enumerate((want - TWO_PI, want + 0.3, want + math.pi, want - 2 * TWO_PI)):
        step = 100 + 10 * k  # a second apart: the rates pass, the position decides
        mon.perceive(obs, step, set())
        pm = wire.PhaseMsg(
            sender_id="0", epoch=1, seq=k, stamp_ns=0, vehicle_id="0",
            intersection_id=next_intersection_id(dsg, seg), segment_id=net.segments[seg].id,
            phase_rad=wire.wrap_phase(claim), phase_unwrapped_rad=claim, omega_rad_s=0.0,
            speed_mps=5.0, s_m=s0, step=step)
        mon.check([pm])
    assert mon.detector.claims[0] == 4
    # the claims half a wave off its crest and two waves behind it (held once per segment)
    assert mon.detector.failures[0] == 2
    # the wire refuses a lag on any state but the first
    with pytest.raises(ValueError, match="entry_phase_lag_rad"):
        wire.StateMsg(sender_id="plant", epoch=1, seq=0, stamp_ns=0, vehicle_id="0", step=0,
                      t_s=0.0, segment_id=net.segments[seg].id, s_m=-90.0, speed_mps=5.0,
                      accel_mps2=0.0, entry_phase_lag_rad=1.0)


@pytest.mark.parametrize(("preset", "n"), [(PAPER, 12), (PAPER_SAFE, 12), (PAPER, 8)],
                         ids=["paper", "paper-safe", "paper-8"])
def test_agents_in_lockstep_drive_the_in_process_run_with_entry_lags(
    preset: Scenario, n: int
) -> None:
    """The plant node's outbox, lags and roadside monitor and one agent per vehicle (their own
    code), exchanging states, phases and commands in memory in the node's order: the in-process
    ``kuramoto`` run with entry links, to rounding; some vehicles were admitted with a lag (not
    vacuous) and the roadside reports none of these honest vehicles (a report would take it
    out of every mean field: before the entry crest (and the one behind), paper-safe seed 1
    had two; paper with 8 vehicles: vehicle 6, reset behind its lagged leader 3 onto the crest
    two waves behind its own, was reported by "its crest or the one behind")."""
    base = _seeded(preset, 1)
    pr = _run("kuramoto", n, base)
    plant, vids = pr.plant, pr.vids
    assert plant.entry_link is not None
    given: list[float] = []

    def take(vid: int) -> float:
        assert plant.entry_link is not None
        lag = plant.entry_link.take_phase_lag(vid)
        given.append(lag)
        return lag

    outbox = StateOutbox(pr.clock_design.network, vids, "plant", pr.scenario.vehicle.length_m)
    lags = EntryLags(take, pr.clock_design)
    outbox.entry_phase_lag = lags.take
    monitor = RoadsideMonitor(pr.clock_design, vids, misbehaviour_params(
        PlantConfig.model_validate({"connect": CONNECT}), pr.scenario), pr.scenario.sim.dt_s,
        "plant", entry_crest=lags.expected_phase, entry_lag=lags.lag_at)
    reports: list[wire.MisbehaviourReport] = []
    agents = {v: AgentRun(AgentConfig.model_validate({"vehicle": v, "connect": CONNECT}),
                          pr.base) for v in vids}
    got: dict[tuple[int, int], float] = {}
    step = 0
    while step < pr.episode.n_steps and not (plant.finished and step > 0):
        obs = plant.observe()
        states = outbox.states(obs, step, tuple(vids[i] for i in obs.ids.tolist()), {})
        beacons, claims = [], []
        for vid, st in states:
            pm = agents[vids[vid]].begin_step(st)
            claims.append(pm)
            beacons.append((wire.phase_key("kv2x", pm.intersection_id, vids[vid]),
                            wire.encode(pm)))
        monitor.perceive(obs, step, set())
        reports += monitor.check(claims)
        jerk, nxt = np.zeros(obs.ids.size), []
        for row, (vid, st) in enumerate(states):
            agent = agents[vids[vid]]
            agent.take_phases([b for j, b in enumerate(beacons) if j != row],
                              round(obs.t_s * 1e9))
            cmd = agent.finish_step(st)
            jerk[row] = cmd.jerk_mps3
            if cmd.phase_next_rad is not None:
                nxt.append(cmd.phase_next_rad)
        if pr.reservation is not None and nxt:  # as the node: the commands' mean phase
            pr.reservation.observe(obs.t_s + plant.dt_s,
                                   float(order_parameter(np.asarray(nxt))[1]))
        for i, s in zip(obs.ids.tolist(), obs.s_m.tolist(), strict=True):
            got[(i, step)] = s
        plant.apply(jerk_mps3=jerk)
        step += 1
    assert sum(1 for g in given if g > 0) >= 3, given  # lagged entries happened
    assert max(given) > 0.5 * TWO_PI, given  # one of them by more than half a wave
    assert reports == [] and monitor.detector.claims.sum() > 1000
    ref = run(pr.scenario, "kuramoto", demand=pr.demand).trajectories
    k = np.rint(ref["t_s"] / pr.scenario.sim.dt_s).astype(np.int64)
    mine = np.array([got.get((int(v), int(j)), np.nan) for v, j in zip(ref["vehicle"], k,
                                                                       strict=True)])
    assert len(got) == ref["s_m"].size
    np.testing.assert_allclose(mine, ref["s_m"], rtol=0, atol=1e-9)


UP_VEHICLES = 8


@pytest.mark.network
@pytest.mark.slow
def test_up_paper_safe_kuramoto_slots_equals_simulate_with_entry_links(tmp_path: Path) -> None:
    """``kv2x up --scenario paper-safe --controller kuramoto-slots --demand-seed 3`` (roadside
    wave-slot manager, one agent per vehicle, lockstep clock, loopback): the vehicles queue on
    the entry links and are admitted there, and the run is ``simulate.run``'s on the same
    vehicles (trajectories, delay, fuel, entry delay), with zero collisions."""
    from kv2x.up import run_up

    res = run_up(
        UP_VEHICLES, tmp_path / "run", network="kvupentry", timeout_s=600.0,
        scenario="paper-safe", controller="kuramoto-slots", demand_seed=SEED, spat=False,
        clock="lockstep", drain_s=150.0, barrier_ms=GENEROUS_WAITS["barrier_ms"],
        deadline_ms=GENEROUS_WAITS["deadline_ms"],
    )
    s = res.summary
    assert [p for p in res.pids if pid_alive(p)] == []
    assert s["lockstep"]["clock"] == "lockstep" and s["missed_deadlines"] == 0
    assert s["collisions"] == 0 and s["conflicts"] == 0 and s["headway_violations"] == 0
    assert s["vehicles_finished"] == UP_VEHICLES
    assert s["misbehaviour"]["detected"] == {}, s["misbehaviour"]["detected"]
    sc, dem = small_scenario(UP_VEHICLES, 150.0, _seeded(PAPER_SAFE))
    ref = run(sc, "kuramoto-slots", demand=dem)
    want = summarize(ref)
    # the entry links ran: every vehicle drove its link and was admitted on it, from where
    # its driver would brake for the admission point (the widened zone), not at v_d at 0
    link = s["entry_link"]
    assert link == want["entry_link"] and link["link_vehicles_max"] >= 1, link
    admit = ref.extra["entry_link_admit_pos_m"]
    assert ref.design is not None and isinstance(admit, np.ndarray)
    plain = grid_plant(sc, wave_slot_design(sc, ref.design), dem, entry_link=True).entry_link
    assert plain is not None
    assert np.all(admit < -max(plain.gate_zone_m.values())), admit
    assert link["collisions"] == 0 and link["headway_violations"] == 0
    assert s["delay_s_per_km_mean"] == pytest.approx(want["delay_s_per_km_mean"], rel=0.02)
    for key in ("delay_s_per_km_mean", "entry_delay_s_mean", "fuel_g_mean",
                "travel_time_s_mean", "steps"):
        assert s[key] == pytest.approx(want[key], rel=1e-6), key
    assert_same_trajectories(tmp_path / "run" / "trajectories.npz", ref.trajectories)
