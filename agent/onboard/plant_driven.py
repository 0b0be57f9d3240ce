"""Whether the plant drives the own vehicle (:class:`PlantDriven`): an orphan of the plant
(:class:`simulator_bridge.plant_process.orphans.OrphanPolicy`; the agent missed too many
deadlines) still gets its states, but outside their barrier list (``StateMsg.active_ids``).

While the plant drives the vehicle (its fallback law), the agent keeps running its steps and
sending commands (that is how the plant sees it answer again), and takes its phase from the
vehicle's position each step, as on entering a segment, so that its beacons stay true to the
vehicle and it rejoins from the vehicle's current state: on the first state back in the
barrier the phase is taken from the position once more. Braked by the plant, the vehicle is off
its slot on that segment, so it yields to every crossing peer at the segment's box
(:meth:`agent.onboard.proxies.ProxyView.mark_disrupted`), as one held up by a proxied vehicle
does.
"""

from __future__ import annotations

__all__ = ["PlantDriven"]


class PlantDriven:
    """The own vehicle's place in the plant's barrier, state by state, with its counts."""

    def __init__(self, vid: str) -> None:
        self.vid = vid
        self.outside = False
        """Whether the last state left the own vehicle out of its barrier list."""
        self.steps = 0
        """States answered while the plant drove the vehicle."""
        self.rejoins = 0
        """States back in the barrier after states outside it."""

    def resync(self, active_ids: tuple[str, ...] | None) -> bool:
        """Take a state's barrier list (None: no barrier, nothing changes); True when the own
        phase is to be taken from the position: outside the list, or back in it for the first
        state."""
        if active_ids is None:
            return False
        out = self.vid not in active_ids
        back = self.outside and not out
        self.outside = out
        self.steps += out
        self.rejoins += back
        return out or back

    def report(self) -> dict[str, int]:
        """The agent report's ``plant_driven`` block."""
        return {"steps": self.steps, "rejoins": self.rejoins}
