"""One run of a SUMO scenario as given (:mod:`simulator_bridge.sumo.sumocfg`) under a signal
program set, with SUMO's own drivers, and its metrics.

The run is the ``sumo`` binary on the scenario's network, route and additional files (an
additional file that writes outputs is copied into the run's folder with its output paths
redirected there, so nothing is written beside the scenario), its kept options, and these
outputs: trip information of every vehicle (``--tripinfo-output`` with the unfinished and the
undeparted ones), SUMO's emissions device (HBEFA fuel), SUMO's SSM device
(:mod:`simulator_bridge.sumo.ssm`), the statistics file (teleports, collisions with junctions
checked) and edge data (time loss per edge, summed per signalised junction).

**Boundary** (the same for every controller): every vehicle the demand inserts, or tries to
insert, in ``[begin, end)``. Its delay is SUMO's ``timeLoss`` (time lost against driving at its
desired speed, the speed limit times its speed factor) plus its ``departDelay`` (the wait
before insertion: a queue outside the network is not a gain), up to its arrival or to ``end``.
"""

from __future__ import annotations

import functools
import math
import subprocess
import time
import xml.etree.ElementTree as ET
from pathlib import Path

from simulator_bridge.sumo.ssm import read_ssm, ssm_options
from simulator_bridge.sumo.sumocfg import SumoScenario
from simulator_bridge.sumo.sumocfg_demand import open_xml
from simulator_bridge.sumo.tools import SumoError, fmt_num, sumo_binary, write_xml

#: Attributes of additional-file elements that name an output file.
OUTPUT_ATTRIBUTES = ("file", "dest")


def redirect_outputs(sc: SumoScenario, run_dir: Path) -> list[Path]:
    """The scenario's additional files, with every one that writes an output replaced by a copy
    in ``run_dir/inputs`` whose output paths point into ``run_dir``."""
    out: list[Path] = []
    for i, path in enumerate(sc.additional_files):
        with open_xml(path) as fh:
            tree = ET.parse(fh)
        hits = [el for el in tree.iter() if any(a in el.attrib for a in OUTPUT_ATTRIBUTES)]
        if not hits:
            out.append(path)
            continue
        for el in hits:
            for a in OUTPUT_ATTRIBUTES:
                if a in el.attrib:
                    el.attrib[a] = str(run_dir / f"scenario_{Path(el.attrib[a]).name}")
        copy = run_dir / "inputs" / f"{i}_{path.name.removesuffix('.gz')}"
        copy.parent.mkdir(parents=True, exist_ok=True)
        write_xml(copy, tree.getroot())
        out.append(copy)
    return out


def edge_data_file(run_dir: Path, sc: SumoScenario) -> tuple[Path, Path]:
    """An additional file asking SUMO for edge data over ``sc``'s window (written under
    ``run_dir/inputs``) and the data file it will write: the delay per junction."""
    add = run_dir / "inputs" / "kv2x_edgedata.add.xml"
    data = run_dir / "edgedata.xml"
    root = ET.Element("additional")
    ET.SubElement(root, "edgeData", id="kv2x", file=str(data), begin=fmt_num(sc.begin_s),
                  end=fmt_num(sc.end_s), excludeEmpty="true")
    add.parent.mkdir(parents=True, exist_ok=True)
    write_xml(add, root)
    return add, data


def sumo_command(
    sc: SumoScenario, additional: list[Path], run_dir: Path, *, home: str | None,
    vehroutes: bool = False,
) -> list[str]:
    """The ``sumo`` command line of one run (see the module docstring)."""
    cmd = [str(sumo_binary("sumo", home)), "-n", str(sc.net_file)]
    if sc.route_files:
        cmd += ["-r", ",".join(str(p) for p in sc.route_files)]
    if additional:
        cmd += ["-a", ",".join(str(p) for p in additional)]
    ours = [
        "--begin", fmt_num(sc.begin_s), "--end", fmt_num(sc.end_s),
        "--tripinfo-output", str(run_dir / "tripinfo.xml"),
        "--tripinfo-output.write-unfinished", "true",
        "--tripinfo-output.write-undeparted", "true",
        "--device.emissions.probability", "1",
        "--statistic-output", str(run_dir / "statistics.xml"),
        "--collision.action", "warn", "--collision.check-junctions", "true",
        "--no-step-log", "true", "--log", str(run_dir / "sumo.log"),
        *ssm_options(run_dir / "ssm.xml"),
    ]
    # the scenario's own options, except those the measurement sets itself (SUMO refuses an
    # option given twice)
    taken = {o[2:] for o in ours if o.startswith("--")}
    for name, val in sc.options:
        if name not in taken:
            cmd += [f"--{name}", val]
    cmd += ours
    if vehroutes:
        cmd += ["--vehroute-output", str(run_dir / "vehroutes.xml"),
                "--vehroute-output.write-unfinished", "true"]
    return cmd


def run_scenario(
    sc: SumoScenario, programs: list[Path], run_dir: Path, *, home: str | None = None,
    vehroutes: bool = False,
) -> dict[str, object]:
    """Run ``sc`` with the additional ``programs`` loaded after its own files (the last program
    loaded for a signal is the one SUMO runs); the metrics of :func:`read_metrics`."""
    run_dir = run_dir.resolve()
    run_dir.mkdir(parents=True, exist_ok=True)
    edge_add, edge_data = edge_data_file(run_dir, sc)
    adds = [*redirect_outputs(sc, run_dir), *programs, edge_add]
    cmd = sumo_command(sc, adds, run_dir, home=home, vehroutes=vehroutes)
    t0 = time.perf_counter()
    proc = subprocess.run(cmd, capture_output=True, text=True, check=False)
    wall = time.perf_counter() - t0
    if proc.returncode != 0:
        log = (run_dir / "sumo.log")
        text = log.read_text(errors="replace") if log.is_file() else proc.stderr
        tail = " | ".join(text.strip().splitlines()[-3:])
        raise SumoError(f"sumo failed on {sc.config_file} (exit {proc.returncode}): {tail}")
    out = read_metrics(run_dir, sc)
    out["junction_delay_s"] = junction_delays(edge_data, sc.net_file)
    out["wall_s"] = round(wall, 3)
    out["sumo_command"] = " ".join(cmd)
    return out


@functools.lru_cache(maxsize=4)
def _edge_ends(net_file: Path, mtime_ns: int, size: int) -> tuple[dict[str, str], frozenset[str]]:
    """Each normal edge's end junction and the signalised junctions of ``net_file`` (read once
    per file version: every baseline run of a scenario asks for the same network)."""
    del mtime_ns, size  # the cache key: a changed file is read again
    to_node: dict[str, str] = {}
    signals: set[str] = set()
    with open_xml(net_file) as fh:
        for _ev, el in ET.iterparse(fh, events=("end",)):
            if el.tag == "edge" and el.attrib.get("function") != "internal":
                to_node[el.attrib["id"]] = el.attrib.get("to", "")
                el.clear()
            elif el.tag == "junction":
                if el.attrib.get("type", "").startswith("traffic_light"):
                    signals.add(el.attrib["id"])
                el.clear()
    return to_node, frozenset(signals)


def _f(el: ET.Element, name: str) -> float:
    try:
        return float(el.attrib.get(name, "nan"))
    except ValueError:
        return math.nan


def read_metrics(run_dir: Path, sc: SumoScenario) -> dict[str, object]:
    """Delay, fuel, teleports, collisions and SSM conflicts of a finished run (module
    docstring for the boundary)."""
    delay: list[float] = []
    length_m = 0.0
    fuel_done: list[float] = []
    fuel_all = 0.0
    arrived = unfinished = undeparted = 0
    for _ev, el in ET.iterparse(run_dir / "tripinfo.xml", events=("end",)):
        if el.tag != "tripinfo":
            continue
        dep, arr = _f(el, "depart"), _f(el, "arrival")
        wait = max(_f(el, "departDelay"), 0.0)
        loss = _f(el, "timeLoss")
        if dep < 0:  # never inserted: waited from its planned departure to the end
            undeparted += 1
            delay.append(wait)
            el.clear()
            continue
        delay.append(wait + (loss if math.isfinite(loss) else 0.0))
        rl = _f(el, "routeLength")
        length_m += rl if math.isfinite(rl) and rl > 0 else 0.0
        em = el.find("emissions")
        fuel = float(em.attrib.get("fuel_abs", "nan")) / 1000.0 if em is not None else math.nan
        if math.isfinite(fuel):
            fuel_all += fuel
        if arr >= 0:
            arrived += 1
            if math.isfinite(fuel):
                fuel_done.append(fuel)
        else:
            unfinished += 1
        el.clear()
    stats = ET.parse(run_dir / "statistics.xml").getroot()
    tele = stats.find("teleports")
    safety = stats.find("safety")
    n = len(delay)

    def r(x: float, nd: int = 3) -> float | None:
        return round(x, nd) if math.isfinite(x) else None

    return {
        "vehicles_counted": n,
        "vehicles_arrived": arrived,
        "vehicles_unfinished": unfinished,
        "vehicles_undeparted": undeparted,
        "delay_s_mean": r(sum(delay) / n) if n else None,
        "delay_s_total": r(sum(delay), 1),
        "delay_s_per_km_mean": r(sum(delay) / (length_m / 1000.0)) if length_m > 0 else None,
        "distance_km_total": r(length_m / 1000.0),
        "sumo_fuel_g_mean": r(sum(fuel_done) / len(fuel_done), 4) if fuel_done else None,
        "sumo_fuel_g_total": r(fuel_all, 2),
        "fuel_g_mean": r(sum(fuel_done) / len(fuel_done), 4) if fuel_done else None,
        "teleports": int(tele.attrib.get("total", "0")) if tele is not None else None,
        "teleports_by_cause": {k: int(v) for k, v in tele.attrib.items() if k != "total"}
        if tele is not None else {},
        "collisions": int(safety.attrib.get("collisions", "0")) if safety is not None else None,
        "emergency_stops": int(safety.attrib.get("emergencyStops", "0"))
        if safety is not None else None,
        "sumo_ssm": read_ssm(run_dir / "ssm.xml"),
        "plant": "sumo",
    }


def junction_delays(edge_data: Path, net_file: Path) -> dict[str, float]:
    """Time loss [s, summed over vehicles] on the edges entering each signalised junction."""
    st = net_file.stat()
    to_node, signals = _edge_ends(net_file.resolve(), st.st_mtime_ns, st.st_size)
    if not edge_data.is_file():
        return {}
    out: dict[str, float] = {}
    for _ev, el in ET.iterparse(edge_data, events=("end",)):
        if el.tag == "edge":
            node = to_node.get(el.attrib.get("id", ""), "")
            if node in signals:
                loss = _f(el, "timeLoss")
                if math.isfinite(loss):
                    out[node] = out.get(node, 0.0) + loss
            el.clear()
    return {k: round(v, 1) for k, v in sorted(out.items())}


__all__ = ["OUTPUT_ATTRIBUTES", "edge_data_file", "junction_delays", "read_metrics",
           "redirect_outputs", "run_scenario", "sumo_command"]
