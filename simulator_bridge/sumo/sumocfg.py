"""Read a SUMO scenario (``.sumocfg``) as its author wrote it: network, demand, additional files.

Both forms SUMO reads are accepted: the modern ``<configuration>`` (or ``<sumoConfiguration>``)
with option sections (``<input><net-file value="..."/></input>``) and the old flat form whose
root is ``<c>`` and whose options may use SUMO's short names (``<net value="..."/>``, as in the
RiLSA examples' ``run.sumo.cfg``). File options are resolved against the configuration's
directory, as SUMO resolves them. A scenario is refused (:class:`SumocfgError`, one line naming
the file, the option and the cause) when the configuration or one of its input files does not
exist, when it names no network, or when its demand produces no vehicle in ``[begin, end)``
(:mod:`simulator_bridge.sumo.sumocfg_demand`).

Options that write files (``*-output``, ``log``, ...) and the GUI's are dropped: a run writes
its outputs to its own directory, never beside the scenario. The kept options are passed on to
SUMO unchanged (``step-length``, routing, teleport, random settings).
"""

from __future__ import annotations

import re
import xml.etree.ElementTree as ET
from collections.abc import Sequence
from pathlib import Path

from pydantic import BaseModel, ConfigDict

from simulator_bridge.sumo.sumocfg_demand import demand_in_window, open_xml, parse_time


class SumocfgError(ValueError):
    """The scenario cannot be run as given: the message names the file, option and cause."""


#: SUMO's short names and synonyms of the options read here -> the long name.
SYNONYMS: dict[str, str] = {
    "n": "net-file", "net": "net-file",
    "r": "route-files", "routes": "route-files",
    "a": "additional-files", "additional": "additional-files",
    "b": "begin", "e": "end",
    "c": "configuration-file",
    "w": "weight-files", "weights": "weight-files",
    "l": "log", "log-file": "log",
}
#: Options whose value is a file or a list of files (resolved against the config's folder).
FILE_OPTIONS = ("net-file", "route-files", "additional-files", "weight-files")
#: Option sections that are not passed on (GUI settings, outputs).
DROPPED_SECTIONS = ("gui_only", "output")
#: Options that are not passed on besides the dropped sections: outputs and logs (a run writes
#: its own), and the ones this reader sets itself.
_DROPPED_OPTION = re.compile(
    r"(.*-output(\..*)?|log|message-log|error-log|gui-settings-file|configuration-file"
    r"|net-file|route-files|additional-files|begin|end|save-configuration.*)$"
)


class SumoScenario(BaseModel):
    """A scenario as read from its ``.sumocfg``; every path absolute."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    config_file: Path
    """The ``.sumocfg`` read."""
    config_form: str
    """``configuration`` (sections) or ``c`` (the old flat form)."""
    net_file: Path
    route_files: tuple[Path, ...]
    additional_files: tuple[Path, ...]
    begin_s: float
    """Start of the run [s] (``--begin``, else the config's, else 0)."""
    end_s: float
    """End of the run [s] (``--end``, else the config's)."""
    step_length_s: float
    """SUMO's step [s] (the config's, else SUMO's default 1 s)."""
    options: tuple[tuple[str, str], ...]
    """The other options passed on to SUMO unchanged (name, value)."""
    dropped_options: tuple[str, ...]
    """Options of the config not passed on (outputs, GUI)."""
    vehicles_expected: float
    """Vehicles the demand inserts in ``[begin, end)`` (expected value for random flows)."""


def _raw_options(path: Path) -> tuple[str, list[tuple[str, str, str]]]:
    """The root tag and every option ``(section, name, value)`` of a config file."""
    try:
        root = ET.parse(path).getroot()
    except ET.ParseError as err:
        raise SumocfgError(f"--sumocfg {path}: not XML ({err})") from None
    form = "c" if root.tag == "c" else "configuration"
    if root.tag not in ("c", "configuration", "sumoConfiguration"):
        raise SumocfgError(
            f"--sumocfg {path}: root element <{root.tag}>, expected <configuration>, "
            "<sumoConfiguration> or <c>"
        )
    out: list[tuple[str, str, str]] = []

    def take(section: str, el: ET.Element) -> None:
        val = el.attrib.get("value", el.attrib.get("v", (el.text or "").strip()))
        out.append((section, SYNONYMS.get(el.tag, el.tag), val))

    for child in root:
        if not isinstance(child.tag, str):  # comments
            continue
        if len(child) and "value" not in child.attrib:  # a section
            for el in child:
                if isinstance(el.tag, str):
                    take(child.tag, el)
        else:
            take("", child)
    return form, out


def split_files(value: str) -> list[str]:
    """A SUMO file list (comma or blank separated) as its items."""
    return [v for v in re.split(r"[,\s]+", value.strip()) if v]


def _time(name: str, value: str, who: str) -> float:
    try:
        return parse_time(value)
    except ValueError:
        raise SumocfgError(f"{who}: option {name}={value!r} is not a time") from None


def read_sumocfg(
    path: str | Path, begin_s: float | None = None, end_s: float | None = None,
    *, label: str | None = None,
) -> SumoScenario:
    """Read ``path`` (see the module docstring); ``begin_s``/``end_s`` override the config's.
    Raises :class:`SumocfgError` for a scenario that cannot run as given; its message starts
    with ``label`` (default ``--sumocfg PATH``: what the user typed)."""
    cfg = Path(path).expanduser().resolve()
    if not cfg.is_file():
        raise SumocfgError(f"--sumocfg {path}: no such file")
    who = label or f"--sumocfg {cfg}"
    form, raw = _raw_options(cfg)
    base = cfg.parent
    files: dict[str, list[Path]] = {k: [] for k in FILE_OPTIONS}
    values: dict[str, str] = {}
    kept: list[tuple[str, str]] = []
    dropped: list[str] = []
    for section, name, val in raw:
        if name in FILE_OPTIONS:
            for item in split_files(val):
                p = Path(item).expanduser()
                files[name].append(p if p.is_absolute() else base / p)
        if name in ("begin", "end", "step-length"):
            values[name] = val
        if section in DROPPED_SECTIONS or _DROPPED_OPTION.match(name):
            if name not in FILE_OPTIONS and name not in ("begin", "end"):
                dropped.append(name)
            continue
        kept.append((name, val))
    if not files["net-file"]:
        raise SumocfgError(f"{who}: names no network (no net-file option)")
    if len(files["net-file"]) > 1:
        raise SumocfgError(f"{who}: net-file names {len(files['net-file'])} files")
    for name in FILE_OPTIONS:
        for p in files[name]:
            if not p.is_file():
                raise SumocfgError(f"{who}: {name} {p}: no such file")
    b = begin_s if begin_s is not None else (
        _time("begin", values["begin"], who) if "begin" in values else 0.0)
    if end_s is not None:
        e = end_s
    elif "end" in values:
        e = _time("end", values["end"], who)
    else:
        raise SumocfgError(f"{who}: no end time in the config: pass --end S")
    if not e > b:
        raise SumocfgError(f"{who}: end {e:g} s must be after begin {b:g} s")
    step = _time("step-length", values["step-length"], who) if "step-length" in values else 1.0
    if not step > 0:
        raise SumocfgError(f"{who}: step-length {step:g} s must be > 0")
    demand = tuple(files["route-files"]) + tuple(files["additional-files"])
    try:
        n_veh = demand_in_window(demand, b, e)
    except ValueError as err:
        raise SumocfgError(f"{who}: {err}") from None
    if n_veh <= 0:
        names = ", ".join(p.name for p in demand) or "none"
        raise SumocfgError(
            f"{who}: its demand (route and additional files: {names}) produces no "
            f"vehicle in [{b:g}, {e:g}) s"
        )
    return SumoScenario(
        config_file=cfg, config_form=form, net_file=files["net-file"][0],
        route_files=tuple(files["route-files"]),
        additional_files=tuple(files["additional-files"]),
        begin_s=float(b), end_s=float(e), step_length_s=float(step), options=tuple(kept),
        dropped_options=tuple(dropped), vehicles_expected=round(float(n_veh), 3),
    )


def write_sumocfg(
    path: Path, net: Path, routes: Sequence[Path], additional: Sequence[Path],
    begin_s: float | None, end_s: float | None,
) -> Path:
    """Write a modern ``<configuration>`` at ``path`` naming the given files (absolute paths)
    and the run window: the scenario of ``kv2x sumo run --net NET --routes R --additional A``,
    which then runs as ``--sumocfg`` does (and opens in ``sumo-gui -c``)."""
    root = ET.Element("configuration")
    inp = ET.SubElement(root, "input")
    ET.SubElement(inp, "net-file", value=str(net.resolve()))
    if routes:
        ET.SubElement(inp, "route-files", value=",".join(str(p.resolve()) for p in routes))
    if additional:
        ET.SubElement(inp, "additional-files",
                      value=",".join(str(p.resolve()) for p in additional))
    if begin_s is not None or end_s is not None:
        tm = ET.SubElement(root, "time")
        if begin_s is not None:
            ET.SubElement(tm, "begin", value=repr(float(begin_s)))
        if end_s is not None:
            ET.SubElement(tm, "end", value=repr(float(end_s)))
    ET.indent(root)
    path.parent.mkdir(parents=True, exist_ok=True)
    ET.ElementTree(root).write(path, encoding="utf-8", xml_declaration=True)
    return path


__all__ = ["SumoScenario", "SumocfgError", "open_xml", "parse_time", "read_sumocfg",
           "split_files", "write_sumocfg"]
