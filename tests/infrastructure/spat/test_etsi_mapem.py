"""MAPEM of the design (ETSI TS 103 301, UPER via pycrate): golden file, placement on the
Earth, lanes that redraw the network, connections carrying the SPaT's signal groups."""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import Literal

import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st
from pycrate_asn1dir import ITS_IS

from agent.design.network import MovementKind, Network, build_grid
from agent.design.network_design import DesignError, design
from agent.scenario.model import PAPER
from agent.scenario.specs import GridSpec
from infrastructure.spat.etsi_its import EtsiDecodeError, EtsiEncodeError
from infrastructure.spat.etsi_mapem import (
    LANE_EGRESS_H,
    LANE_EGRESS_V,
    LANE_INGRESS_H,
    LANE_INGRESS_V,
    MapemGeometry,
    decode_mapem,
    encode_mapem,
    latlon_of_xy,
    mapem_value,
)
from infrastructure.spat.plan import signal_specs
from infrastructure.spat.windows import IntersectionSignalSpec

GOLDEN = Path(__file__).parent / "golden" / "mapem_paper_I00.uper"
DSG = design(PAPER)
NET = DSG.network
SPECS = signal_specs(DSG)
GEO = MapemGeometry(speed_limit_mps=PAPER.speed_limit_mps)
POS_ATOL_CM = 1
"""Node positions are whole centimetres."""
EARTH_MEAN_RADIUS_M = 6_371_008.8
HAVERSINE_RTOL = 6e-3
"""A sphere against the WGS84 ellipsoid: its radii of curvature (6335..6400 km) differ from
6371 km by up to 0.56 %."""
HAVERSINE_ATOL_M = 0.02
"""Two roundings to 1e-7 degree (1.1 cm)."""


def _nodes_cm(lane: dict) -> list[tuple[int, int]]:
    kind, nodes = lane["nodeList"]
    assert kind == "nodes"
    return [(n["delta"][1]["x"], n["delta"][1]["y"]) for n in nodes]


def test_golden_mapem_decodes_to_the_hand_worked_values() -> None:
    """Paper grid (box 10 m, links 90 m, entries 200 m; row 0 runs east, column 0 south) at the
    default reference 48.0 N 11.0 E, which is I00's centre: refPoint (480000000, 110000000) in
    1e-7 degree. Lane 1 = H0-0 (eastbound): stop line 5 m west of the centre (-500, 0) cm,
    then 200 m further west (-20000, 0). Lane 2 = V0-0 (southbound): stop line 5 m north
    (0, 500), then 200 m north (0, 20000). Lane 3 = H0-1 leaves 5 m east (500, 0) for 90 m
    (9000, 0); lane 4 = V0-1 leaves 5 m south (0, -500) for 90 m (0, -9000). I00 has the right
    turn east -> south (H0-0 into V0-1). 13.89 m/s in 0.02 m/s is 694."""
    data = GOLDEN.read_bytes()
    # protocolVersion 2, messageID 5 = mapem, stationID 1
    assert data[:6] == bytes([0x02, 0x05, 0x00, 0x00, 0x00, 0x01])
    pdu = ITS_IS.MAPEM_PDU_Descriptions.MAPEM
    pdu.from_uper(data)
    v = pdu.get_val()
    assert v["header"] == {"protocolVersion": 2, "messageID": 5, "stationID": 1}
    assert v["map"]["msgIssueRevision"] == 0
    assert v["map"]["layerType"] == "intersectionData"
    (geo,) = v["map"]["intersections"]
    assert geo["name"] == "I00"
    assert geo["id"] == {"id": 1}
    assert geo["refPoint"] == {"lat": 480_000_000, "long": 110_000_000}
    assert geo["laneWidth"] == 350
    assert geo["speedLimits"] == [{"type": "vehicleMaxSpeed", "speed": 694}]
    lanes = {lane["laneID"]: lane for lane in geo["laneSet"]}
    assert sorted(lanes) == [1, 2, 3, 4]
    assert (lanes[1]["name"], _nodes_cm(lanes[1])) == ("H0-0", [(-500, 0), (-20000, 0)])
    assert (lanes[2]["name"], _nodes_cm(lanes[2])) == ("V0-0", [(0, 500), (0, 20000)])
    assert (lanes[3]["name"], _nodes_cm(lanes[3])) == ("H0-1", [(500, 0), (9000, 0)])
    assert (lanes[4]["name"], _nodes_cm(lanes[4])) == ("V0-1", [(0, -500), (0, -9000)])
    straight, right = (1 << 11, 12), (1 << 9, 12)  # named bits 0 and 2 of 12
    assert lanes[1]["ingressApproach"] == 1 and lanes[2]["ingressApproach"] == 2
    assert lanes[3]["egressApproach"] == 3 and lanes[4]["egressApproach"] == 4
    assert lanes[1]["laneAttributes"]["directionalUse"] == (2, 2)  # ingressPath
    assert lanes[3]["laneAttributes"]["directionalUse"] == (1, 2)  # egressPath
    assert lanes[1]["maneuvers"] == (straight[0] | right[0], 12)
    assert lanes[1]["connectsTo"] == [
        {"connectingLane": {"lane": 3, "maneuver": straight}, "signalGroup": 1},
        {"connectingLane": {"lane": 4, "maneuver": right}, "signalGroup": 1},
    ]
    assert lanes[2]["connectsTo"] == [
        {"connectingLane": {"lane": 4, "maneuver": straight}, "signalGroup": 2},
    ]
    assert "connectsTo" not in lanes[3] and "connectsTo" not in lanes[4]


def test_golden_mapem_is_what_the_encoder_writes_today() -> None:
    data = GOLDEN.read_bytes()
    assert encode_mapem(NET, SPECS[0], GEO, station_id=1) == data
    assert decode_mapem(data) == mapem_value(NET, SPECS[0], GEO, station_id=1)


def _haversine_m(a: dict, b: dict) -> float:
    la1, lo1 = math.radians(a["lat"] * 1e-7), math.radians(a["long"] * 1e-7)
    la2, lo2 = math.radians(b["lat"] * 1e-7), math.radians(b["long"] * 1e-7)
    h = math.sin((la2 - la1) / 2) ** 2 + math.cos(la1) * math.cos(la2) * math.sin(
        (lo2 - lo1) / 2) ** 2
    return 2 * EARTH_MEAN_RADIUS_M * math.asin(math.sqrt(h))


@pytest.mark.parametrize(("lat", "lon"), [(48.0, 11.0), (-33.9, 151.2), (0.0, -179.9)])
def test_refpoints_are_the_grid_distances_apart(lat: float, lon: float) -> None:
    geo = MapemGeometry(ref_lat_deg=lat, ref_lon_deg=lon)
    refs = {
        s.intersection_id: decode_mapem(encode_mapem(NET, s, geo, station_id=1))["map"][
            "intersections"][0]["refPoint"]
        for s in SPECS
    }
    assert refs["I00"] == {"lat": round(lat * 1e7), "long": round(lon * 1e7)}
    by_id = {i.id: i for i in NET.intersections}
    for a in by_id:
        for b in by_id:
            (xa, ya), (xb, yb) = by_id[a].center_xy, by_id[b].center_xy
            assert _haversine_m(refs[a], refs[b]) == pytest.approx(
                math.hypot(xa - xb, ya - yb), rel=HAVERSINE_RTOL, abs=HAVERSINE_ATOL_M)
    # north is +y, east is +x: I01 is east of I00, I10 south of it
    assert refs["I01"]["long"] > refs["I00"]["long"] and refs["I01"]["lat"] == refs["I00"]["lat"]
    assert refs["I10"]["lat"] < refs["I00"]["lat"]


def test_latitude_degree_length_at_48_degrees() -> None:
    """One degree of latitude at 48 deg is about 111.19 km on WGS84."""
    lat, _ = latlon_of_xy(MapemGeometry(), 0.0, 111_190.0)
    assert lat - 48.0 == pytest.approx(1.0, abs=2e-4)


def _check_lanes_and_connections(net: Network, specs: Sequence[IntersectionSignalSpec]) -> None:
    """For each intersection: nodes summed from refPoint land on the segment's stop line and
    start (ingress) or start and end (egress) within a centimetre; each movement of the network
    is exactly one connection, with the signal group of its approach in the SPaT."""
    for inter, spec in zip(net.intersections, specs, strict=True):
        lane_ids = {inter.approach_h: LANE_INGRESS_H, inter.approach_v: LANE_INGRESS_V,
                    inter.exit_h: LANE_EGRESS_H, inter.exit_v: LANE_EGRESS_V}
        v = decode_mapem(encode_mapem(net, spec, GEO, station_id=spec.j2735_id))
        (geo,) = v["map"]["intersections"]
        assert geo["name"] == inter.id and geo["id"]["id"] == spec.j2735_id
        lanes = {lane["laneID"]: lane for lane in geo["laneSet"]}
        cx, cy = inter.center_xy
        for seg_idx, lane_id in lane_ids.items():
            seg = net.segments[seg_idx]
            lane = lanes[lane_id]
            assert lane["name"] == seg.id
            pts = []
            x = y = 0
            for dx, dy in _nodes_cm(lane):
                x, y = x + dx, y + dy
                pts.append((x, y))
            ingress = lane_id in (LANE_INGRESS_H, LANE_INGRESS_V)
            first, last = (seg.stop_xy, seg.start_xy) if ingress else (seg.start_xy, seg.stop_xy)
            for got, want in ((pts[0], first), (pts[-1], last)):
                assert abs(got[0] - (want[0] - cx) * 100) <= POS_ATOL_CM
                assert abs(got[1] - (want[1] - cy) * 100) <= POS_ATOL_CM
        group_of = {g.approach: g.signal_group_id for g in spec.signal_groups}
        got_conns = sorted(
            (lane_id, c["connectingLane"]["lane"], c["signalGroup"],
             c["connectingLane"]["maneuver"][0])
            for lane_id, lane in lanes.items() for c in lane.get("connectsTo", [])
        )
        want_conns = sorted(
            (lane_ids[m.from_segment], lane_ids[m.to_segment],
             group_of[net.segments[m.from_segment].id],
             1 << 11 if m.kind == MovementKind.STRAIGHT else 1 << 9)
            for m in (net.movements[k] for k in inter.movements)
        )
        assert got_conns == want_conns


def test_lanes_redraw_every_segment_and_connect_every_movement() -> None:
    _check_lanes_and_connections(NET, SPECS)


@settings(max_examples=15, deadline=None)
@given(
    rows=st.integers(1, 4), cols=st.integers(1, 4),
    link_waves=st.integers(1, 60), entry_waves=st.integers(1, 250), exit_waves=st.integers(1, 60),
    directions=st.sampled_from(["alternating", "uniform"]),
)
def test_lanes_and_connections_on_other_grids(
    rows: int, cols: int, link_waves: int, entry_waves: int, exit_waves: int,
    directions: Literal["alternating", "uniform"],
) -> None:
    """Grids whose design holds (link + box and exit + box whole wavelengths of 20 m): up to
    16 intersections, legs up to 5 km (cut into several nodes)."""
    grid = GridSpec(rows=rows, cols=cols, link_length_m=20.0 * link_waves - 10.0,
                    entry_length_m=20.0 * entry_waves, exit_length_m=20.0 * exit_waves - 10.0,
                    directions=directions)
    try:
        dsg = design(PAPER.model_copy(update={"grid": grid}))
    except DesignError:
        assume(False)
        return
    _check_lanes_and_connections(dsg.network, signal_specs(dsg))


def test_long_segments_are_cut_into_nodes_that_fit() -> None:
    """A 1000 m entry does not fit one Node-XY-32b (327.67 m): four equal legs of 250 m."""
    net = build_grid(GridSpec(rows=1, cols=1, entry_length_m=1000.0))
    spec = signal_specs(design(PAPER.model_copy(update={"grid": GridSpec(
        rows=1, cols=1, entry_length_m=1000.0)})))[0]
    v = decode_mapem(encode_mapem(net, spec, MapemGeometry(), station_id=1))
    lanes = {lane["laneID"]: lane for lane in v["map"]["intersections"][0]["laneSet"]}
    assert _nodes_cm(lanes[LANE_INGRESS_H]) == [(-500, 0)] + [(-25000, 0)] * 4


def test_bad_mapem_input_is_refused() -> None:
    data = GOLDEN.read_bytes()
    for cut in range(len(data)):
        with pytest.raises(EtsiDecodeError, match="MAPEM: "):
            decode_mapem(data[:cut])
    with pytest.raises(EtsiDecodeError, match="messageID=4, expected 5"):
        decode_mapem((Path(__file__).parent / "golden" / "spatem_paper_I00_t0.25s.uper")
                     .read_bytes())
    with pytest.raises(EtsiDecodeError, match="trailing"):
        decode_mapem(data + b"\x00\x00")


def test_geometry_and_ids_are_checked() -> None:
    with pytest.raises(ValueError, match="ref_lat_deg"):
        MapemGeometry(ref_lat_deg=91.0)
    with pytest.raises(EtsiEncodeError, match="revision=128 outside 0..127"):
        encode_mapem(NET, SPECS[0], GEO, station_id=1, revision=128)
    other = SPECS[0].model_copy(update={"intersection_id": "I99"})
    with pytest.raises(EtsiEncodeError, match="'I99' not in the network"):
        encode_mapem(NET, other, GEO, station_id=1)
