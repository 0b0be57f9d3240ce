"""In-process simulation: safety on a light demand, determinism, refusals, `kv2x simulate`."""

from __future__ import annotations

import gc
import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from agent.design.network_design import DesignError, design
from agent.scenario.model import PAPER, Scenario, scenario_from_mapping
from kv2x.cli import main
from simulator_bridge.plant.demand import generate_demand
from simulator_bridge.runs import simulate
from simulator_bridge.runs.collector import collector_paused
from simulator_bridge.runs.simulate import coherence_after_transient, run, summarize


def light_scenario(seed: int = 1) -> Scenario:
    return scenario_from_mapping(
        {
            "name": "light",
            "demand": {"rate_veh_h": 400, "duration_s": 100, "seed": seed},
            "sim": {"drain_s": 80},
            "metrics": {"first_vehicle": 5, "last_vehicle": 50},
        }
    )


@pytest.fixture(scope="module")
def kuramoto_light():  # type: ignore[no-untyped-def]
    return run(light_scenario(), "kuramoto")


def test_kuramoto_light_demand_is_safe_and_coherent(kuramoto_light) -> None:  # type: ignore[no-untyped-def]
    s = summarize(kuramoto_light)
    assert s["collisions"] == 0
    assert s["headway_violations"] == 0
    assert s["conflicts"] == 0
    assert s["counted_unfinished"] == 0
    assert s["min_conflict_gap_s"] is not None and s["min_conflict_gap_s"] > 0
    assert s["coherence_mean_after_transient"] > 0.9


def admission_phase_error_s(res) -> np.ndarray:  # type: ignore[no-untyped-def]
    """Per vehicle admitted at an entry after its first (once the clock runs), how far [s] its
    admission is from a whole number of wave periods after that first one. A vehicle admitted
    from its entry link before the admission point is admitted on the crest at its position:
    the crest reaches the admission point ``|y| / v_d`` later."""
    period = res.design.wavelength_m / res.design.speed_mps
    pos = res.extra.get("entry_link_admit_pos_m")
    t = res.admit_s if pos is None else res.admit_s + np.maximum(-pos, 0.0) / res.design.speed_mps
    out = []
    for e in np.unique(res.demand.entry):
        te = np.sort(t[(res.demand.entry == e) & np.isfinite(t) & (t > 5.0)])
        x = (te[1:] - te[0]) / period
        out.append(np.abs(x - np.round(x)) * period)
    return np.concatenate(out)


def test_entry_meter_admits_vehicles_on_the_crests_only(kuramoto_light) -> None:  # type: ignore[no-untyped-def]
    sc = light_scenario()
    # the meter's crests are measured at the admission point: the point-queue entry (no link,
    # whose gated vehicles are admitted upstream of the line, ahead of their crest)
    on = sc.model_copy(
        update={"supervisor": sc.supervisor.model_copy(update={"entry_metering": True}),
                "demand": sc.demand.model_copy(update={"entry_link_length_m": 0.0})}
    )
    metered = run(on, "kuramoto", record=False)
    # Psi turns at omega_n (identical oscillators) up to the entering vehicles' phase picks
    err = admission_phase_error_s(metered)
    assert err.size > 20
    assert float(np.max(err)) <= 2.5 * sc.sim.dt_s
    assert metered.extra["entry_meter"]["closed_entry_steps"] > 0
    s = summarize(metered)
    assert s["collisions"] == 0 and s["conflicts"] == 0 and s["headway_violations"] == 0
    # without the meter (the default) the plant admits on arrival: off the crests
    assert "entry_meter" not in kuramoto_light.extra
    assert float(np.max(admission_phase_error_s(kuramoto_light))) > 0.5


def test_same_seed_same_result(kuramoto_light) -> None:  # type: ignore[no-untyped-def]
    again = run(light_scenario(), "kuramoto")
    for key in ("t_s", "vehicle", "s_m", "speed_mps"):
        np.testing.assert_array_equal(again.trajectories[key], kuramoto_light.trajectories[key])
    other = run(light_scenario(seed=2), "kuramoto", record=False)
    assert other.arrival_s.size != kuramoto_light.arrival_s.size or not np.array_equal(
        other.arrival_s, kuramoto_light.arrival_s
    )


def test_demand_replayed_for_both_controllers() -> None:
    sc = light_scenario()
    b = run(sc, "baseline", record=False)
    k = run(sc, "kuramoto", record=False)
    np.testing.assert_array_equal(b.arrival_s, k.arrival_s)
    np.testing.assert_array_equal(b.demand.routes, k.demand.routes)


def test_demand_statistics() -> None:
    from agent.design.network import build_grid

    net = build_grid(PAPER.grid)
    dem = generate_demand(net, PAPER.demand)
    # 6 entries x 750 veh/h x 600 s = 750 expected; Poisson spread ~ sqrt(750) = 27.
    assert 650 < dem.n < 850
    turned = (dem.route_moves >= 0) & np.isin(
        dem.route_moves, [m.index for m in net.movements if m.kind == 1]
    )
    at_right = np.isin(dem.routes[:, :-1], np.flatnonzero(net.next_right >= 0))
    share = turned[:, 1:].sum() / at_right.sum()
    assert 0.15 < share < 0.25


def test_over_capacity_refuses_kuramoto_and_queues_slots_at_the_entry() -> None:
    """1,000 veh/h per entry at paper-safe's gap (1,240 veh/h on the busiest segment against a
    wave capacity of 1,152): the design is marked over capacity; the paper's method is refused
    by name (it had a conflict there), kuramoto-slots runs on its own clock and its entry
    admission holds the excess back: vehicles held at the gate (none at 300 veh/h), a longer
    entry queue and entry wait than at 300 veh/h, no vehicle lost, nothing unsafe. (With link
    waits, on by default for a design gap, part of the excess waits on the links instead:
    entry delay 3.00 against 2.41 s, 2 vehicles held; without them 4.26 against 3.03 s, 15.)"""
    def short(rate: float) -> Any:
        return scenario_from_mapping({
            "design": {"target_gap_s": 1.0}, "demand": {"rate_veh_h": rate, "duration_s": 90},
            "sim": {"drain_s": 120}, "metrics": {"first_vehicle": 1, "last_vehicle": 40},
        })

    busy, calm = short(1000), short(300)
    assert design(busy).over_capacity and not design(calm).over_capacity
    with pytest.raises(DesignError, match="kuramoto is refused over capacity: demand exceeds"):
        run(busy, "kuramoto", record=False)
    got = {rate: summarize(run(sc, "kuramoto-slots", record=False))
           for rate, sc in ((1000, busy), (300, calm))}
    for rate, summ in got.items():
        assert (summ["collisions"], summ["conflicts"], summ["headway_violations"]) == (0, 0, 0), \
            rate
        assert summ["vehicles_counted"] >= 30 and summ["counted_unfinished"] == 0, rate
    assert got[1000]["entry_link"]["held_vehicles"] > 0 == got[300]["entry_link"]["held_vehicles"]
    assert got[1000]["max_entry_queue"] > got[300]["max_entry_queue"]
    assert got[1000]["entry_delay_s_mean"] > got[300]["entry_delay_s_mean"]
    with pytest.raises(ValueError, match="controller"):
        run(PAPER, "magic")


def _short_scenario_file(tmp_path: Path, duration_s: float, last_vehicle: int) -> Path:
    """A 300 veh/h scenario of ``duration_s`` (60 s drain) counting vehicles 1..last_vehicle."""
    scen = tmp_path / "s.json"
    scen.write_text(
        json.dumps(
            {
                "demand": {"rate_veh_h": 300, "duration_s": duration_s},
                "sim": {"drain_s": 60},
                "metrics": {"first_vehicle": 1, "last_vehicle": last_vehicle},
            }
        )
    )
    return scen


def test_cli_simulate_writes_outputs(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    scen = _short_scenario_file(tmp_path, 60, 30)
    out = tmp_path / "out"
    assert main(["simulate", "--scenario", str(scen), "--out", str(out), "--no-plots"]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["schema_version"] == 1
    for c in ("kuramoto", "baseline", "actuated"):
        r = summary["runs"][c]
        for key in (
            "vehicles_counted",
            "fuel_g_mean",
            "delay_s_per_km_mean",
            "travel_time_s_mean",
            "collisions",
            "headway_violations",
            "conflicts",
            "min_conflict_gap_s",
            "energy_loss_kj_mean",
            "wall_s",
        ):
            assert key in r
        assert set(r["energy_loss_kj_mean"]) == {"brake", "drag", "rolling"}
        assert (out / f"trajectories_{c}.csv.gz").stat().st_size > 100
    assert set(summary["reduction"]) == {"fuel", "delay"}
    # issue 10: speed-limit reference, best baseline, design gap, stops, PET, slot misses.
    limit = summary["scenario"]["speed_limit_mps"]
    assert limit == 13.89
    for c, r in summary["runs"].items():
        assert r["delay_reference_speed_mps"] == limit
        for key in ("stops_mean", "stopped_time_s_mean", "pet_s_min", "pet_s_p01", "delay_by"):
            assert key in r, (c, key)
        assert set(r["delay_by"]) == {"approach", "movement"}
    assert summary["runs"]["kuramoto"]["slot_misses"] >= 0
    assert summary["best_baseline"] in summary["baselines"]
    best = summary["runs"][summary["best_baseline"]]
    assert all(
        best["delay_s_per_km_mean"] <= summary["runs"][b]["delay_s_per_km_mean"]
        for b in summary["baselines"]
    )
    red = summary["reduction_vs_best"]
    k = summary["runs"]["kuramoto"]
    assert red["delay"] == pytest.approx(
        1 - k["delay_s_per_km_mean"] / best["delay_s_per_km_mean"], abs=1e-4
    )
    assert summary["design"]["safety_gap_s"] == pytest.approx(0.4)
    assert "Why these numbers differ" in (out / "report.md").read_text()
    assert (out / "report.md").exists()
    assert "vehicles counted" in capsys.readouterr().out


def test_cli_simulate_bad_scenario(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    scen = tmp_path / "bad.toml"
    scen.write_text("[demand]\nrate_veh_h = -3\n")
    assert main(["simulate", "--scenario", str(scen), "--out", str(tmp_path)]) == 2
    assert "demand.rate_veh_h" in capsys.readouterr().err
    assert main(["simulate", "--seed", "-1", "--out", str(tmp_path)]) == 2


@pytest.mark.slow
def test_paper_scenario_kuramoto_is_safe() -> None:
    """The paper's experiment (750 veh/h per entry, 600 s): safety is an invariant."""
    res = run(PAPER, "kuramoto", record=False)
    s = summarize(res)
    assert s["collisions"] == 0, s["first_events"]
    assert s["headway_violations"] == 0, s["first_events"]
    assert s["conflicts"] == 0, s["first_events"]
    assert s["counted_unfinished"] == 0
    assert s["vehicles_counted"] == 501
    assert s["coherence_mean_after_transient"] > 0.95
    assert s["min_conflict_gap_s"] > 0


@pytest.mark.slow
def test_paper_scenario_baseline_is_safe() -> None:
    """Human drivers under the Webster plan never collide or block a crossing."""
    s = summarize(run(PAPER, "baseline", record=False))
    assert s["collisions"] == 0, s["first_events"]
    assert s["headway_violations"] == 0, s["first_events"]
    assert s["conflicts"] == 0, s["first_events"]


def test_baseline_light_demand_is_safe() -> None:
    s = summarize(run(light_scenario(), "baseline", record=False))
    assert (s["collisions"], s["headway_violations"], s["conflicts"]) == (0, 0, 0), s[
        "first_events"
    ]


def test_merge_progress_closed_form() -> None:
    import math

    from agent.design.network import build_grid
    from agent.safety.box_gate import merge_progress_m

    net = build_grid(PAPER.grid)
    m = merge_progress_m(net, 1.8)
    for mv in net.movements:
        if mv.kind == 0:
            assert m[mv.index] == 0.0
        else:
            # R = 5 m: lateral offset R (1 - sin a) = W at a = asin(1 - 1.8/5).
            assert m[mv.index] == pytest.approx(5.0 * math.asin(1 - 1.8 / 5.0))


def test_cli_simulate_seed_spread(tmp_path: Path) -> None:
    scen = _short_scenario_file(tmp_path, 40, 20)
    out = tmp_path / "out"
    argv = [
        "simulate",
        "--scenario",
        str(scen),
        "--out",
        str(out),
        "--no-plots",
        "--seeds",
        "2",
        "--controller",
        "kuramoto",
    ]
    assert main(argv) == 0
    summary = json.loads((out / "summary.json").read_text())
    spread = summary["seeds"]["kuramoto"]["delay_s_per_km_mean"]
    assert len(spread["values"]) == 2
    assert spread["values"][0] == summary["runs"]["kuramoto"]["delay_s_per_km_mean"]
    assert spread["std"] >= 0.0


def test_coherence_after_transient_skips_missing_rows() -> None:
    t = np.arange(200) / 10.0
    r = np.where(t < 9.0, 0.5, 0.9)
    coh = np.c_[t, r]
    assert coherence_after_transient(coh) == pytest.approx(0.9)  # the second half (20 s run)
    holed = coh.copy()
    holed[-1] = np.nan  # a last step whose phases did not arrive
    holed[150, 1] = np.nan
    assert coherence_after_transient(holed) == pytest.approx(0.9)
    t_long = np.arange(3000) / 10.0
    long = np.c_[t_long, np.where(t_long < 60.0, 0.2, 1.0)]
    assert coherence_after_transient(long) == pytest.approx(1.0)  # from 60 s on
    assert coherence_after_transient(np.full((5, 2), np.nan)) is None
    assert coherence_after_transient(np.zeros((0, 2))) is None


def test_collector_paused_restores_the_collector() -> None:
    assert gc.isenabled()
    with collector_paused():
        assert not gc.isenabled()
    assert gc.isenabled()
    with pytest.raises(RuntimeError), collector_paused():
        raise RuntimeError("inside")
    assert gc.isenabled()
    gc.disable()
    try:
        with collector_paused():
            pass
        assert not gc.isenabled()  # left as it was found
    finally:
        gc.enable()


def test_collector_paused_moves_what_it_made_to_the_oldest_generation() -> None:
    with collector_paused():
        made: list[object] = []
        made.append(made)  # a cycle: tracked by the collector
    assert any(o is made for o in gc.get_objects(generation=2))
    assert gc.get_freeze_count() == 0  # none left frozen
    gc.freeze()  # someone's frozen objects stay frozen
    try:
        frozen = gc.get_freeze_count()
        with collector_paused():
            pass
        assert gc.get_freeze_count() == frozen
    finally:
        gc.unfreeze()


def test_run_builds_its_plant_with_the_collector_paused(monkeypatch: pytest.MonkeyPatch) -> None:
    """numba's first import (in the plant's kernels) runs without the collector's passes."""
    seen: list[bool] = []
    real = simulate.grid_plant

    def plant(*a: Any, **kw: Any) -> Any:
        seen.append(gc.isenabled())
        return real(*a, **kw)

    monkeypatch.setattr(simulate, "grid_plant", plant)
    short = scenario_from_mapping({"name": "short", "demand": {"duration_s": 10, "seed": 1},
                                   "sim": {"drain_s": 5}})
    run(short, "kuramoto", record=False)
    assert seen == [False]
    assert gc.isenabled()
