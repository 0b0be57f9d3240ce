"""Agents on demand (``kv2x plant --agent-requests FILE``, used by ``kv2x up --agents
on-admission``): the plant asks for each vehicle's agent a little before the vehicle can be
admitted, and waits for it before the step that may admit it; the agent leaves when its
vehicle has left (its goodbye state), so the agents alive at once are the vehicles on the
network plus a few per entry queue, not the whole run's demand.

Which vehicles (:meth:`AgentRequests.update`, before every step, on the plant's state):

- *requested* (one line ``<vehicle id>`` appended to the file, once per vehicle, for the
  launcher to start its agent): the first :data:`AHEAD` vehicles of every entry queue (the
  entry link front first, then its spill-back queue; without links the point queue), the
  vehicles arriving within :data:`LEAD_S` of simulated time at a queue shorter than that, and
  any active vehicle not asked for yet;
- *needed* (the step waits until their agents are alive, their liveliness token seen, and
  their state key has a subscriber): the head of every entry queue (only a head is ever
  admitted: :mod:`simulator_bridge.plant.entry_link`, :class:`~simulator_bridge.plant.grid.
  GridPlant`), without entry links also every vehicle that arrives in the step (it may be
  admitted at once), and every active vehicle never seen with its agent.

A vehicle's agent is waited for once: after it was seen alive, its agent's later exit is the
plant's orphan logic's business (:class:`~simulator_bridge.plant_process.orphans.Orphans`),
and a restarted agent rejoins as before. The wait is for processes, not for time: the lockstep
stays deterministic and the run equals the one with every agent started first (and the
in-process run). A needed agent that is not up within ``startup_timeout_s`` ends the run with
:class:`TimeoutError` naming the vehicle.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from simulator_bridge.plant.grid import GridPlant

__all__ = ["AHEAD", "LEAD_S", "AgentRequests"]

AHEAD = 3
"""Vehicles per entry queue whose agents are asked for ahead of their admission (only the head
is waited for; the two behind it start meanwhile, so a queued vehicle's agent is warm)."""
LEAD_S = 10.0
"""A vehicle arriving within this much simulated time at an entry queue shorter than
:data:`AHEAD` is asked for before it arrives [s]."""
ACTIVE = 1
"""``GridPlant.status`` of a vehicle on the network (simulator_bridge.plant.grid.ACTIVE)."""


class AgentRequests:
    """The plant's side of agents on demand over ``path`` (created empty, appended to)."""

    def __init__(
        self, plant: GridPlant, vids: list[str], path: Path, *, ahead: int = AHEAD,
        lead_s: float = LEAD_S,
    ) -> None:
        if ahead < 1:
            raise ValueError(f"ahead={ahead} must be >= 1")
        self.plant, self.vids, self.ahead, self.lead_s = plant, vids, ahead, float(lead_s)
        self.path = path
        path.parent.mkdir(parents=True, exist_ok=True)
        path.touch()
        self.requested: set[int] = set()
        self.ready: set[int] = set()
        """Vehicles whose agent was seen alive with its state key subscribed."""
        self.report: dict[str, Any] = {
            "requested": 0, "waits": 0, "wait_s_total": 0.0, "wait_s_max": 0.0,
            "alive_max": 0, "ahead": ahead, "lead_s": self.lead_s,
        }

    def _queues(self) -> tuple[dict[int, list[int]], int]:
        """Every entry's waiting vehicles, front first, and the index of the first vehicle not
        arrived yet (the demand is in arrival order)."""
        plant = self.plant
        link = plant.entry_link
        if link is not None:
            queues = {e: link.on_link(e) + list(link._spill[e]) for e in link.entries}
            return queues, int(link._next_arrival)
        return {int(e): list(q) for e, q in plant._queues.items()}, int(plant._next_arrival)

    def update(self, t_s: float) -> list[int]:
        """Ask for the agents the plant will soon need (written to the file) and return the
        vehicles whose agents this step needs and that were not seen alive yet."""
        plant, ahead = self.plant, self.ahead
        dem = plant.demand
        queues, nxt = self._queues()
        want: list[int] = []
        need: list[int] = []
        size = {e: len(q) for e, q in queues.items()}
        for q in queues.values():
            if q:
                need.append(q[0])
                want.extend(q[:ahead])
        j = nxt
        arrive_by = t_s + plant.dt_s + 1e-9  # without links an arrival may go at once
        while j < dem.n and dem.arrival_s[j] <= t_s + self.lead_s + 1e-9:
            e = int(dem.entry[j])
            if size.get(e, 0) < ahead:
                want.append(j)
                size[e] = size.get(e, 0) + 1
            if plant.entry_link is None and dem.arrival_s[j] <= arrive_by:
                want.append(j)  # asked for and needed, whatever its queue
                need.append(j)
            j += 1
        active = np.flatnonzero(plant.status == ACTIVE).tolist()
        fresh = [v for v in active if v not in self.ready]
        want.extend(fresh)
        need.extend(fresh)
        new = [v for v in dict.fromkeys(want) if v not in self.requested]
        if new:
            self.requested.update(new)
            self.report["requested"] = len(self.requested)
            with open(self.path, "a", encoding="utf-8") as out:  # whole lines, then closed
                out.write("".join(f"{self.vids[v]}\n" for v in new))
        return [v for v in dict.fromkeys(need) if v not in self.ready]

    def wait(
        self, need: list[int], presence: Any, matched: Callable[[str, float], bool],
        timeout_s: float, stopped: Callable[[], bool],
    ) -> None:
        """Wait until every vehicle of ``need`` has its agent alive (``presence``: the agents'
        liveliness tracker) and its state key subscribed (``matched(vid, timeout)``);
        TimeoutError naming the missing vehicles after ``timeout_s``."""
        if not need:
            return
        t0 = time.monotonic()
        end = t0 + timeout_s
        ids = {self.vids[v] for v in need}

        def up(keys: frozenset[str]) -> bool:
            return ids <= {k.rsplit("/", 1)[-1] for k in keys} or stopped()

        if not presence.wait_until(up, timeout_s=timeout_s):
            missing = sorted(ids - presence.alive_ids("agent"), key=int)
            raise TimeoutError(
                f"agents of vehicles {missing[:10]} not alive {timeout_s} s after the plant "
                f"asked for them (--agent-requests; kv2x up --max-agents too small or the "
                "host out of memory? see the launcher's log)")
        for v in need:
            vid = self.vids[v]
            if not matched(vid, max(0.05, end - time.monotonic())) and not stopped():
                raise TimeoutError(f"no subscriber on the state key of vehicle {vid} "
                                   f"{timeout_s} s after its agent came up")
            self.ready.add(v)
        waited = time.monotonic() - t0
        rep = self.report
        rep["waits"] += 1
        rep["wait_s_total"] = round(rep["wait_s_total"] + waited, 3)
        rep["wait_s_max"] = round(max(rep["wait_s_max"], waited), 3)

    def before_step(
        self, presence: Any, pubs: dict[str, Any], timeout_s: float, stopped: Callable[[], bool]
    ) -> None:
        """Before a step: ask for the agents soon needed, wait for those the step needs."""
        need = self.update(self.plant.t_s)
        self.wait(need, presence, lambda vid, t: bool(pubs[vid].wait_matching(t)), timeout_s,
                  stopped)
        self.report["alive_max"] = max(self.report["alive_max"],
                                       len(presence.alive_ids("agent")))
