"""SUMO as the plant: the exported scenario run through libsumo (or TraCI), same metrics as ours.

:class:`SumoPlant` satisfies :class:`simulator_bridge.plant.Plant`: :meth:`SumoPlant.observe`
maps SUMO's vehicles onto our segments and stop-line frame (a vehicle on a box's internal lane
belongs to its next segment at ``s = -(L_next + box path) + progress``, the continuity
convention of :mod:`core.network`), finds leaders with the bundled plant's own rule
(a :class:`GridPlant` holding SUMO's state is asked for its observation), and
:meth:`SumoPlant.apply` advances SUMO one step.

Two controllers:

* ``baseline``: SUMO's own Krauss drivers under the exported fixed-time programs (the bundled
  baseline's plan, :func:`simulator_bridge.tune_baseline.baseline_signal_plan`); ``apply()``
  with no command.
* ``actuated``: the same drivers under SUMO's own ``actuated`` programs with the bundled
  actuated controller's parameters (:func:`simulator_bridge.sumo_export.actuated_tl_logics`).
* ``kuramoto``: the batched :class:`core.controller.KuramotoController` drives every vehicle
  through one bridge. Lights are switched ``off``; each tick the commanded jerk is integrated
  (triple integrator) to the speed at the end of the step, applied with
  ``vehicle.setSpeed`` under ``speedMode 0`` (SUMO's safe-speed, acceleration bounds and
  right-of-way checks all off: safety is the controller's, SUMO only detects collisions).

Metrics: per-vehicle travel time (SUMO arrival minus our demand's arrival, so SUMO's insertion
backlog counts like our entry queue), our fuel model (:func:`simulator_bridge.fuel.
step_fuel_and_losses`) on SUMO's per-step speed and acceleration plus idle fuel during the
insertion delay, SUMO's HBEFA fuel from the emissions device (``fuel_abs`` [mg] of the
tripinfo output), SUMO collisions (``--collision.action warn``, junctions checked, physical
overlap only) and teleports, and our safety monitors on the observed states.
TraCI/libsumo is imported only inside this module's functions (no import-time side effects).
"""

from __future__ import annotations

import math
import time
import xml.etree.ElementTree as ET
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from types import ModuleType
from typing import cast

import numpy as np
from numpy.typing import NDArray

from core.controller import CoordinationParams, KuramotoController
from core.design import Design, design
from core.network import Network
from core.scenario import Scenario
from simulator_bridge.demand import Demand, generate_demand
from simulator_bridge.episode import Command, EnergyLosses, Episode
from simulator_bridge.fuel import (
    SMALL_CAR_1L2_GASOLINE_LINE,
    SMALL_HATCHBACK_1L2,
    FuelModel,
    VehicleBodyParams,
)
from simulator_bridge.plant import GridPlant, Observation
from simulator_bridge.safety import SafetyMonitor
from simulator_bridge.simulate import (
    RunResult,
    episode_result,
    kuramoto_control,
    make_tracker_params,
    safety_monitor,
    summarize,
)
from simulator_bridge.sumo_export import (
    ACTUATED_PROGRAM,
    VTYPE_ID,
    SumoError,
    SumoExport,
    SumoExportConfig,
    export_scenario,
    read_net,
    sumo_binary,
)

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]
SUMO_CONTROLLERS = ("baseline", "actuated", "kuramoto")
#: speedMode for externally driven vehicles: every SUMO check off (bits 0-5 cleared).
KURAMOTO_SPEED_MODE = 0


def load_backend(prefer: str = "libsumo") -> ModuleType:
    """``libsumo`` (in-process, preferred) or ``traci`` (socket); :class:`SumoError` if neither."""
    order = ["libsumo", "traci"] if prefer == "libsumo" else ["traci", "libsumo"]
    errors = []
    for name in order:
        try:
            return __import__(name)
        except ImportError as err:  # pragma: no cover - depends on the installation
            errors.append(f"{name}: {err}")
    raise SumoError(
        "neither libsumo nor traci is importable (pip install libsumo traci): " + "; ".join(errors)
    )


@dataclass(frozen=True)
class _InternalLane:
    movement: int
    offset_m: float  # distance from the movement's start to this lane's start [m]


class SumoPlant:
    """SUMO behind the :class:`~simulator_bridge.plant.Plant` protocol."""

    def __init__(
        self,
        backend: ModuleType,
        net: Network,
        demand: Demand,
        net_file: Path,
        dt_s: float,
        extension_m: float,
        vehicle_width_m: float,
    ) -> None:
        self.sumo = backend
        self.net = net
        self.demand = demand
        self.dt_s = dt_s
        self.t_s = 0.0
        self._ext = extension_m
        self._seg_index = net.seg_index
        self._edge_len = net.length_m.copy()
        for e in net.entries:
            self._edge_len[e] += extension_m
        info = read_net(net_file)
        lanes = info["lanes"]
        conns = info["connections"]
        assert isinstance(lanes, dict) and isinstance(conns, list)
        chain: dict[str, str] = {}
        for c in ET.parse(net_file).getroot().iter("connection"):
            frm = c.get("from", "")
            if frm.startswith(":") and c.get("via"):
                chain[f"{frm}_{c.get('fromLane', '0')}"] = c.get("via", "")
        by_pair = {(c["from"], c["to"]): c["via"] for c in conns}
        self._internal: dict[str, _InternalLane] = {}
        for m in net.movements:
            via = by_pair.get((net.segments[m.from_segment].id, net.segments[m.to_segment].id))
            off = 0.0
            while via and via in lanes and via not in self._internal:
                self._internal[via] = _InternalLane(m.index, off)
                off += float(lanes[via]["length_m"])
                via = chain.get(via)
        self._internal_total = np.zeros(len(net.movements))
        for lane_id, il in self._internal.items():
            end = il.offset_m + float(lanes[lane_id]["length_m"])
            self._internal_total[il.movement] = max(self._internal_total[il.movement], end)
        self._vars = [
            backend.constants.VAR_ROAD_ID,
            backend.constants.VAR_LANE_ID,
            backend.constants.VAR_LANEPOSITION,
            backend.constants.VAR_ROUTE_INDEX,
            backend.constants.VAR_SPEED,
            backend.constants.VAR_ACCELERATION,
        ]
        self._last_seg: dict[int, int] = {}
        self._active: set[str] = set()
        self._accel_state: dict[int, float] = {}
        self.exit_s = np.full(demand.n, math.nan)
        self.depart_s = np.full(demand.n, math.nan)
        self.collision_pairs: set[tuple[str, str]] = set()
        self.collision_events: list[dict[str, object]] = []
        self.teleports = 0
        self._obs: Observation | None = None
        self._arrived = 0
        #: Drive vehicles from :meth:`apply` (speedMode 0) instead of SUMO's driver model.
        self.external_control = False
        #: Per demand vehicle: which ones are externally driven (``None``: all of them when
        #: :attr:`external_control`). The others stay SUMO (Krauss) drivers obeying the lights.
        self.controlled: NDArray[np.bool_] | None = None
        #: maxSpeed [m/s] set on an externally driven vehicle when it departs (None: its type's).
        self.controlled_max_speed_mps: float | None = None
        # A bundled plant used only for its observation rule (leaders along routes, merges).
        self._shadow = GridPlant(
            net,
            demand,
            dt_s=dt_s,
            speed_mps=1.0,
            entry_clearance_m=1.0,
            headway_m=1.0,
            vehicle_width_m=vehicle_width_m,
        )

    def is_controlled(self, vehicle_id: int) -> bool:
        """True if ``vehicle_id`` is driven by :meth:`apply`, not by SUMO's driver model."""
        if not self.external_control:
            return False
        return self.controlled is None or bool(self.controlled[vehicle_id])

    # ------------------------------------------------------------------ protocol
    @property
    def finished(self) -> bool:
        """True when every vehicle of the demand has left the network."""
        return self._arrived >= self.demand.n

    def observe(self) -> Observation:
        """SUMO's active vehicles in our segment frame, with leaders along their routes."""
        if self._obs is not None:
            return self._obs
        c = self.sumo.constants
        # Only vehicles of this run (libsumo may keep results of an earlier run in the process).
        allres = self.sumo.vehicle.getAllSubscriptionResults()
        res = {vid: allres[vid] for vid in self._active if vid in allres}
        n = len(res)
        ids = np.empty(n, dtype=np.int64)
        seg = np.empty(n, dtype=np.int64)
        hop = np.empty(n, dtype=np.int64)
        move = np.empty(n, dtype=np.int64)
        s = np.empty(n)
        v = np.empty(n)
        a = np.empty(n)
        keep = np.ones(n, dtype=bool)
        routes = self.demand.routes
        moves = self.demand.route_moves
        for k, (vid, r) in enumerate(res.items()):
            i = int(vid)
            ids[k] = i
            road = r[c.VAR_ROAD_ID]
            pos = float(r[c.VAR_LANEPOSITION])
            ri = int(r[c.VAR_ROUTE_INDEX])
            v[k] = float(r[c.VAR_SPEED])
            a[k] = float(r[c.VAR_ACCELERATION])
            if road.startswith(":"):
                il = self._internal.get(r[c.VAR_LANE_ID])
                if il is None or ri + 1 >= routes.shape[1]:
                    keep[k] = False  # teleporting or unknown internal lane
                    continue
                h = ri + 1
                sg = int(routes[i, h])
                mv = il.movement
                scale = self.net.move_length_m[mv] / max(self._internal_total[mv], 1e-9)
                s[k] = -(self.net.length_m[sg] + self.net.move_length_m[mv]) + scale * (
                    il.offset_m + pos
                )
            else:
                sg = self._seg_index.get(road, -1)
                if sg < 0:
                    keep[k] = False
                    continue
                h = ri
                mv = int(moves[i, h])
                s[k] = pos - self._edge_len[sg]
            seg[k], hop[k], move[k] = sg, h, mv
        order = np.flatnonzero(keep)
        order = order[np.argsort(ids[order], kind="stable")]
        ids, seg, hop, move = ids[order], seg[order], hop[order], move[order]
        s, v, a = s[order], v[order], a[order]
        if self.external_control:
            # Our triple-integrator acceleration state (SUMO reports the mean of the last step);
            # SUMO's own for vehicles SUMO drives.
            a = np.array(
                [self._accel_state.get(int(i), float(ak)) for i, ak in zip(ids, a, strict=True)],
                dtype=np.float64,
            )
        entered = np.array(
            [self._last_seg.get(int(i), -2) != int(sg) for i, sg in zip(ids, seg, strict=True)],
            dtype=bool,
        )
        self._last_seg = {int(i): int(sg) for i, sg in zip(ids, seg, strict=True)}
        # Leaders (and merge flags) by the bundled plant's own rule, on SUMO's state.
        sh = self._shadow
        sh.load_state(self.t_s, ids, seg, hop, move, np.column_stack([s, v, a]), entered)
        self._obs = sh.observe()
        return self._obs

    def apply(
        self, jerk_mps3: FloatArray | None = None, accel_mps2: FloatArray | None = None
    ) -> None:
        """Command the observed vehicles (jerk or acceleration, optional) and step SUMO once.

        Rows of vehicles SUMO drives (:meth:`is_controlled` false) are ignored."""
        dt = self.dt_s
        if jerk_mps3 is not None or accel_mps2 is not None:
            obs = self.observe()
            v0, a0 = obs.v_mps, obs.a_mps2
            if jerk_mps3 is not None:
                j = np.nan_to_num(np.asarray(jerk_mps3, dtype=np.float64))
                v1 = v0 + a0 * dt + 0.5 * j * dt * dt
                a1 = a0 + j * dt
            else:
                a1 = np.nan_to_num(np.asarray(accel_mps2, dtype=np.float64))
                v1 = v0 + a1 * dt
            stopped = v1 < 0.0
            v1 = np.where(stopped, 0.0, v1)
            a1 = np.where(stopped, np.maximum(a1, 0.0), a1)
            veh = self.sumo.vehicle
            for i, vi, ai in zip(obs.ids.tolist(), v1.tolist(), a1.tolist(), strict=True):
                if i in self._accel_state:  # externally driven (set on departure)
                    veh.setSpeed(str(i), vi)
                    self._accel_state[i] = ai
        self.sumo.simulationStep()
        self.t_s = float(self.sumo.simulation.getTime())
        sim = self.sumo.simulation
        for vid in sim.getDepartedIDList():
            self._active.add(vid)
            self.sumo.vehicle.subscribe(vid, self._vars)
            self.depart_s[int(vid)] = self.t_s
            if self.is_controlled(int(vid)):
                self.sumo.vehicle.setSpeedMode(vid, KURAMOTO_SPEED_MODE)
                if self.controlled_max_speed_mps is not None:
                    self.sumo.vehicle.setMaxSpeed(vid, self.controlled_max_speed_mps)
                self._accel_state[int(vid)] = 0.0
        for vid in sim.getArrivedIDList():
            self._active.discard(vid)
            self.exit_s[int(vid)] = self.t_s
            self._arrived += 1
            self._accel_state.pop(int(vid), None)
        self.teleports += int(sim.getStartingTeleportNumber())
        for col in sim.getCollisions():
            key = (str(col.collider), str(col.victim))
            if key not in self.collision_pairs:
                self.collision_pairs.add(key)
                if len(self.collision_events) < 50:
                    self.collision_events.append(
                        {
                            "t_s": round(self.t_s, 3),
                            "collider": key[0],
                            "victim": key[1],
                            "type": str(col.type),
                            "lane": str(col.lane),
                        }
                    )
        self._obs = None


@dataclass
class SumoRunResult:
    """A SUMO run: our :class:`RunResult` plus SUMO's own measurements."""

    result: RunResult
    sumo_fuel_g: FloatArray  # HBEFA fuel per vehicle [g] (NaN if unfinished)
    sumo_route_length_m: FloatArray
    teleports: int
    sumo_collisions: int
    collision_events: list[dict[str, object]]
    backend: str
    export: SumoExport


def _parse_tripinfo(path: Path, n: int) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """arrival [s], fuel [g], route length [m], depart delay [s] per vehicle (NaN if absent)."""
    arrival = np.full(n, math.nan)
    fuel = np.full(n, math.nan)
    length = np.full(n, math.nan)
    delay = np.full(n, math.nan)
    if not path.is_file():
        return arrival, fuel, length, delay
    for _, el in ET.iterparse(path, events=("end",)):
        if el.tag != "tripinfo":
            continue
        i = int(el.get("id", "-1"))
        if 0 <= i < n:
            arrival[i] = float(el.get("arrival", "nan"))
            length[i] = float(el.get("routeLength", "nan"))
            delay[i] = float(el.get("departDelay", "nan"))
            em = el.find("emissions")
            if em is not None:
                fuel[i] = float(em.get("fuel_abs", "nan")) / 1000.0  # mg -> g
        el.clear()
    return arrival, fuel, length, delay


@dataclass
class SumoSession:
    """A started SUMO run: the export, the backend, the plant and the run's :class:`Episode`.

    :func:`start_session` builds it, :meth:`Episode.run` steps it, :func:`finish_session`
    closes SUMO and assembles the :class:`SumoRunResult`.
    """

    scenario: Scenario
    controller: str
    design: Design
    demand: Demand
    export: SumoExport
    backend: ModuleType
    plant: SumoPlant
    tripinfo: Path
    t_end_s: float
    episode: Episode
    t0_wall: float

    @property
    def monitor(self) -> SafetyMonitor:
        """The run's safety monitor."""
        return self.episode.monitor


def start_session(
    scenario: Scenario,
    controller: str,
    out_dir: str | Path,
    *,
    cfg: SumoExportConfig | None = None,
    demand: Demand | None = None,
    sumo_home_dir: str | Path | None = None,
    backend: str = "libsumo",
    body: VehicleBodyParams = SMALL_HATCHBACK_1L2,
    fuel_model: FuelModel = SMALL_CAR_1L2_GASOLINE_LINE,
    record: bool = False,
    plan_cache_dir: str | Path | None = None,
) -> SumoSession:
    """Export ``scenario`` to ``out_dir``, start SUMO on it and wrap it in a :class:`SumoPlant`.

    ``controller`` only names the output files (``tripinfo_<controller>.xml``, ...); with
    ``record`` the run keeps SUMO's trajectories (``RunResult.trajectories``, as
    :func:`simulate.run` does; needed by :func:`simulator_bridge.report.write_plots`)."""
    t0 = time.perf_counter()
    cfg = cfg or SumoExportConfig()
    dsg: Design = design(scenario)
    net = dsg.network
    dem = demand if demand is not None else generate_demand(net, scenario.demand)
    out = Path(out_dir)
    exp = export_scenario(
        scenario,
        out,
        cfg=cfg,
        demand=dem,
        sumo_home_dir=sumo_home_dir,
        plan_cache_dir=plan_cache_dir,
        tune_baseline=controller == "baseline",
    )
    mod = load_backend(backend)
    dt = scenario.sim.dt_s
    t_end = scenario.demand.duration_s + scenario.sim.drain_s
    tripinfo = out / f"tripinfo_{controller}.xml"
    cmd = [
        str(sumo_binary("sumo", sumo_home_dir)),
        "-c",
        str(exp.config_file),
        "--tripinfo-output",
        str(tripinfo),
        "--no-warnings",
        "true",
        "--no-step-log",
        "true",
        "--duration-log.statistics",
        "false",
        "--verbose",
        "false",
        "--end",
        f"{t_end:g}",
        "--log",
        str(out / f"sumo_{controller}.log"),
    ]
    mod.start(cmd)
    try:
        plant = SumoPlant(
            mod,
            net,
            dem,
            exp.net_file,
            dt,
            float(cast(float, exp.report["entry_extension_m"])),
            scenario.vehicle.width_m,
        )
    except BaseException:
        mod.close()
        raise
    episode = Episode(
        plant,
        safety_monitor(scenario, dsg),
        EnergyLosses(dem.n, dt, body, fuel_model),
        n_steps=int(math.ceil(t_end / dt)),
        record=record,
    )
    return SumoSession(
        scenario=scenario,
        controller=controller,
        design=dsg,
        demand=dem,
        export=exp,
        backend=mod,
        plant=plant,
        tripinfo=tripinfo,
        t_end_s=t_end,
        episode=episode,
        t0_wall=t0,
    )


def raise_speed_limits(mod: ModuleType, v_max_mps: float, *, vehicle_type: bool) -> None:
    """Let externally driven vehicles reach the tracker's ``v_max`` (+1 m/s) on every lane.

    ``vehicle_type``: raise the shared vType's maxSpeed too (every vehicle externally driven);
    otherwise SUMO drivers keep the type's maxSpeed (= v_d) as their desired speed."""
    if vehicle_type:
        mod.vehicletype.setMaxSpeed(VTYPE_ID, v_max_mps + 1.0)
    for lane in mod.lane.getIDList():
        mod.lane.setMaxSpeed(lane, max(v_max_mps + 1.0, mod.lane.getMaxSpeed(lane)))


def finish_session(session: SumoSession, *, with_paths: bool) -> SumoRunResult:
    """Close SUMO, read its tripinfo and assemble the run's :class:`SumoRunResult`."""
    ss = session
    plant, dem = ss.plant, ss.demand
    backend_name = ss.backend.__name__
    ss.backend.close()
    arrival, sumo_fuel, sumo_len, depart_delay = _parse_tripinfo(ss.tripinfo, dem.n)
    exit_s = np.where(np.isfinite(arrival), arrival, plant.exit_s)
    # Idle fuel while waiting for insertion (our entry queue), as the bundled simulation does.
    admit = np.where(np.isfinite(plant.depart_s), plant.depart_s, math.nan)
    wait = np.where(
        np.isfinite(depart_delay),
        depart_delay,
        np.where(
            np.isfinite(admit), admit - dem.arrival_s, np.clip(plant.t_s - dem.arrival_s, 0, None)
        ),
    )
    wait = np.clip(wait, 0.0, None)
    result = episode_result(
        ss.episode,
        controller=ss.controller,
        scenario=ss.scenario,
        design=ss.design,
        demand=dem,
        exit_s=exit_s,
        admit_s=dem.arrival_s + wait,
        idle_wait_s=wait,
        path_counts=ss.episode.path_counts() if with_paths else {},
        t0_wall=ss.t0_wall,
    )
    return SumoRunResult(
        result=result,
        sumo_fuel_g=sumo_fuel,
        sumo_route_length_m=sumo_len,
        teleports=plant.teleports,
        sumo_collisions=len(plant.collision_pairs),
        collision_events=plant.collision_events,
        backend=backend_name,
        export=ss.export,
    )


def run_sumo(
    scenario: Scenario,
    controller: str,
    out_dir: str | Path,
    *,
    cfg: SumoExportConfig | None = None,
    demand: Demand | None = None,
    sumo_home_dir: str | Path | None = None,
    backend: str = "libsumo",
    body: VehicleBodyParams = SMALL_HATCHBACK_1L2,
    fuel_model: FuelModel = SMALL_CAR_1L2_GASOLINE_LINE,
    progress: Callable[[float, float], None] | None = None,
    record: bool = False,
    plan_cache_dir: str | Path | None = None,
) -> SumoRunResult:
    """Export ``scenario`` to ``out_dir`` and run it in SUMO under ``controller``.

    ``record``: keep SUMO's trajectories in the result (for the plots).

    ``mixed`` (a share of Kuramoto agents among SUMO drivers under SPaT-driven lights) is
    :func:`simulator_bridge.sumo_mixed.run_mixed`."""
    if controller not in SUMO_CONTROLLERS:
        raise ValueError(f"controller must be one of {SUMO_CONTROLLERS}, got {controller!r}")
    ss = start_session(
        scenario,
        controller,
        out_dir,
        cfg=cfg,
        demand=demand,
        sumo_home_dir=sumo_home_dir,
        backend=backend,
        body=body,
        fuel_model=fuel_model,
        record=record,
        plan_cache_dir=plan_cache_dir,
    )
    mod, plant, dsg, dt = ss.backend, ss.plant, ss.design, scenario.sim.dt_s
    try:
        kur: KuramotoController | None = None
        if controller == "actuated":
            for tls in mod.trafficlight.getIDList():
                mod.trafficlight.setProgram(tls, ACTUATED_PROGRAM)
        if controller == "kuramoto":
            plant.external_control = True
            for tls in mod.trafficlight.getIDList():
                mod.trafficlight.setProgram(tls, "off")  # unsignalised
            raise_speed_limits(mod, make_tracker_params(scenario).v_max_mps, vehicle_type=True)
            kur = KuramotoController(
                CoordinationParams.from_design(dsg, dt),
                make_tracker_params(scenario),
                dsg.offsets_rad,
            )
            ss.episode.run(
                kuramoto_control(kur), forget=kur.forget, progress=progress, t_end_s=ss.t_end_s
            )
        else:  # SUMO's own drivers: no commands
            ss.episode.run(lambda obs, step: Command(), progress=progress, t_end_s=ss.t_end_s)
    except BaseException:
        mod.close()
        raise
    return finish_session(ss, with_paths=kur is not None)


def summarize_sumo(run: SumoRunResult) -> dict[str, object]:
    """``runs.<controller>`` of ``summary.json``: :func:`simulate.summarize` keys plus SUMO's.

    ``collisions`` is SUMO's own count (the plant's physics); ``monitor_collisions`` is our
    safety monitor's on the observed states (bodies overlapping on one path).
    """
    res = run.result
    out = summarize(res)
    counted = res.counted & res.finished
    sf = run.sumo_fuel_g[counted]
    sf = sf[np.isfinite(sf)]
    rl = run.sumo_route_length_m[counted]
    rl = rl[np.isfinite(rl)]
    out["monitor_collisions"] = out.get("collisions")
    out["collisions"] = run.sumo_collisions
    out["sumo_fuel_g_mean"] = round(float(sf.mean()), 4) if sf.size else None
    out["sumo_route_length_m_mean"] = round(float(rl.mean()), 4) if rl.size else None
    out["teleports"] = run.teleports
    out["sumo_collision_events"] = run.collision_events[:20]
    out["plant"] = "sumo"
    out["backend"] = run.backend
    if res.controller in ("baseline", "actuated"):
        out.update(_signal_blocks(run))
    return out


def _signal_blocks(run: SumoRunResult) -> dict[str, object]:
    """``signal_plan`` / ``degree_of_saturation`` of a SUMO baseline run (the exported plan)."""
    from simulator_bridge.signal_plan import SignalPlan, approach_flows_veh_h, degree_of_saturation

    res = run.result
    tls = run.export.report["tls"]
    assert isinstance(tls, dict)
    if res.controller == "baseline":
        plan = SignalPlan.model_validate(tls["plan"])
        flows = approach_flows_veh_h(res.design.network, res.scenario.demand)
        return {
            "signal_plan": plan.as_dict(),
            "degree_of_saturation": degree_of_saturation(plan, flows, res.scenario.baseline),
        }
    return {
        "signal_plan": {"method": "SUMO actuated tlLogic", **tls["actuated"]},
        "degree_of_saturation": None,
    }


__all__ = [
    "KURAMOTO_SPEED_MODE",
    "SUMO_CONTROLLERS",
    "SumoPlant",
    "SumoRunResult",
    "SumoSession",
    "finish_session",
    "load_backend",
    "raise_speed_limits",
    "run_sumo",
    "start_session",
    "summarize_sumo",
]
