"""The entry links of a scenario and their lines in a run's summary (see
:mod:`simulator_bridge.plant.entry_link`)."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from agent.coordination.phase import TWO_PI
from agent.design.network_design import Design
from agent.scenario.model import Scenario, scenario_tracker_params
from simulator_bridge.baselines.gipps import GIPPS_1981
from simulator_bridge.evaluation.fuel import FuelModel, VehicleBodyParams
from simulator_bridge.plant.demand import Demand
from simulator_bridge.plant.entry_link import EntryLinks

if TYPE_CHECKING:
    from simulator_bridge.runs.simulate import RunResult

FloatArray = NDArray[np.float64]

#: A vehicle admitted slower than the crests is given the crest it reaches accelerating at this
#: share of the tracker's maximum acceleration (at the full maximum, from rest on ``paper-safe``'s
#: 200 m entry road, v_d = 10.67 m/s, v_max = 13.89 m/s, the slot leaves under 1 s of slack).
CATCH_UP_SHARE = 0.5


def scenario_entry_links(
    scenario: Scenario, dsg: Design, dem: Demand, body: VehicleBodyParams,
    fuel_model: FuelModel,
) -> EntryLinks | None:
    """The upstream entry links of ``scenario`` (None when ``demand.entry_link_length_m`` is 0).

    Vehicles enter them at the design speed ``v_d`` (the speed at which the plant admitted
    them before, for every controller) and follow Gipps' mean driver (Gipps 1981) at that
    desired speed. A gated entry's admission zone is one wavelength of the entry segment (a
    crest position always lies in it) and its crests move at that segment's wave speed
    ``omega_n lambda_e / 2 pi``."""
    length = scenario.demand.entry_link_length_m
    if length <= 0.0:
        return None
    net = dsg.network
    entries = [int(e) for e in net.entries]
    lam = np.broadcast_to(np.asarray(dsg.wavelengths_m, dtype=np.float64), net.length_m.shape)
    zone = {e: min(float(lam[e]), 0.5 * length) for e in entries}
    crest = {e: dsg.omega_rad_s * float(lam[e]) / TWO_PI for e in entries}
    gipps = GIPPS_1981.model_copy(update={"vehicle_length_m": scenario.vehicle.length_m})
    return EntryLinks(
        dem.n, entries,
        length_m=length,
        entry_speed_mps=dsg.speed_mps,
        gipps=gipps,
        headway_m=scenario.design.safety_distance_m,
        clearance_m=scenario.demand.entry_clearance_m,
        entry_brake_mps2=2.0,  # GridPlant's entry_brake_mps2 default (the same entry rule)
        reference_speed_mps=scenario.speed_limit_mps,
        body=body,
        fuel_model=fuel_model,
        gate_zone_m=zone,
        crest_speed_mps=crest,
        wavelength_m={e: float(lam[e]) for e in entries},
        catch_up_accel_mps2=CATCH_UP_SHARE * scenario_tracker_params(scenario).a_max_mps2,
    )


def entry_summary(res: RunResult, counted: NDArray[np.bool_]) -> dict[str, object]:
    """``entry_delay_s_mean`` (time lost before the first box, entry queue included: demand
    time to the entry segment's stop line, less the link at the entry speed and the entry
    segment at the delay reference speed), ``entry_queue_max_veh`` and the link's counters,
    for any run (without a link the point queue is the whole entry)."""
    out: dict[str, object] = {}
    link = res.extra.get("entry_link")
    if res.hop_time_s is None or res.design is None:
        return out
    net = res.design.network
    entry_seg = res.demand.routes[:, 0]
    t_line = res.admit_s + res.hop_time_s[:, 0]
    free = net.length_m[entry_seg] / res.delay_reference_speed_mps
    link_free = res.entry_free_s if res.entry_free_s is not None else 0.0
    lost = t_line - res.arrival_s - free - link_free
    ok = counted & np.isfinite(lost)
    out["entry_delay_s_mean"] = round(float(lost[ok].mean()), 4) if ok.any() else None
    fuel = res.extra.get("entry_link_fuel_g")
    fin = counted & np.isfinite(res.exit_s)
    if isinstance(fuel, np.ndarray) and fin.any():
        # fuel burnt before the admission point beyond the link's cruise fuel (queueing,
        # braking, idling, creeping; the spill-back queue's idling) [g], in fuel_g_mean
        out["entry_fuel_g_mean"] = round(float(fuel[fin].mean()), 4)
    if isinstance(link, dict):
        out["entry_queue_max_veh"] = link["queue_max_veh"]
        out["entry_link"] = link
    else:
        out["entry_queue_max_veh"] = int(res.queue[:, 1].max()) if res.queue.size else 0
    return out


__all__ = ["entry_summary", "scenario_entry_links"]
