"""Demand: seeded Poisson arrivals per entry road and their routes (paper Section IV.B).

The same :class:`Demand` (injection times and paths) is replayed for every controller, as the
paper does ("the same vehicle injection times and paths").
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from agent.design.network import Network
from agent.scenario.specs import DemandSpec


@dataclass(frozen=True)
class Demand:
    """Vehicles in entry order: arrival time [s], entry segment and route (segment indices)."""

    arrival_s: NDArray[np.float64]  # (V,) sorted
    entry: NDArray[np.int64]  # (V,)
    routes: NDArray[np.int64]  # (V, H) segment indices, padded with -1
    route_moves: NDArray[np.int64]  # (V, H) movement leading into routes[:, h] (-1 for entry)
    route_length_m: NDArray[np.float64]  # (V,) path length entry start -> network exit [m]

    @property
    def n(self) -> int:
        """Number of vehicles."""
        return int(self.arrival_s.size)


def generate_demand(net: Network, spec: DemandSpec) -> Demand:
    """Poisson arrivals at ``spec.rate_veh_h`` on every entry for ``spec.duration_s``; at each
    intersection with a right turn a vehicle turns right with probability ``right_turn_share``."""
    rng = np.random.default_rng(spec.seed)
    rate_per_s = spec.rate_veh_h / 3600.0
    times: list[float] = []
    entries: list[int] = []
    for e in net.entries:
        t = 0.0
        while True:
            t += float(rng.exponential(1.0 / rate_per_s))
            if t >= spec.duration_s:
                break
            times.append(t)
            entries.append(e)
    order = np.argsort(np.asarray(times), kind="stable")
    arrival = np.asarray(times, dtype=np.float64)[order]
    entry = np.asarray(entries, dtype=np.int64)[order]
    max_hops = len(net.segments)
    routes = np.full((arrival.size, max_hops), -1, dtype=np.int64)
    moves = np.full((arrival.size, max_hops), -1, dtype=np.int64)
    length = np.zeros(arrival.size)
    # Route draws happen in entry order after all arrival draws: a route never depends on
    # another entry's arrivals.
    for v in range(arrival.size):
        seg = int(entry[v])
        h = 0
        routes[v, 0] = seg
        total = float(net.length_m[seg])
        while True:
            st, rt = int(net.next_straight[seg]), int(net.next_right[seg])
            if st < 0 and rt < 0:
                break
            if rt >= 0 and rng.random() < spec.right_turn_share:
                nxt, mv = rt, int(net.move_right[seg])
            else:
                nxt, mv = st, int(net.move_straight[seg])
            h += 1
            routes[v, h] = nxt
            moves[v, h] = mv
            total += float(net.move_length_m[mv] + net.length_m[nxt])
            seg = nxt
        length[v] = total
    keep = int((routes >= 0).sum(axis=1).max()) if arrival.size else 1
    return Demand(arrival, entry, routes[:, :keep], moves[:, :keep], length)
