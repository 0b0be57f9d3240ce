"""``kv2x sumo run --net NET --routes R --additional A --end S`` (issue 23: ``--routes`` and
``--additional`` also work with ``--net``): the given files run as a ``--sumocfg`` of them
would, through ``OUT/given.sumocfg``; flags the run does not apply, missing files and an empty
demand window are errors naming the flag, the file or the window.

The run test needs Eclipse SUMO (``eclipse-sumo``); it fails, not skips, without it.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from kv2x.cli import main
from simulator_bridge.sumo.sumocfg import read_sumocfg, write_sumocfg

RAND = Path(__file__).resolve().parents[2] / "simulator_bridge" / "nets" / "rand-seed11.net.xml"

ROUTES = """<routes>
  <route id="r" edges="a b"/>
  <vehicle id="v0" route="r" depart="5"/>
  <flow id="f" route="r" begin="0" end="100" period="10"/>
</routes>
"""


def _files(tmp: Path, routes: str = ROUTES) -> tuple[Path, Path]:
    rou = tmp / "d.rou.xml"
    rou.write_text(routes)
    add = tmp / "x.add.xml"
    add.write_text("<additional/>")
    return rou, add


def _err(argv: list[str], capsys: pytest.CaptureFixture[str]) -> str:
    assert main(["sumo", "run", *argv]) == 2
    return capsys.readouterr().err


def test_written_config_reads_back_with_absolute_files_and_the_window(tmp_path: Path) -> None:
    rou, add = _files(tmp_path)
    cfg = write_sumocfg(tmp_path / "o" / "given.sumocfg", RAND, [rou], [add], 20.0, 80.0)
    sc = read_sumocfg(cfg)
    assert sc.net_file == RAND.resolve()
    assert sc.route_files == (rou.resolve(),) and sc.additional_files == (add.resolve(),)
    assert (sc.begin_s, sc.end_s, sc.step_length_s) == (20.0, 80.0, 1.0)
    # flow f departs at 20, 30, ..., 70 in [20, 80): 6; v0 (5 s) is before the window
    assert sc.vehicles_expected == 6.0


def test_flags_that_do_not_apply_are_refused(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    rou, _ = _files(tmp_path)
    out = str(tmp_path / "o")
    net = ["--net", str(RAND), "--routes", str(rou)]
    assert "apply only with --net" in _err(["--routes", str(rou), "--end", "60"], capsys)
    assert "pass --end S" in _err([*net, "--out", out], capsys)
    err = _err([*net, "--end", "60", "--rate-veh-h", "300", "--out", out], capsys)
    assert "--rate-veh-h: not applied with --routes/--additional" in err
    err = _err([*net, "--end", "60", "--lanes", "rightmost", "--out", out], capsys)
    assert "--lanes: not applied" in err
    err = _err([*net, "--end", "60", "--controller", "kuramoto-slots", "--out", out], capsys)
    assert "--controller kuramoto-slots with --routes/--additional: expected one of" in err
    err = _err(["--sumocfg", "x.sumocfg", "--routes", str(rou)], capsys)
    assert "not applied with --sumocfg" in err
    assert "--begin: applies only with" in _err(["--begin", "5"], capsys)


def test_missing_files_and_an_empty_window_are_named(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    rou, add = _files(tmp_path)
    out = str(tmp_path / "o")
    err = _err(["--net", str(RAND), "--routes", f"{rou},{tmp_path}/none.rou.xml", "--end",
                "60", "--out", out], capsys)
    assert f"--routes {tmp_path}/none.rou.xml: no such file" in err
    err = _err(["--net", str(tmp_path / "n.net.xml"), "--additional", str(add), "--end", "60",
                "--out", out], capsys)
    assert f"--net {tmp_path}/n.net.xml: no such file" in err
    # demand from 0 to 100 s: a window after it has no vehicle, said with the flags typed
    err = _err(["--net", str(RAND), "--routes", str(rou), "--begin", "200", "--end", "300",
                "--out", out], capsys)
    assert f"--net {RAND} --routes {rou}: its demand" in err
    assert "produces no vehicle in [200, 300) s" in err
    # the additional files alone carry no vehicle here either
    err = _err(["--net", str(RAND), "--additional", str(add), "--end", "60", "--out", out],
               capsys)
    assert "produces no vehicle" in err


def _wheel_corridor() -> tuple[Path, Path, Path]:
    import sumo

    game = Path(sumo.__file__).parent / "tools" / "game"
    return (game / "corridor" / "corridor.net.xml", game / "corridor" / "corridor.rou.xml",
            game / "input_additional.add.xml")


@pytest.mark.sumo
def test_the_given_files_run_as_their_sumocfg_does(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    net, rou, add = _wheel_corridor()
    out = tmp_path / "given"
    code = main(["sumo", "run", "--net", str(net), "--routes", str(rou), "--additional",
                 str(add), "--end", "90", "--controller", "baseline", "--out", str(out)])
    assert code == 0, capsys.readouterr().err
    s = json.loads((out / "summary.json").read_text())
    assert s["command"] == "sumo run --net --routes/--additional"
    assert s["given_files"] == {"net": str(net), "routes": str(rou), "additional": str(add)}
    assert s["scenario"]["route_files"] == [str(rou.resolve())]
    assert set(s["baselines"]) == {"actuated", "retimed"}
    # the same run through the written configuration, as --sumocfg
    again = tmp_path / "cfg"
    assert main(["sumo", "run", "--sumocfg", str(out / "given.sumocfg"), "--controller",
                 "baseline", "--out", str(again)]) == 0
    t = json.loads((again / "summary.json").read_text())
    for b in ("actuated", "retimed"):
        for key in ("vehicles_counted", "vehicles_arrived", "delay_s_mean", "collisions",
                    "teleports"):
            assert s["runs"][b][key] == t["runs"][b][key], (b, key)
    # (the corridor's flows are random: the reader's expected count is 57.8 in [0, 90) s)
    assert s["runs"]["actuated"]["vehicles_counted"] > 10
    assert s["scenario"]["vehicles_expected"] > 10
