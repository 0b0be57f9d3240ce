"""The SUMO network of our grid: plain XML (nodes, edges, connections), netconvert, and the
check of SUMO's lane and internal-lane lengths against ours.

The mapping is described in :mod:`simulator_bridge.sumo.export`."""

from __future__ import annotations

import math
import subprocess
import xml.etree.ElementTree as ET
from pathlib import Path
from typing import Any

from agent.design.network import HEADINGS, Axis, Network, SegmentKind
from agent.scenario.model import Scenario
from simulator_bridge.sumo.config import SumoExportConfig
from simulator_bridge.sumo.tools import SumoError, fmt_num, sumo_binary

NET_PREFIX = "kv2x"


def entry_extension_m(scenario: Scenario) -> float:
    """Length [m] added upstream of every entry edge (one vehicle body, see module note)."""
    return float(scenario.vehicle.length_m)


def fringe_node_id(seg_id: str, end: str) -> str:
    """Id of the fringe node at the ``start`` of an entry or ``end`` of an exit segment."""
    return f"{seg_id}.{end}"


def nodes_xml(net: Network, extension_m: float) -> ET.Element:
    """``<nodes>``: intersections (traffic lights with box shapes) and fringe dead ends."""
    root = ET.Element("nodes")
    for inter in net.intersections:
        cx, cy = inter.center_xy
        h = inter.box_m / 2.0
        shape = " ".join(
            f"{fmt_num(cx + dx)},{fmt_num(cy + dy)}"
            for dx, dy in ((-h, -h), (h, -h), (h, h), (-h, h))
        )
        ET.SubElement(
            root,
            "node",
            {
                "id": inter.id,
                "x": fmt_num(cx),
                "y": fmt_num(cy),
                "type": "traffic_light",
                "tl": inter.id,
                "shape": shape,
            },
        )
    for seg in net.segments:
        hx, hy = HEADINGS[seg.heading]
        if seg.kind == SegmentKind.ENTRY:
            x, y = seg.start_xy[0] - hx * extension_m, seg.start_xy[1] - hy * extension_m
            nid = fringe_node_id(seg.id, "start")
        elif seg.kind == SegmentKind.EXIT:
            x, y = seg.stop_xy
            nid = fringe_node_id(seg.id, "end")
        else:
            continue
        attrs = {"id": nid, "x": fmt_num(x), "y": fmt_num(y), "type": "dead_end"}
        ET.SubElement(root, "node", attrs)
    return root


def target_edge_length_m(net: Network, seg_index: int, extension_m: float) -> float:
    """Lane length [m] the SUMO edge of a segment must have."""
    seg = net.segments[seg_index]
    return seg.length_m + (extension_m if seg.kind == SegmentKind.ENTRY else 0.0)


def edges_xml(
    net: Network,
    extension_m: float,
    cfg: SumoExportConfig,
    forced_length_m: dict[str, float] | None = None,
    speed_limit_mps: float = 13.89,
) -> ET.Element:
    """``<edges>``: one single-lane one-way edge per segment, speed = the limit [m/s]."""
    root = ET.Element("edges")
    speed = cfg.edge_speed_mps if cfg.edge_speed_mps is not None else speed_limit_mps
    for seg in net.segments:
        frm = (
            fringe_node_id(seg.id, "start")
            if seg.upstream < 0
            else net.intersections[seg.upstream].id
        )
        to = (
            fringe_node_id(seg.id, "end")
            if seg.downstream < 0
            else net.intersections[seg.downstream].id
        )
        attrs = {
            "id": seg.id,
            "from": frm,
            "to": to,
            "numLanes": "1",
            "speed": fmt_num(speed),
            "width": fmt_num(cfg.lane_width_m),
            "spreadType": "center",
            "priority": "2" if seg.axis == Axis.HORIZONTAL else "1",
        }
        if forced_length_m and seg.id in forced_length_m:
            attrs["length"] = fmt_num(forced_length_m[seg.id])
        ET.SubElement(root, "edge", attrs)
    return root


def connections_xml(net: Network, forced_length_m: dict[int, float] | None = None) -> ET.Element:
    """``<connections>``: exactly our movements (no other turn is possible in SUMO)."""
    root = ET.Element("connections")
    for m in net.movements:
        attrs = {
            "from": net.segments[m.from_segment].id,
            "to": net.segments[m.to_segment].id,
            "fromLane": "0",
            "toLane": "0",
        }
        if forced_length_m and m.index in forced_length_m:
            attrs["length"] = fmt_num(forced_length_m[m.index])
        ET.SubElement(root, "connection", attrs)
    return root


def run_netconvert(out: Path, home: str | Path | None = None) -> Path:
    """Build ``kv2x.net.xml`` from the plain files in ``out`` with SUMO's netconvert."""
    net_file = out / f"{NET_PREFIX}.net.xml"
    cmd = [
        str(sumo_binary("netconvert", home)),
        "--node-files",
        f"{NET_PREFIX}.nod.xml",
        "--edge-files",
        f"{NET_PREFIX}.edg.xml",
        "--connection-files",
        f"{NET_PREFIX}.con.xml",
        "--output-file",
        net_file.name,
        "--no-turnarounds",
        "true",
        "--offset.disable-normalization",
        "true",
        "--junctions.limit-turn-speed",
        "-1",
        "--no-warnings",
        "false",
    ]
    proc = subprocess.run(cmd, cwd=out, capture_output=True, text=True, check=False)
    (out / "netconvert.log").write_text(proc.stdout + proc.stderr, encoding="utf-8")
    if proc.returncode != 0 or not net_file.is_file():
        raise SumoError(
            f"netconvert failed (exit {proc.returncode}):\n{(proc.stderr or proc.stdout)[-2000:]}"
        )
    return net_file


def read_net(net_file: Path) -> dict[str, object]:
    """Lane lengths, internal lanes of connections and tls link indices of a ``.net.xml``."""
    tree = ET.parse(net_file)
    lanes: dict[str, dict[str, object]] = {}
    for edge in tree.getroot().iter("edge"):
        for lane in edge.iter("lane"):
            shape = [tuple(map(float, p.split(","))) for p in lane.get("shape", "").split()]
            geo = sum(math.dist(a, b) for a, b in zip(shape[:-1], shape[1:], strict=True))
            lanes[lane.get("id", "")] = {
                "edge": edge.get("id"),
                "function": edge.get("function", "normal"),
                "length_m": float(lane.get("length", "nan")),
                "geometry_m": geo,
                "speed_mps": float(lane.get("speed", "nan")),
            }
    conns = []
    for c in tree.getroot().iter("connection"):
        if c.get("from", "").startswith(":"):
            continue
        conns.append(
            {
                "from": c.get("from"),
                "to": c.get("to"),
                "via": c.get("via"),
                "tl": c.get("tl"),
                "link_index": int(c.get("linkIndex", "-1")),
            }
        )
    return {"lanes": lanes, "connections": conns}


def internal_length_m(lanes: dict[str, dict[str, object]], via: str | None) -> float:
    """Length [m] of the internal lane chain starting at ``via`` (``:I00_0_0``)."""
    total = 0.0
    seen = set()
    while via and via not in seen:
        seen.add(via)
        lane = lanes.get(via)
        if lane is None:
            break
        total += float(lane["length_m"])  # type: ignore[arg-type]
        via = lane.get("next")  # type: ignore[assignment]
    return total


def internal_chain(net_file: Path) -> dict[str, str]:
    """Internal lane -> next internal lane (split internal links through internal junctions)."""
    nxt: dict[str, str] = {}
    for c in ET.parse(net_file).getroot().iter("connection"):
        frm = c.get("from", "")
        if frm.startswith(":") and c.get("via"):
            nxt[f"{frm}_{c.get('fromLane', '0')}"] = c.get("via", "")
    return nxt


def length_report(net: Network, net_file: Path, extension_m: float) -> dict[str, object]:
    """Our lengths against the SUMO network's lane and internal-lane lengths [m]."""
    info = read_net(net_file)
    lanes = info["lanes"]
    assert isinstance(lanes, dict)
    for lane_id, nxt in internal_chain(net_file).items():
        if lane_id in lanes:
            lanes[lane_id]["next"] = nxt
    segs: list[dict[str, Any]] = []
    for seg in net.segments:
        lane = lanes.get(f"{seg.id}_0")
        if lane is None:
            raise SumoError(f"netconvert produced no lane for segment {seg.id}")
        target = target_edge_length_m(net, seg.index, extension_m)
        segs.append(
            {
                "segment": seg.id,
                "model_m": target,
                "sumo_m": round(float(lane["length_m"]), 4),
                "geometry_m": round(float(lane["geometry_m"]), 4),
                "diff_m": round(float(lane["length_m"]) - target, 4),
            }
        )
    conns = info["connections"]
    assert isinstance(conns, list)
    by_pair = {(c["from"], c["to"]): c for c in conns}
    moves: list[dict[str, Any]] = []
    link_axes: dict[str, dict[int, int]] = {}
    for m in net.movements:
        a, b = net.segments[m.from_segment], net.segments[m.to_segment]
        c = by_pair.get((a.id, b.id))
        if c is None:
            raise SumoError(f"netconvert dropped the connection {a.id} -> {b.id}")
        length = internal_length_m(lanes, c["via"])
        geo = 0.0
        via = c["via"]
        seen: set[str] = set()
        while via and via in lanes and via not in seen:
            seen.add(via)
            geo += float(lanes[via]["geometry_m"])
            via = lanes[via].get("next")
        moves.append(
            {
                "from": a.id,
                "to": b.id,
                "kind": m.kind.name.lower(),
                "model_m": round(m.length_m, 4),
                "sumo_m": round(length, 4),
                "geometry_m": round(geo, 4),
                "diff_m": round(length - m.length_m, 4),
                "internal_speed_mps": (
                    round(float(lanes[c["via"]]["speed_mps"]), 3) if c["via"] in lanes else None
                ),
            }
        )
        inter = net.intersections[m.intersection].id
        if c["tl"] != inter or c["link_index"] < 0:
            raise SumoError(f"connection {a.id} -> {b.id} is not controlled by tls {inter}")
        link_axes.setdefault(inter, {})[c["link_index"]] = int(a.axis)
    extra = [c for c in conns if (c["from"], c["to"]) not in {(m["from"], m["to"]) for m in moves}]
    return {
        "segments": segs,
        "movements": moves,
        "extra_connections": extra,
        "link_axes": {k: [v[i] for i in sorted(v)] for k, v in link_axes.items()},
        "max_segment_diff_m": max(abs(float(s["diff_m"])) for s in segs),
        "max_movement_diff_m": max(abs(float(m["diff_m"])) for m in moves),
    }


__all__ = [
    "NET_PREFIX",
    "connections_xml",
    "edges_xml",
    "entry_extension_m",
    "fringe_node_id",
    "internal_chain",
    "internal_length_m",
    "length_report",
    "nodes_xml",
    "read_net",
    "run_netconvert",
    "target_edge_length_m",
]
