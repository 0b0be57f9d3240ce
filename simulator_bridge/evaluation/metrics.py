"""Per-vehicle traffic metrics beyond delay and fuel: stops, stopped time, delay per approach and
per movement (what a traffic engineer reads off a signal study).

* A **stop** is a vehicle whose speed falls below :data:`STOP_SPEED_MPS` after it has moved
  faster than that (each fall counts once, until it moves again); **stopped time** is the time
  spent below it after first moving. The wait in an entry queue before admission is reported
  separately (``entry_wait_s_mean``), not as a stop.
* **Delay per approach** of hop ``h`` of a route (the time on segment ``routes[h]``, including
  the box of the movement that led into it) is that time less the free-flow time over the same
  distance at the reference speed (the road's speed limit). It is charged to the approach
  ``routes[h]`` and to the movement taken at its end (``route_moves[h + 1]``), i.e. to the stop
  line where the vehicle queued; the last hop is charged to the exit.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from agent.arrays import FloatArray, IntArray
from agent.design.network import MovementKind, Network
from simulator_bridge.plant import compiled as _compiled

#: Speed [m/s] below which a vehicle counts as stopped.
STOP_SPEED_MPS = 0.5


class StopAndHopAccumulator:
    """Per-step bookkeeping of stops, stopped time and time per route hop (vectorised)."""

    def __init__(self, n_vehicles: int, max_hops: int, dt_s: float) -> None:
        self.dt_s = dt_s
        self.stops = np.zeros(n_vehicles, dtype=np.int64)
        self.stopped_s = np.zeros(n_vehicles)
        self.hop_time_s = np.zeros((n_vehicles, max(max_hops, 1)))
        self._moved = np.zeros(n_vehicles, dtype=bool)
        self._stopped = np.zeros(n_vehicles, dtype=bool)
        #: Add with the compiled kernel (:func:`simulator_bridge.evaluation.kernels.
        #: stop_hop_accumulate`); False: :meth:`add_reference` (same totals).
        self.compiled = _compiled.AVAILABLE
        self._k: Any = _compiled.kernels("evaluation.kernels") if self.compiled else None

    def add(self, ids: IntArray, v_mps: FloatArray, hop: IntArray) -> None:
        """One step of the observed vehicles ``ids`` with speeds and route hop indices."""
        if ids.size == 0:
            return
        if self.compiled:
            self._k.stop_hop_accumulate(
                ids, v_mps, np.asarray(hop, dtype=np.int64), STOP_SPEED_MPS, float(self.dt_s),
                self.stops, self.stopped_s, self.hop_time_s, self._moved, self._stopped,
            )
            return
        self.add_reference(ids, v_mps, hop)

    def add_reference(self, ids: IntArray, v_mps: FloatArray, hop: IntArray) -> None:
        """:meth:`add` in numpy (the reference the compiled kernel is tested against)."""
        if ids.size == 0:
            return
        slow = v_mps < STOP_SPEED_MPS
        moved = self._moved[ids]
        new_stop = slow & moved & ~self._stopped[ids]
        self.stops[ids[new_stop]] += 1
        self.stopped_s[ids[slow & moved]] += self.dt_s
        self._stopped[ids] = slow & moved
        self._moved[ids] = moved | ~slow
        self.hop_time_s[ids, np.minimum(hop, self.hop_time_s.shape[1] - 1)] += self.dt_s


def hop_free_time_s(
    net: Network, routes: IntArray, route_moves: IntArray, speed_mps: float
) -> FloatArray:
    """Free-flow time [s] of every route hop (segment plus the box leading into it); 0 padded."""
    seg_len = np.where(routes >= 0, net.length_m[np.maximum(routes, 0)], 0.0)
    mv_len = np.where(route_moves >= 0, net.move_length_m[np.maximum(route_moves, 0)], 0.0)
    return (seg_len + mv_len) / speed_mps


def _label(net: Network, move: int) -> str:
    m = net.movements[move]
    kind = "straight" if m.kind == MovementKind.STRAIGHT else "right"
    return (
        f"{net.intersections[m.intersection].id} {net.segments[m.from_segment].id}->"
        f"{net.segments[m.to_segment].id} {kind}"
    )


def delay_by_approach(
    net: Network,
    routes: IntArray,
    route_moves: IntArray,
    hop_time_s: FloatArray,
    speed_mps: float,
    vehicles: NDArray[np.bool_],
) -> dict[str, dict[str, dict[str, float | int]]]:
    """Mean delay [s] and vehicle count per approach segment and per movement (see module)."""
    routes, moves = routes[vehicles], route_moves[vehicles]
    delay = hop_time_s[vehicles, : routes.shape[1]] - hop_free_time_s(net, routes, moves, speed_mps)
    nxt_move = np.full_like(moves, -1)
    nxt_move[:, :-1] = moves[:, 1:]
    on = routes >= 0
    out: dict[str, dict[str, dict[str, float | int]]] = {"approach": {}, "movement": {}}
    for key, labels in (("approach", routes), ("movement", nxt_move)):
        lab = labels[on]
        d = delay[on]
        for value in np.unique(lab):
            sel = lab == value
            if key == "approach":
                name = net.segments[int(value)].id
            else:
                name = "exit" if value < 0 else _label(net, int(value))
            out[key][name] = {
                "delay_s_mean": round(float(d[sel].mean()), 3),
                "vehicles": int(sel.sum()),
            }
    return out
