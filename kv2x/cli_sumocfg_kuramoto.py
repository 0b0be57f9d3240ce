"""``kv2x sumo run --sumocfg FILE --controller kuramoto|aim|both|all``: the method (or the
reservation competitor ``aim``) on a SUMO scenario's own vehicles, where the ``--net`` path can
drive them (:mod:`simulator_bridge.sumo.scenario_kuramoto`). ``aim`` drives the same vehicles
on the same designed lane-level graph (its conflict zones come from it), so where the design
refuses the network ``aim`` does not run either, for the same reasons.

Steps: the network's blockers (multi-lane roads); SUMO's expansion of the demand (the actuated
baseline's run: planned departures and routes of every vehicle,
:func:`simulator_bridge.sumo.scenario_demand.scenario_vehicles`); one vehicle type; the design
of ``kv2x design --net`` (:func:`kv2x.cli_design_net.net_design`, the design values of
:data:`DESIGN_SCENARIO`, ``paper-safe``: g = 1 s, so that no crossing pair keeps less; the
paper's lambda = 20 m leaves a phased pair 0.14 s on a SUMO junction's zones; a network with
lanes whose speed limit is below the slowest wave those values can run is refused with every
such lane counted: :func:`~simulator_bridge.sumo.scenario_kuramoto.speed_blocker`); every route
on the designed graph; then :func:`simulator_bridge.sumo.net_run.run_net` with that demand over
``[begin, end)`` (no drain, as the baselines), measured on the baselines' boundary
(:func:`~simulator_bridge.sumo.scenario_kuramoto.boundary_delays`). Any failed step is a reason
in ``not_run``, and no number is given. Every step before the drive is shared by the two
methods: :func:`prepare_methods` makes it once per invocation (the design is solved once) and
each :func:`run_kuramoto` is handed it.
"""

from __future__ import annotations

import shutil
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

from simulator_bridge.sumo.sumocfg import SumoScenario

if TYPE_CHECKING:
    from agent.scenario.model import Scenario
    from infrastructure.roads.design import RoadDesign
    from simulator_bridge.plant.demand import Demand
    from simulator_bridge.sumo.scenario_demand import ScenarioVehicle

#: The scenario whose design values (g, lambda, v_d) the method and ``aim`` run a SUMO
#: scenario with: the safe preset (g = 1 s), never an opt-in.
DESIGN_SCENARIO = "paper-safe"
#: The blocker of ``aim`` on a scenario with vehicles it cannot drive (buses, lorries, ...).
MIXED = "mixed_traffic"
#: Keys of the --net run's summary carried into the kuramoto run's block.
NET_KEYS = ("sumo_fuel_g_mean", "fuel_g_mean", "collisions", "monitor_collisions",
            "headway_violations", "conflicts", "teleports", "pet_s_min", "pet_s_min_by_kind",
            "slot_misses",
            "fallback", "vehicles_not_driven", "wall_s")
#: The scenario's vehicle types for SUMO, in each method's directory.
VTYPES = "vtypes.add.xml"


@dataclass(frozen=True)
class MethodInputs:
    """What ``kuramoto`` and ``aim`` share in one invocation (:func:`prepare_methods`): made
    once and handed to each run, so the design (a MILP) is solved once. ``design`` is None
    when a step failed (the reasons in ``blockers``); the runs copy ``blockers`` and ``info``
    before adding to them."""

    blockers: dict[str, str]
    """Cause -> why the methods cannot run (empty: they can)."""
    info: dict[str, object]
    """What was checked (vehicles, their types and classes)."""
    vtype_file: Path | None = None
    """The scenario's vehicle types and stopping places for SUMO (None: not written)."""
    classes: dict[str, str] = field(default_factory=dict)
    """Vehicle type id -> vClass."""
    scenario: Scenario | None = None
    """:data:`DESIGN_SCENARIO` over the scenario's window."""
    design: RoadDesign | None = None
    """The lane-level design (None: refused, or not reached)."""
    demand: Demand | None = None
    """The scenario's vehicles on the designed graph."""
    held: tuple[ScenarioVehicle, ...] = ()
    """Per demand vehicle, the scenario's vehicle it is."""
    unrouted: tuple[float, ...] = ()
    """The waits of the vehicles never inserted in the actuated run [s]."""


def run_kuramoto(
    sc: SumoScenario, out: Path, home: str | None, fallback_slots: bool | None = None,
    controller: str = "kuramoto", *, expanded: bool = False,
    prepared: MethodInputs | None = None,
) -> tuple[dict[str, object] | None, dict[str, str], dict[str, object]]:
    """The ``controller`` run's block (``kuramoto`` or ``aim``; None if it cannot run), the
    blockers (cause -> why) and what was checked; ``fallback_slots`` (``kuramoto`` only; None:
    :data:`~simulator_bridge.sumo.net_run.FALLBACK_SLOTS_DEFAULT`) as ``kv2x sumo run
    --fallback-slots``. ``prepared``: this invocation's :func:`prepare_methods` (None: made
    here, with ``expanded`` as there)."""
    if controller not in ("kuramoto", "aim"):
        raise ValueError(f"controller {controller!r}: expected kuramoto or aim")
    own = out / controller
    prep = prepared if prepared is not None else prepare_methods(
        sc, out, home, own, expanded=expanded)
    blockers, info = dict(prep.blockers), dict(prep.info)
    if prep.vtype_file is not None and prep.vtype_file != own / VTYPES:
        own.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(prep.vtype_file, own / VTYPES)
    d, scenario, dem = prep.design, prep.scenario, prep.demand
    if blockers or d is None or scenario is None or dem is None:
        return None, blockers, info
    run = _drive(sc, d, scenario, dem, list(prep.held), prep.classes, own, home, controller,
                 fallback_slots, prep.unrouted, blockers)
    info["design"] = _design_info(d)
    return run, blockers, info


def prepare_methods(
    sc: SumoScenario, out: Path, home: str | None, own: Path, *, expanded: bool = False,
) -> MethodInputs:
    """The methods' shared inputs: the network's blockers (multi-lane roads), the scenario's
    vehicles from SUMO's expansion of the demand in ``OUT/actuated`` (``expanded``: this
    invocation has run the actuated baseline there, its vehicles are reused; else SUMO expands
    the demand there first), their types copied into ``own`` (the first method's directory),
    the design and the demand on it."""
    from simulator_bridge.sumo.scenario_baselines import expand_demand
    from simulator_bridge.sumo.scenario_demand import (
        scenario_demand,
        scenario_vehicles,
        undeparted_waits,
    )
    from simulator_bridge.sumo.scenario_kuramoto import (
        DESIGN,
        ROUTES,
        kuramoto_blockers,
        scenario_vtypes,
    )

    blockers = kuramoto_blockers(sc)
    info: dict[str, object] = {}
    if blockers:
        return MethodInputs(blockers, info)
    act = out / "actuated"
    if not (expanded and (act / "vehroutes.xml").is_file()):
        expand_demand(sc, act, home)  # never an earlier run's files left in OUT
    vehicles, never = scenario_vehicles(act / "tripinfo.xml", act / "vehroutes.xml")
    vtype_file = own / VTYPES
    classes = scenario_vtypes(sc, vtype_file)
    types = sorted({v.type_id for v in vehicles})
    info.update({"vehicles": len(vehicles), "never_inserted_in_actuated": never,
                 "vehicle_types": types})
    info["not_driven_by_class"] = _not_driven(vehicles, classes)
    unrouted = undeparted_waits(act / "tripinfo.xml") if never else ()
    scenario = _design_scenario(sc)
    wall0, cpu0 = time.perf_counter(), time.process_time()
    d = _design(sc, scenario, vehicles, blockers)
    # made once for both methods; their runs' own wall_s leave it out
    info.update({"design_wall_s": round(time.perf_counter() - wall0, 3),
                 "design_cpu_s": round(time.process_time() - cpu0, 3)})
    if d is None:
        return MethodInputs(blockers, info, vtype_file, classes)
    dem, ids, bad = scenario_demand(d, vehicles, sc.begin_s)
    if bad:
        blockers[ROUTES] = (f"{len(bad)} of {len(vehicles)} routes leave the designed graph "
                            f"({'; '.join(bad[:3])})")
    if blockers:
        return MethodInputs(blockers, info, vtype_file, classes)
    if sc.begin_s != 0.0:
        blockers[DESIGN] = "the --net path starts SUMO at 0 s: --begin must be 0"
        return MethodInputs(blockers, info, vtype_file, classes)
    by_id = {v.id: v for v in vehicles}
    return MethodInputs(blockers, info, vtype_file, classes, scenario, d, dem,
                        tuple(by_id[i] for i in ids), unrouted)


def _drive(
    sc: SumoScenario, d: RoadDesign, scenario: Scenario, dem: Demand,
    held: list[ScenarioVehicle], classes: dict[str, str], own: Path, home: str | None,
    controller: str, fallback_slots: bool | None, unrouted: tuple[float, ...],
    blockers: dict[str, str],
) -> dict[str, object] | None:
    """``controller`` on the scenario's vehicles ``held`` (the demand ``dem`` on the design
    ``d``): the run's block, or None with the reason in ``blockers`` (``aim`` beside vehicles
    that SUMO drives)."""
    import numpy as np

    from simulator_bridge.sumo.net_aim import AimMixedTraffic
    from simulator_bridge.sumo.net_run import FALLBACK_SLOTS_DEFAULT, run_net
    from simulator_bridge.sumo.scenario_kuramoto import boundary_delays
    from simulator_bridge.sumo.scenario_run import edge_data_file, junction_delays
    from simulator_bridge.sumo.ssm import read_ssm

    edge_add, edge_data = edge_data_file(own, sc)  # the baselines' delay per junction too
    try:
        res, net_summary = run_net(
            d, scenario, sc.net_file, controller=controller,
            rate_veh_h=scenario.demand.rate_veh_h, out_dir=own, sumo_home=home,
            demand=dem,
            type_ids=[v.type_id for v in held], vtype_file=own / VTYPES,
            ssm_file=own / "ssm.xml",
            controlled=np.array([classes.get(v.type_id, "passenger") == "passenger"
                                 for v in held], dtype=bool),
            route_stops=[v.stops for v in held],
            fallback_slots=FALLBACK_SLOTS_DEFAULT if fallback_slots is None else fallback_slots,
            additional=(edge_add,),
        )
    except AimMixedTraffic as err:  # found once SUMO has given the vehicle types' lengths
        blockers[MIXED] = str(err)
        return None
    run: dict[str, object] = {**boundary_delays(res, d, sc.end_s, unrouted)}
    run.update({k: net_summary.get(k) for k in NET_KEYS})
    run["sumo_ssm"] = read_ssm(own / "ssm.xml")
    run["junction_delay_s"] = junction_delays(edge_data, sc.net_file)
    run["design_speed_mps"] = d.params.speed_mps
    run["plant"] = "sumo"
    return run


def _design(
    sc: SumoScenario, scenario: Scenario, vehicles: list[ScenarioVehicle],
    blockers: dict[str, str],
) -> RoadDesign | None:
    """``kv2x design --net``'s design (:func:`kv2x.cli_design_net.net_design`) of ``sc``'s
    lane-level graph, or None with the reason added to ``blockers``: a network with lanes
    slower than the design's wave is refused with every such lane counted, not only the first
    the designer meets (:func:`~simulator_bridge.sumo.scenario_kuramoto.speed_blocker`), and
    then with the routes that no chain of lane connections follows counted too
    (:func:`~simulator_bridge.sumo.scenario_kuramoto.lane_chain_blocker`)."""
    from agent.design.milp import DesignOptError
    from infrastructure.roads.design import design_road_graph
    from infrastructure.roads.graph import RoadGraphError
    from kv2x.cli_design_net import net_design_params
    from simulator_bridge.sumo.lane_graph import read_lane_graph
    from simulator_bridge.sumo.net_import import SumoImportError
    from simulator_bridge.sumo.scenario_kuramoto import (
        DESIGN,
        ROUTES,
        SPEED,
        lane_chain_blocker,
        slowest_wave_mps,
        speed_blocker,
    )

    params = net_design_params(scenario)
    try:
        graph = read_lane_graph(sc.net_file)
        routes = [v.edges for v in vehicles]
        slow = speed_blocker(graph, slowest_wave_mps(params), routes)
        if slow is not None:
            blockers[SPEED] = f"kv2x design --net refuses the network: {slow}"
            chains = lane_chain_blocker(graph, routes)
            if chains is not None:
                blockers[ROUTES] = chains
            return None
        return design_road_graph(graph, params)
    except (SumoImportError, RoadGraphError, DesignOptError) as err:
        blockers[DESIGN] = f"kv2x design --net refuses the network: {err}"
        return None


def _design_scenario(sc: SumoScenario) -> Scenario:
    """:data:`DESIGN_SCENARIO`'s design values over ``sc``'s window (no drain, as the
    baselines)."""
    from agent.scenario.model import load_scenario

    scenario = load_scenario(DESIGN_SCENARIO)
    return scenario.model_copy(update={
        "demand": scenario.demand.model_copy(update={"duration_s": sc.end_s - sc.begin_s}),
        "sim": scenario.sim.model_copy(update={"drain_s": 0.0}),
    })


def _design_info(d: RoadDesign) -> dict[str, object]:
    """What was designed: the design values and the lane-level graph's size."""
    return {"wavelength_m": d.params.wavelength_m, "speed_mps": d.params.speed_mps,
            "lane_segments": len(d.graph.segments), "lane_connections": len(d.graph.movements),
            "conflicts": len(d.graph.conflicts)}


def _not_driven(vehicles: list[ScenarioVehicle], classes: dict[str, str]) -> dict[str, int]:
    """Vehicles of a class other than ``passenger`` (SUMO drives them in mixed traffic), by
    class."""
    out: dict[str, int] = {}
    for v in vehicles:
        c = classes.get(v.type_id, "passenger")
        if c != "passenger":
            out[c] = out.get(c, 0) + 1
    return dict(sorted(out.items()))


__all__ = ["DESIGN_SCENARIO", "MIXED", "NET_KEYS", "VTYPES", "MethodInputs", "prepare_methods",
           "run_kuramoto"]
