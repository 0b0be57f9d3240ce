"""SUMO bridge: netconvert accepts the export, lengths match, short runs are safe.

These tests need Eclipse SUMO (``eclipse-sumo``, ``libsumo``); they fail, not skip, without it.
"""

from __future__ import annotations

import argparse
import json
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest

from agent.design.network_design import design
from agent.scenario.model import Scenario, scenario_from_mapping
from kv2x import cli_sumo
from simulator_bridge.plant.demand import generate_demand
from simulator_bridge.sumo.export import export_scenario
from simulator_bridge.sumo.grid_net import read_net
from simulator_bridge.sumo.run import run_sumo, summarize_sumo
from simulator_bridge.sumo.tools import sumo_binary

pytestmark = pytest.mark.sumo

#: Lengths [m]: SUMO stores lane lengths with two decimals.
LENGTH_ATOL_M = 0.01

SUMMARY_KEYS = {
    "fuel_g_mean",
    "delay_s_per_km_mean",
    "travel_time_s_mean",
    "collisions",
    "vehicles_counted",
    "wall_s",
    "sumo_fuel_g_mean",
    "teleports",
}


def short_scenario() -> Scenario:
    return scenario_from_mapping(
        {
            "name": "sumo-short",
            "demand": {"rate_veh_h": 400, "duration_s": 60, "seed": 3},
            "sim": {"drain_s": 160},
            "metrics": {"first_vehicle": 1, "last_vehicle": 40},
        }
    )


@pytest.fixture(scope="module")
def exported(tmp_path_factory: pytest.TempPathFactory):  # type: ignore[no-untyped-def]
    return export_scenario(short_scenario(), tmp_path_factory.mktemp("sumo_export"))


def test_sumo_is_installed() -> None:
    import libsumo  # noqa: F401

    assert sumo_binary("netconvert").is_file()
    assert sumo_binary("sumo").is_file()


def test_netconvert_accepts_export_and_lengths_match(exported) -> None:  # type: ignore[no-untyped-def]
    sc = short_scenario()
    net = design(sc).network
    assert exported.net_file.is_file()
    info = read_net(exported.net_file)
    lanes = info["lanes"]
    ext = sc.vehicle.length_m
    for seg in net.segments:
        lane = lanes[f"{seg.id}_0"]
        target = seg.length_m + (ext if seg.upstream < 0 else 0.0)
        assert lane["length_m"] == pytest.approx(target, abs=LENGTH_ATOL_M), seg.id
        # The geometry itself already matches (box-shaped junctions cut edges at stop lines).
        assert lane["geometry_m"] == pytest.approx(target, abs=LENGTH_ATOL_M), seg.id
    final = exported.report["final"]
    assert final["max_segment_diff_m"] <= LENGTH_ATOL_M
    assert final["max_movement_diff_m"] <= LENGTH_ATOL_M
    assert final["extra_connections"] == []
    # Every movement is a tls-controlled connection; no other connection exists.
    conns = [c for c in info["connections"]]
    assert len(conns) == len(net.movements)
    assert all(c["tl"] and c["link_index"] >= 0 for c in conns)


def test_export_with_entry_links_lengthens_the_entries_and_the_run(tmp_path: Path) -> None:
    """``entry_link_m`` (the bench's floor, like the bundled run's upstream links): every entry
    edge is that much longer, the others unchanged, and the run ends the link's free travel
    time at the design speed later."""
    sc = short_scenario()
    dsg = design(sc)
    link_m = 250.0
    exp = export_scenario(sc, tmp_path, entry_link_m=link_m, tune_baseline=False)
    lanes = read_net(exp.net_file)["lanes"]
    assert isinstance(lanes, dict)
    for seg in dsg.network.segments:
        extra = sc.vehicle.length_m + link_m if seg.upstream < 0 else 0.0
        assert lanes[f"{seg.id}_0"]["length_m"] == pytest.approx(
            seg.length_m + extra, abs=LENGTH_ATOL_M
        ), seg.id
    end = ET.parse(exp.config_file).getroot().find("time/end")
    assert end is not None
    expected = sc.demand.duration_s + sc.sim.drain_s + link_m / dsg.speed_mps
    assert float(end.get("value", "nan")) == pytest.approx(expected, abs=1e-3)
    with pytest.raises(ValueError, match="entry_link_m"):
        export_scenario(sc, tmp_path / "bad", entry_link_m=-1.0, tune_baseline=False)


def test_routes_replay_our_demand(exported) -> None:  # type: ignore[no-untyped-def]
    sc = short_scenario()
    net = design(sc).network
    dem = generate_demand(net, sc.demand)
    root = ET.parse(exported.routes_file).getroot()
    vehs = root.findall("vehicle")
    assert len(vehs) == dem.n
    for v, el in enumerate(vehs):
        assert el.get("id") == str(v)
        assert float(el.get("depart", "nan")) == pytest.approx(dem.arrival_s[v], abs=5e-4)
        edges = el.find("route").get("edges").split()  # type: ignore[union-attr]
        assert edges == [net.segments[int(s)].id for s in dem.routes[v] if s >= 0]


def test_tls_programs_match_baseline_plan(exported) -> None:  # type: ignore[no-untyped-def]
    """SUMO's signal states equal the bundled plan's at sample times away from switching."""
    import libsumo

    from simulator_bridge.baselines.signal_plan import SignalPlan, plan_signal_timing

    rep = exported.report["tls"]
    axes = rep["link_axes"]
    plan = SignalPlan.model_validate(rep["plan"])
    assert plan.method.startswith("Webster")
    index = {name: k for k, name in enumerate(plan.intersections)}
    letter = {"green": "G", "amber": "y", "red": "r"}
    libsumo.start(["sumo", "-c", str(exported.config_file), "--no-warnings", "true"])
    try:
        checked = 0
        for k in range(1, 1300):
            libsumo.simulationStep()
            t = libsumo.simulation.getTime()
            if k % 7:
                continue
            # The state after a step is the one vehicles used during it, [t - dt, t).
            st_all, rem_all, _ = plan_signal_timing(t - 0.05, plan)
            for tls, ax in axes.items():
                st = libsumo.trafficlight.getRedYellowGreenState(tls)
                i = index[tls]
                if np.any(rem_all[i] < 0.2):
                    continue
                assert st == "".join(letter[st_all[i, a]] for a in ax), (tls, t)
                checked += 1
    finally:
        libsumo.close()
    assert checked > 1000


def test_actuated_programs_are_exported(exported) -> None:  # type: ignore[no-untyped-def]
    sc = short_scenario()
    root = ET.parse(exported.out_dir / "kv2x_actuated.tls.xml").getroot()
    logics = root.findall("tlLogic")
    assert len(logics) == 9 and all(tl.get("type") == "actuated" for tl in logics)
    params = {p.get("key"): p.get("value") for p in logics[0].findall("param")}
    assert float(params["max-gap"]) == sc.actuated.passage_s
    assert float(params["detector-gap"]) * sc.speed_limit_mps == pytest.approx(
        sc.actuated.detector_distance_m, abs=1e-4
    )
    greens = [ph for ph in logics[0].findall("phase") if "G" in ph.get("state", "")]
    assert [float(ph.get("minDur", "nan")) for ph in greens] == [sc.actuated.min_green_s] * 2
    assert [float(ph.get("maxDur", "nan")) for ph in greens] == [sc.actuated.max_green_s] * 2
    # Every vehicle carries the bundled driver's speed factor.
    from simulator_bridge.plant.gipps import driver_speed_factors

    vehs = ET.parse(exported.routes_file).getroot().findall("vehicle")
    f = driver_speed_factors(sc.demand.seed, len(vehs))
    got = np.array([float(v.get("speedFactor", "nan")) for v in vehs])
    np.testing.assert_allclose(got, f, atol=1e-6)


def test_compare_bundled_baselines_with_sumo(tmp_path: Path) -> None:
    """``--compare``: bundled baseline and actuated mean delays within 25 % of SUMO's."""
    from kv2x.cli import main

    scen = tmp_path / "s.json"
    scen.write_text(
        json.dumps(
            {
                "demand": {"rate_veh_h": 600, "duration_s": 240, "seed": 5},
                "sim": {"drain_s": 200},
                "metrics": {"first_vehicle": 20, "last_vehicle": 220},
            }
        )
    )
    out = tmp_path / "cmp"
    def compare_run(controller: str) -> int:
        argv = ["sumo", "run", "--controller", controller, "--scenario", str(scen), "--compare"]
        return main([*argv, "--no-plots", "--out", str(out)])

    code = compare_run("baseline")
    summary = json.loads((out / "summary.json").read_text())
    cmp = summary["compare"]
    assert set(cmp) == {"baseline"}
    assert cmp["baseline"]["within_tolerance"], cmp
    assert code == 0
    code = compare_run("actuated")
    cmp = json.loads((out / "summary.json").read_text())["compare"]
    assert cmp["actuated"]["within_tolerance"], cmp
    assert code == 0


def test_compare_verdict_closed_form() -> None:
    from kv2x.cli_sumo_report import compare_delays

    runs = {"baseline": {"delay_s_per_km_mean": 100.0}, "actuated": {"delay_s_per_km_mean": 80.0}}
    bundled = {
        "baseline": {"delay_s_per_km_mean": 124.0},
        "actuated": {"delay_s_per_km_mean": 101.0},
    }
    c = compare_delays(runs, bundled)  # type: ignore[arg-type]
    assert c["baseline"]["relative_difference"] == 0.24 and c["baseline"]["within_tolerance"]
    assert c["actuated"]["relative_difference"] == 0.2625
    assert not c["actuated"]["within_tolerance"]


def test_short_baseline_run_is_safe(tmp_path: Path) -> None:
    res = run_sumo(short_scenario(), "baseline", tmp_path)
    s = summarize_sumo(res)
    assert SUMMARY_KEYS <= set(s)
    assert s["collisions"] == 0
    assert s["teleports"] == 0
    assert s["conflicts"] == 0
    assert s["counted_unfinished"] == 0
    assert s["vehicles_counted"] == 40
    assert s["delay_s_per_km_mean"] is not None and s["delay_s_per_km_mean"] > 0
    assert s["sumo_fuel_g_mean"] is not None and s["sumo_fuel_g_mean"] > 0
    # Travel time is at least the free-flow time of the route at the fastest desired speed.
    from simulator_bridge.plant.gipps import SPEED_FACTOR_CLIP

    r = res.result
    fin = r.finished
    free = r.route_length_m[fin] / (r.scenario.speed_limit_mps * SPEED_FACTOR_CLIP[1])
    assert np.all(r.travel_time_s[fin] >= free - 0.5)


def test_short_kuramoto_run_is_safe(tmp_path: Path) -> None:
    sc = scenario_from_mapping(
        {
            "name": "sumo-kuramoto",
            "demand": {"rate_veh_h": 400, "duration_s": 40, "seed": 3},
            "sim": {"drain_s": 70},
            "metrics": {"first_vehicle": 1, "last_vehicle": 25},
        }
    )
    s = summarize_sumo(run_sumo(sc, "kuramoto", tmp_path))
    assert s["collisions"] == 0
    assert s["teleports"] == 0
    assert s["monitor_collisions"] == 0
    assert s["conflicts"] == 0
    assert s["counted_unfinished"] == 0
    # SUMO's SSM device saw the same crossings: its PET is never below ours by more than
    # SUMO's geometry allows (its zones are the lanes' foe areas, ours a body around the
    # crossing point), and it logged the paper design's tight crossings (PET < 2 s).
    ssm = s["sumo_ssm"]
    assert isinstance(ssm, dict) and ssm["conflicts_logged"] > 0
    assert ssm["pet_s_min"] is not None and ssm["pet_s_min"] > 0.0
    assert s["pet_s_min"] is not None and abs(ssm["pet_s_min"] - s["pet_s_min"]) <= 0.5


def test_cli_export_and_run(tmp_path: Path) -> None:
    parser = argparse.ArgumentParser(prog="kv2x")
    sub = parser.add_subparsers(dest="command", required=True)
    cli_sumo.register(sub)
    out = tmp_path / "cli"
    args = parser.parse_args(["sumo", "export", "--duration", "30", "--out", str(out)])
    assert args.func(args) == 0
    assert (out / "kv2x.net.xml").is_file() and (out / "kv2x.sumocfg").is_file()
    counted = tmp_path / "counted.json"  # the paper grid, counting from its first vehicle
    counted.write_text(json.dumps({"metrics": {"first_vehicle": 1, "last_vehicle": 10_000}}))
    args = parser.parse_args(
        ["sumo", "run", "--controller", "baseline", "--duration", "30", "--scenario",
         str(counted), "--out", str(out)]
    )
    assert args.func(args) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert SUMMARY_KEYS <= set(summary["runs"]["baseline"])
    bad = parser.parse_args(["sumo", "run", "--scenario", "nope.toml", "--out", str(out)])
    assert bad.func(bad) == 2


def test_cli_run_both_writes_what_simulate_writes_from_sumo_trajectories(tmp_path: Path) -> None:
    """``kv2x sumo run --controller both`` and ``kv2x simulate`` on one scenario: the same
    summary keys (SUMO's runs add their own), the same plot files, trajectories and report."""
    import gzip

    from kv2x.cli import main

    scen = tmp_path / "s.json"
    scen.write_text(
        json.dumps(
            {
                "name": "sumo-vs-simulate",
                "demand": {"rate_veh_h": 400, "duration_s": 40, "seed": 3},
                "sim": {"drain_s": 70},
                "metrics": {"first_vehicle": 1, "last_vehicle": 25},
            }
        )
    )
    sim_out, sumo_out = tmp_path / "simulate", tmp_path / "sumo"
    assert main(
        ["simulate", "--controller", "both", "--scenario", str(scen), "--out", str(sim_out)]
    ) == 0
    assert (
        main(
            ["sumo", "run", "--controller", "both", "--scenario", str(scen), "--out", str(sumo_out)]
        )
        == 0
    )
    sim = json.loads((sim_out / "summary.json").read_text())
    sumo = json.loads((sumo_out / "summary.json").read_text())
    assert set(sim) <= set(sumo)
    assert sumo["plant"] == "sumo" and set(sumo["reduction"]) == {"fuel", "delay"}
    for c in ("baseline", "kuramoto"):
        # delay per approach/movement needs the bundled plant's per-hop times (not in SUMO runs);
        # the safety supervisor's counters are reported by the bundled run only; a SUMO
        # run has SUMO's own HBEFA fuel (sumo_fuel_g_mean, its emissions device) instead of the
        # bundled run's emissionsDrivingCycle block
        # bundled run's emissionsDrivingCycle block; SUMO inserts vehicles through its own
        # insertion queue, so the bundled plant's entry-link keys are not in SUMO runs
        only_bundled = {"delay_by", "delay_by_vehicles", "supervisor", "hbefa", "entry_link",
                        "entry_delay_s_mean", "entry_queue_max_veh", "entry_fuel_g_mean"}
        assert set(sim["runs"][c]) - only_bundled <= set(sumo["runs"][c]), c
        assert "sumo_fuel_g_mean" in sumo["runs"][c]
        assert sumo["runs"][c]["collisions"] == 0 and sumo["runs"][c]["teleports"] == 0
    pngs = {

        "junction_kuramoto.png",
        "junction_baseline.png",
        "state_trajectory.png",
        "fuel_vs_delay.png",
        "energy_losses.png",
        "coherence.png",
    }  # the paper's figures; both runs may add the fair-comparison figures
    assert pngs <= {p.name for p in sim_out.glob("*.png")}
    assert pngs <= {p.name for p in sumo_out.glob("*.png")}
    assert all((sumo_out / n).stat().st_size > 1000 for n in pngs)
    report = (sumo_out / "report.md").read_text()
    assert "plant: sumo" in report
    assert all(f"({n})" in report for n in pngs)
    for c in ("baseline", "kuramoto"):
        with gzip.open(sim_out / f"trajectories_{c}.csv.gz", "rt") as fh:
            sim_header = fh.readline()
        with gzip.open(sumo_out / f"trajectories_{c}.csv.gz", "rt") as fh:
            assert fh.readline() == sim_header
            rows = np.loadtxt(fh, delimiter=",", ndmin=2)
        # SUMO's vehicles: every counted vehicle observed, speeds from SUMO within the limits
        assert set(range(25)) <= set(rows[:, 1].astype(int).tolist()), c
        assert rows[:, 6].min() >= 0.0 and rows[:, 6].max() < 20.0, c
    # SUMO's runs are its own: the Kuramoto trajectories differ from the bundled plant's
    with gzip.open(sim_out / "trajectories_kuramoto.csv.gz", "rt") as fh:
        bundled = np.loadtxt(fh, delimiter=",", skiprows=1, ndmin=2)
    assert rows.shape != bundled.shape or not np.allclose(rows, bundled)


def test_cli_run_no_plots(tmp_path: Path) -> None:
    from kv2x.cli import main

    out = tmp_path / "np"
    counted = tmp_path / "counted.json"  # the paper grid, counting from its first vehicle
    counted.write_text(json.dumps({"metrics": {"first_vehicle": 1, "last_vehicle": 10_000}}))
    assert (
        main(
            [
                "sumo",
                "run",
                "--controller",
                "baseline",
                "--duration",
                "20",
                "--scenario",
                str(counted),
                "--no-plots",
                "--out",
                str(out),
            ]
        )
        == 0
    )
    assert list(out.glob("*.png")) == []
    assert (out / "report.md").is_file() and (out / "trajectories_baseline.csv.gz").is_file()
