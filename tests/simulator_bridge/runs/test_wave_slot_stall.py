"""Issue 22's stall of ``kuramoto-slots``: a vehicle stopped too close to its stop line to reach
the design speed there misses every crest (the slot check asks for ``v_d`` at the line); re-granted
one crest later on every miss, it waited there for good with its lane behind it (development
seed 2 at 600 veh/h per entry on paper-safe: 42 vehicles unfinished, one vehicle re-granted 254
times). It now gets a slow crossing: the box instants after its own too, kept while it can
reach its crest."""

from __future__ import annotations

import numpy as np
import pytest

from agent.controller.factory import tracker_params
from agent.coordination.phase import TWO_PI
from agent.design.network_design import design
from agent.scenario.model import PAPER_SAFE
from simulator_bridge.runs.kuramoto_episode import (
    regrant_missed,
    wave_slot_design,
    wave_slot_reservation,
)
from tests.hand_built import ObservationStub

H0 = np.array([0, 1, 2, 3])
H0_MOVES = np.array([-1, 0, 3, 6])


def test_a_vehicle_stopped_near_its_stop_line_keeps_one_slow_crossing() -> None:
    """A vehicle admitted on H0 stands 20 m before its stop line (30 m are needed to reach
    v_d = 10.35 m/s from standstill at the tracker's 2 m/s^2 and 3 m/s^3 with a = 0 at the
    line); its slot check flags it on every step. The first miss re-grants it once, with the
    next box instants held too; the next 14 steps (1.4 s, its crest still reachable) keep that
    grant. Before the fix each of them moved it a crest later, so it never crossed."""
    tp = tracker_params(PAPER_SAFE)
    wave = wave_slot_reservation(PAPER_SAFE, wave_slot_design(PAPER_SAFE, design(PAPER_SAFE)))
    wave.observe(0.0, 0.0)
    assert wave.admit(0, H0, H0_MOVES, 0.0)
    wave.enter(0, 0)
    dt, period = wave.dt_s, TWO_PI / wave.omega_rad_s
    crests = []
    for step in range(15):
        t = 10.0 * period + step * dt
        wave.observe(t, (wave.omega_rad_s * t + np.pi) % TWO_PI - np.pi)
        obs = ObservationStub(t, np.array([0]), np.array([0]), np.array([-20.0]), np.array([0.0]))
        assert regrant_missed(wave, tp, obs, 0) == [0]  # type: ignore[arg-type]
        crests.append(wave.slot_of(0, 0))
    assert len(set(crests)) == 1, crests
    k = crests[0]
    assert k is not None
    # reachable: it would need sqrt(2 * 20 / 1) = 6.3 s at the comfortable 1 m/s^2
    t_cross = k * period  # the crest's instant on the clock above (offset 0)
    assert t_cross >= 10.0 * period + np.sqrt(40.0) - period
    assert {(0, k), (0, k + 1)} <= wave.box_taken  # box 0: its instant and the next
    rep = wave.report()
    assert rep["regrants"] == 1 and rep["slow_crossings"] == 1
    assert rep["slow_crossings_kept"] == 14


def test_a_vehicle_that_can_still_reach_the_design_speed_is_regranted_as_before() -> None:
    tp = tracker_params(PAPER_SAFE)
    wave = wave_slot_reservation(PAPER_SAFE, wave_slot_design(PAPER_SAFE, design(PAPER_SAFE)))
    wave.observe(0.0, 0.0)
    assert wave.admit(0, H0, H0_MOVES, 0.0)
    wave.enter(0, 0)
    k0 = wave.slot_of(0, 0)  # the reach admission's crest (the lead rule's was 12)
    assert k0 == 10
    obs = ObservationStub(0.0, np.array([0]), np.array([0]), np.array([-150.0]), np.array([10.0]))
    assert regrant_missed(wave, tp, obs, 0) == [0]  # type: ignore[arg-type]
    k = wave.slot_of(0, 0)
    # one crest later (it could reach crest 8: 11.3 s at 1 m/s^2 up to 13.89 m/s)
    assert k == k0 + 1 and (0, k0 + 2) not in wave.box_taken  # no extra instant
    assert wave.report()["slow_crossings"] == 0


@pytest.mark.slow
def test_development_seed_2_at_600_veh_h_finishes_every_vehicle_safely() -> None:
    """The stall's reproduction (about 15 s): every vehicle finishes, no collision, conflict or
    headway violation, PET at least g."""
    from simulator_bridge.runs.simulate import run, summarize

    sc = PAPER_SAFE.model_copy(
        update={"demand": PAPER_SAFE.demand.model_copy(update={"rate_veh_h": 600.0, "seed": 2})}
    )
    res = run(sc, "kuramoto-slots", record=False)
    assert np.isfinite(res.exit_s).all()
    s = summarize(res)
    assert s["collisions"] == 0 and s["conflicts"] == 0 and s["headway_violations"] == 0
    assert s["pet_s_min"] >= design(sc).safety_gap_s  # type: ignore[operator]
