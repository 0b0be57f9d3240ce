"""The bundled plant of a scenario: the grid plant on its demand, with the scenario's upstream
entry links (:func:`grid_plant`)."""

from __future__ import annotations

from agent.design.network_design import Design
from agent.scenario.model import Scenario
from simulator_bridge.plant.demand import Demand
from simulator_bridge.plant.entry_link_setup import scenario_entry_links
from simulator_bridge.plant.fuel import (
    SMALL_CAR_1L2_GASOLINE_LINE,
    SMALL_HATCHBACK_1L2,
    FuelModel,
    VehicleBodyParams,
)
from simulator_bridge.plant.grid import GridPlant


def grid_plant(
    scenario: Scenario,
    dsg: Design,
    dem: Demand,
    *,
    entry_link: bool = False,
    body: VehicleBodyParams = SMALL_HATCHBACK_1L2,
    fuel_model: FuelModel = SMALL_CAR_1L2_GASOLINE_LINE,
) -> GridPlant:
    """The bundled plant of ``scenario`` (designed as ``dsg``) on the demand ``dem``; with
    ``entry_link`` its entries are the scenario's upstream entry links
    (:func:`simulator_bridge.plant.entry_link_setup.scenario_entry_links`, none if their length is
    0)."""
    links = scenario_entry_links(scenario, dsg, dem, body, fuel_model) if entry_link else None
    return GridPlant(
        dsg.network,
        dem,
        dt_s=scenario.sim.dt_s,
        speed_mps=dsg.speed_mps,
        entry_clearance_m=scenario.demand.entry_clearance_m,
        headway_m=scenario.design.safety_distance_m,
        vehicle_width_m=scenario.vehicle.width_m,
        entry_link=links,
    )
