"""The signal programs of a SUMO scenario and the baselines built from them.

* :func:`scenario_programs`: every ``<tlLogic>`` of the network and of the additional files, in
  SUMO's load order (network first, then the additional files in their order); the program
  loaded last for a signal is the one SUMO runs.
* :func:`manual_programs`: programs written for a human player (the game scenarios'
  ``programID="manual"``, greens of 10,000 s): any phase of at least
  :data:`MANUAL_PHASE_S`. Such programs are not a baseline.
* :func:`write_actuated`: SUMO's actuated control on the scenario's phase structure (the
  active program's phases; greens get netconvert's actuated defaults, ``minDur`` 5 s and
  ``maxDur`` 50 s; SUMO places its own detectors for an actuated program without any).
* :func:`write_fixed`: the active programs with every manual green cut to
  :data:`FIXED_GREEN_S` (the fallback of signals the retiming leaves out).
* :func:`retime`: SUMO's ``tlsCycleAdaptation.py`` (Webster's cycle and greens from the
  flows of the given routes) and ``tlsCoordinator.py`` (offsets along the main flows).
"""

from __future__ import annotations

import os
import subprocess
import sys
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

from simulator_bridge.sumo.sumocfg import SumoScenario
from simulator_bridge.sumo.sumocfg_demand import open_xml
from simulator_bridge.sumo.tools import SumoError, fmt_num, sumo_home, write_xml

#: A phase this long [s] or longer marks a program switched by hand, not a signal plan.
MANUAL_PHASE_S = 1000.0
#: Actuated greens: netconvert's defaults for ``--tls.default-type actuated`` [s].
ACTUATED_MIN_S = 5.0
ACTUATED_MAX_S = 50.0
#: Green of a manual phase in the fixed fallback [s].
FIXED_GREEN_S = 30.0
#: Program ids written here.
ACTUATED_ID = "kv2x_actuated"
FIXED_ID = "kv2x_fixed"
RETIMED_ID = "kv2x_retimed"


@dataclass(frozen=True)
class Phase:
    """One phase: duration [s] and SUMO's signal state string (kept inside the bridge)."""

    duration_s: float
    state: str

    @property
    def green(self) -> bool:
        """A phase that gives some link green and none yellow."""
        return any(c in "Gg" for c in self.state) and not any(c in "yY" for c in self.state)


@dataclass(frozen=True)
class Program:
    """A ``<tlLogic>`` as loaded: signal, program id, type, offset [s], phases, source file."""

    tls_id: str
    program_id: str
    type: str
    offset_s: float
    phases: tuple[Phase, ...]
    source: Path

    @property
    def manual(self) -> bool:
        """Written for a human player: a phase of :data:`MANUAL_PHASE_S` or more."""
        return any(p.duration_s >= MANUAL_PHASE_S for p in self.phases)


def _programs_in(path: Path) -> list[Program]:
    out: list[Program] = []
    try:
        with open_xml(path) as fh:
            for _ev, el in ET.iterparse(fh, events=("end",)):
                if el.tag == "tlLogic" and len(el):
                    phases = tuple(
                        Phase(float(ph.attrib.get("duration", "0")), ph.attrib.get("state", ""))
                        for ph in el.iter("phase")
                    )
                    if phases:
                        out.append(Program(
                            el.attrib["id"], el.attrib.get("programID", "0"),
                            el.attrib.get("type", "static"),
                            float(el.attrib.get("offset", "0") or 0), phases, path,
                        ))
                    el.clear()
                elif el.tag in ("edge", "junction", "connection"):
                    el.clear()
    except ET.ParseError as err:
        raise SumoError(f"{path}: not XML ({err})") from None
    return out


def scenario_programs(sc: SumoScenario) -> list[Program]:
    """Every signal program of the scenario in SUMO's load order (see the module docstring)."""
    progs = _programs_in(sc.net_file)
    for f in sc.additional_files:
        progs.extend(_programs_in(f))
    return progs


def active_programs(progs: list[Program]) -> dict[str, Program]:
    """Per signal, the program SUMO runs: the one loaded last."""
    out: dict[str, Program] = {}
    for p in progs:
        out[p.tls_id] = p
    return out


def manual_programs(progs: list[Program]) -> list[str]:
    """``tls:programID`` of every active program written for a human player."""
    return [f"{p.tls_id}:{p.program_id}" for p in active_programs(progs).values() if p.manual]


def _write(path: Path, progs: list[tuple[Program, str, str, list[dict[str, str]]]]) -> Path:
    root = ET.Element("additional")
    for base, pid, typ, phases in progs:
        tl = ET.SubElement(root, "tlLogic", id=base.tls_id, type=typ, programID=pid,
                           offset=fmt_num(base.offset_s))
        for ph in phases:
            ET.SubElement(tl, "phase", ph)
    path.parent.mkdir(parents=True, exist_ok=True)
    write_xml(path, root)
    return path


def write_actuated(progs: list[Program], path: Path) -> Path:
    """SUMO's actuated control on every signal's active phase structure (module docstring)."""
    rows = []
    for p in active_programs(progs).values():
        phases = []
        for ph in p.phases:
            if ph.green:
                dur = min(max(ph.duration_s, ACTUATED_MIN_S), ACTUATED_MAX_S)
                phases.append({"duration": fmt_num(dur), "state": ph.state,
                               "minDur": fmt_num(ACTUATED_MIN_S),
                               "maxDur": fmt_num(ACTUATED_MAX_S)})
            else:
                phases.append({"duration": fmt_num(min(ph.duration_s, FIXED_GREEN_S)),
                               "state": ph.state})
        rows.append((p, ACTUATED_ID, "actuated", phases))
    return _write(path, rows)


def write_fixed(progs: list[Program], path: Path) -> Path:
    """The active programs, static, with manual phases cut to :data:`FIXED_GREEN_S`."""
    rows = []
    for p in active_programs(progs).values():
        phases = [{"duration": fmt_num(min(ph.duration_s, FIXED_GREEN_S) if p.manual
                                       else ph.duration_s), "state": ph.state}
                  for ph in p.phases]
        rows.append((p, FIXED_ID, "static", phases))
    return _write(path, rows)


def _tool(script: str, args: list[str], cwd: Path, home: str | None) -> str:
    tools = sumo_home(home) / "tools"
    env = {**os.environ, "SUMO_HOME": str(sumo_home(home))}
    cmd = [sys.executable, str(tools / script), *args]
    proc = subprocess.run(cmd, cwd=cwd, env=env, capture_output=True, text=True, check=False)
    if proc.returncode != 0:
        tail = (proc.stderr or proc.stdout).strip().splitlines()[-3:]
        raise SumoError(f"{script} failed (exit {proc.returncode}): {' | '.join(tail)}")
    return proc.stdout


def _offsets_in(path: Path) -> list[str]:
    """Signals whose offset ``path`` (``tlsCoordinator.py``'s output) sets."""
    return [el.attrib.get("id", "") for el in ET.parse(path).getroot().iter("tlLogic")]


def retime(sc: SumoScenario, routes: Path, out_dir: Path, home: str | None = None,
           ) -> tuple[list[Path], dict[str, object]]:
    """Programs retimed for the demand of ``routes`` (vehicles with their routes, e.g. SUMO's
    ``--vehroute-output``): ``tlsCycleAdaptation.py`` on the network's programs, then
    ``tlsCoordinator.py`` for their offsets. The files to load (in order) and what they hold."""
    cycle = out_dir / "retimed_cycle.add.xml"
    coord = out_dir / "retimed_offsets.add.xml"
    _tool("tlsCycleAdaptation.py", [
        "-n", str(sc.net_file), "-r", str(routes), "-o", str(cycle),
        "-b", fmt_num(sc.begin_s), "-p", RETIMED_ID,
    ], out_dir, home)
    retimed = _programs_in(cycle)
    files = [cycle]
    info: dict[str, object] = {"tls_retimed": sorted({p.tls_id for p in retimed}),
                               "cycle_s": {p.tls_id: round(sum(ph.duration_s for ph in p.phases),
                                                           1) for p in retimed}}
    if retimed:
        try:
            _tool("tlsCoordinator.py", [
                "-n", str(sc.net_file), "-r", str(routes), "-a", str(cycle), "-o", str(coord),
            ], out_dir, home)
            files.append(coord)
            n_off = len(_offsets_in(coord))
            info["offsets"] = (f"tlsCoordinator.py: {n_off} signals" if n_off
                               else "tlsCoordinator.py: no coordinated pair")
        except SumoError as err:  # no coordinated pair (a single signal): cycles alone
            info["offsets"] = f"none ({err})"
    return files, info


__all__ = [
    "ACTUATED_ID", "FIXED_ID", "MANUAL_PHASE_S", "RETIMED_ID", "Phase", "Program",
    "active_programs", "manual_programs", "retime", "scenario_programs", "write_actuated",
    "write_fixed",
]
