"""The city scenario builder (:mod:`simulator_bridge.sumo.scenario_city`): a short demand
(``--end 60``) gives a scenario that the ``--sumocfg`` reader accepts, with the wheel's city
network, its signal programs on, routes that SUMO's network holds edge after edge, the same
vehicles from the same seed, and a config that SUMO itself loads and runs.

Needs Eclipse SUMO (``eclipse-sumo``); fails, not skips, without it.
"""

from __future__ import annotations

import subprocess
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

from simulator_bridge.sumo.scenario_city import (
    ROUTES_NAME,
    CityDemand,
    build_city_scenario,
    city_net,
)
from simulator_bridge.sumo.scenario_tls import active_programs, manual_programs, scenario_programs
from simulator_bridge.sumo.sumocfg import read_sumocfg
from simulator_bridge.sumo.tools import sumo_binary

pytestmark = pytest.mark.sumo

SHORT = CityDemand(period_s=1.5, seed=7, end_s=60.0)


def _vehicles(routes: Path) -> list[tuple[str, float, tuple[str, ...]]]:
    out = []
    for veh in ET.parse(routes).getroot().iter("vehicle"):
        route = veh.find("route")
        assert route is not None, veh.attrib
        out.append((veh.attrib["id"], float(veh.attrib["depart"]),
                    tuple(route.attrib["edges"].split())))
    return out


def test_city_scenario_is_valid_and_deterministic(tmp_path: Path) -> None:
    import sumolib

    cfg = build_city_scenario(tmp_path / "a", SHORT)
    sc = read_sumocfg(cfg)
    assert sc.net_file == city_net()
    assert sc.begin_s == 0.0 and sc.end_s == 60.0
    # signals on: no option switches them off; every program the network has is active
    assert not any(name.startswith("tls") for name, _ in sc.options)
    progs = active_programs(scenario_programs(sc))
    assert len(progs) == 15  # the network's 15 programs for its 20 signalised junctions
    assert manual_programs(scenario_programs(sc)) == []
    vehicles = _vehicles(tmp_path / "a" / ROUTES_NAME)
    # one trip every 1.5 s in [0, 60): 40, less any that duarouter could not route
    assert 30 <= len(vehicles) <= 40
    assert sc.vehicles_expected == len(vehicles)
    assert all(0.0 <= dep < 60.0 for _, dep, _ in vehicles)
    net = sumolib.net.readNet(str(sc.net_file))
    for vid, _, edges in vehicles:
        assert len(edges) >= 1, vid
        for a, b in zip(edges, edges[1:], strict=False):
            ea, eb = net.getEdge(a), net.getEdge(b)
            assert eb in ea.getOutgoing(), f"{vid}: {a} does not lead to {b}"
            assert ea.allows("passenger") and eb.allows("passenger"), vid
    # the same seed gives the same vehicles; another seed others
    assert _vehicles(build_city_scenario(tmp_path / "b", SHORT).parent / ROUTES_NAME) \
        == vehicles
    other = build_city_scenario(tmp_path / "c", SHORT.model_copy(update={"seed": 8}))
    assert _vehicles(other.parent / ROUTES_NAME) != vehicles
    # SUMO itself loads the config and runs it (20 s)
    proc = subprocess.run([str(sumo_binary("sumo")), "-c", str(cfg), "--end", "20",
                           "--no-step-log", "true"], capture_output=True, text=True,
                          check=False, cwd=cfg.parent)
    assert proc.returncode == 0, proc.stderr[-500:]


def test_city_demand_refuses_bad_values() -> None:
    with pytest.raises(ValueError, match="period_s"):
        CityDemand(period_s=0.0)
    with pytest.raises(ValueError, match="end_s"):
        CityDemand(end_s=-1.0)
