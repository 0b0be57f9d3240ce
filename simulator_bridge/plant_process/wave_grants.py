"""The half-wave slot desk of ``kuramoto-slots`` over the bundled plant's demand and
observations (:class:`WaveGrantDesk`, no zenoh): the roadside manager's core
(:class:`infrastructure.slots.wave_desk.WaveDesk`, module docstring there) with the routes of
the plant's demand and its entry gate. The plant node no longer hosts it: it talks to the
roadside wave-slot manager process (:mod:`simulator_bridge.plant_process.wave_link`); this
in-process form drives the same core in tests (the lockstep order without the network).
"""

from __future__ import annotations

from collections.abc import Sequence

from agent.safety.wave_slot_reservation import WaveSlotReservation
from agent.tracker.params import TrackerParams
from infrastructure.slots.wave_desk import WaveDesk
from simulator_bridge.plant.demand import Demand
from simulator_bridge.plant.grid import GridPlant

__all__ = ["WaveGrantDesk"]


class WaveGrantDesk(WaveDesk):
    """:class:`WaveDesk` whose vehicles' routes are the plant's ``demand``'s (also for a
    vehicle admitted through ``wave`` directly); ``plant_id``: the manager id."""

    def __init__(
        self, wave: WaveSlotReservation, demand: Demand, vids: list[str], plant_id: str,
        tracker: TrackerParams,
    ) -> None:
        super().__init__(wave, vids, plant_id, tracker)
        self.demand = demand
        self.plant_id = plant_id

    def moves_of(self, vid: int) -> Sequence[int]:
        """The demand's movements into each segment of the vehicle's route."""
        return [int(m) for m in self.demand.route_moves[vid].tolist()]

    def attach(self, plant: GridPlant) -> None:
        """Gate the plant's entries through the scheduler (as the in-process run)."""
        dem = self.demand
        plant.entry_gate_vehicle = lambda v, t: self.admit(
            v, dem.routes[v], dem.route_moves[v], t
        )
