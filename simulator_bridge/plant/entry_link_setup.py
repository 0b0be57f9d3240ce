"""The entry links of a scenario and their lines in a run's summary (see
:mod:`simulator_bridge.plant.entry_link`)."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from agent.coordination.phase import TWO_PI
from agent.design.network_design import Design
from agent.scenario.model import Scenario, scenario_tracker_params
from simulator_bridge.plant.demand import Demand
from simulator_bridge.plant.entry_link import EntryLinks
from simulator_bridge.plant.fuel import FuelModel, VehicleBodyParams
from simulator_bridge.plant.gipps import GIPPS_1981

if TYPE_CHECKING:
    pass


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


__all__ = ["scenario_entry_links"]
