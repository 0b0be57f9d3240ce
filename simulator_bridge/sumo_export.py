"""Export a designed scenario to SUMO: plain XML network, demand, fixed-time programs, config.

Mapping of our grid (:mod:`core.network`) onto SUMO
--------------------------------------------------------------
* Every intersection is a ``traffic_light`` node at the box centre with a custom square
  ``shape`` of side ``box_length_m``, so netconvert cuts the edges at the box edges, i.e. at our
  stop lines. Entry / exit segments start / end at ``dead_end`` fringe nodes.
* Every segment is one one-way, single-lane edge (``spreadType="center"``: the lane centre line
  is our road line), id = segment id (``H0-1``). Entry edges are extended upstream by one
  vehicle length: SUMO inserts a vehicle with its *back* at the lane start (``departPos="base"``),
  so its front starts exactly at our entry start, where the bundled plant admits vehicles.
* Connections are exactly our movements (straight and right turn); netconvert builds the
  internal (box) lanes. Edge and internal-lane lengths are compared with our segment and
  movement lengths after netconvert; the report records every difference. Lane lengths are
  forced to ours with the edges' / connections' ``length`` attribute when the geometry differs
  by more than :attr:`SumoExportConfig.length_tolerance_m`.
* Demand: one ``<vehicle>`` per demand entry, id = entry-order index, ``depart`` = our arrival
  time, route = our segment sequence. SUMO's insertion backlog plays our entry queue.
* Drivers: Krauss with the Gipps driver's acceleration, braking and reaction time; every
  vehicle carries its own ``speedFactor`` (the bundled drivers' factor,
  :func:`simulator_bridge.gipps.driver_speed_factors`) and the edges' speed is the scenario's
  ``speed_limit_mps``, so SUMO's desired speed ``speedFactor * limit`` equals the bundled
  ``V_n``.
* Programs: :func:`baseline_tl_logics` writes one static ``tlLogic`` per intersection
  (``programID="baseline"``) with the bundled baseline's plan
  (:func:`simulator_bridge.tune_baseline.baseline_signal_plan`: the same cycle, greens and
  offsets), and :func:`actuated_tl_logics` one ``type="actuated"`` program
  (``programID="actuated"``) with the bundled actuated controller's parameters; both are in
  additional files loaded by the ``.sumocfg`` (the last loaded program, ``baseline``, is the
  active one; a run of ``actuated`` switches to it through TraCI).

SUMO binaries are found through the ``sumo`` Python package (``eclipse-sumo`` on PyPI) or an
explicit ``sumo_home`` passed by the caller; no path is hard-coded and no environment variable
is read here.
"""

from __future__ import annotations

import json
import math
import subprocess
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path
from typing import Any, cast

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from core.design import Design, design
from core.network import HEADINGS, Axis, MovementKind, Network, SegmentKind
from core.scenario import Scenario
from simulator_bridge.demand import Demand, generate_demand
from simulator_bridge.gipps import GIPPS_1981, driver_speed_factors
from simulator_bridge.signal_plan import SignalPlan
from simulator_bridge.tune_baseline import baseline_signal_plan

NET_PREFIX = "kv2x"
BASELINE_PROGRAM = "baseline"
ACTUATED_PROGRAM = "actuated"
VTYPE_ID = "kv2x_car"


class SumoError(RuntimeError):
    """SUMO is missing or one of its tools failed; the message says which and why."""


class SumoExportConfig(BaseModel):
    """Choices of the SUMO export that our scenario does not fix."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    lane_width_m: float = Field(default=3.2, gt=0, le=10, description="SUMO lane width [m]")
    edge_speed_mps: float | None = Field(
        default=None,
        gt=0,
        le=60,
        description="Edge speed limit [m/s]; null = the scenario's speed_limit_mps",
    )
    sigma: float = Field(default=0.5, ge=0, le=1, description="Krauss driver imperfection [-]")
    tau_s: float = Field(
        default=GIPPS_1981.reaction_time_s,
        gt=0,
        le=5,
        description="Krauss reaction time [s] (SUMO's default is 1 s; ours: the Gipps driver's)",
    )
    accel_mps2: float = Field(
        default=GIPPS_1981.max_accel_mps2, gt=0, le=10, description="Max acceleration [m/s^2]"
    )
    decel_mps2: float = Field(
        default=-GIPPS_1981.max_braking_mps2, gt=0, le=10, description="Desired max braking"
    )
    min_gap_m: float = Field(
        default=GIPPS_1981.min_gap_m, ge=0, le=20, description="Standstill gap back-to-front [m]"
    )
    emission_class: str = Field(
        default="HBEFA4/PC_petrol_Euro-4", description="SUMO emission class (HBEFA)"
    )
    limit_turn_speed: bool = Field(
        default=False,
        description="Let netconvert cap speeds on turning internal lanes (ours has no cap)",
    )
    length_tolerance_m: float = Field(
        default=0.01, gt=0, description="Geometry vs model length difference forced away [m]"
    )
    time_to_teleport_s: float = Field(
        default=300.0, description="SUMO --time-to-teleport [s] (<= 0 disables teleports)"
    )
    seed: int = Field(default=42, ge=0, description="SUMO random seed (Krauss dawdling)")


@dataclass(frozen=True)
class SumoExport:
    """Paths and checks of one export."""

    out_dir: Path
    net_file: Path
    routes_file: Path
    tls_file: Path
    config_file: Path
    report_file: Path
    report: dict[str, object]


# ---------------------------------------------------------------------------- binaries
def sumo_home(explicit: str | Path | None = None) -> Path:
    """SUMO_HOME: ``explicit`` if given, else the ``sumo`` package's (``eclipse-sumo``)."""
    if explicit:
        home = Path(explicit)
    else:
        try:
            import sumo
        except ImportError as err:
            raise SumoError(
                "SUMO not found: install the 'eclipse-sumo' package (pip install eclipse-sumo) "
                "or pass SUMO_HOME"
            ) from err
        home = Path(sumo.SUMO_HOME)
    if not (home / "bin").is_dir():
        raise SumoError(f"SUMO_HOME {home} has no bin/ directory")
    return home


def sumo_binary(name: str, home: str | Path | None = None) -> Path:
    """Path of a SUMO tool (``netconvert``, ``sumo``) under :func:`sumo_home`."""
    base = sumo_home(home) / "bin"
    for cand in (base / name, base / f"{name}.exe"):
        if cand.is_file():
            return cand
    raise SumoError(f"SUMO tool {name!r} not found in {base}")


# ---------------------------------------------------------------------------- XML builders
def _fmt(x: float) -> str:
    text = f"{x:.4f}".rstrip("0").rstrip(".")
    return "0" if text in ("", "-0") else text


def _write(path: Path, root: ET.Element) -> None:
    ET.indent(root)
    path.write_text(ET.tostring(root, encoding="unicode") + "\n", encoding="utf-8")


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
            f"{_fmt(cx + dx)},{_fmt(cy + dy)}" for dx, dy in ((-h, -h), (h, -h), (h, h), (-h, h))
        )
        ET.SubElement(
            root,
            "node",
            {
                "id": inter.id,
                "x": _fmt(cx),
                "y": _fmt(cy),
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
        ET.SubElement(root, "node", {"id": nid, "x": _fmt(x), "y": _fmt(y), "type": "dead_end"})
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
            "speed": _fmt(speed),
            "width": _fmt(cfg.lane_width_m),
            "spreadType": "center",
            "priority": "2" if seg.axis == Axis.HORIZONTAL else "1",
        }
        if forced_length_m and seg.id in forced_length_m:
            attrs["length"] = _fmt(forced_length_m[seg.id])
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
            attrs["length"] = _fmt(forced_length_m[m.index])
        ET.SubElement(root, "connection", attrs)
    return root


def routes_xml(net: Network, dem: Demand, scenario: Scenario, cfg: SumoExportConfig) -> ET.Element:
    """``<routes>``: one vehicle type (Krauss) and our demand, departures and routes unchanged.

    Every vehicle's ``speedFactor`` is its bundled driver's factor; the type's ``maxSpeed`` only
    caps far above the largest desired speed."""
    root = ET.Element("routes")
    veh = scenario.vehicle
    factors = driver_speed_factors(scenario.demand.seed, dem.n)
    max_speed = max(scenario.speed_limit_mps * 1.5, scenario.design.speed_mps)
    ET.SubElement(
        root,
        "vType",
        {
            "id": VTYPE_ID,
            "vClass": "passenger",
            "carFollowModel": "Krauss",
            "length": _fmt(veh.length_m),
            "width": _fmt(veh.width_m),
            "minGap": _fmt(cfg.min_gap_m),
            "accel": _fmt(cfg.accel_mps2),
            "decel": _fmt(cfg.decel_mps2),
            "sigma": _fmt(cfg.sigma),
            "tau": _fmt(cfg.tau_s),
            "maxSpeed": _fmt(max_speed),
            "speedFactor": "1",
            "speedDev": "0",
            "emissionClass": cfg.emission_class,
        },
    )
    for v in range(dem.n):
        route = [net.segments[int(s)].id for s in dem.routes[v] if s >= 0]
        el = ET.SubElement(
            root,
            "vehicle",
            {
                "id": str(v),
                "type": VTYPE_ID,
                "depart": f"{dem.arrival_s[v]:.3f}",
                "departLane": "0",
                "departPos": "base",
                "departSpeed": "max",
                "arrivalPos": "max",
                "speedFactor": f"{factors[v]:.6f}",
            },
        )
        ET.SubElement(el, "route", {"edges": " ".join(route)})
    return root


def baseline_plan(
    scenario: Scenario, plan_cache_dir: str | Path | None = None, *, tune: bool = True
) -> SignalPlan:
    """The bundled fixed-time baseline's plan (cycle, greens, offsets per intersection)."""
    return baseline_signal_plan(scenario, plan_cache_dir, tune=tune)


def _axes_state(axes: list[int]) -> object:
    def state(h: str, v: str) -> str:
        return "".join(h if a == int(Axis.HORIZONTAL) else v for a in axes)

    return state


def baseline_tl_logics(
    dsg: Design, plan: SignalPlan, link_axes: dict[str, list[int]]
) -> ET.Element:
    """``<additional>`` with one static program per intersection.

    ``link_axes[tls_id][i]`` is the axis (0 horizontal, 1 vertical) of the approach that SUMO link
    index ``i`` leaves from. Horizontal links are green in ``[0, G_h)`` of the local cycle, amber
    in ``[G_h, G_h + amber)``, all-red, then the vertical ones
    (:func:`simulator_bridge.signal_plan.plan_signal_timing`); ``offset`` = the time the
    horizontal green starts, which is SUMO's meaning of a static program's offset (phase 0
    starts at ``offset + k cycle``).
    """
    root = ET.Element("additional")
    y, ar = plan.amber_s, plan.all_red_s
    for inter in dsg.network.intersections:
        state = _axes_state(link_axes[inter.id])
        k = inter.index
        tl = ET.SubElement(
            root,
            "tlLogic",
            {
                "id": inter.id,
                "type": "static",
                "programID": BASELINE_PROGRAM,
                "offset": _fmt(float(plan.offsets_s[k]) % plan.cycle_s),
            },
        )
        phases = [
            (plan.green_h_s[k], state("G", "r")),  # type: ignore[operator]
            (y, state("y", "r")),  # type: ignore[operator]
            (ar, state("r", "r")),  # type: ignore[operator]
            (plan.green_v_s[k], state("r", "G")),  # type: ignore[operator]
            (y, state("r", "y")),  # type: ignore[operator]
            (ar, state("r", "r")),  # type: ignore[operator]
        ]
        for dur, st in phases:
            if dur > 0:
                ET.SubElement(tl, "phase", {"duration": _fmt(dur), "state": st})
    return root


def actuated_tl_logics(
    dsg: Design, scenario: Scenario, link_axes: dict[str, list[int]]
) -> ET.Element:
    """``<additional>`` with SUMO's gap-based ``actuated`` program per intersection.

    Parameters of :mod:`simulator_bridge.actuated`: green phases ``minDur = min_green_s``,
    ``maxDur = max_green_s``; ``max-gap = passage_s``; SUMO places its detectors
    ``detector-gap`` seconds of travel at the lane speed upstream of the stop line, so
    ``detector-gap = detector_distance_m / speed_limit`` puts them at our distance. Amber and
    all-red phases are fixed. Offset 0: both start with the horizontal green at t = 0.
    """
    a, b = scenario.actuated, scenario.baseline
    root = ET.Element("additional")
    gap_s = a.detector_distance_m / scenario.speed_limit_mps
    for inter in dsg.network.intersections:
        state = _axes_state(link_axes[inter.id])
        tl = ET.SubElement(
            root,
            "tlLogic",
            {"id": inter.id, "type": "actuated", "programID": ACTUATED_PROGRAM, "offset": "0"},
        )
        for key, val in (
            ("max-gap", _fmt(a.passage_s)),
            ("detector-gap", f"{gap_s:.6f}"),
            ("show-detectors", "false"),
            ("file", "NULL"),
        ):
            ET.SubElement(tl, "param", {"key": key, "value": val})
        green = {
            "duration": _fmt(a.min_green_s),
            "minDur": _fmt(a.min_green_s),
            "maxDur": _fmt(a.max_green_s),
        }
        for h, v, attrs in (
            ("G", "r", green),
            ("y", "r", {"duration": _fmt(b.amber_s)}),
            ("r", "r", {"duration": _fmt(b.all_red_s)}),
            ("r", "G", green),
            ("r", "y", {"duration": _fmt(b.amber_s)}),
            ("r", "r", {"duration": _fmt(b.all_red_s)}),
        ):
            if float(attrs["duration"]) > 0:
                ET.SubElement(tl, "phase", {**attrs, "state": state(h, v)})  # type: ignore[operator]
    return root


# ---------------------------------------------------------------------------- net reading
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


def _internal_chain(net_file: Path) -> dict[str, str]:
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
    for lane_id, nxt in _internal_chain(net_file).items():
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


# ---------------------------------------------------------------------------- export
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


def sumocfg_xml(
    scenario: Scenario, cfg: SumoExportConfig, additional: list[str], end_s: float
) -> ET.Element:
    """``.sumocfg``: files, step length, collision and teleport settings, emissions device."""
    root = ET.Element("configuration")

    def section(name: str, items: dict[str, str]) -> None:
        sec = ET.SubElement(root, name)
        for k, v in items.items():
            ET.SubElement(sec, k, {"value": v})

    files = {"net-file": f"{NET_PREFIX}.net.xml", "route-files": f"{NET_PREFIX}.rou.xml"}
    if additional:
        files["additional-files"] = ",".join(additional)
    section("input", files)
    section(
        "time",
        {"begin": "0", "end": _fmt(end_s), "step-length": _fmt(scenario.sim.dt_s)},
    )
    section(
        "processing",
        {
            "step-method.ballistic": "true",
            "collision.action": "warn",
            "collision.check-junctions": "true",
            "collision.mingap-factor": "0",
            "time-to-teleport": _fmt(cfg.time_to_teleport_s),
            "ignore-route-errors": "false",
        },
    )
    section("random_number", {"seed": str(cfg.seed)})
    section("emissions", {"device.emissions.probability": "1"})
    section("report", {"no-step-log": "true", "duration-log.statistics": "true"})
    return root


def export_scenario(
    scenario: Scenario,
    out_dir: str | Path,
    *,
    cfg: SumoExportConfig | None = None,
    demand: Demand | None = None,
    sumo_home_dir: str | Path | None = None,
    plan_cache_dir: str | Path | None = None,
    tune_baseline: bool = True,
) -> SumoExport:
    """Write the SUMO files of ``scenario`` to ``out_dir`` and build the net with netconvert.

    ``tune_baseline=False``: a missing baseline plan is not tuned (its program is not run)."""
    cfg = cfg or SumoExportConfig()
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    dsg = design(scenario)
    net = dsg.network
    dem = demand if demand is not None else generate_demand(net, scenario.demand)
    ext = entry_extension_m(scenario)
    _write(out / f"{NET_PREFIX}.nod.xml", nodes_xml(net, ext))
    v_lim = scenario.speed_limit_mps
    _write(out / f"{NET_PREFIX}.edg.xml", edges_xml(net, ext, cfg, None, v_lim))
    _write(out / f"{NET_PREFIX}.con.xml", connections_xml(net))
    net_file = run_netconvert(out, sumo_home_dir)
    geometric = length_report(net, net_file, ext)
    # Force lane lengths where the geometry differs from the model by more than the tolerance.
    seg_force = {
        str(s["segment"]): float(s["model_m"])
        for s in cast("list[dict[str, Any]]", geometric["segments"])
        if abs(float(s["diff_m"])) > cfg.length_tolerance_m
    }
    mv_force = {
        m_idx: net.movements[m_idx].length_m
        for m_idx, m in enumerate(cast("list[dict[str, Any]]", geometric["movements"]))
        if abs(float(m["diff_m"])) > cfg.length_tolerance_m
    }
    final = geometric
    if seg_force or mv_force:
        _write(out / f"{NET_PREFIX}.edg.xml", edges_xml(net, ext, cfg, seg_force, v_lim))
        _write(out / f"{NET_PREFIX}.con.xml", connections_xml(net, mv_force))
        net_file = run_netconvert(out, sumo_home_dir)
        final = length_report(net, net_file, ext)
    link_axes = final["link_axes"]
    assert isinstance(link_axes, dict)
    plan = baseline_plan(scenario, plan_cache_dir, tune=tune_baseline)
    tls_file = out / f"{NET_PREFIX}_{BASELINE_PROGRAM}.tls.xml"
    act_file = out / f"{NET_PREFIX}_{ACTUATED_PROGRAM}.tls.xml"
    _write(act_file, actuated_tl_logics(dsg, scenario, link_axes))
    _write(tls_file, baseline_tl_logics(dsg, plan, link_axes))
    routes_file = out / f"{NET_PREFIX}.rou.xml"
    _write(routes_file, routes_xml(net, dem, scenario, cfg))
    end_s = scenario.demand.duration_s + scenario.sim.drain_s
    config_file = out / f"{NET_PREFIX}.sumocfg"
    _write(config_file, sumocfg_xml(scenario, cfg, [act_file.name, tls_file.name], end_s))
    report: dict[str, object] = {
        "schema_version": 1,
        "scenario": scenario.name,
        "vehicles": dem.n,
        "entry_extension_m": ext,
        "config": json.loads(cfg.model_dump_json()),
        "geometry_vs_model": {
            "max_segment_diff_m": geometric["max_segment_diff_m"],
            "max_movement_diff_m": geometric["max_movement_diff_m"],
            "segments": geometric["segments"],
            "movements": geometric["movements"],
        },
        "forced_lengths": {
            "segments": seg_force,
            "movements": {
                f"{net.segments[net.movements[k].from_segment].id}->"
                f"{net.segments[net.movements[k].to_segment].id}": round(v, 4)
                for k, v in mv_force.items()
            },
        },
        "final": {
            "max_segment_diff_m": final["max_segment_diff_m"],
            "max_movement_diff_m": final["max_movement_diff_m"],
            "segments": final["segments"],
            "movements": final["movements"],
            "extra_connections": final["extra_connections"],
        },
        "tls": {
            "program": BASELINE_PROGRAM,
            "programs": [BASELINE_PROGRAM, ACTUATED_PROGRAM],
            "plan": json.loads(plan.model_dump_json()),
            "offsets_s": {
                i.id: round(float(plan.offsets_s[i.index]), 4) for i in net.intersections
            },
            "actuated": json.loads(scenario.actuated.model_dump_json()),
            "link_axes": link_axes,
        },
        "route_length_m": {
            "model_mean": round(float(np.mean(dem.route_length_m)), 4) if dem.n else None,
        },
        "movement_kinds": sorted({m.kind.name.lower() for m in net.movements}),
    }
    report_file = out / "export.json"
    report_file.write_text(json.dumps(report, indent=2) + "\n", encoding="utf-8")
    return SumoExport(
        out_dir=out,
        net_file=net_file,
        routes_file=routes_file,
        tls_file=tls_file,
        config_file=config_file,
        report_file=report_file,
        report=report,
    )


__all__ = [
    "ACTUATED_PROGRAM",
    "BASELINE_PROGRAM",
    "actuated_tl_logics",
    "MovementKind",
    "SumoError",
    "SumoExport",
    "SumoExportConfig",
    "baseline_tl_logics",
    "export_scenario",
    "read_net",
    "sumo_binary",
    "sumo_home",
]
