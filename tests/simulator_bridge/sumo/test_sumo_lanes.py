"""Lane-level control on SUMO networks (issue 23): the conflict graph per lane connection from
SUMO's foe matrix (:mod:`simulator_bridge.sumo.lane_graph`), and a route's lanes fixed before
the box.

These tests need Eclipse SUMO (``eclipse-sumo``) and ``sumolib``; they fail, not skip, without
them.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from infrastructure.roads.graph import road_graph
from simulator_bridge.sumo.lane_graph import (
    LANE_LEVEL,
    lane_conflicts,
    plan_lanes,
    read_lane_graph,
)
from simulator_bridge.sumo.net_import import read_sumo_net
from tests.simulator_bridge.sumo.t_junction import t_junction_plant, t_net, write_t_net

pytestmark = pytest.mark.sumo


# The junction as netconvert (eclipse-sumo 1.29) writes it, read off t.net.xml by hand:
#   link 0 EC_0->CN_0 (r)  foes 1001000  response 0000000
#   link 1 EC_0->CW_0 (s)  foes 1011000  response 0000000
#   link 2 SC_0->CE_0 (r)  foes 0100000  response 0100000
#   link 3 SC_0->CN_0 (s)  foes 1100011  response 1100011
#   link 4 SC_0->CW_0 (l)  foes 1100010  response 1100010
#   link 5 WC_0->CE_0 (s)  foes 0011100  response 0000000
#   link 6 WC_1->CN_0 (l)  foes 0011011  response 0000011
# (bit k from the right: link k). Foe pairs: 0-3 0-6 1-3 1-4 1-6 2-5 3-5 3-6 4-5 4-6; a pair
# into the same exit lane merges, the others cross; the yielder is the link whose response
# row has the other's bit. The two lanes of WC (links 5, 6) are not foes: parallel trains.
HAND_CONFLICTS = {
    ("EC_0->CN_0", "SC_0->CN_0"): ("merging", "SC_0->CN_0"),   # 0-3
    ("EC_0->CN_0", "WC_1->CN_0"): ("merging", "WC_1->CN_0"),   # 0-6
    ("EC_0->CW_0", "SC_0->CN_0"): ("crossing", "SC_0->CN_0"),  # 1-3
    ("EC_0->CW_0", "SC_0->CW_0"): ("merging", "SC_0->CW_0"),   # 1-4
    ("EC_0->CW_0", "WC_1->CN_0"): ("crossing", "WC_1->CN_0"),  # 1-6
    ("SC_0->CE_0", "WC_0->CE_0"): ("merging", "SC_0->CE_0"),   # 2-5
    ("SC_0->CN_0", "WC_0->CE_0"): ("crossing", "SC_0->CN_0"),  # 3-5
    ("SC_0->CN_0", "WC_1->CN_0"): ("merging", "SC_0->CN_0"),   # 3-6
    ("SC_0->CW_0", "WC_0->CE_0"): ("crossing", "SC_0->CW_0"),  # 4-5
    ("SC_0->CW_0", "WC_1->CN_0"): ("crossing", "SC_0->CW_0"),  # 4-6
}


@pytest.fixture(scope="module")
def net(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return t_net(tmp_path_factory.mktemp("lanes"))


def test_lane_conflict_graph_is_the_hand_read_foe_matrix(net: Path) -> None:
    g = read_lane_graph(net)
    assert g.lane_policy == LANE_LEVEL
    assert {s.lane_id for s in g.segments} == {"WC_0", "WC_1", "CE_0", "EC_0", "CW_0", "SC_0",
                                               "CN_0"}
    assert len(g.movements) == 7
    assert lane_conflicts(g, "C") == HAND_CONFLICTS
    # every connection's link index is SUMO's
    names = {m.link_index: (g.segments[m.from_segment].lane_id,
                            g.segments[m.to_segment].lane_id) for m in g.movements}
    assert names[6] == ("WC_1", "CN_0") and names[5] == ("WC_0", "CE_0")


def test_edge_level_model_drops_the_left_turn_lane(net: Path) -> None:
    """Against the edge-level model (rightmost lane): the left-turn lane's connection and its
    four conflicts are missing there, which is what the lane-level graph adds."""
    g = road_graph(read_sumo_net(net), "rightmost")
    assert len(g.movements) == 6 and len(g.conflicts) == 6
    assert g.links_not_modelled == ("WC_1->CN_0",)


def test_route_lane_is_fixed_before_the_box(net: Path) -> None:
    g = read_lane_graph(net)
    lane = [s.lane_id for s in g.segments]
    left = plan_lanes(g, ("WC", "CN"))
    straight = plan_lanes(g, ("WC", "CE"))
    assert left is not None and [lane[s] for s in left] == ["WC_1", "CN_0"]
    assert straight is not None and [lane[s] for s in straight] == ["WC_0", "CE_0"]
    assert plan_lanes(g, ("WC", "CW")) is None  # no U-turn connection
    assert plan_lanes(g, ("WC", "nowhere")) is None


def test_planned_lanes_are_kept_in_sumo_to_the_box(net: Path) -> None:
    """Two vehicles from W, one turning left (its lane WC_1), one straight (WC_0), on the
    plant of the method's run (externally driven, laneChangeMode 0): each departs on its
    planned lane and is on it at every step on WC, then crosses by that lane's connection
    (SUMO's internal lane of link 6, resp. 5)."""
    import numpy as np

    from agent.scenario.model import load_scenario

    routes = {"left": ("WC", "CN"), "straight": ("WC", "CE")}
    with t_junction_plant(net, load_scenario("paper"), routes) as (mod, _, plant):
        plant.controlled_lane_change_mode = 0
        seen: dict[int, set[str]] = {0: set(), 1: set()}
        for _ in range(300):
            obs = plant.observe()
            plant.apply(jerk_mps3=np.zeros(obs.ids.size))
            for v in (0, 1):
                if str(v) in plant._active:
                    seen[v].add(mod.vehicle.getLaneID(str(v)))
            if plant.finished:
                break
    on_wc = {v: {ln for ln in lanes if ln.startswith("WC_")} for v, lanes in seen.items()}
    assert on_wc == {0: {"WC_1"}, 1: {"WC_0"}}
    assert ":C_6_0" in seen[0] and ":C_5_0" in seen[1]
    assert "CN_0" in seen[0] and "CE_0" in seen[1]


def bus_scenario(tmp: Path) -> Path:
    """The junction of :func:`t_net` signalised, cars on every movement and a bus line W->E
    (vClass bus, SUMO's driver) serving a stop on WC; a .sumocfg of 150 s."""
    write_t_net(tmp, junction_type="traffic_light", west_x_m=-200.0)
    (tmp / "stops.add.xml").write_text(
        '<additional><busStop id="halt" lane="WC_0" startPos="60" endPos="80"/></additional>')
    flows = "".join(
        f'<flow id="{fid}" from="{a}" to="{b}" begin="0" end="100" period="{p}"/>'
        for fid, a, b, p in (("we", "WC", "CE", 12), ("wn", "WC", "CN", 20),
                             ("sw", "SC", "CW", 25), ("ew", "EC", "CW", 15)))
    (tmp / "t.rou.xml").write_text(
        '<routes><vType id="bus" vClass="bus"/>' + flows +
        '<flow id="line" type="bus" from="WC" to="CE" begin="5" end="100" period="40">'
        '<stop busStop="halt" duration="10"/></flow></routes>')
    (tmp / "t.sumocfg").write_text(
        '<configuration><input><net-file value="t.net.xml"/><route-files value="t.rou.xml"/>'
        '<additional-files value="stops.add.xml"/></input>'
        '<time><begin value="0"/><end value="150"/></time></configuration>')
    return tmp / "t.sumocfg"


def test_a_bus_line_is_served_in_mixed_traffic(tmp_path: Path) -> None:
    """Buses are SUMO's drivers among the method's cars: they reach the end of their line
    and serve their stop (SUMO's stop time at least the stop's duration), with no collision;
    the method drives the cars (the buses are not counted as driven)."""
    import json
    import xml.etree.ElementTree as ET

    from kv2x.cli import main

    cfg = bus_scenario(tmp_path)
    out = tmp_path / "out"
    assert main(["sumo", "run", "--sumocfg", str(cfg), "--controller", "both",
                 "--out", str(out)]) == 0
    s = json.loads((out / "summary.json").read_text())
    assert "kuramoto" in s["runs"], s["not_run"]
    k = s["runs"]["kuramoto"]
    assert s["kuramoto_checks"]["not_driven_by_class"] == {"bus": 3}
    for key in ("collisions", "teleports"):
        assert k[key] == 0, key
    trips = ET.parse(out / "kuramoto" / "tripinfo_net_kuramoto.xml").getroot()
    buses = [t.attrib for t in trips if t.attrib["vType"] == "bus"]
    assert len(buses) == 3
    for b in buses:
        assert float(b["arrival"]) > 0 and b["arrivalLane"] == "CE_0"
        assert float(b["stopTime"]) >= 10.0
    cars = [t.attrib for t in trips if t.attrib["vType"] != "bus"]
    assert len(cars) > 20
