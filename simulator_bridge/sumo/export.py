"""Export a designed scenario to SUMO: plain XML network, demand, fixed-time programs, config.

Mapping of our grid (:mod:`agent.design.network`) onto SUMO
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
  :func:`simulator_bridge.plant.gipps.driver_speed_factors`) and the edges' speed is the
  scenario's
  ``speed_limit_mps``, so SUMO's desired speed ``speedFactor * limit`` equals the bundled
  ``V_n``.
* Programs: :func:`baseline_tl_logics` writes one static ``tlLogic`` per intersection
  (``programID="baseline"``) with the bundled baseline's plan
  (:func:`simulator_bridge.runs.tune_baseline.baseline_signal_plan`: the same cycle, greens and
  offsets), and :func:`actuated_tl_logics` one ``type="actuated"`` program
  (``programID="actuated"``) with the bundled actuated controller's parameters; both are in
  additional files loaded by the ``.sumocfg`` (the last loaded program, ``baseline``, is the
  active one; a run of ``actuated`` switches to it through TraCI).

Modules: :mod:`simulator_bridge.sumo.tools` (finding SUMO's binaries through the ``sumo`` Python
package, ``eclipse-sumo`` on PyPI, or an explicit ``sumo_home``; no path is hard-coded and no
environment variable is read), :mod:`simulator_bridge.sumo.config` (:class:`SumoExportConfig`),
:mod:`simulator_bridge.sumo.grid_net` (network XML, netconvert, length report),
:mod:`simulator_bridge.sumo.tls` (programs) and this one (demand, ``.sumocfg``, the export).
"""

from __future__ import annotations

import json
import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path
from typing import Any, cast

import numpy as np

from agent.design.network import Network
from agent.design.network_design import design
from agent.scenario.model import Scenario
from simulator_bridge.baselines.signal_plan import SignalPlan
from simulator_bridge.plant.demand import Demand, generate_demand
from simulator_bridge.plant.gipps import driver_speed_factors
from simulator_bridge.sumo.config import SumoExportConfig
from simulator_bridge.sumo.grid_net import (
    NET_PREFIX,
    connections_xml,
    edges_xml,
    entry_extension_m,
    length_report,
    nodes_xml,
    run_netconvert,
)
from simulator_bridge.sumo.tls import (
    ACTUATED_PROGRAM,
    BASELINE_PROGRAM,
    actuated_tl_logics,
    baseline_plan,
    baseline_tl_logics,
)
from simulator_bridge.sumo.tools import fmt_num, write_xml

VTYPE_ID = "kv2x_car"


@dataclass(frozen=True)
class SumoExport:
    """Paths and checks of one export."""

    out_dir: Path
    net_file: Path
    routes_file: Path
    #: The vehicle type alone (no vehicle): the route file of a run whose entry gate adds every
    #: vehicle itself (:class:`simulator_bridge.sumo.slots.SlotInsertion`), so that SUMO never
    #: loads a route-file vehicle in the step it departs, before it can be withdrawn.
    types_file: Path
    tls_file: Path
    config_file: Path
    report_file: Path
    report: dict[str, object]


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
            "length": fmt_num(veh.length_m),
            "width": fmt_num(veh.width_m),
            "minGap": fmt_num(cfg.min_gap_m),
            "accel": fmt_num(cfg.accel_mps2),
            "decel": fmt_num(cfg.decel_mps2),
            "sigma": fmt_num(cfg.sigma),
            "tau": fmt_num(cfg.tau_s),
            "maxSpeed": fmt_num(max_speed),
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
        {"begin": "0", "end": fmt_num(end_s), "step-length": fmt_num(scenario.sim.dt_s)},
    )
    section(
        "processing",
        {
            "step-method.ballistic": "true",
            "collision.action": "warn",
            "collision.check-junctions": "true",
            "collision.mingap-factor": "0",
            "time-to-teleport": fmt_num(cfg.time_to_teleport_s),
            "ignore-route-errors": "false",
        },
    )
    section("random_number", {"seed": str(cfg.seed)})
    section("emissions", {"device.emissions.probability": "1"})
    section("report", {"no-step-log": "true", "duration-log.statistics": "true"})
    return root


@dataclass(frozen=True)
class _BuiltNet:
    """The netconvert network of an export: its file, the length report of the plain
    geometry (``geometric``) and of the final net (``final``), and the lane lengths forced to
    the model's (segment id -> m, movement index -> m)."""

    net_file: Path
    geometric: dict[str, object]
    final: dict[str, object]
    seg_force: dict[str, float]
    mv_force: dict[int, float]


def _build_net(
    net: Network, out: Path, ext: float, cfg: SumoExportConfig, v_lim: float,
    sumo_home_dir: str | Path | None,
) -> _BuiltNet:
    """Write the plain XML network and run netconvert; where a lane's geometry differs from
    the model by more than the tolerance, force the model's lengths and run it again."""
    write_xml(out / f"{NET_PREFIX}.nod.xml", nodes_xml(net, ext))
    write_xml(out / f"{NET_PREFIX}.edg.xml", edges_xml(net, ext, cfg, None, v_lim))
    write_xml(out / f"{NET_PREFIX}.con.xml", connections_xml(net))
    net_file = run_netconvert(out, sumo_home_dir)
    geometric = length_report(net, net_file, ext)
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
        write_xml(out / f"{NET_PREFIX}.edg.xml", edges_xml(net, ext, cfg, seg_force, v_lim))
        write_xml(out / f"{NET_PREFIX}.con.xml", connections_xml(net, mv_force))
        net_file = run_netconvert(out, sumo_home_dir)
        final = length_report(net, net_file, ext)
    return _BuiltNet(net_file, geometric, final, seg_force, mv_force)


def export_scenario(
    scenario: Scenario,
    out_dir: str | Path,
    *,
    cfg: SumoExportConfig | None = None,
    demand: Demand | None = None,
    sumo_home_dir: str | Path | None = None,
    plan_cache_dir: str | Path | None = None,
    tune_baseline: bool = True,
    entry_link_m: float = 0.0,
) -> SumoExport:
    """Write the SUMO files of ``scenario`` to ``out_dir`` and build the net with netconvert.

    ``tune_baseline=False``: a missing baseline plan is not tuned (its program is not run).
    ``entry_link_m`` [m]: every entry edge is that much longer upstream and the run ends that
    link's free travel time at the design speed later (the in-process run's upstream entry
    link, ``demand.entry_link_length_m``, :func:`simulator_bridge.runs.simulate.run`): plain
    SUMO on the same road and duration as the bundled run (``bench/bench_sumo.py``); 0: SUMO's
    vehicles start at the network's entries, as every ``kv2x sumo`` run's do."""
    if not (math.isfinite(entry_link_m) and entry_link_m >= 0.0):
        raise ValueError(f"entry_link_m must be finite and >= 0, got {entry_link_m!r}")
    cfg = cfg or SumoExportConfig()
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    dsg = design(scenario)
    net = dsg.network
    dem = demand if demand is not None else generate_demand(net, scenario.demand)
    ext = entry_extension_m(scenario) + entry_link_m
    built = _build_net(net, out, ext, cfg, scenario.speed_limit_mps, sumo_home_dir)
    link_axes = built.final["link_axes"]
    assert isinstance(link_axes, dict)
    plan = baseline_plan(scenario, plan_cache_dir, tune=tune_baseline)
    tls_file = out / f"{NET_PREFIX}_{BASELINE_PROGRAM}.tls.xml"
    act_file = out / f"{NET_PREFIX}_{ACTUATED_PROGRAM}.tls.xml"
    write_xml(act_file, actuated_tl_logics(dsg, scenario, link_axes))
    write_xml(tls_file, baseline_tl_logics(dsg, plan, link_axes))
    routes_file = out / f"{NET_PREFIX}.rou.xml"
    routes = routes_xml(net, dem, scenario, cfg)
    write_xml(routes_file, routes)
    types_file = out / f"{NET_PREFIX}_types.rou.xml"
    types = ET.Element("routes")
    types.extend(routes.findall("vType"))
    write_xml(types_file, types)
    end_s = scenario.demand.duration_s + scenario.sim.drain_s + entry_link_m / dsg.speed_mps
    config_file = out / f"{NET_PREFIX}.sumocfg"
    write_xml(config_file, sumocfg_xml(scenario, cfg, [act_file.name, tls_file.name], end_s))
    report = _export_report(scenario, net, dem, cfg, ext, built, plan, link_axes)
    report_file = out / "export.json"
    report_file.write_text(json.dumps(report, indent=2) + "\n", encoding="utf-8")
    return SumoExport(
        out_dir=out,
        net_file=built.net_file,
        routes_file=routes_file,
        types_file=types_file,
        tls_file=tls_file,
        config_file=config_file,
        report_file=report_file,
        report=report,
    )


def _export_report(
    scenario: Scenario, net: Network, dem: Demand, cfg: SumoExportConfig, ext: float,
    built: _BuiltNet, plan: SignalPlan, link_axes: dict[str, Any],
) -> dict[str, object]:
    """``export.json``: the lengths of the geometry and of the final net against the model,
    the forced lengths, the programs and the demand."""
    geometric, final = built.geometric, built.final
    return {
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
            "segments": built.seg_force,
            "movements": {
                f"{net.segments[net.movements[k].from_segment].id}->"
                f"{net.segments[net.movements[k].to_segment].id}": round(v, 4)
                for k, v in built.mv_force.items()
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


__all__ = [
    "VTYPE_ID",
    "SumoExport",
    "export_scenario",
    "routes_xml",
    "sumocfg_xml",
]
