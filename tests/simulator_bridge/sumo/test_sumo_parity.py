"""The SUMO bridge's ``kuramoto`` run against the bundled plant's, both gating their entries with
a point queue (``demand.entry_link_length_m = 0``: the bundled plant creates an admitted vehicle
at its entry start at the design speed, the SUMO gate adds it there, :mod:`simulator_bridge.sumo.
slots`): the same controller stack on the same demand must give the same vehicles the same
travel times and fuel.

What may differ, and the tolerances it explains: SUMO inserts an added vehicle in the step after
the gate's (one ``dt`` more insertion wait), integrates positions ballistically from the speed
we set, and its internal lanes are scaled onto our box paths (:class:`simulator_bridge.sumo.
plant.SumoPlant`). On ``paper`` (development seed 3, 200 s of demand, 181 counted vehicles)
the measured gaps were 0.16 % for the delay, 0.05 % for travel time and fuel, and 0.09 s of
insertion wait; the tolerances leave room for a few vehicles meeting the scheduler one step
apart, not for a different entry model (with the bundled plant's 1 km entry link the delay of
the full paper run is 77 % higher: 61.8 against 35.0 s/km).

This test needs Eclipse SUMO (``eclipse-sumo``, ``libsumo``); it fails, not skips, without it.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from agent.scenario.model import PAPER, Scenario
from simulator_bridge.runs.simulate import run, summarize
from simulator_bridge.sumo.run import run_sumo, summarize_sumo

pytestmark = pytest.mark.sumo

#: relative tolerance of the means (delay, travel time, fuel) [-]
MEAN_RTOL = 0.01
#: tolerance of the mean insertion wait [s]: SUMO inserts one step (0.1 s) after the gate
WAIT_ATOL_S = 0.25


def _point_queue_paper(duration_s: float, seed: int) -> Scenario:
    dem = PAPER.demand.model_copy(
        update={"entry_link_length_m": 0.0, "duration_s": duration_s, "seed": seed})
    return PAPER.model_copy(update={
        "demand": dem,
        "sim": PAPER.sim.model_copy(update={"drain_s": 90.0}),
        "metrics": PAPER.metrics.model_copy(update={"first_vehicle": 20, "last_vehicle": 200}),
    })


def test_sumo_kuramoto_matches_the_bundled_point_queue_run(tmp_path: Path) -> None:
    sc = _point_queue_paper(200.0, seed=3)
    bundled = summarize(run(sc, "kuramoto", record=False))
    sumo = summarize_sumo(run_sumo(sc, "kuramoto", tmp_path))
    assert sumo["vehicles_finished"] == sumo["vehicles_total"] == bundled["vehicles_total"]
    assert sumo["vehicles_counted"] == bundled["vehicles_counted"]
    counted = bundled["vehicles_counted"]
    assert isinstance(counted, int) and counted >= 100
    for key in ("delay_s_per_km_mean", "travel_time_s_mean", "fuel_g_mean"):
        assert sumo[key] == pytest.approx(bundled[key], rel=MEAN_RTOL), key
    assert sumo["entry_wait_s_mean"] == pytest.approx(bundled["entry_wait_s_mean"],
                                                      abs=WAIT_ATOL_S)
    for s in (bundled, sumo):
        assert (s["collisions"], s["conflicts"], s["headway_violations"]) == (0, 0, 0)
    assert sumo["teleports"] == 0 and sumo["monitor_collisions"] == 0
