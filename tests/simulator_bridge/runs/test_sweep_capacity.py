"""The demand sweep's capacity rules (issue 22) on hand-made rows, and one short real sweep."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import pytest

from kv2x.cli import main
from simulator_bridge.report.capacity_markdown import capacity_markdown
from simulator_bridge.runs import sweep
from simulator_bridge.runs.capacity import (
    capacity_report,
    level_stats,
    reference_rate,
    throughput_share,
)

T_975_1 = 12.7062047  # Student's t, 0.975 quantile, 1 degree of freedom


def _row(rate: float, seed: int, c: str, delay: float, *, unfinished: int = 0,
         status: str = "ok", conflicts: int = 0) -> dict[str, Any]:
    if status != "ok":
        return {"rate_veh_h": rate, "seed": seed, "controller": c, "status": status,
                "reason": "demand exceeds capacity"}
    return {
        "rate_veh_h": rate, "seed": seed, "controller": c, "status": "ok",
        "delay_s_per_km_mean": delay, "fuel_g_mean": 100.0 + seed,
        "vehicles_counted": 100, "counted_unfinished": unfinished,
        "collisions": 0, "headway_violations": 0, "conflicts": conflicts,
        "min_conflict_gap_s": 1.0 + seed, "pet_s_min": 1.5 + seed,
    }


def _sweep(delays: dict[str, dict[float, float | str]]) -> list[dict[str, Any]]:
    """Two seeds per controller and level, delays mean +/- 1; "U" = 3 unfinished vehicles on
    seed 1; "X" = infeasible."""
    rows = []
    for c, per in delays.items():
        for rate, d in per.items():
            for seed, off in ((0, -1.0), (1, 1.0)):
                if d == "X":
                    rows.append(_row(rate, seed, c, 0.0, status="infeasible"))
                elif d == "U":
                    rows.append(_row(rate, seed, c, 500.0, unfinished=3 * seed))
                else:
                    rows.append(_row(rate, seed, c, float(d) + off))
    return rows


def test_level_stats_mean_spread_throughput_and_safety_sums() -> None:
    rows = [_row(500, 0, "aim", 9.0, unfinished=5, conflicts=1), _row(500, 1, "aim", 11.0)]
    st = level_stats(rows)
    assert st["delay_s_per_km_mean"]["mean"] == pytest.approx(10.0)
    assert st["delay_s_per_km_mean"]["std"] == pytest.approx(math.sqrt(2.0))
    # half width t_{0.975,1} s / sqrt(2) with s = sqrt(2)
    assert st["delay_s_per_km_mean"]["ci95"] == pytest.approx(T_975_1, rel=1e-6)
    assert st["throughput_share"]["mean"] == pytest.approx((0.95 + 1.0) / 2)
    assert throughput_share({"vehicles_counted": 0, "counted_unfinished": 0}) is None
    assert st["counted_unfinished_total"] == 5 and st["counted_unfinished_max"] == 5
    assert (st["collisions"], st["headway_violations"], st["conflicts"]) == (0, 0, 1)
    assert st["min_conflict_gap_s"] == 1.0 and st["pet_s_min"] == 1.5
    assert st["seeds"] == [0, 1] and st["status"] == "ok"


def test_reference_is_250_or_the_lowest_level() -> None:
    assert reference_rate([1000, 250, 500]) == 250.0
    assert reference_rate([400, 800]) == 400.0
    with pytest.raises(ValueError, match="no demand levels"):
        reference_rate([])


def test_undersaturation_and_capacity_rules() -> None:
    rows = _sweep({
        # 15/10 = 1.5 and 19.9/10 = 1.99 under twice the 250 delay; 20/10 = 2.0 is not under
        "baseline": {250: 10.0, 500: 15.0, 750: 19.9, 1000: 20.0},
        # unfinished at 500: capacity 250, though 750 is under the delay bound again
        "actuated": {250: 12.0, 500: "U", 750: 13.0, 1000: 14.0},
        # unfinished at the reference level: no capacity
        "aim": {250: "U", 500: 8.0, 750: 9.0, 1000: 9.0},
        # under at every level that ran, the design refused 1000: a lower bound
        "kuramoto": {250: 5.0, 500: 6.0, 750: 9.0, 1000: "X"},
    })
    rep = capacity_report(rows)
    c = rep["controllers"]
    assert rep["reference_rate_veh_h"] == 250.0
    b = {lv["rate_veh_h"]: lv for lv in c["baseline"]["levels"]}
    assert [b[r]["delay_ratio"] for r in (250, 500, 750, 1000)] == pytest.approx(
        [1.0, 1.5, 1.99, 2.0])
    assert [b[r]["undersaturated"] for r in (250, 500, 750, 1000)] == [True, True, True, False]
    assert c["baseline"]["capacity_veh_h"] == 750.0
    assert c["baseline"]["capacity_lower_bound"] is False
    assert c["baseline"]["first_level_over"] == 1000.0
    assert "2.00 x" in c["baseline"]["why_over"]
    assert c["actuated"]["capacity_veh_h"] == 250.0
    assert "3 counted vehicles unfinished" in c["actuated"]["why_over"]
    assert c["aim"]["capacity_veh_h"] is None
    assert c["aim"]["reference_delay_s_per_km"] is None
    assert not any(lv["undersaturated"] for lv in c["aim"]["levels"])
    assert c["kuramoto"]["capacity_veh_h"] == 750.0
    assert c["kuramoto"]["capacity_lower_bound"] is True
    assert c["kuramoto"]["why_over"].startswith("not run: infeasible")
    assert rep["safety_totals"] == {"collisions": 0, "headway_violations": 0, "conflicts": 0}


def test_kuramoto_against_the_best_human_baseline_where_it_is_undersaturated() -> None:
    rows = _sweep({
        "baseline": {250: 20.0, 500: 30.0, 750: 80.0, 1000: "U"},
        "actuated": {250: 25.0, 500: 28.0, 750: 39.0, 1000: 300.0},
        # above the best (actuated, 39) at 750, where actuated is undersaturated (39/25 < 2)
        "kuramoto": {250: 10.0, 500: 20.0, 750: 40.0, 1000: 100.0},
        "aim": {250: 19.0, 500: 27.0, 750: 38.0, 1000: "X"},
    })
    rep = capacity_report(rows)
    vs = rep["versus_best_human"]
    best = {e["rate_veh_h"]: (e["best_human"], e["best_human_undersaturated"])
            for e in vs["levels"]}
    # 1000: actuated has the lowest delay (300 < 500 of baseline) but 300/25 = 12 >= 2
    assert best == {250: ("baseline", True), 500: ("actuated", True),
                    750: ("actuated", True), 1000: ("actuated", False)}
    assert vs["levels_checked"] == [250.0, 500.0, 750.0]
    assert vs["controllers"]["kuramoto"] == {"below_at_every_checked_level": False,
                                             "levels_failed": [750.0]}
    assert rep["kuramoto_below_best_human"] is False
    # aim is below at every checked level; its infeasible 1000 is not checked
    assert vs["controllers"]["aim"]["below_at_every_checked_level"] is True
    assert "baseline" not in vs["controllers"] and "actuated" not in vs["controllers"]
    md = capacity_markdown(rep, "hand-made")
    assert "| kuramoto | 750 | 2 |" in md and "| 1000 | actuated |" in md
    # the verdict names every controller that is not a human baseline (kuramoto-slots too)
    assert "undersaturated: kuramoto **no**, aim **yes** (levels checked: 250, 500, 750)" in md


def test_a_controller_absent_at_a_checked_level_fails_there() -> None:
    rows = _sweep({"baseline": {250: 20.0, 500: 30.0}, "kuramoto": {250: 10.0, 500: "X"}})
    rep = capacity_report(rows)
    assert rep["versus_best_human"]["controllers"]["kuramoto"]["levels_failed"] == [500.0]
    assert rep["kuramoto_below_best_human"] is False


def test_level_plans_reads_or_tunes_one_plan_per_level(monkeypatch: pytest.MonkeyPatch) -> None:
    """The baseline is re-timed per level: one plan look-up per (scenario, level), none for
    other controllers, and each baseline task carries its level's plan."""
    import simulator_bridge.runs.simulate as simulate

    asked: list[float] = []

    def fake_plan(sc: Any, cache: object = None, progress: object = None) -> str:
        asked.append(sc.demand.rate_veh_h)
        return f"plan-{sc.demand.rate_veh_h:g}"

    monkeypatch.setattr(simulate, "scenario_baseline_plan", fake_plan)
    ts = sweep.tasks("paper", [250, 500], [0, 1], ["kuramoto", "baseline", "actuated"])
    plans = sweep.level_plans(ts)
    assert asked == [250.0, 500.0]
    assert plans == {("paper", 250.0): "plan-250", ("paper", 500.0): "plan-500"}


def test_a_short_real_sweep_writes_capacity_with_safety_counters(tmp_path: Path) -> None:
    """Two levels, two development seeds, every controller, 20 s of demand at g = 1 s."""
    scen = tmp_path / "short-safe.json"
    scen.write_text(json.dumps({
        "name": "short-safe",
        "design": {"target_gap_s": 1.0},
        "supervisor": {"slot_reservation": True},
        "demand": {"duration_s": 20},
        "sim": {"drain_s": 120},
        "metrics": {"first_vehicle": 1, "last_vehicle": 20},
        "baseline": {"plan": "paper"},  # no tuning in a unit test
    }))
    out = tmp_path / "out"
    argv = ["sweep", "--scenario", str(scen), "--demands", "250", "500", "--seed-set",
            "development", "--seeds", "2", "--jobs", "1", "--out", str(out),
            "--plan-cache", str(tmp_path / "plans")]
    assert main(argv) == 0
    rep = json.loads((out / "sweep_capacity.json").read_text())
    assert rep["seeds"] == [0, 1] and rep["seed_set"] == "development"
    assert rep["rates_veh_h"] == [250.0, 500.0] and rep["reference_rate_veh_h"] == 250.0
    from simulator_bridge.runs.simulate import CONTROLLERS

    assert set(rep["controllers"]) == set(CONTROLLERS)
    for blk in rep["controllers"].values():
        assert {"capacity_veh_h", "capacity_lower_bound", "first_level_over",
                "reference_delay_s_per_km", "levels"} <= set(blk)
        for lv in blk["levels"]:
            assert lv["status"] == "ok", lv
            for key in ("delay_s_per_km_mean", "fuel_g_mean", "throughput_share"):
                assert set(lv[key]) == {"mean", "std", "ci95", "n"} and lv[key]["n"] == 2
            for key in ("collisions", "headway_violations", "conflicts"):
                assert lv[key] == 0, (key, lv)  # present and zero: the safety invariant
            assert isinstance(lv["undersaturated"], bool)
            assert lv["counted_unfinished_total"] >= 0
    assert rep["safety_totals"] == {"collisions": 0, "headway_violations": 0, "conflicts": 0}
    assert rep["kuramoto_below_best_human"] in (True, False, None)
    assert "| veh/h | best human |" in (out / "sweep_capacity.md").read_text()
    assert (out / "sweep_capacity.png").stat().st_size > 1000
    base = json.loads(next((out / "runs").glob("*_250_0_baseline.json")).read_text())
    assert base["signal_plan_cycle_s"] == 60.0  # the paper's plan, as the scenario asks


def test_sweep_seed_set_flags(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["sweep", "--seed-set", "evaluation", "--seeds", "30", "--demands", "300"]) == 2
    assert "--seed-set evaluation" in capsys.readouterr().err
    with pytest.raises(SystemExit):  # not a sweep's set (argparse refuses the choice)
        main(["sweep", "--seed-set", "calibration"])


def test_capacity_plot_draws_what_ran_and_nothing_when_nothing_ran(tmp_path: Path) -> None:
    from simulator_bridge.report.plots import plot_capacity

    rep = capacity_report(_sweep({"baseline": {250: 20.0, 500: 50.0, 1000: "X"},
                                  "kuramoto": {250: 10.0, 500: 12.0, 1000: "X"}}))
    path = plot_capacity(rep, tmp_path / "cap.png", "hand-made")
    assert path is not None and path.stat().st_size > 1000
    none_ran = capacity_report(_sweep({"kuramoto": {250: "X"}}))
    assert none_ran["controllers"]["kuramoto"]["capacity_veh_h"] is None
    assert plot_capacity(none_ran, tmp_path / "none.png", "none") is None
    assert not (tmp_path / "none.png").exists()
