"""``kuramoto-slots`` with link waves on the in-process plant (issue 22, docs/results/wave_slots.md
"Link waits at the design speed"): a vehicle granted a later crest on its next link used to
start braking for it in the box, holding the conflict zone longer than its slot allows (least
PET under g). With the box hold (:mod:`agent.safety.wave_slot_box`, on whenever link waves are)
no vehicle decelerates between its stop line and the box's far side plus the tail, and the
plant's checker finds every crossing at least g apart. One 150 s paper-safe run each way.

"Decelerates" is counted on a free road (no leader within :data:`FREE_GAP_M`: the supervisor's
car-following rule runs after the hold and may brake) and past the first :data:`LINE_M` of the
box (a vehicle that reaches its line still easing off, ``a`` about -0.35 m/s^2 on this run,
recovers at the jerk bound within about 1 m)."""

from __future__ import annotations

import functools

import numpy as np

from agent.safety.wave_slot_box import in_box_mask
from agent.safety.wave_slot_reservation import WaveSlotReservation
from agent.scenario.model import PAPER_SAFE
from simulator_bridge.evaluation.episode import Command, Control
from simulator_bridge.plant.protocol import Observation
from simulator_bridge.runs.simulate import run, summarize
from tests.helpers import short_scenario

LINK_WAVES = 2
#: front-to-front distance [m] to the leader beyond which the road counts as free
FREE_GAP_M = 25.0
#: distance [m] past the stop line from which a deceleration in the box counts
LINE_M = 2.0


@functools.cache
def _run(hold: bool | None) -> tuple[dict[str, object], float, bool, int]:
    """A 150 s paper-safe run with ``LINK_WAVES`` link waves and the box hold ``hold`` (None:
    the shipped rule): its summary, the least acceleration [m/s^2] seen in a box (and its tail)
    on a free road past its first ``LINE_M``, whether the scheduler held the box and how many
    vehicles waited on a link."""
    made: list[WaveSlotReservation] = []
    least = [np.inf]

    def tap(wave: WaveSlotReservation, control: Control) -> Control:
        wave.max_link_waves = LINK_WAVES
        wave.hold_box = hold
        made.append(wave)

        def wrapped(obs: Observation, step: int) -> Command:
            box = in_box_mask(obs.s_m, obs.seg, obs.move, wave.segment_length_m,
                              wave.move_length_m)
            prog = obs.s_m + wave.segment_length_m[obs.seg] + np.where(
                obs.move >= 0, wave.move_length_m[np.maximum(obs.move, 0)], 0.0)
            box &= (prog > LINE_M) & ~(obs.leader_s_m - obs.s_m < FREE_GAP_M)
            if box.any():
                least[0] = min(least[0], float(obs.a_mps2[box].min()))
            return control(obs, step)

        return wrapped

    res = run(short_scenario(PAPER_SAFE), "kuramoto-slots", record=False, wave_tap=tap)
    return summarize(res), least[0], made[0].holds_box, made[0].link_waits


def test_link_waits_cross_their_box_at_speed_and_keep_g() -> None:
    s, least_a, held, waits = _run(None)
    assert held  # on by default with link waves
    assert waits > 0  # the run exercised link waits
    assert least_a >= -1e-9, least_a  # nobody braked in a box on a free road
    assert s["collisions"] == 0 and s["conflicts"] == 0 and s["headway_violations"] == 0
    gap = s["min_conflict_gap_s"]
    assert isinstance(gap, float) and gap >= 1.0 - 1e-9, gap  # g = 1 s on paper-safe
    assert s["counted_unfinished"] == 0


def test_without_the_hold_link_waits_brake_in_the_box() -> None:
    _s, least_a, held, waits = _run(False)
    assert not held and waits > 0
    assert least_a < -0.5, least_a  # the cause of the sub-g PET
