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
  or that stood still, before its stop line (it has lost its slot; ``off_slot``). The summary
  counts both and their waits (``fallback``).
* **Safety**: SUMO's collisions (junctions checked) and teleports; our monitors
  (:class:`~simulator_bridge.evaluation.net_safety.NetSafetyMonitor`): headway violations,
  collisions and
  conflicts of every pair of foe movements.
"""

from __future__ import annotations

import math
import time
from pathlib import Path
from typing import Any

import numpy as np

from agent.controller.factory import kuramoto_controller, road_coordination
from agent.controller.kuramoto import KuramotoController
from agent.coordination.phase import order_parameter
from agent.safety.safe_following import SupervisorParams, filter_jerk, step_state, stop_distance_m
from agent.scenario.model import Scenario, scenario_tracker_params
from infrastructure.roads.design import RoadDesign
from infrastructure.roads.yield_rule import (
    Approach,
    Candidate,
    FallbackYield,
    YieldParams,
    crossing_jerk,
)
from simulator_bridge.evaluation.episode import Command, Control, EnergyLosses, Episode
from simulator_bridge.evaluation.metrics import STOP_SPEED_MPS, StopAndHopAccumulator
from simulator_bridge.evaluation.net_safety import NetSafetyMonitor
from simulator_bridge.plant.demand import Demand
from simulator_bridge.plant.fuel import SMALL_CAR_1L2_GASOLINE_LINE, SMALL_HATCHBACK_1L2
from simulator_bridge.plant.grid import Observation
from simulator_bridge.runs.simulate import (
    RunResult,
    SlotTally,
    counting_stops,
    episode_result,
    summarize,
)
from simulator_bridge.sumo.config import SumoExportConfig
from simulator_bridge.sumo.hbefa import hbefa_idle_gps
from simulator_bridge.sumo.net_plant import NetSumoPlant, net_demand, served_movements
from simulator_bridge.sumo.plant import load_backend
from simulator_bridge.sumo.run import sumo_keys
from simulator_bridge.sumo.session import tripinfo_times
from simulator_bridge.sumo.tools import sumo_binary

#: The vehicle type of every vehicle of the run.
NET_VTYPE = "kv2x_net_car"
#: A held fallback vehicle is considered for release from this far before its stop line [m].
CANDIDATE_RANGE_M = 30.0
#: Other vehicles are considered by the yield rule up to this far (route distance) [s at v_max].
YIELD_HORIZON_S = 30.0


def _start(d: RoadDesign, scenario: Scenario, net_file: Path, controller: str, out_dir: Path,
           t_end: float, home: str | None) -> tuple[Any, Path]:
    mod = load_backend("libsumo")
    out_dir.mkdir(parents=True, exist_ok=True)
    tripinfo = out_dir / f"tripinfo_net_{controller}.xml"
    mod.start([
        str(sumo_binary("sumo", home)), "-n", str(net_file),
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


def run_net(
    d: RoadDesign, scenario: Scenario, net_file: Path, *, controller: str, rate_veh_h: float,
    out_dir: Path, sumo_home: str | None = None, demand: Demand | None = None,
) -> tuple[RunResult, dict[str, object]]:
    """Run ``scenario``'s demand (its seed, duration, drain and turn share; ``rate_veh_h`` per
    entry), or the given ``demand`` (a SUMO scenario's own vehicles), on ``net_file`` under
    ``controller``; the :class:`RunResult` and the summary block (:func:`simulate.summarize`'s
    keys, :func:`sumo_run.sumo_keys`' and ``fallback``)."""
    if controller not in ("kuramoto", "baseline"):
        raise ValueError(f"controller {controller!r}: expected kuramoto or baseline")
    t0 = time.perf_counter()
    dt = scenario.sim.dt_s
    dm = scenario.demand
    t_end = dm.duration_s + scenario.sim.drain_s
    dem = demand if demand is not None else net_demand(
        d, rate_veh_h, dm.duration_s, dm.right_turn_share, dm.seed)
    # every vehicle is counted (the scenario's window is the paper grid's 100th to 600th)
    scenario = scenario.model_copy(update={"metrics": scenario.metrics.model_copy(
        update={"first_vehicle": 1, "last_vehicle": max(dem.n, 1)})})
    mod, tripinfo = _start(d, scenario, net_file, controller, out_dir, t_end, sumo_home)
    try:
        plant = NetSumoPlant(mod, d, dem, dt, d.params.speed_mps, NET_VTYPE)
        veh = scenario.vehicle
        ep = Episode(
            plant, NetSafetyMonitor(d.graph, veh.length_m, veh.width_m, d.params.safety_distance_m),
            EnergyLosses(dem.n, dt, SMALL_HATCHBACK_1L2, SMALL_CAR_1L2_GASOLINE_LINE),
            n_steps=int(math.ceil(t_end / dt)),
        )
        gate: FallbackYield | None = None
        stops = StopAndHopAccumulator(dem.n, dem.routes.shape[1], dt)
        slots = SlotTally()

        def counted(control: Control) -> Control:
            return counting_stops(control, stops, lambda ids: plant.hop[ids])

        if controller == "kuramoto":
            plant.external_control = True
            plant.controlled_max_speed_mps = scenario_tracker_params(scenario).v_max_mps
            kur, gate, control = _kuramoto(d, scenario, plant, slots)

            def forget(vid: int) -> None:
                kur.forget(vid)
                assert gate is not None
                gate.forget(vid)
                gate.off_slot.pop(vid, None)

            ep.run(counted(control), forget=forget, t_end_s=t_end)
        else:
            ep.run(counted(lambda obs, step: Command()), t_end_s=t_end)
        teleports, collisions = plant.teleports, len(plant.collision_pairs)
    finally:
        mod.close()
    # SUMO's fuel with the insertion wait at its class's idle rate: both numbers cover the same
    # vehicles (counted, finished) from arrival to exit
    idle_gps = hbefa_idle_gps(SumoExportConfig().emission_class)
    exit_s, wait, sumo_fuel, sumo_len = tripinfo_times(tripinfo, plant, dem, idle_gps)
    res = episode_result(
        ep, controller=controller, scenario=scenario, design=None, demand=dem, exit_s=exit_s,
        admit_s=dem.arrival_s + wait, idle_wait_s=wait,
        path_counts=ep.path_counts() if controller == "kuramoto" else {}, t0_wall=t0,
    )
    res.extra["design_gap_s"] = d.safety_gap_s
    res.stops, res.stopped_s = stops.stops, stops.stopped_s
    res.slot_misses, res.slot_miss_vehicles = slots.misses, len(slots.vehicles)
    out = summarize(res)
    out.update(sumo_keys(res, sumo_fuel, sumo_len, collisions, teleports,
                         plant.collision_events))
    # like with like: our raw fuel over the same counted finished vehicles as SUMO's
    done = res.counted & res.finished
    ours = round(float(res.fuel_g[done].mean()), 4) if done.any() else None
    theirs = out["sumo_fuel_g_mean"]
    out["sumo_fuel_idle_gps"] = idle_gps
    out["sumo_fuel_ratio_to_model"] = (
        round(theirs / ours, 4) if isinstance(ours, float) and isinstance(theirs, float)
        and ours > 0 else None)
    fb_moves = {m.index for m in d.graph.movements} - served_movements(d)
    used = np.zeros(dem.n, dtype=bool)
    for v in range(dem.n):
        used[v] = bool(np.isin(dem.route_moves[v], list(fb_moves)).any())
    fb: dict[str, object] = {"vehicles_routed": int(used.sum()),
                             "movements": len(fb_moves)}
    if gate is not None:
        fb.update(gate.report.as_dict(fb_moves))
    out["fallback"] = fb
    out["teleports"] = teleports
    return res, out


def _kuramoto(
    d: RoadDesign, scenario: Scenario, plant: NetSumoPlant, slots: SlotTally
) -> tuple[KuramotoController, FallbackYield, Control]:
    """The Kuramoto controller, the yield rule of the fallback movements and the episode
    callback that drives both through the car-following rule."""
    dt = scenario.sim.dt_s
    cp = road_coordination(
        scenario, wavelength_m=d.params.wavelength_m, speed_mps=d.params.speed_mps,
        omega_rad_s=d.omega_rad_s, segment_wavelengths_m=d.wavelengths_m,
    )
    kur = kuramoto_controller(scenario, cp, d.offsets_rad)
    tp = kur.tracker.params
    sup = SupervisorParams(headway_m=d.params.safety_distance_m)
    g = d.graph
    fallback = {m.index for m in g.movements} - served_movements(d)
    v_cross = d.params.speed_mps
    yp = YieldParams(
        dt_s=dt, gap_s=d.safety_gap_s, v_max_mps=max(tp.v_max_mps, scenario.speed_limit_mps),
        a_max_mps2=max(tp.a_max_mps2, SumoExportConfig().accel_mps2),
        v_cross_mps=v_cross, a_cross_mps2=tp.a_max_mps2, jerk_mps3=tp.jerk_max_mps3,
        length_m=scenario.vehicle.length_m, width_m=scenario.vehicle.width_m,
        headway_m=d.params.safety_distance_m, hold_margin_m=sup.hold_margin_m,
    )
    d_stop = float(stop_distance_m(np.array([v_cross]), np.array([0.0]),
                                   sup.emergency_decel_mps2, sup.emergency_jerk_mps3)[0])
    gate = FallbackYield(g, fallback, yp, d_stop)
    move_of = {(m.from_segment, m.to_segment): m.index for m in g.movements}
    seg_len, box = plant.length_m, plant.box_m
    dem = plant.demand
    horizon_m = yp.v_max_mps * YIELD_HORIZON_S
    #: phased vehicles pushed off their slot (the car-following rule braked them on the
    #: approach): vehicle -> the movement at whose stop line they yield as a fallback vehicle
    off_slot: dict[int, int] = {}
    gate.off_slot = off_slot

    def control(obs: Observation, step: int) -> Command:
        n = obs.ids.size
        if not n:
            return Command(jerk_mps3=np.zeros(0))
        state = np.column_stack([obs.s_m, obs.v_mps, obs.a_mps2])
        out = kur.step(obs.ids, obs.seg, state, obs.entered, obs.leader, obs.leader_s_m,
                       obs.leader_same_segment)
        slots.add(obs.ids, out.slot_miss)
        jerk = np.asarray(out.jerk_mps3, dtype=np.float64).copy()
        hold = np.full(n, math.inf)
        cross = np.zeros(n, dtype=bool)
        cands: list[tuple[int, Candidate]] = []
        for k in range(n):
            vid, sg, s = int(obs.ids[k]), int(obs.seg[k]), float(obs.s_m[k])
            m = int(obs.move[k])
            in_box = m >= 0 and s < -seg_len[sg]
            if in_box and gate.crossing(vid, m, s + seg_len[sg] + box[m]):
                cross[k] = True
                continue
            if in_box and off_slot.get(vid) == m:
                off_slot.pop(vid)  # crossed
            nx = int(obs.next_seg[k])
            mn = move_of.get((sg, nx), -1) if nx >= 0 else -1
            if mn < 0 or (mn not in fallback and off_slot.get(vid) != mn):
                continue
            if gate.crossing(vid, mn, s):
                cross[k] = True
                continue
            hold[k] = gate.hold_position_m(mn)
            if s >= -CANDIDATE_RANGE_M:
                lead = int(obs.leader[k])
                cands.append((k, Candidate(
                    vid, mn, s, float(obs.v_mps[k]), float(obs.a_mps2[k]),
                    float(obs.leader_s_m[k]), float(obs.v_mps[lead]) if lead >= 0 else 0.0,
                )))
        if cands:
            released = gate.step(obs.t_s, [c for _, c in cands], _others(obs, hold))
            for k, c in cands:
                if c.vehicle_id in released:
                    hold[k], cross[k] = math.inf, True
        if cross.any():
            jerk[cross] = crossing_jerk(obs.v_mps[cross], obs.a_mps2[cross], yp)
        jerk, braked = _car_following(state, jerk, obs.leader, obs.leader_s_m, hold, sup, dt)
        # a phased vehicle braked by the rule, or standing (a queue, a hold for a later wave:
        # from a standstill it crosses too slowly for its slot), before its stop line has lost
        # its slot: from now on it yields at that box, if it can still stop before it
        d_em = stop_distance_m(obs.v_mps, obs.a_mps2, sup.emergency_decel_mps2,
                               sup.emergency_jerk_mps3)
        lost = braked | (obs.v_mps < STOP_SPEED_MPS)
        for k in np.flatnonzero(lost & ~cross & ~np.isfinite(hold)).tolist():
            nx = int(obs.next_seg[k])
            mn = move_of.get((int(obs.seg[k]), nx), -1) if nx >= 0 else -1
            if mn >= 0 and obs.s_m[k] + d_em[k] <= gate.hold_position_m(mn):
                off_slot[int(obs.ids[k])] = mn
        r, _ = order_parameter(out.theta_rad)
        return Command(jerk_mps3=jerk, r=float(r), path=out.path)

    def _others(obs: Observation, hold: np.ndarray) -> list[Approach]:
        """Every vehicle's passages of the boxes ahead within the horizon, and the vehicles
        the demand inserts within it."""
        res: list[Approach] = []
        routes, rmoves = dem.routes, dem.route_moves
        for k in range(obs.ids.size):
            vid, sg, s = int(obs.ids[k]), int(obs.seg[k]), float(obs.s_m[k])
            v, a = float(obs.v_mps[k]), float(obs.a_mps2[k])
            m = int(obs.move[k])
            if m >= 0 and s < -seg_len[sg]:
                res.append(Approach(vid, m, s + seg_len[sg] + box[m], v, a))
            h, prog = int(plant.hop[vid]), s
            first = True
            while h + 1 < routes.shape[1] and routes[vid, h + 1] >= 0 and prog > -horizon_m:
                mn = int(rmoves[vid, h + 1])
                res.append(Approach(vid, mn, prog, v, a, held=first and math.isfinite(hold[k])))
                first = False
                h += 1
                prog -= box[mn] + seg_len[int(routes[vid, h])]
        t = obs.t_s
        for vid in np.flatnonzero(~np.isfinite(plant.depart_s)
                                  & (dem.arrival_s < t + YIELD_HORIZON_S)).tolist():
            if routes.shape[1] < 2 or routes[vid, 1] < 0:
                continue
            e = int(routes[vid, 0])
            lag = max(0.0, float(dem.arrival_s[vid]) - t)
            res.append(Approach(vid, int(rmoves[vid, 1]), -seg_len[e] - yp.v_max_mps * lag,
                                d.params.speed_mps, 0.0))
        return res

    return kur, gate, control


def _car_following(
    state: np.ndarray, jerk: np.ndarray, leader: np.ndarray, lead_s: np.ndarray,
    hold_m: np.ndarray, p: SupervisorParams, dt: float,
) -> tuple[np.ndarray, np.ndarray]:
    """The stopping invariant towards the leader and the hold position (``inf``: none); the
    jerk and the mask of the vehicles it braked."""
    n = state.shape[0]
    obstacle = hold_m.copy()
    limit = hold_m.copy()
    has = leader >= 0
    if has.any():
        lr = leader[has]
        s_hw = p.headway_m + p.headway_margin_m
        d_l = stop_distance_m(state[lr, 1], state[lr, 2], p.emergency_decel_mps2,
                              p.emergency_jerk_mps3)
        obstacle[has] = np.minimum(obstacle[has], lead_s[has] + d_l - s_hw)
        s1, _, _ = step_state(lead_s[has], state[lr, 1], state[lr, 2],
                              np.full(lr.size, -p.emergency_jerk_mps3), dt)
        limit[has] = np.minimum(limit[has], np.maximum(s1, lead_s[has]) - s_hw)
    assert obstacle.size == n
    out, changed = filter_jerk(state, jerk, obstacle, dt, p, position_limit_m=limit)
    return np.asarray(out, dtype=np.float64), np.asarray(changed, dtype=bool)


__all__ = ["CANDIDATE_RANGE_M", "NET_VTYPE", "YIELD_HORIZON_S", "run_net"]
