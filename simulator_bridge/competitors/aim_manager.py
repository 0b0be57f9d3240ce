"""An intersection manager in the style of AIM (Dresner & Stone, "A Multiagent Approach to
Autonomous Intersection Management", JAIR 31, 2008): first-come-first-served reservation of
space-time tiles of each box (pure numpy, no I/O).

Idea (from the paper, implemented here from its description): the box is cut into square tiles;
a vehicle asks the manager for a passage, described by the trajectory it will drive through the
box; the manager sweeps the vehicle's body (enlarged by a *static buffer*) along the trajectory,
finds the time interval in which each tile is touched (widened by a *time buffer* on both
sides) and grants the request only if no tile is then held by a conflicting reservation less
than the gap ``g`` away. Requests are served in the order they arrive (FCFS); a refused vehicle
slows down and asks again later (:mod:`simulator_bridge.competitors.aim_control`).

Geometry (:class:`TileMap`): for every movement, the body is covered by discs along its path
centreline (spacing ``sample_m``; radius ``sqrt((W/2)^2 + (sample_m/2)^2) + static_buffer_m``,
which covers the ``L x W`` rectangle between samples). For every tile the movement's map holds
the range of *front progress* ``q`` (distance of the front bumper past the stop line, along the
path) over which some body sample touches the tile, widened by one sample spacing on each side.
A trajectory (front progress at increasing times, non-decreasing) then touches the tile from the
last sample time before ``q_in`` to the first sample time after ``q_out``: conservative to the
trajectory's sampling.

The manager itself (:class:`ReservationManager`, with :func:`movement_intervals`) needs only a
:class:`ResourceMap`: per movement its box, approach and resources with their front-progress
ranges. :class:`TileMap` is the bundled grid's; a SUMO network's conflict zones are another
(:class:`simulator_bridge.sumo.aim_zones.ZoneMap`), so one FCFS core serves both plants.

Conflicts: reservations of different approaches of one box (the grid's boxes have two; their
movements cross or merge inside the box) conflict on a tile they both touch. Two vehicles of one
approach share a lane and are kept apart by the car-following rule (:mod:`agent.safety.supervisor`),
not by the table. Guarantee: if a tile's padded intervals of two approaches are ``>= g`` apart,
the bodies (as swept by the trajectories given) never touch a common point of the box less
than ``g + 2 * time_buffer_s`` apart (the ``g`` of the design is kept with the buffer spare for
the plant's sampling); a vehicle that drives the trajectory it reserved keeps it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from agent.arrays import FloatArray, IntArray
from agent.counters import Counters
from agent.design.network import HEADINGS, Network


class AimParams(BaseModel):
    """Settings of the reservation manager."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    gap_s: float = Field(ge=0, le=10, description="Least time between conflicting occupancies "
                                                  "of one tile [s] (the design gap g)")
    tile_m: float = Field(default=0.5, gt=0, le=5, description="Side of a square tile [m]")
    static_buffer_m: float = Field(
        default=0.2, ge=0, le=2, description="Added around the vehicle body [m]"
    )
    time_buffer_s: float = Field(
        default=0.1, ge=0, le=2, description="Added before and after each tile interval [s]"
    )
    sample_m: float = Field(
        default=0.1, gt=0, le=1, description="Spacing of the body samples along the path [m]"
    )
    length_m: float = Field(gt=0, le=30, description="Vehicle length L [m]")
    width_m: float = Field(gt=0, le=5, description="Vehicle width W [m]")


@dataclass(frozen=True)
class MovementTiles:
    """Tiles of one box touched by one movement: indices and the front-progress range [m]."""

    movement: int
    intersection: int
    approach: int  # from_segment
    tiles: IntArray  # (k,) tile indices of the box
    q_in_m: FloatArray  # (k,) front progress from which the tile may be touched [m]
    q_out_m: FloatArray  # (k,) front progress after which it is not [m]
    clear_m: float  # front progress at which the body (with buffer) has left the box [m]


def movement_intervals(
    mt: MovementTiles, t_s: FloatArray, q_m: FloatArray
) -> tuple[IntArray, FloatArray, FloatArray]:
    """The resources (tiles, or conflict zones on another plant) of ``mt`` touched by its
    movement driving front progress ``q_m`` [m] at times ``t_s`` [s] (non-decreasing; it must
    reach :attr:`MovementTiles.clear_m`), and their occupancy intervals (start, end) [s],
    without the time buffer: from the last sample strictly before ``q_in`` (``-inf`` when the
    trajectory starts inside) to the first sample at or after ``q_out`` (module note). Pure:
    the scheduling core that every plant's resource map shares."""
    move = mt.movement
    if q_m.size == 0 or q_m[-1] < mt.clear_m:
        raise ValueError(
            f"trajectory of movement {move} ends at progress "
            f"{float(q_m[-1]) if q_m.size else math.nan:.3f} m, before the box is clear "
            f"({mt.clear_m:.3f} m)"
        )
    if q_m.size > 1 and np.any(np.diff(q_m) < -1e-9):
        raise ValueError(f"trajectory of movement {move}: front progress must not decrease")
    # last sample strictly before q_in (the first one if none), first sample at/after q_out
    i_in = np.searchsorted(q_m, mt.q_in_m, side="left") - 1
    i_out = np.searchsorted(q_m, mt.q_out_m, side="left")
    start = t_s[np.clip(i_in, 0, q_m.size - 1)]
    start = np.where(i_in < 0, -np.inf, start)  # touched from before the trajectory began
    end = t_s[np.clip(i_out, 0, q_m.size - 1)]
    return mt.tiles, start, end


class ResourceMap(Protocol):
    """What :class:`ReservationManager` needs of a plant's geometry: per movement its
    :class:`MovementTiles` (box, approach, resources and their front-progress ranges), the
    number of boxes and of resources per box, and the gap and time buffer (``params``)."""

    movements: list[MovementTiles]

    @property
    def params(self) -> AimParams:
        """The gap ``g`` and the time buffer (its ``gap_s``, ``time_buffer_s``)."""
        ...

    @property
    def n_boxes(self) -> int:
        """Number of boxes (one reservation table each)."""
        ...

    def n_resources(self, box: int) -> int:
        """Number of resources (tiles, zones) of box ``box``."""
        ...


def _path_xy(net: Network, move: int, q: FloatArray) -> FloatArray:
    """Points ``(n, 2)`` at path coordinate ``q`` [m] of movement ``move`` (0: its stop line;
    negative: on the approach; past the path's end: on the exit road)."""
    m = net.movements[move]
    src = net.segments[m.from_segment]
    dst = net.segments[m.to_segment]
    h_in = np.array(HEADINGS[src.heading])
    h_out = np.array(HEADINGS[dst.heading])
    entry = np.array(src.stop_xy)
    out = np.empty((q.size, 2))
    before = q < 0
    after = q > m.length_m
    inside = ~before & ~after
    out[before] = entry + h_in * q[before, None]
    end = net.xy(np.array([m.to_segment]), np.array([-dst.length_m]), np.array([move]))[0]
    out[after] = end + h_out * (q[after] - m.length_m)[:, None]
    if inside.any():
        k = int(inside.sum())
        s = q[inside] - m.length_m - dst.length_m
        out[inside] = net.xy(
            np.full(k, m.to_segment, dtype=np.int64), s, np.full(k, move, dtype=np.int64)
        )
    return out


class TileMap:
    """The tiles of every box and, per movement, the tiles its body touches (module note)."""

    def __init__(self, net: Network, params: AimParams) -> None:
        self.net = net
        self.params = params
        p = params
        self.n_side: list[int] = []
        self.movements: list[MovementTiles] = []
        for inter in net.intersections:
            self.n_side.append(max(1, math.ceil(inter.box_m / p.tile_m - 1e-9)))
        radius = math.hypot(p.width_m / 2, p.sample_m / 2) + p.static_buffer_m
        for m in net.movements:
            inter = net.intersections[m.intersection]
            n = self.n_side[m.intersection]
            side = inter.box_m / n
            cx, cy = inter.center_xy
            x0 = cx - inter.box_m / 2 + side * np.arange(n)
            y0 = cy - inter.box_m / 2 + side * np.arange(n)
            # tile (i, j): x in [x0[i], x0[i] + side], y in [y0[j], y0[j] + side]; index i*n + j
            tx0 = np.repeat(x0, n)
            ty0 = np.tile(y0, n)
            q_front = np.arange(-radius - p.sample_m,
                                m.length_m + p.length_m + radius + 2 * p.sample_m, p.sample_m)
            q_body = np.arange(0.0, p.length_m + p.sample_m / 2, p.sample_m)  # front to rear
            q_in = np.full(n * n, np.inf)
            q_out = np.full(n * n, -np.inf)
            for qf in q_front:
                pts = _path_xy(net, m.index, qf - q_body)
                # distance from each point to each tile (closed squares)
                dx = np.maximum(np.maximum(tx0[None, :] - pts[:, :1], 0.0),
                                pts[:, :1] - (tx0[None, :] + side))
                dy = np.maximum(np.maximum(ty0[None, :] - pts[:, 1:], 0.0),
                                pts[:, 1:] - (ty0[None, :] + side))
                hit = ((dx * dx + dy * dy) <= radius * radius).any(axis=0)
                if hit.any():
                    q_in[hit] = np.minimum(q_in[hit], qf)
                    q_out[hit] = np.maximum(q_out[hit], qf)
            used = np.flatnonzero(np.isfinite(q_in))
            clear = float(q_out[used].max() + p.sample_m) if used.size else 0.0
            self.movements.append(MovementTiles(
                movement=m.index,
                intersection=m.intersection,
                approach=m.from_segment,
                tiles=used.astype(np.int64),
                q_in_m=q_in[used] - p.sample_m,
                q_out_m=q_out[used] + p.sample_m,
                clear_m=clear,
            ))

    @property
    def n_boxes(self) -> int:
        """Number of boxes of the network."""
        return len(self.net.intersections)

    def n_resources(self, box: int) -> int:
        """Number of tiles of box ``box``."""
        return self.n_side[box] ** 2

    def intervals(
        self, move: int, t_s: FloatArray, q_m: FloatArray
    ) -> tuple[IntArray, FloatArray, FloatArray]:
        """Tiles touched by movement ``move`` driving front progress ``q_m`` at times ``t_s``
        and their occupancy intervals (:func:`movement_intervals`)."""
        return movement_intervals(self.movements[move], t_s, q_m)


@dataclass
class Reservation:
    """One granted passage: a vehicle's tiles of one box and their padded intervals [s]."""

    vehicle: int
    intersection: int
    approach: int
    movement: int
    tiles: IntArray
    start_s: FloatArray  # padded by the time buffer
    end_s: FloatArray
    arrival_s: float  # front at the stop line [s]

    @property
    def last_s(self) -> float:
        """End of the last padded interval [s]."""
        return float(self.end_s.max()) if self.end_s.size else -math.inf


@dataclass
class AimReport(Counters):
    """Counters of the manager."""

    requests: int = 0
    granted: int = 0
    refused: int = 0
    cancelled: int = 0
    amended: int = 0


class ReservationManager:
    """The reservation tables of every box (one per intersection), FCFS on request order."""

    def __init__(self, tiles: ResourceMap) -> None:
        self.tiles = tiles
        self.params = tiles.params
        self._table: list[dict[int, Reservation]] = [{} for _ in range(tiles.n_boxes)]
        self.report = AimReport()

    def reservations(self, intersection: int) -> list[Reservation]:
        """The live reservations of one box."""
        return list(self._table[intersection].values())

    def holds(self, vehicle: int, intersection: int) -> bool:
        """Whether ``vehicle`` holds a reservation of box ``intersection``."""
        return vehicle in self._table[intersection]

    def candidate(
        self, vehicle: int, move: int, t_s: FloatArray, q_m: FloatArray, arrival_s: float
    ) -> Reservation:
        """The reservation that the trajectory ``(t_s, q_m)`` of ``move`` would take."""
        mt = self.tiles.movements[move]
        tiles, start, end = movement_intervals(mt, t_s, q_m)
        b = self.params.time_buffer_s
        return Reservation(vehicle, mt.intersection, mt.approach, move, tiles,
                           start - b, end + b, arrival_s)

    def conflicts(self, cand: Reservation) -> list[int]:
        """Vehicles whose reservations of the box conflict with ``cand`` (module note)."""
        g = self.params.gap_s
        out = []
        n_tiles = self.tiles.n_resources(cand.intersection)
        c_start = np.full(n_tiles, np.nan)
        c_end = np.full(n_tiles, np.nan)
        c_start[cand.tiles] = cand.start_s
        c_end[cand.tiles] = cand.end_s
        for res in self._table[cand.intersection].values():
            if res.approach == cand.approach or res.vehicle == cand.vehicle:
                continue
            s2 = c_start[res.tiles]
            e2 = c_end[res.tiles]
            both = np.isfinite(e2)
            if not both.any():
                continue
            s2, e2 = s2[both], e2[both]
            s1, e1 = res.start_s[both], res.end_s[both]
            clash = (s2 < e1 + g) & (s1 < e2 + g)
            if clash.any():
                out.append(res.vehicle)
        return out

    def request(
        self, vehicle: int, move: int, t_s: FloatArray, q_m: FloatArray, arrival_s: float
    ) -> Reservation | None:
        """Grant the passage ``(t_s, q_m)`` of ``move`` to ``vehicle`` if it conflicts with no
        reservation held (first come, first served); None (refused) otherwise. A vehicle's
        earlier reservation of the same box is replaced when the new one is granted."""
        self.report.requests += 1
        cand = self.candidate(vehicle, move, t_s, q_m, arrival_s)
        if self.conflicts(cand):
            self.report.refused += 1
            return None
        self._table[cand.intersection][vehicle] = cand
        self.report.granted += 1
        return cand

    def amend(
        self, vehicle: int, move: int, t_s: FloatArray, q_m: FloatArray, arrival_s: float
    ) -> list[int]:
        """A vehicle that cannot keep its granted trajectory and can no longer stop before its
        line: its reservation of the box becomes the union, tile by tile, of the one held and
        the passage ``(t_s, q_m)`` it is now expected to drive (tiles the passage has not
        cleared by its end are held to +inf), without a check (it is coming anyway). Returns
        the vehicles whose reservations now conflict with it (to be revoked)."""
        mt = self.tiles.movements[move]
        if q_m.size == 0 or q_m[-1] < mt.clear_m:
            last = float(q_m[-1]) if q_m.size else mt.clear_m
            t_s = np.append(t_s, np.inf)
            q_m = np.append(q_m, max(mt.clear_m, last))
        cand = self.candidate(vehicle, move, t_s, q_m, arrival_s)
        old = self._table[cand.intersection].get(vehicle)
        if old is not None and old.movement == move:
            cand.start_s = np.minimum(cand.start_s, old.start_s)
            cand.end_s = np.maximum(cand.end_s, old.end_s)
            cand.arrival_s = min(cand.arrival_s, old.arrival_s)
        self._table[cand.intersection][vehicle] = cand
        self.report.amended += 1
        return self.conflicts(cand)

    def cancel(self, vehicle: int, intersection: int) -> None:
        """Give a reservation back (the vehicle cannot keep it); no error if none."""
        if self._table[intersection].pop(vehicle, None) is not None:
            self.report.cancelled += 1

    def release(self, vehicle: int) -> None:
        """Drop every reservation of ``vehicle`` (it left the network)."""
        for table in self._table:
            table.pop(vehicle, None)

    def expire(self, t_s: float) -> None:
        """Drop reservations whose last padded interval ended more than ``g`` before ``t_s``
        (no later request can conflict with them)."""
        g = self.params.gap_s
        for table in self._table:
            done = [v for v, r in table.items() if r.last_s + g < t_s]
            for v in done:
                del table[v]


__all__ = [
    "AimParams", "AimReport", "MovementTiles", "Reservation", "ReservationManager",
    "ResourceMap", "TileMap", "movement_intervals",
]
