"""``kuramoto-slots``' reach admission on the in-process plant (issue 22's entry delay,
docs/results/wave_slots.md): the head of an entry link is offered the first crest it can reach
at its stop line driving its entry segment faster than the crests
(:data:`~agent.safety.wave_slot_reservation.ADMIT_REACH_SPEED_MPS`), not the crest at its
position, which it would follow at the design speed ``v_d`` the whole 200 m. One 150 s
paper-safe run each way: with it vehicles drive their entry segments faster than ``v_d``, lose
less time before the first box, and every crossing still keeps the design gap (the plant's own
checker: least interpolated PET >= g, no collision, conflict or headway violation)."""

from __future__ import annotations

import functools

import numpy as np
import pytest

import agent.safety.wave_slot_reservation as wsrv
from agent.safety.wave_slot_reservation import WaveSlotReservation
from agent.scenario.model import PAPER_SAFE
from simulator_bridge.evaluation.episode import Command, Control
from simulator_bridge.plant.protocol import Observation
from simulator_bridge.runs.simulate import run, summarize
from tests.helpers import short_scenario


@functools.cache
def _run(reach: bool) -> tuple[dict[str, object], float, float]:
    """A 150 s paper-safe run with the reach admission on (the shipped rule) or off (the crest
    at the head, the rule before): its summary, the mean over vehicles of their top speed on
    their entry segment, and ``v_d``."""
    top: dict[int, float] = {}
    made: list[WaveSlotReservation] = []

    def tap(wave: WaveSlotReservation, control: Control) -> Control:
        if not reach:
            wave.admit_reach = None
        made.append(wave)

        def wrapped(obs: Observation, step: int) -> Command:
            for j in np.flatnonzero(obs.move < 0).tolist():
                vid = int(obs.ids[j])
                top[vid] = max(top.get(vid, 0.0), float(obs.v_mps[j]))
            return control(obs, step)

        return wrapped

    res = run(short_scenario(PAPER_SAFE), "kuramoto-slots", record=False, wave_tap=tap)
    assert made and (made[0].admit_reach is not None) is reach
    v_d = made[0].design_speed_mps(int(res.demand.routes[0, 0]))
    return summarize(res), float(np.mean(list(top.values()))), v_d


def _safe(s: dict[str, object]) -> None:
    assert s["collisions"] == 0 and s["conflicts"] == 0 and s["headway_violations"] == 0
    gap = s["min_conflict_gap_s"]
    assert isinstance(gap, float) and gap >= 1.0 - 1e-9, gap  # g = 1 s on paper-safe
    assert s["counted_unfinished"] == 0


def test_the_reach_admission_is_shipped() -> None:
    assert wsrv.ADMIT_RULE == "wave" and wsrv.ADMIT_REACH_SPEED_MPS is not None
    assert wsrv.ADMIT_REACH_SPEED_MPS <= PAPER_SAFE.speed_limit_mps  # the tracker's v_max


@pytest.mark.slow
def test_reach_drives_the_entry_segment_faster_and_loses_less_time_safely() -> None:
    """Fails on the old admission: there vehicles rode the crest at their position at ``v_d``
    (their top speed on the entry segment about ``v_d``)."""
    new, top_new, v_d = _run(True)
    old, top_old, _ = _run(False)
    _safe(new)
    _safe(old)
    assert top_new > v_d + 1.0 > top_old, (top_new, top_old, v_d)
    e_new, e_old = new["entry_delay_s_mean"], old["entry_delay_s_mean"]
    assert isinstance(e_new, float) and isinstance(e_old, float)
    assert e_new < e_old - 1.0, (e_new, e_old)
    d_new, d_old = new["delay_s_per_km_mean"], old["delay_s_per_km_mean"]
    assert isinstance(d_new, float) and isinstance(d_old, float) and d_new < d_old
