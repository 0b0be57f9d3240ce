"""A SUMO run's lifecycle: export, start SUMO, wrap it in a :class:`SumoPlant` and an
:class:`Episode` (:func:`start_session`), then close SUMO, read its tripinfo and assemble the
:class:`SumoRunResult` (:func:`finish_session`). The runs (:func:`simulator_bridge.sumo.run.
run_sumo`, :func:`simulator_bridge.sumo.mixed.run_mixed`) step the episode in between.
"""

from __future__ import annotations

import math
import time
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path
from types import ModuleType
from typing import TypedDict, cast

import numpy as np

from agent.arrays import FloatArray
from agent.design.network_design import Design, design
from agent.scenario.model import Scenario
from simulator_bridge.evaluation.episode import Episode
from simulator_bridge.evaluation.safety import SafetyMonitor
from simulator_bridge.plant.demand import Demand, generate_demand
from simulator_bridge.plant.fuel import (
    SMALL_CAR_1L2_GASOLINE_LINE,
    SMALL_HATCHBACK_1L2,
    FuelModel,
    VehicleBodyParams,
)
from simulator_bridge.runs.simulate import RunResult, episode_result, scenario_episode
from simulator_bridge.sumo.config import SumoExportConfig
from simulator_bridge.sumo.export import VTYPE_ID, SumoExport, export_scenario
from simulator_bridge.sumo.hbefa import hbefa_idle_gps
from simulator_bridge.sumo.plant import SumoPlant, SumoStepper, load_backend
from simulator_bridge.sumo.ssm import read_ssm, ssm_options
from simulator_bridge.sumo.tools import sumo_binary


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
    #: SUMO's SSM device (:func:`simulator_bridge.sumo.ssm.read_ssm`): TTC, PET
    ssm: dict[str, object] = field(default_factory=dict)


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


class SessionOptions(TypedDict, total=False):
    """The keyword options of :func:`start_session` that a run passes through unchanged."""

    cfg: SumoExportConfig | None
    demand: Demand | None
    sumo_home_dir: str | Path | None
    backend: str
    body: VehicleBodyParams
    fuel_model: FuelModel
    record: bool
    plan_cache_dir: str | Path | None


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
    idle_fuel_gps: float
    """SUMO's emission class at idle [g/s]: its fuel of the insertion wait (see
    :func:`tripinfo_times`)."""
    #: what a run's controller reports beside the episode (e.g. ``aim``'s counters)
    extra: dict[str, object] = field(default_factory=dict)
    #: the run adds its vehicles itself when it admits them (``kuramoto-slots``,
    #: :mod:`simulator_bridge.sumo.slots`): their insertion wait is their departure minus the
    #: demand's arrival, not SUMO's departDelay (counted from the add)
    added_at_admission: bool = False
    #: Started on the vehicle type alone (``start_session(gated=True)``): no route-file vehicle.
    gated: bool = False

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
    gated: bool = False,
) -> SumoSession:
    """Export ``scenario`` to ``out_dir``, start SUMO on it and wrap it in a :class:`SumoPlant`.

    ``gated``: an entry gate adds every vehicle itself (``kuramoto``, ``kuramoto-slots``:
    :class:`simulator_bridge.sumo.slots.SlotInsertion`), so SUMO loads the vehicle type alone
    (:attr:`SumoExport.types_file`), not the demand of the route file: SUMO loads a route-file
    vehicle as late as the step in which it departs, too late to be withdrawn.

    ``controller`` only names the output files (``tripinfo_<controller>.xml``, ...); with
    ``record`` the run keeps SUMO's trajectories (``RunResult.trajectories``, as
    :func:`simulate.run` does; needed by :func:`simulator_bridge.report.plots.write_plots`)."""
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
    cmd = sumo_command(exp, out, controller, t_end, sumo_home_dir)
    if gated:
        cmd += ["--route-files", str(exp.types_file)]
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
    episode = scenario_episode(plant, scenario, dsg, dem.n, body, fuel_model, record=record)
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
        idle_fuel_gps=hbefa_idle_gps(cfg.emission_class),
        gated=gated,
    )


def sumo_command(
    exp: SumoExport, out: Path, controller: str, t_end_s: float,
    sumo_home_dir: str | Path | None,
) -> list[str]:
    """SUMO's command line for a run of ``controller`` on the export: its tripinfo, log and SSM
    files in ``out`` (named after the controller), quiet, ending at ``t_end_s``."""
    return [
        str(sumo_binary("sumo", sumo_home_dir)),
        "-c",
        str(exp.config_file),
        "--tripinfo-output",
        str(out / f"tripinfo_{controller}.xml"),
        "--no-warnings",
        "true",
        "--no-step-log",
        "true",
        "--duration-log.statistics",
        "false",
        "--verbose",
        "false",
        "--end",
        f"{t_end_s:g}",
        "--log",
        str(out / f"sumo_{controller}.log"),
        *ssm_options(out / f"ssm_{controller}.xml"),
    ]


def raise_speed_limits(mod: ModuleType, v_max_mps: float, *, vehicle_type: bool) -> None:
    """Let externally driven vehicles reach the tracker's ``v_max`` (+1 m/s) on every lane.

    ``vehicle_type``: raise the shared vType's maxSpeed too (every vehicle externally driven);
    otherwise SUMO drivers keep the type's maxSpeed (= v_d) as their desired speed."""
    if vehicle_type:
        mod.vehicletype.setMaxSpeed(VTYPE_ID, v_max_mps + 1.0)
    for lane in mod.lane.getIDList():
        mod.lane.setMaxSpeed(lane, max(v_max_mps + 1.0, mod.lane.getMaxSpeed(lane)))


def tripinfo_times(
    tripinfo: Path, plant: SumoStepper, dem: Demand, idle_fuel_gps: float,
    *, added_at_admission: bool = False,
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """Exit time [s], insertion wait [s] (SUMO's departDelay, else departure or now minus the
    demand's arrival), SUMO's fuel [g] and route length [m] per vehicle of a closed SUMO run.

    SUMO's emissions device starts at the insertion, our fuel model's idle fuel at the demand's
    arrival: SUMO's fuel gets the insertion wait at its class's idle rate ``idle_fuel_gps``
    [g/s], so both numbers cover the same span, arrival to exit. ``added_at_admission``
    (:attr:`SumoSession.added_at_admission`): the wait is the departure minus the arrival."""
    arrival, sumo_fuel, sumo_len, depart_delay = _parse_tripinfo(tripinfo, dem.n)
    if added_at_admission:
        depart_delay = np.full(dem.n, math.nan)
    exit_s = np.where(np.isfinite(arrival), arrival, plant.exit_s)
    admit = np.where(np.isfinite(plant.depart_s), plant.depart_s, math.nan)
    wait = np.where(
        np.isfinite(depart_delay),
        depart_delay,
        np.where(
            np.isfinite(admit), admit - dem.arrival_s, np.clip(plant.t_s - dem.arrival_s, 0, None)
        ),
    )
    wait = np.clip(wait, 0.0, None)
    return exit_s, wait, sumo_fuel + idle_fuel_gps * wait, sumo_len


def finish_session(session: SumoSession, *, with_paths: bool) -> SumoRunResult:
    """Close SUMO, read its tripinfo and assemble the run's :class:`SumoRunResult`."""
    ss = session
    plant, dem = ss.plant, ss.demand
    backend_name = ss.backend.__name__
    ss.backend.close()
    # Idle fuel while waiting for insertion (our entry queue), as the bundled simulation does.
    exit_s, wait, sumo_fuel, sumo_len = tripinfo_times(
        ss.tripinfo, plant, dem, ss.idle_fuel_gps, added_at_admission=ss.added_at_admission)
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
        ssm=read_ssm(ss.tripinfo.with_name(f"ssm_{ss.controller}.xml")),
    )


__all__ = [
    "SessionOptions",
    "SumoRunResult",
    "SumoSession",
    "finish_session",
    "raise_speed_limits",
    "start_session",
    "sumo_command",
    "tripinfo_times",
]
