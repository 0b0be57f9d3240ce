"""SUMO networks into the designer: ``simulator_bridge.sumo.net_import`` (sumolib),
``infrastructure.roads.graph`` and ``infrastructure.roads.design`` (issue 14, ``kv2x design
--net``).

These tests need Eclipse SUMO (``eclipse-sumo``) and ``sumolib``; they fail, not skip, without
them.
"""

from __future__ import annotations

import dataclasses
import math
import subprocess
from pathlib import Path

import numpy as np
import pytest

from agent.coordination.phase import TWO_PI, wrap_pi
from agent.design.milp import DesignOptError
from agent.design.network_design import design
from agent.scenario.model import load_scenario
from infrastructure.roads.design import RoadDesignParams, design_road_graph
from infrastructure.roads.graph import (
    RoadGraphError,
    meeting_point,
    road_graph,
)
from infrastructure.roads.report import road_design_report
from simulator_bridge.sumo.example_nets import EXAMPLES, build_example, example_net, net_body
from simulator_bridge.sumo.export import export_scenario
from simulator_bridge.sumo.net_import import SumoImportError, read_sumo_net
from simulator_bridge.sumo.tools import sumo_binary
from tests.helpers import three_flows_graph

pytestmark = pytest.mark.sumo

PAPER = RoadDesignParams(
    wavelength_m=20.0, speed_mps=10.0, safety_distance_m=6.0, speed_limit_mps=13.89,
    band_ratio=0.25, tolerance_rad=1e-9, rate_veh_h=750.0, turn_share=0.2,
    vehicle_length_m=4.0, vehicle_width_m=1.8, sample_s=0.1,
)
LANE_WIDTH_M = 3.2  # netconvert's default lane width


def cross_net(tmp: Path, lanes_we: int = 1, speed_we: float = 13.89) -> Path:
    """One priority junction C of two two-way roads (W-E, N-S), 100 m arms, built with
    netconvert from nodes and edges written here."""
    (tmp / "c.nod.xml").write_text(
        '<nodes><node id="C" x="0" y="0" type="priority"/>'
        '<node id="N" x="0" y="100" type="dead_end"/><node id="S" x="0" y="-100" type="dead_end"/>'
        '<node id="E" x="100" y="0" type="dead_end"/><node id="W" x="-100" y="0" type="dead_end"/>'
        "</nodes>"
    )
    edges = []
    for a, b, prio in (("W", "C", 2), ("C", "W", 2), ("E", "C", 2), ("C", "E", 2),
                       ("N", "C", 1), ("C", "N", 1), ("S", "C", 1), ("C", "S", 1)):
        lanes = lanes_we if (a, b) == ("W", "C") else 1
        speed = speed_we if (a, b) == ("W", "C") else 13.89
        edges.append(
            f'<edge id="{a}{b}" from="{a}" to="{b}" numLanes="{lanes}" speed="{speed}" '
            f'priority="{prio}"/>'
        )
    (tmp / "c.edg.xml").write_text("<edges>" + "".join(edges) + "</edges>")
    subprocess.run(
        [str(sumo_binary("netconvert")), "--node-files", "c.nod.xml", "--edge-files",
         "c.edg.xml", "--no-turnarounds", "true", "-o", "c.net.xml"],
        cwd=tmp, check=True, capture_output=True,
    )
    return tmp / "c.net.xml"


# ---------------------------------------------------------------------------- geometry
def test_meeting_point_of_crossing_and_parallel_paths() -> None:
    gap, da, db = meeting_point(((0.0, 0.0), (10.0, 0.0)), ((3.0, -5.0), (3.0, 5.0)))
    assert gap == pytest.approx(0.0) and da == pytest.approx(3.0) and db == pytest.approx(5.0)
    gap, da, db = meeting_point(((0.0, 0.0), (10.0, 0.0)), ((0.0, 2.0), (10.0, 2.0)))
    assert gap == pytest.approx(2.0)


# ---------------------------------------------------------------------------- the cross
def test_cross_model_from_sumo_junction_logic(tmp_path: Path) -> None:
    g = road_graph(read_sumo_net(cross_net(tmp_path)))
    assert len(g.segments) == 8 and g.junctions == ("C",) and len(g.movements) == 12
    assert {s.id for s in g.segments if s.kind == "entry"} == {"WC", "EC", "NC", "SC"}
    phased = [m for m in g.movements if m.phased]
    assert sorted(m.direction for m in phased) == ["s"] * 4  # the four straights
    # every left turn is a foe of the opposite straight (SUMO's request foes bits)
    name = {m.index: f"{g.segments[m.from_segment].id}->{g.segments[m.to_segment].id}"
            for m in g.movements}
    pairs = {frozenset((name[c.move_a], name[c.move_b])) for c in g.conflicts}
    assert frozenset(("WC->CN", "EC->CW")) in pairs and frozenset(("WC->CE", "EC->CW")) not in pairs
    # crossing straights meet where the lanes' centre lines cross: the near lane 1.6 m before
    # the box middle, the far one 1.6 m after (lanes of 3.2 m either side of the axis)
    straight = [
        c for c in g.conflicts
        if g.movements[c.move_a].phased and g.movements[c.move_b].phased
    ]
    assert len(straight) == 4
    for c in straight:
        box = g.movements[c.move_a].length_m
        assert {round(c.dist_a_m, 6), round(c.dist_b_m, 6)} == {
            round(box / 2 - LANE_WIDTH_M / 2, 6), round(box / 2 + LANE_WIDTH_M / 2, 6)
        }
        assert c.kind == "crossing"
    # box paths are SUMO's internal lane lengths
    net = read_sumo_net(tmp_path / "c.net.xml")
    via = {(lk.from_edge, lk.to_edge): sum(v.length_m for v in lk.via) for lk in net.links}
    for m in g.movements:
        assert m.length_m == via[(g.segments[m.from_segment].id, g.segments[m.to_segment].id)]


def test_cross_slot_shortfall_is_the_hand_value(tmp_path: Path) -> None:
    """Four straight flows on two two-way roads: each straight crosses the two crossing
    straights at d and d + w (w: lane width). Around the 4-cycle of conflicts the slot rows
    add up to 2 pi * 4 w / lambda (mod 2 pi): with kappa = 1 (the band is [lambda_0, ...]
    and a longer wave only widens the gap) three rows hold and the fourth's separation is
    |wrap(pi + 2 pi 4 w / lambda)|."""
    g = road_graph(read_sumo_net(cross_net(tmp_path)))
    d = design_road_graph(g, PAPER)
    assert np.all(d.wavelengths_m == 20.0)
    slots = [r for r in d.rows if r.row.kind == "servicing"]
    assert len(slots) == 4 and sum(not r.held for r in slots) == 1
    sep = abs(float(wrap_pi(math.pi + TWO_PI * 4 * LANE_WIDTH_M / 20.0)))
    bad = next(r for r in slots if not r.held)
    assert bad.separation_rad == pytest.approx(sep, abs=1e-6)
    assert bad.residual_rad == pytest.approx(math.pi - sep, abs=1e-6)
    assert max(abs(r.residual_rad) for r in d.rows if r.held) <= 1e-6
    rep = road_design_report(d)
    assert rep["violated_constraints"] == 1
    assert rep["max_servicing_residual_rad"] == pytest.approx(math.pi - sep, abs=1e-6)
    # the violated slot is not ignored: the movement that yields by SUMO's response is listed
    slot_fb = [f for f in rep["fallback_movements"] if "slot separation" in f["reason"]]
    assert len(slot_fb) == 1 and slot_fb[0]["fallback"] == "yield"
    # every turn has no phase and is listed with its fallback
    turns = [f for f in rep["fallback_movements"] if f["direction"] in ("l", "r")]
    assert len(turns) == 8 and all(f["fallback"] == "yield" for f in turns)


def test_multi_lane_edge_refused_unless_rightmost(tmp_path: Path) -> None:
    raw = read_sumo_net(cross_net(tmp_path, lanes_we=2))
    with pytest.raises(RoadGraphError, match=r"edge 'WC' has 2 lanes.*--lanes rightmost") as err:
        road_graph(raw)
    assert "\n" not in str(err.value)
    g = road_graph(raw, "rightmost")
    assert g.segment("WC").lane_id == "WC_0"
    assert g.links_not_modelled  # the links from WC_1 are listed, not designed
    assert all(s.startswith("WC_1->") for s in g.links_not_modelled)


def test_segment_speed_limit_below_design_speed_is_refused(tmp_path: Path) -> None:
    g = road_graph(read_sumo_net(cross_net(tmp_path, speed_we=5.0)))
    with pytest.raises(DesignOptError, match=r"segment WC: its speed limit 5 m/s"):
        design_road_graph(g, PAPER)


def test_bad_files(tmp_path: Path) -> None:
    with pytest.raises(SumoImportError, match="no such file"):
        read_sumo_net(tmp_path / "missing.net.xml")
    (tmp_path / "a.xml").write_text("not xml at all")
    with pytest.raises(SumoImportError, match="not XML"):
        read_sumo_net(tmp_path / "a.xml")
    (tmp_path / "b.xml").write_text("<nodes/>")
    with pytest.raises(SumoImportError, match="not a SUMO network"):
        read_sumo_net(tmp_path / "b.xml")


# ---------------------------------------------------------------------------- k = 3
def test_three_mutually_conflicting_flows_are_not_put_two_pi_over_three_apart() -> None:
    """One box, three entries each straight on into its own exit, all three paths through
    one conflict point 4 m past the stop lines. Slots 2 pi / 3 apart on the paper's 20 m
    would put two cars 20 / 3 = 6.67 m apart at a zone each occupies over 2 W + L = 7.6 m
    (they would overlap): every pair needs pi (the gap (10 - 7.6) / 10 - dt = 0.14 s), so
    two rows hold and the third's yielder is a fallback movement."""
    g = three_flows_graph()
    d = design_road_graph(g, PAPER)
    assert d.slots["J"]["k"] == 3 and d.slots["J"]["slot_rad"] == pytest.approx(math.pi)
    seps = sorted(r.separation_rad for r in d.rows if r.row.kind == "servicing")
    assert seps == pytest.approx([0.0, math.pi, math.pi], abs=1e-6)
    assert d.violated_rows == 1 and len(d.fallbacks) == 1
    assert d.safety_gap_s == pytest.approx((20.0 / 2 - 7.6) / 10.0 - 0.1, abs=1e-6)


# ---------------------------------------------------------------------------- paper grid
def test_exported_paper_grid_gives_back_the_paper_design(tmp_path: Path) -> None:
    scenario = load_scenario("paper")
    exp = export_scenario(scenario, tmp_path, tune_baseline=False)
    g = road_graph(read_sumo_net(exp.net_file))
    ref = design(scenario)
    net = ref.network
    assert len(g.segments) == len(net.segments) and len(g.junctions) == len(net.intersections)
    assert len(g.movements) == len(net.movements)
    d = design_road_graph(g, PAPER)
    assert d.violated_rows == 0
    assert max(abs(r.residual_rad) for r in d.rows) <= 1e-12
    assert np.all(d.wavelengths_m == 20.0)
    # the same offsets as the paper's (0 on horizontal roads, pi on vertical), up to one shift
    ours = {s.id: float(d.offsets_rad[s.index]) for s in g.segments}
    shift = ours["H0-0"] - float(ref.offsets_rad[net.seg_index["H0-0"]])
    for seg in net.segments:
        assert abs(float(wrap_pi(ours[seg.id] - float(ref.offsets_rad[seg.index]) - shift))) \
            <= 1e-12, seg.id
    # phased = the straights, and the 9 right turns are the listed fallbacks
    assert sum(m.phased for m in g.movements) == 18
    assert len(d.fallbacks) == 9 and all(f.direction == "r" for f in d.fallbacks)
    assert d.capacity_veh_h == pytest.approx(ref.capacity_veh_h)
    # the grid's gap counts S = 6 m of zone; the road network's monitor 2 W + L = 7.6 m (a
    # zone +- W about the point, any crossing angle) and samples every dt = 0.1 s
    assert ref.safety_gap_s == pytest.approx((10.0 - 6.0) / 10.0)
    assert d.safety_gap_s == pytest.approx((10.0 - 7.6) / 10.0 - 0.1)


# ---------------------------------------------------------------------------- examples
@pytest.mark.parametrize("name", sorted(EXAMPLES))
def test_example_nets_are_reproduced_by_their_script(tmp_path: Path, name: str) -> None:
    built = build_example(name, tmp_path)
    assert net_body(built) == net_body(example_net(name))


def test_example_nets_are_single_lane_and_designed() -> None:
    grid = road_graph(read_sumo_net(example_net("two-way-grid")))
    assert len(grid.junctions) == 4
    assert any(m.direction == "l" for m in grid.movements)  # left turns
    ids = {s.id for s in grid.segments}
    assert sum(1 for s in grid.segments if f"{s.to_node}{s.from_node}" in ids) == len(ids)
    rand = road_graph(read_sumo_net(example_net("rand-seed11")))
    assert len(rand.junctions) >= 10
    d = design_road_graph(rand, PAPER)
    # the held rows are solved exactly by the polish (offsets and off-nominal wavenumbers)
    assert max(abs(r.residual_rad) for r in d.rows if r.held) <= PAPER.tolerance_rad
    # every violated row is somebody's listed fallback
    assert sum("slot separation" in f.reason or "continuity residual" in f.reason
               for f in d.fallbacks) == d.violated_rows
    rep = road_design_report(d)
    assert d.time_limited_stages == () and rep["milp_time_limit_hit_stages"] == []
    # a time limit far below the solve time (about 2 s here): stage 1 stops with its best
    # found and the report says so, or (no solution found yet) the error names the limit
    try:
        short = design_road_graph(rand, dataclasses.replace(PAPER, time_limit_s=0.1))
    except DesignOptError as err:
        assert "Time limit reached" in str(err)
    else:
        assert 1 in short.time_limited_stages and short.violated_rows >= d.violated_rows
        assert road_design_report(short)["milp_time_limit_hit_stages"] == list(
            short.time_limited_stages)


def test_node_limited_design_is_the_same_run_to_run() -> None:
    # stage 1 needs about 100 branch-and-bound nodes on this net: a node limit of 2 stops it
    # with its best found, which (unlike a wall-clock limit) does not depend on the machine's
    # load, so two designs of the same net are the same, and the report names the limit
    rand = road_graph(read_sumo_net(example_net("rand-seed11")))
    params = dataclasses.replace(PAPER, node_limit=2)
    first = design_road_graph(rand, params)
    second = design_road_graph(rand, params)
    assert 1 in first.time_limited_stages
    assert first.time_limited_stages == second.time_limited_stages
    assert np.array_equal(first.offsets_rad, second.offsets_rad)
    assert first.violated_rows == second.violated_rows
    assert road_design_report(first)["milp_node_limit"] == 2


def test_road_graph_refuses_a_net_without_car_movements() -> None:
    from infrastructure.roads.graph import RawEdge, RawLane, RawNet

    lane = RawLane("a_0", 10.0, 13.89, ((0.0, 0.0), (10.0, 0.0)))
    with pytest.raises(RoadGraphError, match="no junction has a movement"):
        road_graph(RawNet("x", (RawEdge("a", "n1", "n2", (lane,)),), ()))
