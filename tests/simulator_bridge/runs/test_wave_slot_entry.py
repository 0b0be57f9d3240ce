"""``kuramoto-slots`` at a real entry (issue 22, docs/results/wave_slots.md): the head of an
entry link is admitted onto the crest at or behind it whenever it asks (the scheduler's
``"wave"`` admission), and it is asked from where its driver would start braking for the
admission point. Under the old rule (admitted only while a crest passed it, asked within one
half wave of the point) a head driving at the crests' speed was passed by none, so it braked
for the point first: vehicles entered the network at 4.6 m/s on average (calibration seeds
1000003-1000010 of paper-safe) and paid about 1.4 g each to accelerate again."""

from __future__ import annotations

import functools

import numpy as np
import pytest

from agent.design.network_design import design
from agent.safety.wave_slot_reservation import ADMIT_RULE, WaveSlotReservation
from agent.scenario.model import PAPER_SAFE, Scenario
from simulator_bridge.evaluation.episode import Command, Control
from simulator_bridge.plant.build import grid_plant
from simulator_bridge.plant.demand import generate_demand
from simulator_bridge.plant.entry_link import EntryLinks
from simulator_bridge.plant.gipps import stop_line_speed
from simulator_bridge.plant.protocol import Observation
from simulator_bridge.runs.kuramoto_episode import (
    braking_onset_m,
    wave_slot_design,
    widen_entry_zone,
)
from simulator_bridge.runs.simulate import run, summarize
from tests.helpers import short_scenario


def _short(sc: Scenario) -> Scenario:
    short: Scenario = short_scenario(sc)
    return short


def _links() -> EntryLinks:
    dsg = design(PAPER_SAFE)
    clock = wave_slot_design(PAPER_SAFE, dsg)
    dem = generate_demand(dsg.network, PAPER_SAFE.demand)
    plant = grid_plant(PAPER_SAFE, clock, dem, entry_link=True)
    assert plant.entry_link is not None
    return plant.entry_link


def test_braking_onset_is_where_the_stop_line_speed_falls_below_the_link_speed() -> None:
    link = _links()
    d = braking_onset_m(link)
    v = np.array([link.v_in])
    assert float(stop_line_speed(v, np.array([d]), link.gipps)[0]) >= link.v_in - 1e-9
    assert float(stop_line_speed(v, np.array([d - 0.05]), link.gipps)[0]) < link.v_in
    # at 10.35 m/s Gipps' mean driver starts braking 26.1 m before a held line: beyond the
    # half wave (16.7 m) the plant's own zone asks from
    assert 25.0 < d < 28.0 and max(link.gate_zone_m.values()) < d


def test_widen_entry_zone_asks_from_the_braking_onset_plus_one_step() -> None:
    link = _links()
    widen_entry_zone(link, 0.1)
    want = braking_onset_m(link) + link.v_in * 0.1
    assert link.gate_zone_m and all(z == pytest.approx(want) for z in link.gate_zone_m.values())
    widen_entry_zone(None, 0.1)  # no links (a point queue): nothing to do


@functools.cache
def _admitted_speeds() -> tuple[dict[str, object], float, float]:
    """One 150 s paper-safe run: its summary, the mean speed at which vehicles enter the
    network from the links, and the link speed."""
    speeds: dict[int, float] = {}
    made: list[WaveSlotReservation] = []

    def tap(wave: WaveSlotReservation, control: Control) -> Control:
        made.append(wave)

        def wrapped(obs: Observation, step: int) -> Command:
            for j in np.flatnonzero(obs.entered & (obs.move < 0)).tolist():
                speeds.setdefault(int(obs.ids[j]), float(obs.v_mps[j]))
            return control(obs, step)

        return wrapped

    res = run(_short(PAPER_SAFE), "kuramoto-slots", record=False, wave_tap=tap)
    assert made and made[0].admit_rule == ADMIT_RULE
    v_in = made[0].design_speed_mps(int(res.demand.routes[0, 0]))
    return summarize(res), float(np.mean(list(speeds.values()))), v_in


@pytest.mark.slow
def test_link_heads_enter_near_the_link_speed_and_every_rule_holds() -> None:
    """Fails on the old admission (mean 4.6 m/s of 10.35 on calibration seeds)."""
    s, v_mean, v_in = _admitted_speeds()
    assert ADMIT_RULE == "wave"
    assert v_mean >= 0.75 * v_in, (v_mean, v_in)
    assert s["collisions"] == 0 and s["conflicts"] == 0 and s["headway_violations"] == 0
    gap = s["min_conflict_gap_s"]
    assert isinstance(gap, float) and gap >= 1.0 - 1e-9, gap
    assert s["counted_unfinished"] == 0
