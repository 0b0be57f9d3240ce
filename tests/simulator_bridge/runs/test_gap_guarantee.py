"""The designed gap, measured without allowance: every Kuramoto run's minimum conflict-point gap
(PET from interpolated zone entry and exit times, simulator_bridge/evaluation/zone_crossings.py)
is at least the design gap g less the slot tolerance, with no conflict; g itself is not kept
yet (a strict xfail, issue 22)."""

from __future__ import annotations

import functools

import pytest

from agent.scenario.model import PAPER, PAPER_SAFE, PRESETS, Scenario
from simulator_bridge.runs.simulate import RunResult, run, summarize
from tests.helpers import short_scenario


def _short(sc: Scenario) -> Scenario:
    short: Scenario = short_scenario(sc)
    return short


@functools.cache
def _run(name: str, controller: str = "kuramoto") -> tuple[RunResult, dict[str, object]]:
    """One 150 s run per preset and controller, shared by the tests below."""
    res = run(_short(PRESETS[name]), controller, record=False)
    return res, summarize(res)


@pytest.mark.slow
@pytest.mark.parametrize("preset", [PAPER, PAPER_SAFE], ids=["paper", "paper-safe"])
def test_kuramoto_never_collides_or_violates_headway(preset: Scenario) -> None:
    """The supervisor's car-following rule (agent/safety/supervisor.py) holds on both presets."""
    _res, s = _run(preset.name)
    assert s["collisions"] == 0 and s["headway_violations"] == 0
    assert s["min_front_gap_m"] is not None
    assert s["min_front_gap_m"] >= preset.design.safety_distance_m - 1e-9
    sup = s["supervisor"]
    assert isinstance(sup, dict)
    # both presets admit vehicles into free route slots only (agent/safety/slot_reservation.py)
    resv = s["slot_reservation"]
    assert isinstance(resv, dict) and resv["admitted"] > 0


@pytest.mark.slow
@pytest.mark.parametrize("preset", [PAPER, PAPER_SAFE], ids=["paper", "paper-safe"])
def test_kuramoto_gap_at_least_design_gap_less_the_slot_tolerance(preset: Scenario) -> None:
    """What the method guarantees today: no conflict, and a gap of at least g less the slot
    check's tolerance (one control step: a vehicle up to dt off its slot is let through)."""
    res, s = _run(preset.name)
    g = res.design.safety_gap_s
    tol = preset.sim.dt_s  # CoordinationParams.slot_tolerance_s of the factory
    assert s["collisions"] == 0 and s["conflicts"] == 0 and s["headway_violations"] == 0
    assert s["conflicts_sampled"] == 0 and s["pet_method"] == "interpolated"
    assert s["min_conflict_gap_s"] is not None
    assert s["min_conflict_gap_s"] >= g - tol - 1e-9, (s["min_conflict_gap_s"], g)


@pytest.mark.slow
@pytest.mark.xfail(strict=True, reason=(
    "known defect (issue 22): judged on interpolated PET with no allowance the method does not "
    "keep the design gap g: 150 s runs measured 0.350 s against 0.4 s (paper) and 0.952 s "
    "against 1.0 s (paper-safe); strict: this test fails once the gap is kept"))
@pytest.mark.parametrize("preset", [PAPER, PAPER_SAFE], ids=["paper", "paper-safe"])
def test_kuramoto_gap_at_least_design_gap(preset: Scenario) -> None:
    res, s = _run(preset.name)
    g = res.design.safety_gap_s
    assert s["collisions"] == 0 and s["conflicts"] == 0 and s["headway_violations"] == 0
    assert s["conflicts_sampled"] == 0 and s["pet_method"] == "interpolated"
    assert s["min_conflict_gap_s"] is not None
    assert s["min_conflict_gap_s"] >= g - 1e-9, (s["min_conflict_gap_s"], g)
    assert s["pet_s_min"] == s["min_conflict_gap_s"]
    assert s["pet_s_p01"] >= s["pet_s_min"]
    assert s["delay_reference_speed_mps"] == preset.speed_limit_mps
    assert s["slot_misses"] >= 0
    if preset is PAPER_SAFE:
        assert g >= 1.0 - 1e-9


@pytest.mark.slow
@pytest.mark.parametrize("preset", [PAPER, PAPER_SAFE], ids=["paper", "paper-safe"])
def test_kuramoto_slots_keeps_the_design_gap_and_every_lane_rule(preset: Scenario) -> None:
    """The half-wave slot scheduler keeps g at every crossing on interpolated PET, with no
    allowance: two granted crossings of a box are a crest apart, the design speed is lowered by
    the tracking margin (runs.kuramoto_episode.WAVE_SLOT_SPEED_MARGIN)."""
    res, s = _run(preset.name, "kuramoto-slots")
    g = res.design.safety_gap_s
    assert s["collisions"] == 0 and s["conflicts"] == 0 and s["headway_violations"] == 0
    assert s["conflicts_sampled"] == 0 and s["pet_method"] == "interpolated"
    assert s["min_conflict_gap_s"] is not None
    assert s["min_conflict_gap_s"] >= g - 1e-9, (s["min_conflict_gap_s"], g)
    assert s["counted_unfinished"] == 0
    resv = s["slot_reservation"]
    assert isinstance(resv, dict) and resv["admitted"] > 100
    assert resv["lane_sep"] == (2 if preset is PAPER else 1)
