"""``kv2x sumo run --net FILE.net.xml``: SUMO as the plant on an imported network (issue 14).

The network is designed by :func:`infrastructure.roads.design.design_road_graph` (see ``kv2x design
--net``); the run is the shared episode loop (:class:`simulator_bridge.evaluation.episode.Episode`)
on a
:class:`~simulator_bridge.sumo.net_plant.NetSumoPlant`, so it has the summary keys, report and
plots of ``kv2x simulate`` (:func:`simulator_bridge.runs.simulate.summarize`, our fuel model on
SUMO's
speeds and accelerations plus idle fuel while SUMO delays an insertion) and those of the SUMO
grid run (:func:`simulator_bridge.sumo.run.sumo_keys`: SUMO's collisions and HBEFA fuel from
the emissions device, teleports). Both fuel numbers cover the same vehicles and span: SUMO's
device counts from the insertion, so the insertion wait is added at the class's idle rate
(``sumo_fuel_idle_gps``), as our model adds its own; ``sumo_fuel_ratio_to_model`` is their
ratio (HBEFA4 ``PC_petrol_Euro-4`` burns about 3x the paper's small car: 0.58 against
0.18 g/s at 10 m/s, 0.49 against 0.075 g/s idling).

* **Demand** (:func:`~simulator_bridge.sumo.net_plant.net_demand`): Poisson arrivals per entry
  edge; at every box the route takes the movement served by phase, or with the scenario's
  ``demand.right_turn_share`` one of the fallback movements; both controllers get the same
  vehicles and routes; every vehicle is counted.
* **Controllers.** ``baseline``: SUMO's Krauss drivers (the grid export's
  :class:`~simulator_bridge.sumo.config.SumoExportConfig`) under the network's own right of way.
  ``kuramoto``: every vehicle driven by :class:`agent.controller.kuramoto.KuramotoController`
  (offsets and
  per-segment wavelengths of the design) through the car-following rule
  (:func:`agent.safety.safe_following.filter_jerk`, the stopping invariant towards the leader),
  under
  speedMode 0. A vehicle about to take a fallback movement yields at its stop line by
  :class:`infrastructure.roads.yield_rule.FallbackYield` (to every vehicle of a conflicting
  movement) and crosses
  by its profile; so does a vehicle of a phased movement that the car-following rule braked,
  or that stood still, before its stop line, or whose slot the controller pushed back a wave
  while it can still stop there (it has lost its slot; ``off_slot``); one pushed back too
  late to stop is yielded to by the vehicles of the movements in conflict with it. The summary
  counts both and their waits (``fallback``). The entry admission
  (:class:`infrastructure.roads.admission.EntryAdmission`) holds an arrived vehicle in a point
  queue outside the network until its route can take it, then adds it to SUMO (the plant is
  gated: :meth:`NetSumoPlant.insert`); ``admission`` counts them (held, mean / max hold, still
  held at the end, the longest queue). Its wait counts from its arrival to SUMO's insertion,
  the boundary at which SUMO's ``departDelay`` counts the baseline's (a vehicle added at its
  arrival): :func:`_gated_wait`; so do its delay and idle fuel.
  ``aim``: every vehicle driven by :class:`~simulator_bridge.sumo.net_aim.NetAimControl` (AIM
  drivers reserving each junction's conflict zones first come, first served from the bundled
  plant's manager, the design gap g between foe reservations; ``aim`` block of the summary).
* **Safety**: SUMO's collisions (junctions checked) and teleports; our monitors
  (:class:`~simulator_bridge.evaluation.net_safety.NetSafetyMonitor`): headway violations,
  collisions and
  conflicts of every pair of foe movements, every vehicle with its own vehicle type's length
  and gap (:func:`vehicle_geometry`).
"""

from __future__ import annotations

import math
import time
from pathlib import Path
from typing import Any

import numpy as np

from agent.scenario.model import Scenario, scenario_tracker_params
from infrastructure.roads.design import RoadDesign
from infrastructure.roads.yield_rule import FallbackYield
from simulator_bridge.evaluation.episode import Command, Control, EnergyLosses, Episode
from simulator_bridge.evaluation.metrics import StopAndHopAccumulator
from simulator_bridge.evaluation.net_safety import NetSafetyMonitor, VehicleGeometry
from simulator_bridge.plant.demand import Demand
from simulator_bridge.plant.fuel import SMALL_CAR_1L2_GASOLINE_LINE, SMALL_HATCHBACK_1L2
from simulator_bridge.runs.simulate import (
    RunResult,
    SlotTally,
    counting_stops,
    episode_result,
    summarize,
)
from simulator_bridge.sumo.config import SumoExportConfig
from simulator_bridge.sumo.hbefa import hbefa_idle_gps
from simulator_bridge.sumo.net_kuramoto import (
    CANDIDATE_RANGE_M,
    YIELD_HORIZON_S,
    NetKuramotoControl,
)
from simulator_bridge.sumo.net_plant import NetSumoPlant, net_demand, served_movements
from simulator_bridge.sumo.plant import load_backend
from simulator_bridge.sumo.run import sumo_keys
from simulator_bridge.sumo.session import tripinfo_times
from simulator_bridge.sumo.ssm import ssm_options
from simulator_bridge.sumo.tools import sumo_binary

#: The vehicle type of every vehicle of the run.
NET_VTYPE = "kv2x_net_car"


def _start(d: RoadDesign, scenario: Scenario, net_file: Path, controller: str, out_dir: Path,
           t_end: float, home: str | None, vtype_file: Path | None = None,
           ssm_file: Path | None = None,
           additional: tuple[Path, ...] = ()) -> tuple[Any, Path]:
    mod = load_backend("libsumo")
    out_dir.mkdir(parents=True, exist_ok=True)
    tripinfo = out_dir / f"tripinfo_net_{controller}.xml"
    adds = ([vtype_file] if vtype_file is not None else []) + list(additional)
    extra = ["-a", ",".join(str(a) for a in adds)] if adds else []
    if ssm_file is not None:
        extra += ssm_options(ssm_file)
    mod.start([
        str(sumo_binary("sumo", home)), "-n", str(net_file), *extra,
        "--step-length", f"{scenario.sim.dt_s:g}", "--end", f"{t_end:g}",
        "--collision.action", "warn", "--collision.check-junctions", "true",
        "--collision.mingap-factor", "0", "--time-to-teleport", "300",
        "--device.emissions.probability", "1", "--tripinfo-output", str(tripinfo),
        "--no-step-log", "true", "--no-warnings", "true", "--seed", "42",
        "--log", str(out_dir / f"sumo_net_{controller}.log"),
    ])
    cfg, veh = SumoExportConfig(), scenario.vehicle
    vt = mod.vehicletype
    vt.copy("DEFAULT_VEHTYPE", NET_VTYPE)
    vt.setLength(NET_VTYPE, veh.length_m)
    vt.setWidth(NET_VTYPE, veh.width_m)
    vt.setMinGap(NET_VTYPE, cfg.min_gap_m)
    vt.setAccel(NET_VTYPE, cfg.accel_mps2)
    vt.setDecel(NET_VTYPE, cfg.decel_mps2)
    vt.setImperfection(NET_VTYPE, cfg.sigma)
    vt.setTau(NET_VTYPE, cfg.tau_s)
    vt.setEmissionClass(NET_VTYPE, cfg.emission_class)
    return mod, tripinfo


#: Whether ``kuramoto`` on ``--net`` (and ``--sumocfg``) gives held vehicles fallback slots
#: (:mod:`simulator_bridge.sumo.net_fallback_slots`) by default; ``--no-fallback-slots``
#: (or ``run_net(..., fallback_slots=False)``) runs the yield rule alone.
FALLBACK_SLOTS_DEFAULT = False


def run_net(
    d: RoadDesign, scenario: Scenario, net_file: Path, *, controller: str, rate_veh_h: float,
    out_dir: Path, sumo_home: str | None = None, demand: Demand | None = None,
    type_ids: list[str] | None = None, vtype_file: Path | None = None,
    ssm_file: Path | None = None, controlled: np.ndarray | None = None,
    route_stops: list[tuple[tuple[tuple[str, str], ...], ...]] | None = None,
    fallback_slots: bool = FALLBACK_SLOTS_DEFAULT, additional: tuple[Path, ...] = (),
) -> tuple[RunResult, dict[str, object]]:
    """Run ``scenario``'s demand (its seed, duration, drain and turn share; ``rate_veh_h`` per
    entry), or the given ``demand`` (a SUMO scenario's own vehicles, of the vehicle types
    ``type_ids`` defined in ``vtype_file``: each keeps its length and emission class, the
    leaders' positions are shifted by their length beyond the scenario's car), on ``net_file``
    under ``controller``; the :class:`RunResult` and the summary block
    (:func:`simulate.summarize`'s keys, :func:`sumo_run.sumo_keys`' and ``fallback``). With
    ``ssm_file`` every vehicle carries SUMO's SSM device writing it. Under ``kuramoto``,
    ``controlled`` (per demand vehicle; None: all) names the vehicles the method may drive
    (:func:`_driven`); the others are SUMO's drivers in mixed traffic (:func:`_take_over`).
    ``route_stops``: per demand vehicle, its stops (SUMO's vehroute attributes).
    ``fallback_slots`` (``kuramoto``): held vehicles take half-wave slots instead of the yield
    rule alone (default :data:`FALLBACK_SLOTS_DEFAULT`). ``additional``: more files for SUMO."""
    if controller not in ("kuramoto", "baseline", "aim"):
        raise ValueError(f"controller {controller!r}: expected kuramoto, baseline or aim")
    t0 = time.perf_counter()
    dt = scenario.sim.dt_s
    dm = scenario.demand
    t_end = dm.duration_s + scenario.sim.drain_s
    dem = demand if demand is not None else net_demand(
        d, rate_veh_h, dm.duration_s, dm.right_turn_share, dm.seed)
    # every vehicle is counted (the scenario's window is the paper grid's 100th to 600th)
    scenario = scenario.model_copy(update={"metrics": scenario.metrics.model_copy(
        update={"first_vehicle": 1, "last_vehicle": max(dem.n, 1)})})
    mod, tripinfo = _start(d, scenario, net_file, controller, out_dir, t_end, sumo_home,
                           vtype_file, ssm_file, additional)
    try:
        plant = NetSumoPlant(
            mod, d, dem, dt, d.params.speed_mps, NET_VTYPE, type_ids=type_ids,
            nominal_length_m=scenario.vehicle.length_m if type_ids is not None else None,
            stops=route_stops, gated=controller == "kuramoto")
        if controller in ("kuramoto", "aim"):
            _take_over(plant, mod, scenario, d, controlled)
        ep = Episode(
            plant, _monitor(plant, d, scenario),
            EnergyLosses(dem.n, dt, SMALL_HATCHBACK_1L2, SMALL_CAR_1L2_GASOLINE_LINE),
            n_steps=int(math.ceil(t_end / dt)),
        )
        stops = StopAndHopAccumulator(dem.n, dem.routes.shape[1], dt)
        slots = SlotTally()
        gate, extra = _drive(controller, d, scenario, plant, ep, stops, slots, t_end,
                             fallback_slots)
        teleports, collisions = plant.teleports, len(plant.collision_pairs)
    finally:
        mod.close()
    # SUMO's fuel with the insertion wait at its class's idle rate: both numbers cover the same
    # vehicles (counted, finished) from arrival to exit
    idle_gps = hbefa_idle_gps(SumoExportConfig().emission_class)
    exit_s, wait, sumo_fuel, sumo_len = tripinfo_times(tripinfo, plant, dem, idle_gps,
                                                       added_at_admission=plant.gated)
    if plant.gated:
        wait, sumo_fuel = _gated_wait(plant, dem, dt, wait, sumo_fuel, idle_gps)
    res = episode_result(
        ep, controller=controller, scenario=scenario, design=None, demand=dem, exit_s=exit_s,
        admit_s=dem.arrival_s + wait, idle_wait_s=wait,
        path_counts=ep.path_counts() if controller == "kuramoto" else {}, t0_wall=t0,
    )
    res.extra["design_gap_s"] = d.safety_gap_s
    hold = extra.pop("admission_hold_s", None)
    if hold is not None:  # per vehicle, its time in the point queue [s] (NaN: not admitted)
        res.extra["admission_hold_s"] = hold
    res.stops, res.stopped_s = stops.stops, stops.stopped_s
    res.slot_misses, res.slot_miss_vehicles = slots.misses, len(slots.vehicles)
    out = summarize(res)
    out.update(sumo_keys(res, sumo_fuel, sumo_len, collisions, teleports,
                         plant.collision_events))
    out["sumo_fuel_idle_gps"] = idle_gps
    out["sumo_fuel_ratio_to_model"] = _fuel_ratio(res, out["sumo_fuel_g_mean"])
    out.update({"fallback": _fallback_block(d, dem, gate), "teleports": teleports})
    out.update(extra)
    if plant.controlled is not None:
        out["vehicles_not_driven"] = int((~plant.controlled).sum())
    return res, out


def _drive(
    controller: str, d: RoadDesign, scenario: Scenario, plant: NetSumoPlant, ep: Episode,
    stops: StopAndHopAccumulator, slots: SlotTally, t_end: float, fallback_slots: bool = False,
) -> tuple[FallbackYield | None, dict[str, object]]:
    """Step the episode under ``controller``; the yield rule (``kuramoto``, None for the
    others) and the summary blocks of the controller: ``admission`` (``kuramoto``: the entry
    admission's counters; ``admission_hold_s``, per vehicle its time in the point queue, for
    the result), ``aim`` (the AIM counters)."""

    def counted(control: Control) -> Control:
        return counting_stops(control, stops, lambda ids: plant.hop[ids])

    if controller == "kuramoto":
        ctl = NetKuramotoControl(d, scenario, plant, slots, fallback_slots=fallback_slots)
        ep.run(counted(ctl), forget=ctl.forget, t_end_s=t_end)
        rep = ctl.admission.report
        hold = np.full(plant.demand.n, math.nan)
        hold[np.fromiter(rep.wait_s, np.int64)] = np.fromiter(rep.wait_s.values(), float)
        out: dict[str, object] = {"admission": rep.as_dict(), "admission_hold_s": hold}
        out["fallback_slots_on"] = ctl.fb_slots is not None
        if ctl.fb_slots is not None:  # the fallback slots' grants
            out["fallback_slots"] = ctl.fb_slots.book.report.as_dict()
        return ctl.gate, out
    if controller == "aim":
        from simulator_bridge.sumo.net_aim import NetAimControl

        aim = NetAimControl(d, scenario, plant)
        ep.run(counted(aim), forget=aim.forget, t_end_s=t_end)
        return None, {"aim": aim.report()}
    ep.run(counted(lambda obs, step: Command()), t_end_s=t_end)
    return None, {}


def _gated_wait(plant: NetSumoPlant, dem: Demand, dt: float, wait: np.ndarray,
                sumo_fuel: np.ndarray, idle_gps: float) -> tuple[np.ndarray, np.ndarray]:
    """The insertion wait of a gated run at the baseline's boundary: SUMO's departDelay of
    a vehicle added at its arrival is its insertion instant (the start of the step in which it
    departs: the plant's departure time less one step) less its arrival, so a vehicle held in
    the point queue counts the same, from its arrival to that instant (one still outside at
    the end: to the end); SUMO's fuel gets the idle fuel of that wait."""
    departed = np.isfinite(plant.depart_s)
    out = np.where(departed, np.clip(plant.depart_s - dt - dem.arrival_s, 0.0, None), wait)
    return out, sumo_fuel - idle_gps * (wait - out)


def _monitor(plant: NetSumoPlant, d: RoadDesign, scenario: Scenario) -> NetSafetyMonitor:
    """The run's safety monitor, every vehicle with its own geometry."""
    veh, headway = scenario.vehicle, d.params.safety_distance_m
    return NetSafetyMonitor(d.graph, veh.length_m, veh.width_m, headway,
                            geometry=vehicle_geometry(plant, veh.length_m, headway))


def vehicle_geometry(plant: NetSumoPlant, nominal_m: float, headway_m: float
                     ) -> VehicleGeometry:
    """Every vehicle's own geometry for the safety monitor: its vehicle type's length; the
    gap it must keep, bumper to bumper: one of ours the design's (headway less the nominal
    length), one of SUMO's drivers its type's ``minGap`` if that is less (SUMO's driver keeps
    its own standstill gap, never held to more than ours); as a leader the plant's shift."""
    design_gap = headway_m - nominal_m
    ours = np.array([plant.is_controlled(v) for v in range(plant.demand.n)], dtype=bool)
    gap = np.where(ours, design_gap, np.minimum(plant.min_gap_m, design_gap))
    return VehicleGeometry(plant.vehicle_length_m.copy(), gap, plant.extra_length_m.copy())


def _take_over(plant: NetSumoPlant, mod: Any, scenario: Scenario, d: RoadDesign,
               controlled: np.ndarray | None) -> None:
    """The method drives its vehicles (speedMode 0, the tracker's top speed, their planned
    lanes kept on a lane-level graph) and runs the junctions (SUMO's signals off)."""
    plant.external_control = True
    plant.controlled_max_speed_mps = scenario_tracker_params(scenario).v_max_mps
    if plant.lane_level:
        plant.controlled_lane_change_mode = 0
    plant.controlled = _driven(plant, controlled, scenario.vehicle.length_m,
                               d.params.safety_distance_m)
    for tls in mod.trafficlight.getIDList():
        mod.trafficlight.setProgram(tls, "off")


def _driven(plant: NetSumoPlant, controlled: np.ndarray | None, nominal_m: float,
            safety_m: float) -> np.ndarray | None:
    """The vehicles the method drives: those of ``controlled`` (None: all) no longer than the
    design's safety distance (the slots keep vehicles of up to that length apart; a longer
    one, a bus or a truck, is SUMO's driver in mixed traffic)."""
    fits = plant.extra_length_m + nominal_m <= safety_m
    if controlled is None and bool(fits.all()):
        return None
    return fits if controlled is None else np.asarray(controlled, dtype=bool) & fits


def _fuel_ratio(res: RunResult, theirs: object) -> float | None:
    """SUMO's mean fuel over our raw one, like with like: over the same counted finished
    vehicles (None where either is missing)."""
    done = res.counted & res.finished
    ours = round(float(res.fuel_g[done].mean()), 4) if done.any() else None
    return (
        round(theirs / ours, 4) if isinstance(ours, float) and isinstance(theirs, float)
        and ours > 0 else None)


def _fallback_block(d: RoadDesign, dem: Demand, gate: FallbackYield | None) -> dict[str, object]:
    """``fallback``: how many vehicles the demand routes over a fallback movement, how many
    such movements there are and, under Kuramoto, the yield rule's report."""
    fb_moves = {m.index for m in d.graph.movements} - served_movements(d)
    used = np.zeros(dem.n, dtype=bool)
    for v in range(dem.n):
        used[v] = bool(np.isin(dem.route_moves[v], list(fb_moves)).any())
    fb: dict[str, object] = {"vehicles_routed": int(used.sum()),
                             "movements": len(fb_moves)}
    if gate is not None:
        fb.update(gate.report.as_dict(fb_moves))
    return fb


__all__ = ["CANDIDATE_RANGE_M", "NET_VTYPE", "YIELD_HORIZON_S", "run_net", "vehicle_geometry"]
