"""``kv2x sumo run --controller kuramoto-slots``: the half-wave slot scheduler of the in-process
run on SUMO's grid (:mod:`simulator_bridge.sumo.slots`). Short libsumo runs on a 2 x 2 grid with
every safety check of the other SUMO controllers: SUMO's collisions (junctions checked), our
monitors (collisions, headway violations, conflicting box occupancy, PET) and teleports.

The SUMO tests need Eclipse SUMO (``eclipse-sumo``, ``libsumo``); they fail, not skip, without
it. The insertion-wait rule at the end needs no SUMO.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from agent.scenario.model import Scenario, load_scenario
from simulator_bridge.plant.demand import Demand
from simulator_bridge.sumo.run import SUMO_CONTROLLERS, run_sumo, summarize_sumo
from simulator_bridge.sumo.session import tripinfo_times


def _small(name: str, rate_veh_h: float = 600.0, duration_s: float = 60.0) -> Scenario:
    """``name`` on a 2 x 2 grid, ``duration_s`` of demand, every vehicle counted."""
    sc = load_scenario(name)
    return sc.model_copy(update={
        "grid": sc.grid.model_copy(update={"rows": 2, "cols": 2}),
        "demand": sc.demand.model_copy(update={"duration_s": duration_s, "seed": 5,
                                               "rate_veh_h": rate_veh_h}),
        "sim": sc.sim.model_copy(update={"drain_s": 90.0}),
        "metrics": sc.metrics.model_copy(update={"first_vehicle": 1, "last_vehicle": 10_000}),
    })


@pytest.mark.sumo
@pytest.mark.slow
@pytest.mark.parametrize("preset", ["paper-safe", "paper"])
def test_kuramoto_slots_on_a_small_sumo_grid_is_safe(tmp_path: Path, preset: str) -> None:
    sc = _small(preset)
    run = run_sumo(sc, "kuramoto-slots", tmp_path, record=True)
    out = summarize_sumo(run)
    res = run.result
    total = out["vehicles_total"]
    assert isinstance(total, int) and total > 40
    # the invariant: SUMO's own collision check and every monitor of ours
    assert out["collisions"] == 0 and out["monitor_collisions"] == 0
    assert out["conflicts"] == 0 and out["headway_violations"] == 0
    assert out["teleports"] == 0
    # every (counted) vehicle finishes
    assert out["vehicles_counted"] == total
    assert out["counted_unfinished"] == 0 and out["vehicles_finished"] == total
    # a granted sequence keeps the design gap at every conflict point (measured on our zones)
    assert res.design is not None
    pet = out["pet_s_min"]
    assert isinstance(pet, float) and pet >= res.design.safety_gap_s
    # the scheduler admitted every vehicle into SUMO, each once (on the wave admission rule it
    # admits the head of a queue onto the crest at or ahead of it whenever asked, so it need
    # not refuse a step; the entry clearance still holds vehicles back: the wait below)
    slots = out["slot_reservation"]
    entry = out["sumo_entry"]
    assert isinstance(slots, dict) and isinstance(entry, dict)
    assert slots["admitted"] == total and entry["added"] == total
    # SUMO loads no route-file vehicle: the gate adds each itself (the type-only route file)
    assert entry["withdrawn_from_route_file"] == 0 and entry["queued_at_end"] == 0
    assert isinstance(entry["refused_scheduler_steps"], int)
    # the wait outside counts from the demand's arrival to the insertion
    wait = res.admit_s - res.arrival_s
    assert np.all(wait >= -1e-9) and float(wait.max()) > 0.0
    # SUMO put each vehicle at our entry start at its admission (its front 0.1 m past it:
    # SUMO's departPos="base" puts the back at the lane start plus its position epsilon)
    tr = res.trajectories
    net = res.design.network
    first: dict[int, int] = {}
    for k in np.argsort(tr["t_s"], kind="stable").tolist():
        first.setdefault(int(tr["vehicle"][k]), k)
    for v, k in first.items():
        assert int(tr["segment"][k]) == int(res.demand.entry[v])
        start = -float(net.length_m[int(tr["segment"][k])])
        assert tr["s_m"][k] == pytest.approx(start, abs=0.15)
        assert tr["t_s"][k] == pytest.approx(res.admit_s[v], abs=1e-6)


@pytest.mark.sumo
@pytest.mark.slow
def test_kuramoto_on_sumo_runs_the_scenarios_route_slot_reservation(tmp_path: Path) -> None:
    """``kuramoto`` (the paper's method without the scheduler) on SUMO keeps the protection
    the scenario turns on (``supervisor.slot_reservation`` in paper-safe) through the same gate
    of SUMO's insertion: the design gap holds, every vehicle passed the reservation."""
    sc = _small("paper-safe")
    assert sc.supervisor.slot_reservation
    out = summarize_sumo(run_sumo(sc, "kuramoto", tmp_path))
    total = out["vehicles_total"]
    assert isinstance(total, int) and total > 40
    assert out["collisions"] == 0 and out["monitor_collisions"] == 0
    assert out["conflicts"] == 0 and out["headway_violations"] == 0
    assert out["teleports"] == 0 and out["counted_unfinished"] == 0
    pet = out["pet_s_min"]
    assert isinstance(pet, float) and pet >= 1.0  # paper-safe's g
    resv, entry = out["slot_reservation"], out["sumo_entry"]
    assert isinstance(resv, dict) and isinstance(entry, dict)
    assert resv["admitted"] == total == entry["added"]
    assert resv["refused_no_crest"] > 0


@pytest.mark.sumo
@pytest.mark.slow
def test_cli_sumo_run_kuramoto_slots_writes_its_run(tmp_path: Path) -> None:
    from kv2x.cli import main

    scen = tmp_path / "s.json"
    scen.write_text(_small("paper-safe", 400.0, 30.0).model_dump_json())
    out = tmp_path / "out"
    assert main(["sumo", "run", "--controller", "kuramoto-slots", "--scenario", str(scen),
                 "--no-plots", "--out", str(out)]) == 0
    summary = json.loads((out / "summary.json").read_text())
    run = summary["runs"]["kuramoto-slots"]
    assert run["collisions"] == 0 and run["conflicts"] == 0 and run["counted_unfinished"] == 0
    assert summary["baselines"] == []
    assert (out / "trajectories_kuramoto-slots.csv.gz").is_file()
    assert "kuramoto-slots" in (out / "report.md").read_text()


def test_all_includes_kuramoto_slots() -> None:
    from kv2x.cli_sumo import RUN_SETS

    assert "kuramoto-slots" in SUMO_CONTROLLERS
    assert set(RUN_SETS["all"]) == set(SUMO_CONTROLLERS)


def test_insertion_wait_of_added_vehicles_counts_from_the_arrival(tmp_path: Path) -> None:
    """A vehicle added at its admission (``kuramoto-slots``) has SUMO's departDelay counted from
    the add: its wait is its departure minus its arrival; unfinished, the time since."""
    info = tmp_path / "tripinfo.xml"
    info.write_text(
        '<tripinfos><tripinfo id="0" arrival="50.0" routeLength="400" departDelay="0.00">'
        '<emissions fuel_abs="100000"/></tripinfo></tripinfos>'
    )
    dem = Demand(arrival_s=np.array([2.0, 3.0]), entry=np.zeros(2, dtype=np.int64),
                 routes=np.zeros((2, 1), dtype=np.int64),
                 route_moves=np.full((2, 1), -1, dtype=np.int64),
                 route_length_m=np.full(2, 400.0))
    plant = SimpleNamespace(exit_s=np.array([50.0, math.nan]), depart_s=np.array([9.5, math.nan]),
                            t_s=20.0)
    _, wait, fuel, _ = tripinfo_times(info, plant, dem, 0.5,  # type: ignore[arg-type]
                                      added_at_admission=True)
    assert wait.tolist() == pytest.approx([7.5, 17.0])
    assert fuel[0] == pytest.approx(100.0 + 0.5 * 7.5)
    _, wait_sumo, _, _ = tripinfo_times(info, plant, dem, 0.5)  # type: ignore[arg-type]
    assert wait_sumo[0] == 0.0  # SUMO's own departDelay when SUMO inserted it


def test_kuramoto_slots_with_net_is_refused_naming_why(capsys: pytest.CaptureFixture[str]) -> None:
    """The scheduler runs on the grid only: ``--net`` with it exits 2 naming the controllers
    that run there."""
    from kv2x.cli import main
    from simulator_bridge.sumo.example_nets import example_net

    net = example_net("rand-seed11")
    assert main(["sumo", "run", "--net", str(net), "--controller", "kuramoto-slots"]) == 2
    err = capsys.readouterr().err
    assert "--controller kuramoto-slots with --net" in err and "'kuramoto'" in err


@pytest.mark.sumo
@pytest.mark.parametrize("controller", ["kuramoto", "kuramoto-slots"])
def test_the_gated_runs_never_meet_a_route_file_vehicle(tmp_path: Path, controller: str) -> None:
    """The paper grid's first arrivals come 1.001 s and 1.037 s into the run: SUMO used to load
    the second from the route file in the step it departed, before the gate could withdraw it
    (``kuramoto``: a SumoError; ``kuramoto-slots``: a TraCI error, the gate's own vehicle of
    that id already there). A gated run loads only the vehicle type; the gate adds every
    vehicle, each once."""
    sc = load_scenario("paper")
    sc = sc.model_copy(update={
        "demand": sc.demand.model_copy(update={"duration_s": 20.0}),
        "sim": sc.sim.model_copy(update={"drain_s": 40.0}),
        "metrics": sc.metrics.model_copy(update={"first_vehicle": 1, "last_vehicle": 10_000}),
    })
    out = summarize_sumo(run_sumo(sc, controller, tmp_path))
    entry = out["sumo_entry"]
    assert isinstance(entry, dict)
    assert entry["withdrawn_from_route_file"] == 0 and entry["added"] == out["vehicles_total"]
    assert out["collisions"] == 0 and out["conflicts"] == 0 and out["headway_violations"] == 0
