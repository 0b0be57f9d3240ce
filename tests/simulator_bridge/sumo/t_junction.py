"""The T-like priority junction the SUMO lane tests drive (built by netconvert), and one
libsumo run on it with the method's plant (:func:`t_junction_plant`).

Needs Eclipse SUMO (``eclipse-sumo``); callers are marked ``sumo``.
"""

from __future__ import annotations

import subprocess
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import TYPE_CHECKING, Any

from simulator_bridge.sumo.tools import sumo_binary

if TYPE_CHECKING:
    from agent.scenario.model import Scenario
    from infrastructure.roads.design import RoadDesign
    from simulator_bridge.sumo.net_plant import NetSumoPlant

T_EDGES = (("WC", "W", "C", 2, 2), ("CE", "C", "E", 1, 2), ("EC", "E", "C", 1, 2),
           ("CW", "C", "W", 1, 2), ("SC", "S", "C", 1, 1), ("CN", "C", "N", 1, 1))
"""Edges of the junction: id, from, to, lanes, priority (W->C two lanes, the others one)."""


def write_t_net(tmp: Path, junction_type: str = "priority", west_x_m: float = -100.0) -> Path:
    """Write the junction's nodes and edges into ``tmp`` (C of ``junction_type``, the W end at
    ``west_x_m``), run netconvert and return ``tmp/t.net.xml``."""
    (tmp / "t.nod.xml").write_text(
        f'<nodes><node id="C" x="0" y="0" type="{junction_type}"/>'
        '<node id="N" x="0" y="100" type="dead_end"/><node id="S" x="0" y="-100" type="dead_end"/>'
        f'<node id="E" x="100" y="0" type="dead_end"/><node id="W" x="{west_x_m:g}" y="0" '
        'type="dead_end"/></nodes>'
    )
    edges = "".join(
        f'<edge id="{i}" from="{a}" to="{b}" numLanes="{n}" priority="{p}"/>'
        for i, a, b, n, p in T_EDGES
    )
    (tmp / "t.edg.xml").write_text(f"<edges>{edges}</edges>")
    subprocess.run(
        [str(sumo_binary("netconvert")), "--node-files", "t.nod.xml", "--edge-files",
         "t.edg.xml", "--no-turnarounds", "true", "-o", "t.net.xml"],
        cwd=tmp, check=True, capture_output=True,
    )
    return tmp / "t.net.xml"


def t_net(tmp: Path) -> Path:
    """A priority junction C: the major road W-E (W->C two lanes, the others one), the minor
    road S->C and C->N (one lane each); built by netconvert from the nodes and edges here."""
    return write_t_net(tmp)


@contextmanager
def t_junction_plant(
    net: Path, scenario: Scenario, routes: dict[str, tuple[str, str]], gated: bool = False,
) -> Iterator[tuple[Any, RoadDesign, NetSumoPlant]]:
    """Start libsumo on ``net`` (step 0.1 s) with one vehicle per ``routes`` entry (name ->
    edge route, all departing at 0 s, SUMO's default type) and yield ``(libsumo, design,
    plant)``: the lane-level design of ``scenario`` on the net and an externally driven
    :class:`~simulator_bridge.sumo.net_plant.NetSumoPlant` (``gated``: its vehicles added by
    an entry gate); libsumo is closed on exit."""
    from kv2x.cli_design_net import net_design
    from simulator_bridge.sumo.net_plant import NetSumoPlant
    from simulator_bridge.sumo.plant import load_backend
    from simulator_bridge.sumo.scenario_demand import ScenarioVehicle, scenario_demand

    d = net_design(scenario, str(net), "lanes")
    vehicles = [ScenarioVehicle(name, 0.0, route, "DEFAULT_VEHTYPE")
                for name, route in routes.items()]
    dem, ids, bad = scenario_demand(d, vehicles, 0.0)
    assert bad == [] and ids == list(routes)
    mod = load_backend("libsumo")
    mod.start([str(sumo_binary("sumo")), "-n", str(net), "--step-length", "0.1",
               "--no-step-log", "true", "--no-warnings", "true"])
    try:
        plant = NetSumoPlant(mod, d, dem, 0.1, 8.0, gated=gated)
        plant.external_control = True
        yield mod, d, plant
    finally:
        mod.close()
