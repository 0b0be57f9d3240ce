"""``kv2x sumo run --sumocfg``: the scenario reader (both config forms, demand in a window,
refusals), the manual-program check, and the signal baselines on the wheel's ``game/cross``.

The run tests need Eclipse SUMO (``eclipse-sumo``); they fail, not skip, without it.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from kv2x.cli import main
from simulator_bridge.sumo.scenario_tls import manual_programs, scenario_programs
from simulator_bridge.sumo.sumocfg import SumocfgError, read_sumocfg
from simulator_bridge.sumo.sumocfg_demand import flow_in_window, parse_time

ROUTES = """<routes>
  <vType id="car" length="5"/>
  <route id="r" edges="a b"/>
  <vehicle id="v0" route="r" depart="5"/>
  <vehicle id="late" route="r" depart="400"/>
  <flow id="f" route="r" begin="0" end="100" period="10"/>
  <flow id="g" route="r" begin="0" end="60" number="6"/>
</routes>
"""


def _scenario(tmp: Path, cfg_text: str, routes: str = ROUTES) -> Path:
    (tmp / "sub").mkdir(exist_ok=True)
    (tmp / "sub" / "n.net.xml").write_text("<net/>")
    (tmp / "sub" / "d.rou.xml").write_text(routes)
    (tmp / "sub" / "x.add.xml").write_text("<additional/>")
    cfg = tmp / "s.sumocfg"
    cfg.write_text(cfg_text)
    return cfg


MODERN = """<configuration>
  <input>
    <net-file value="sub/n.net.xml"/>
    <route-files value="sub/d.rou.xml"/>
    <additional-files value="sub/x.add.xml"/>
  </input>
  <output><tripinfo-output value="trips.xml"/></output>
  <time><begin value="30"/><end value="300"/><step-length value="0.5"/></time>
  <processing><time-to-teleport value="120"/></processing>
  <gui_only><gui-settings-file value="gui.xml"/></gui_only>
</configuration>
"""

OLD = """<c>
  <net value="sub/n.net.xml"/>
  <route-files value="sub/d.rou.xml"/>
  <additional-files value="sub/x.add.xml"/>
  <log value="log.txt"/>
</c>
"""


def test_modern_form_paths_options_and_demand(tmp_path: Path) -> None:
    sc = read_sumocfg(_scenario(tmp_path, MODERN))
    assert sc.config_form == "configuration"
    assert sc.net_file == (tmp_path / "sub" / "n.net.xml").resolve()
    assert sc.route_files == ((tmp_path / "sub" / "d.rou.xml").resolve(),)
    assert sc.additional_files == ((tmp_path / "sub" / "x.add.xml").resolve(),)
    assert (sc.begin_s, sc.end_s, sc.step_length_s) == (30.0, 300.0, 0.5)
    assert ("time-to-teleport", "120") in sc.options
    assert set(sc.dropped_options) == {"tripinfo-output", "gui-settings-file"}
    # in [30, 300): flow f departs at 30, 40, ..., 90 (7), flow g every 10 s from 0 (30, 40,
    # 50: 3), v0 (depart 5) and 'late' (400) fall outside
    assert sc.vehicles_expected == 10.0


def test_old_c_form_short_names_and_end_override(tmp_path: Path) -> None:
    cfg = _scenario(tmp_path, OLD)
    with pytest.raises(SumocfgError, match="no end time in the config: pass --end"):
        read_sumocfg(cfg)
    sc = read_sumocfg(cfg, end_s=500.0)
    assert sc.config_form == "c"
    assert sc.net_file.name == "n.net.xml" and sc.begin_s == 0.0
    assert sc.dropped_options == ("log",)
    # v0, late (400 < 500), f: 10 (0..90), g: 6
    assert sc.vehicles_expected == 18.0


def test_refusals_name_the_cause(tmp_path: Path) -> None:
    with pytest.raises(SumocfgError, match="no such file"):
        read_sumocfg(tmp_path / "absent.sumocfg")
    no_net = _scenario(tmp_path, OLD.replace('<net value="sub/n.net.xml"/>', ""))
    with pytest.raises(SumocfgError, match="names no network"):
        read_sumocfg(no_net, end_s=100.0)
    missing = _scenario(tmp_path, OLD.replace("d.rou.xml", "gone.rou.xml"))
    with pytest.raises(SumocfgError, match=r"route-files .*gone\.rou\.xml: no such file"):
        read_sumocfg(missing, end_s=100.0)
    cfg = _scenario(tmp_path, OLD)
    with pytest.raises(SumocfgError, match=r"produces no vehicle in \[200, 300\) s"):
        read_sumocfg(cfg, begin_s=200.0, end_s=300.0)
    with pytest.raises(SumocfgError, match="must be after begin"):
        read_sumocfg(cfg, begin_s=50.0, end_s=50.0)


def test_flow_forms_and_times() -> None:
    import xml.etree.ElementTree as ET

    def flow(attrs: str) -> ET.Element:
        return ET.fromstring(f"<flow id='x' {attrs}/>")

    assert flow_in_window(flow('begin="0" end="3600" vehsPerHour="360"'), 0, 60) == 6.0
    assert flow_in_window(flow('begin="0" end="100" probability="0.1"'), 50, 300) == 5.0
    assert flow_in_window(flow('begin="0" period="exp(0.5)" end="20"'), 0, 60) == 10.0
    assert flow_in_window(flow('begin="10" period="5" number="3"'), 0, 60) == 3.0
    with pytest.raises(ValueError, match="none of period"):
        flow_in_window(flow('begin="0"'), 0, 60)
    assert parse_time("1:00:00") == 3600.0 and parse_time("90.5") == 90.5
    # a bad value: one line naming the element, the attribute, the value and what it is not
    with pytest.raises(ValueError, match=r"^<flow id='x'> begin='soon' is not a time$"):
        flow_in_window(flow('begin="soon" period="5"'), 0, 60)
    with pytest.raises(ValueError, match=r"^<flow id='x'> number='six' is not a number$"):
        flow_in_window(flow('begin="0" period="5" number="six"'), 0, 60)


def test_manual_programs_are_found(tmp_path: Path) -> None:
    cfg = _scenario(tmp_path, MODERN)
    (tmp_path / "sub" / "n.net.xml").write_text(
        '<net><tlLogic id="J" programID="0" type="static"><phase duration="30" state="Gr"/>'
        '<phase duration="30" state="rG"/></tlLogic></net>')
    (tmp_path / "sub" / "x.add.xml").write_text(
        '<additional><tlLogic id="J" programID="manual" type="static">'
        '<phase duration="10000" state="Gr"/><phase duration="3" state="yr"/></tlLogic>'
        "</additional>")
    sc = read_sumocfg(cfg)
    progs = scenario_programs(sc)
    assert [p.program_id for p in progs] == ["0", "manual"]
    assert manual_programs(progs) == ["J:manual"]  # the one loaded last is the one run
    (tmp_path / "sub" / "x.add.xml").write_text("<additional/>")
    assert manual_programs(scenario_programs(sc)) == []


def _wheel_cross() -> Path:
    import sumo

    return Path(sumo.__file__).parent / "tools" / "game" / "cross.sumocfg"


@pytest.mark.sumo
def test_baselines_on_game_cross(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "out"
    code = main(["sumo", "run", "--sumocfg", str(_wheel_cross()), "--end", "60",
                 "--controller", "both", "--out", str(out)])
    assert code == 0, capsys.readouterr().err
    s = json.loads((out / "summary.json").read_text())
    # the game's own program is for a human player: reported, not run
    assert "own" not in s["runs"] and "not a baseline (manual)" in s["not_run"]["own"]
    assert set(s["runs"]) == {"actuated", "retimed", "kuramoto"}
    assert set(s["baselines"]) == {"actuated", "retimed"}
    best = s["best_baseline"]
    assert best in s["baselines"]
    assert s["runs"][best]["delay_s_per_km_mean"] == min(
        s["runs"][b]["delay_s_per_km_mean"] for b in s["baselines"])
    for r in (s["runs"][b] for b in s["baselines"]):
        for key in ("vehicles_counted", "delay_s_mean", "delay_s_per_km_mean",
                    "sumo_fuel_g_mean", "teleports", "collisions", "sumo_ssm",
                    "junction_delay_s"):
            assert key in r, key
        assert r["vehicles_counted"] > 0 and r["delay_s_mean"] >= 0
        # the reader's count of the (periodic) flows is SUMO's
        assert r["vehicles_counted"] == s["scenario"]["vehicles_expected"]
        assert r["collisions"] == 0 and r["teleports"] == 0
        assert "conflicts_logged" in r["sumo_ssm"]
    # the retimed run ran the retimed program (tlsCycleAdaptation.py's), not the manual one
    assert s["programs"]["retimed"]["tls_retimed"] == ["0"]
    assert "kv2x_retimed" in (out / "retimed" / "scenario_tlsstate.xml").read_text()
    # kuramoto on the three-lane approaches, lane by lane, the scenario's vehicles as given
    k = s["runs"]["kuramoto"]
    assert k["vehicles_counted"] == s["runs"]["actuated"]["vehicles_counted"]
    for key in ("collisions", "monitor_collisions", "headway_violations", "conflicts",
                "teleports"):
        assert k[key] == 0, key
    assert "conflicts_logged" in k["sumo_ssm"]
    assert s["kuramoto_checks"]["vehicle_types"] == ["bus", "passenger", "truck/trailer"]
    assert s["kuramoto_checks"]["design"]["lane_segments"] == 22
    assert "Not run" in (out / "report.md").read_text()  # the own programs


@pytest.mark.sumo
def test_kuramoto_alone_that_cannot_run_exits_nonzero(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # the method's path starts SUMO at 0 s: a later --begin is refused, with the reason
    code = main(["sumo", "run", "--sumocfg", str(_wheel_cross()), "--begin", "30", "--end",
                 "60", "--controller", "kuramoto", "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err
    assert code == 3, err
    assert "--controller kuramoto: not run" in err and "--begin must be 0" in err


def test_flags_it_does_not_apply_are_refused(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    cfg = str(_scenario(tmp_path, MODERN))
    assert main(["sumo", "run", "--sumocfg", cfg, "--net", "x.net.xml"]) == 2
    assert "--net: not applied with --sumocfg" in capsys.readouterr().err
    assert main(["sumo", "run", "--sumocfg", cfg, "--controller", "mixed"]) == 2
    assert "--controller mixed with --sumocfg" in capsys.readouterr().err
    assert main(["sumo", "run", "--end", "60"]) == 2
    assert "--end: applies only with --sumocfg" in capsys.readouterr().err
    out = tmp_path / "o"
    assert main(["sumo", "run", "--sumocfg", str(tmp_path / "no.sumocfg"), "--out",
                 str(out)]) == 2
    assert "no such file" in capsys.readouterr().err
    assert not out.exists()  # a refused scenario leaves nothing behind


@pytest.mark.sumo
def test_kuramoto_drives_the_corridor_scenarios_own_vehicles(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    """``--controller all`` on the corridor: both methods drive the scenario's own vehicles
    safely; SUMO expands the demand once (the actuated baseline's run), the vehicles are read
    and the lane-level design solved once, and both methods drive on it."""
    import infrastructure.roads.design as design
    import simulator_bridge.sumo.scenario_baselines as baselines
    import simulator_bridge.sumo.scenario_demand as demand

    calls: dict[str, int] = {}

    def counted(module: object, name: str) -> None:
        real = getattr(module, name)

        def wrapper(*args: object, **kwargs: object) -> object:
            calls[name] = calls.get(name, 0) + 1
            return real(*args, **kwargs)

        monkeypatch.setattr(module, name, wrapper)

    counted(design, "design_road_graph")
    counted(baselines, "expand_demand")
    counted(demand, "scenario_vehicles")
    cfg = _wheel_cross().parent / "corridor.sumocfg"  # single-lane roads, one vehicle type
    out = tmp_path / "out"
    code = main(["sumo", "run", "--sumocfg", str(cfg), "--end", "90", "--controller", "all",
                 "--out", str(out)])
    assert code == 0, capsys.readouterr().err
    assert calls == {"design_road_graph": 1, "expand_demand": 1, "scenario_vehicles": 1}
    for method in ("kuramoto", "aim"):  # each run's SUMO loads the vehicle types from its own
        assert (out / method / "vtypes.add.xml").read_bytes() == \
            (out / "kuramoto" / "vtypes.add.xml").read_bytes()
    s = json.loads((out / "summary.json").read_text())
    k, act = s["runs"]["kuramoto"], s["runs"]["actuated"]
    # the same vehicles: every one SUMO inserted (or tried to) in the actuated run
    assert k["vehicles_counted"] == act["vehicles_counted"] == s["kuramoto_checks"]["vehicles"]
    checks = s["kuramoto_checks"]  # the design's time, made once for both methods
    assert 0 < checks["design_wall_s"] and 0 < checks["design_cpu_s"]
    assert k["vehicles_counted"] > 10
    for key in ("collisions", "monitor_collisions", "headway_violations", "conflicts",
                "teleports"):
        assert k[key] == 0, key
    assert k["delay_s_mean"] is not None and k["delay_s_mean"] >= 0
    assert set(s["reduction_vs_best"]) >= {"delay_s_mean", "delay_s_per_km_mean"}
    assert s["best_baseline"] in ("actuated", "retimed")  # the method is never a baseline
    # aim on the same vehicles (the corridor's cars are longer than the design car: they book
    # their zones at their own length), on the same boundary, just as safe
    # the delay per signalised junction for every controller, the same junctions
    assert set(k["junction_delay_s"]) == set(act["junction_delay_s"]) == {
        "gneJ10", "gneJ11", "gneJ12"}
    assert all(v >= 0 for v in k["junction_delay_s"].values())
    a = s["runs"]["aim"]
    assert a["vehicles_counted"] == act["vehicles_counted"]
    assert set(a["junction_delay_s"]) == set(act["junction_delay_s"])
    for key in ("collisions", "monitor_collisions", "headway_violations", "conflicts",
                "teleports"):
        assert a[key] == 0, key
    assert a["pet_s_min"] is None or a["pet_s_min"] >= 1.0  # the design's g (paper-safe)
    k_pet = s["runs"]["kuramoto"]["pet_s_min_by_kind"]["crossing"]
    assert k_pet is None or k_pet >= 1.0
    assert a["delay_s_mean"] is not None and a["delay_s_mean"] >= 0


@pytest.mark.sumo
def test_aim_beside_vehicles_sumo_drives_is_refused_with_the_count(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # game/cross has buses and trucks (SUMO's drivers in mixed traffic): aim has none
    code = main(["sumo", "run", "--sumocfg", str(_wheel_cross()), "--end", "60", "--controller",
                 "aim", "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err
    assert code == 3, err
    assert "--controller aim: not run: aim drives every vehicle and has no mixed traffic" in err
    assert "of 24 vehicles would be SUMO's drivers" in err


def test_boundary_delays_closed_form() -> None:
    """One 100 m segment at 10 m/s (free time 10 s), end 30 s: a vehicle out at 15 s (delay
    5 s), one inserted at 10 s with 40 m left at the end (60 m driven: 20 - 6 = 14 s) and one
    never inserted from 25 s (5 s)."""
    from types import SimpleNamespace

    import numpy as np

    from simulator_bridge.sumo.scenario_kuramoto import boundary_delays

    seg = SimpleNamespace(length_m=100.0, speed_limit_mps=10.0)
    d = SimpleNamespace(graph=SimpleNamespace(segments=[seg], movements=[]))
    dem = SimpleNamespace(n=3, routes=np.zeros((3, 1), dtype=np.int64),
                          route_moves=np.full((3, 1), -1, dtype=np.int64))
    res = SimpleNamespace(
        demand=dem, route_length_m=np.full(3, 100.0), arrival_s=np.array([0.0, 10.0, 25.0]),
        exit_s=np.array([15.0, np.nan, np.nan]), admit_s=np.array([0.0, 10.0, np.nan]),
        end_remaining_m=np.array([0.0, 40.0, np.nan]),
    )
    got = boundary_delays(res, d, 30.0)  # type: ignore[arg-type]
    assert (got["vehicles_arrived"], got["vehicles_unfinished"], got["vehicles_undeparted"]) \
        == (1, 1, 1)
    assert got["delay_s_total"] == pytest.approx(24.0)
    assert got["delay_s_mean"] == pytest.approx(8.0)
    assert got["delay_s_per_km_mean"] == pytest.approx(24.0 / 0.16)
    # a vehicle never inserted in the actuated run (its route unknown) with 4 s of wait there
    got = boundary_delays(res, d, 30.0, (4.0,))  # type: ignore[arg-type]
    assert (got["vehicles_counted"], got["vehicles_undeparted"], got["vehicles_unrouted"]) \
        == (4, 2, 1)
    assert got["delay_s_total"] == pytest.approx(28.0)
    assert got["delay_s_mean"] == pytest.approx(7.0)


def test_an_option_the_measurement_sets_is_not_given_twice(tmp_path: Path) -> None:
    """A scenario that sets an option the run sets too (our own `kv2x sumo export` sets
    collision and emission options) runs: the measurement's value is the one given."""
    from simulator_bridge.sumo.scenario_run import sumo_command
    from simulator_bridge.sumo.sumocfg import read_sumocfg

    net = tmp_path / "n.net.xml"
    net.write_text("<net/>")
    cfg = tmp_path / "s.sumocfg"
    (tmp_path / "r.rou.xml").write_text(
        '<routes><vehicle id="v0" depart="1"><route edges="a b"/></vehicle></routes>')
    cfg.write_text(
        '<configuration><input><net-file value="n.net.xml"/><route-files value="r.rou.xml"/>'
        '</input><time><begin value="0"/><end value="10"/></time>'
        '<processing><collision.action value="teleport"/><seed value="3"/></processing>'
        '</configuration>'
    )
    cmd = sumo_command(read_sumocfg(cfg), [], tmp_path, home=None)
    names = [c for c in cmd if c.startswith("--")]
    assert len(names) == len(set(names)), names
    assert cmd[cmd.index("--collision.action") + 1] == "warn" and "--seed" in cmd