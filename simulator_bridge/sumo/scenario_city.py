"""The city scenario of issue 23: the eclipse-sumo wheel's city network
(``tools/game/DRT/osm.net.xml``: about 1,900 edges, 20 signalised junctions) with its signals
on and a stated random demand.

The wheel's own ``game/DRT.sumocfg`` switches the lights off (``tls.all-off``) and carries a
single trip, so it is no test of a signal baseline. :func:`build_city_scenario` writes a
``.sumocfg`` of its own: the network as shipped (referred to where the wheel has it, not
copied), its signal programs as netconvert wrote them (SUMO runs a network's programs unless
told otherwise), and a demand made by SUMO's ``randomTrips.py`` (``--period``, ``--seed``,
``--end``; routes validated by ``duarouter``: ``--validate``), every vehicle a passenger car of
SUMO's default type. Nothing else is set: SUMO's defaults (1 s steps, its teleport rule).

The files are regenerated deterministically from the seed (randomTrips' and duarouter's
output depends only on the network and the options), so they are not committed:
``python bench/city_scenario.py OUT`` writes them.
"""

from __future__ import annotations

import os
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

from pydantic import BaseModel, ConfigDict, Field

from simulator_bridge.sumo.tools import SumoError, fmt_num, sumo_home, write_xml

#: The city network inside the wheel's SUMO_HOME.
CITY_NET = Path("tools") / "game" / "DRT" / "osm.net.xml"
#: The scenario's file names in its folder.
CONFIG_NAME = "city.sumocfg"
ROUTES_NAME = "city.rou.xml"
TRIPS_NAME = "city.trips.xml"


class CityDemand(BaseModel):
    """The demand of the city scenario: ``randomTrips.py``'s options."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    period_s: float = Field(default=1.5, gt=0.0)
    """One trip every ``period_s`` [s] over the whole network (``--period``)."""
    seed: int = Field(default=7, ge=0)
    """randomTrips' random seed (``--seed``)."""
    end_s: float = Field(default=900.0, gt=0.0)
    """Trips depart in [0, ``end_s``) [s] (``--end``); also the scenario's end."""


def city_net(home: str | Path | None = None) -> Path:
    """The city network of the wheel (or of ``home``); :class:`SumoError` if it is missing."""
    net = sumo_home(home) / CITY_NET
    if not net.is_file():
        raise SumoError(f"city network {net}: no such file (the eclipse-sumo wheel ships it)")
    return net


def random_trips_command(net: Path, demand: CityDemand, out_dir: Path,
                         home: str | Path | None = None) -> list[str]:
    """The ``randomTrips.py`` command line writing the trips and validated routes."""
    tool = sumo_home(home) / "tools" / "randomTrips.py"
    return [
        sys.executable, str(tool), "-n", str(net),
        "--period", fmt_num(demand.period_s), "--seed", str(demand.seed),
        "--begin", "0", "--end", fmt_num(demand.end_s), "--validate",
        "-o", str(out_dir / TRIPS_NAME), "-r", str(out_dir / ROUTES_NAME),
    ]


def write_city_config(out_dir: Path, net: Path, end_s: float) -> Path:
    """The ``.sumocfg``: the network, the routes, [0, ``end_s``); signals as the network has
    them."""
    root = ET.Element("configuration")
    inp = ET.SubElement(root, "input")
    ET.SubElement(inp, "net-file", value=str(net))
    ET.SubElement(inp, "route-files", value=ROUTES_NAME)
    tim = ET.SubElement(root, "time")
    ET.SubElement(tim, "begin", value="0")
    ET.SubElement(tim, "end", value=fmt_num(end_s))
    cfg = out_dir / CONFIG_NAME
    write_xml(cfg, root)
    return cfg


def build_city_scenario(out_dir: str | Path, demand: CityDemand | None = None,
                        home: str | Path | None = None) -> Path:
    """Write the city scenario into ``out_dir`` (module docstring); its ``.sumocfg``.
    Raises :class:`SumoError` when randomTrips or duarouter fails or routes no vehicle."""
    demand = demand or CityDemand()
    out = Path(out_dir).expanduser().resolve()
    out.mkdir(parents=True, exist_ok=True)
    net = city_net(home)
    env = {**os.environ, "SUMO_HOME": str(sumo_home(home))}
    cmd = random_trips_command(net, demand, out, home)
    proc = subprocess.run(cmd, cwd=out, env=env, capture_output=True, text=True, check=False)
    routes = out / ROUTES_NAME
    if proc.returncode != 0 or not routes.is_file():
        tail = " | ".join((proc.stderr or proc.stdout).strip().splitlines()[-3:])
        raise SumoError(f"randomTrips.py failed (exit {proc.returncode}): {tail}")
    n = sum(1 for _ev, el in ET.iterparse(routes) if el.tag == "vehicle")
    if n == 0:
        raise SumoError(f"randomTrips.py routed no vehicle into {routes} "
                        f"(period {demand.period_s:g} s, end {demand.end_s:g} s)")
    return write_city_config(out, net, demand.end_s)


__all__ = ["CITY_NET", "CONFIG_NAME", "ROUTES_NAME", "TRIPS_NAME", "CityDemand",
           "build_city_scenario", "city_net", "random_trips_command", "write_city_config"]
