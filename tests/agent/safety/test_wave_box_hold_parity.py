"""Link waits safe by construction (issue 22, docs/results/wave_slots.md "Link waits on every
preset"): the entry spacing of the scheduler's book (:data:`agent.safety.wave_slot_book.
SPACE_ENTRIES`) and the optional longer box hold (:func:`agent.safety.wave_slot_box.
hold_tail_m`, off by default), both against hand-computed cases, and the
agents of ``kv2x up`` holding exactly as the in-process run: the plant's state messages
(:class:`simulator_bridge.plant_process.lockstep.StateOutbox`, ``from_segment_id``) give an
agent's :class:`agent.onboard.crest_grants.CrestGrants` the mask and the jerk that
:meth:`agent.safety.wave_slot_reservation.WaveSlotReservation.box_hold_mask` gives the in-process
control, on every row of every step of a run with link waits."""

from __future__ import annotations

import numpy as np
import pytest

import agent.safety.wave_slot_reservation as wsr
from agent import wire
from agent.controller.factory import tracker_params
from agent.design.network_design import design
from agent.onboard.crest_grants import CrestGrants
from agent.safety.wave_slot_box import BOX_HOLD_TAIL_M, BoxHold, hold_tail_m, hold_through_box
from agent.safety.wave_slot_reservation import WaveSlotReservation, box_hold_for
from agent.scenario.model import PAPER, PAPER_SAFE
from agent.wire.codec import decode_as
from simulator_bridge.evaluation.episode import Command, Control
from simulator_bridge.plant.protocol import Observation
from simulator_bridge.plant_process.lockstep import StateOutbox
from simulator_bridge.runs.kuramoto_episode import wave_slot_design, wave_slot_reservation
from simulator_bridge.runs.simulate import run, summarize
from tests.helpers import short_scenario


def _book(scenario: object) -> WaveSlotReservation:
    return wave_slot_reservation(scenario, wave_slot_design(scenario, design(scenario)))  # type: ignore[arg-type]


def test_entries_into_one_link_keep_lane_sep_instants() -> None:
    """Hand-computed: the paper preset's lane separation is 2 crests (lambda/2 = 10 m, a 1 s
    bumper gap at 9.7 m/s needs 4 + 9.7 = 13.7 m, so 20 m). A vehicle holds slot 20 of an inner
    segment, entered at box instant 10 (the 100 m hop's nominal 10 crests). A second one
    entering at instant 11 (one crest later, from the crossing approach) with slot 23 (a link
    wait: 3 >= 2 after the first's) keeps the slot rule but would cross into the link 10 m
    behind it: refused; at instant 12 granted. The lane spacing along the link
    (agent/safety/wave_link_spacing.py) refuses the first too: 10 m is under 13.7 m from the
    start. An entry segment (order keys are admission counts) is not spaced."""
    wave = _book(PAPER)
    assert wave.lane_sep == 2
    net = design(PAPER).network
    inner = next(s.index for s in net.segments if s.upstream >= 0 and s.downstream >= 0)
    entry = net.entries[0]
    wave._take(1, [inner], [20], 0, 10.0)
    assert wave.space_entries and wave.link_spacing is not None
    assert not wave.ok(2, inner, 11.0, 23)
    assert wave.ok(2, inner, 12.0, 23)
    assert not wave.ok(2, inner, 11.0, 21)  # the slot rule alone: 21 < 20 + 2
    wave.space_entries = False
    assert not wave.ok(2, inner, 11.0, 23)  # the spacing along the link alone
    spacing, wave.link_spacing = wave.link_spacing, None
    assert wave.ok(2, inner, 11.0, 23)  # what link waits allowed before
    wave.space_entries, wave.link_spacing = True, spacing
    wave._take(3, [entry], [30], 0, 10.0)
    assert wave.ok(4, entry, 11.0, 33)


def test_hold_tail_covers_the_follower_hand_computed() -> None:
    """The hold lasts ``tail + lane_sep lambda/2`` past the box: paper 6 + 2 x 10 = 26 m,
    paper-safe 6 + 1 x 100/6 = 22.667 m. When the leader's front is there, a follower
    ``lane_sep`` crests behind on its crest has its front ``tail`` = 6 m past its box, its rear
    (4 m behind) 2 m past it: out of the box before the leader may slow."""
    for scenario, sep, half in ((PAPER, 2, 10.0), (PAPER_SAFE, 1, 100.0 / 6.0)):
        wave = _book(scenario)
        assert wave.lane_sep == sep
        assert float(wave.wavelengths_m[0]) == pytest.approx(half)
        tail = hold_tail_m(wave.wavelengths_m, wave.lane_sep)
        assert tail == pytest.approx(np.full(tail.shape, BOX_HOLD_TAIL_M + sep * half))
        follower_front = float(tail[0]) - sep * half
        assert follower_front - scenario.vehicle.length_m == pytest.approx(2.0)
    with pytest.raises(ValueError, match="lane_sep"):
        hold_tail_m(np.array([10.0]), -1)


def test_agents_build_the_hold_only_with_link_waits(monkeypatch: pytest.MonkeyPatch) -> None:
    """An agent holds the box exactly when its scenario's scheduler has link waves: the paper
    preset (no design gap) reads MAX_LINK_WAVES, paper-safe (a design gap)
    GAP_DESIGN_LINK_WAVES, each without the other."""
    from agent.onboard.control import AgentRun
    from agent.runtime.process_config import AgentConfig

    cfg = AgentConfig.model_validate({"vehicle": "0", "connect": ("tcp/127.0.0.1:7447",),
                                      "controller": "kuramoto-slots"})
    clock = wave_slot_design(PAPER_SAFE, design(PAPER_SAFE))
    sep = 1 if wsr.HOLD_FOR_FOLLOWER else 0  # paper-safe's lane separation is one crest
    for paper_waves, safe_waves in ((0, 0), (0, 3), (3, 0)):
        monkeypatch.setattr(wsr, "MAX_LINK_WAVES", paper_waves)
        monkeypatch.setattr(wsr, "GAP_DESIGN_LINK_WAVES", safe_waves)
        assert wsr.scenario_link_waves(PAPER) == paper_waves
        assert wsr.scenario_link_waves(PAPER_SAFE) == safe_waves
        assert wave_slot_reservation(PAPER_SAFE, clock).max_link_waves == safe_waves
        for sc, waves in ((PAPER, paper_waves), (PAPER_SAFE, safe_waves)):
            crests = AgentRun(cfg, sc).crests
            assert crests is not None
            assert (crests.hold is not None) == (waves > 0)
        if safe_waves:
            hold = AgentRun(cfg, PAPER_SAFE).crests
            assert hold is not None and isinstance(hold.hold, BoxHold)
            assert hold.hold.tail_m == pytest.approx(hold_tail_m(clock.wavelengths_m, sep))


@pytest.mark.slow
def test_agent_hold_matches_the_in_process_hold_on_a_run() -> None:
    """A 150 s paper run with 3 link waves: at every step, every vehicle's state message as the
    plant node builds it gives the agent's hold the in-process mask and jerk (on a braking
    demand of -3 m/s^3, so that the hold changes it wherever it holds)."""
    scenario = short_scenario(PAPER)
    net = design(scenario).network
    seg_index = {s.id: s.index for s in net.segments}
    steps = {"rows": 0, "held": 0}

    def tap(wave: WaveSlotReservation, control: Control) -> Control:
        wave.max_link_waves = 3
        clock = wave_slot_design(scenario, design(scenario))
        hold = box_hold_for(scenario, clock, max_link_waves=3)
        assert hold is not None
        outbox = StateOutbox(net, [str(i) for i in range(100_000)], "plant",
                             scenario.vehicle.length_m)

        def wrapped(obs: Observation, step: int) -> Command:
            cmd = control(obs, step)
            if not obs.ids.size:
                return cmd
            demand = np.full(obs.ids.size, -3.0)
            mask = wave.box_hold_mask(obs.s_m, obs.seg, obs.move)
            want = hold_through_box(demand, obs.a_mps2, mask, scenario.sim.dt_s,
                                    tracker_params(scenario).jerk_max_mps3)
            msgs = dict(outbox.states(obs, step, (), {}))
            for row in range(obs.ids.size):
                st = decode_as(wire.StateMsg, wire.encode(msgs[int(obs.ids[row])]))  # received
                assert isinstance(st, wire.StateMsg)
                crests = CrestGrants(st.vehicle_id, "plant", 1.0, seg_index, 1, hold)
                got = crests.hold_box(st, np.array([-3.0, 7.0]))
                assert got[1] == 7.0  # the ghost row is never touched
                assert got[0] == pytest.approx(want[row], abs=1e-6), (step, row)
                steps["rows"] += 1
                steps["held"] += int(mask[row] and want[row] != -3.0)
            return cmd

        return wrapped

    s = summarize(run(scenario, "kuramoto-slots", record=False, wave_tap=tap))
    assert steps["rows"] > 10_000 and steps["held"] > 100, steps
    assert s["collisions"] == 0 and s["conflicts"] == 0 and s["headway_violations"] == 0
