"""Last applied plans of the controller's vehicles in one array (a row per vehicle).

:class:`agent.controller.kuramoto.KuramotoController` predicts a leader by the leader's own last
plan
(positions over the horizon). Kept as one ``(capacity, H)`` array with a row per vehicle id, the
plans of a whole batch are stored with one assignment and its leaders' plans read with one
gather, instead of a dictionary of per-vehicle arrays stacked every step. The array is copied on
write and handed out read-only, so a plan read with :meth:`PlanBank.get` stays what it was.
"""

from __future__ import annotations

from itertools import repeat
from typing import cast

import numpy as np
from numpy.typing import ArrayLike

from agent.arrays import FloatArray, IntArray


class PlanBank:
    """Plans ``(H,)`` by vehicle id; rows of vehicles that left are reused."""

    def __init__(self, horizon_steps: int, capacity: int = 64) -> None:
        """An empty bank for plans of ``horizon_steps`` positions."""
        self.h = int(horizon_steps)
        self._data = np.empty((max(1, capacity), self.h))
        self._data.flags.writeable = False
        self._row: dict[int, int] = {}
        self._free: list[int] = []
        self._next = 0

    def __len__(self) -> int:
        """Number of vehicles with a plan."""
        return len(self._row)

    def _slot(self, vid: int, data: FloatArray) -> tuple[int, FloatArray]:
        """Row of ``vid`` (a new one if needed) in ``data``, grown (copied) if full."""
        r = self._row.get(vid)
        if r is None:
            if self._free:
                r = self._free.pop()
            else:
                r = self._next
                self._next += 1
                if r >= data.shape[0]:
                    grown = np.empty((2 * data.shape[0], self.h))
                    grown[: data.shape[0]] = data
                    data = grown
            self._row[vid] = r
        return r, data

    def get(self, vehicle_id: int) -> FloatArray | None:
        """The vehicle's plan (a read-only snapshot: the bank's array is never written after it
        is stored, a write copies it), or None."""
        r = self._row.get(int(vehicle_id))
        return None if r is None else self._data[r]

    def set(self, vehicle_id: int, plan_s_m: ArrayLike) -> None:
        """Store one plan of shape ``(H,)``."""
        plan = np.asarray(plan_s_m, dtype=np.float64)
        if plan.shape != (self.h,):
            raise ValueError(f"plan_s_m must have shape ({self.h},), got {plan.shape}")
        self.set_many([int(vehicle_id)], plan[None, :])

    def set_many(self, ids: list[int], plans: FloatArray) -> None:
        """Store the plans ``(N, H)`` of the vehicles ``ids`` (one copy and one assignment)."""
        data = self._data.copy()
        get = self._row.get
        known = [get(v) for v in ids]
        if None in known:  # new vehicles: rows of their own, in order
            for k, v in enumerate(ids):
                if known[k] is None:
                    known[k], data = self._slot(v, data)
        rows = cast("list[int]", known)
        data[rows] = plans
        data.flags.writeable = False
        self._data = data

    def rows(self, ids: list[int]) -> IntArray:
        """Bank rows of ``ids`` (-1: no plan), for :meth:`take`."""
        return np.fromiter(map(self._row.get, ids, repeat(-1, len(ids))), np.int64,
                           count=len(ids))

    def take(self, rows: IntArray) -> FloatArray:
        """Plans ``(len(rows), H)`` at bank rows (all >= 0), a copy."""
        return self._data[rows]

    def forget(self, vehicle_id: int) -> None:
        """Drop a vehicle's plan (no error if unknown)."""
        r = self._row.pop(int(vehicle_id), None)
        if r is not None:
            self._free.append(r)
