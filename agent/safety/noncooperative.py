"""Yielding to non-cooperating vehicles at the boxes (pure numpy, no I/O).

A non-cooperating vehicle (a vehicle without its agent, announced by the roadside's proxy, see
:mod:`agent.wire.proxy_msg`) sends no phase and follows no slot: the Kuramoto design no longer keeps
the crossing flows apart from it. What the others know is its perceived state; from it
:func:`occupancy_bounds` bounds when it can be at each conflict point of its box:

* it enters a zone no earlier than if it held ``max(a, 0)`` from now (up to the speed limit):
  it is not assumed to brake (:func:`predict_positions`, ``early``);
* it leaves it no later than if it held ``min(a, 0)`` (``late``; infinite if it would stop
  before leaving: it may stand inside).

A cooperating vehicle whose own plan through the same conflict point does not keep the design
gap ``g`` to that window, and that can still stop before its stop line (emergency profile), is
held at the line (:class:`YieldGate`: a virtual obstacle enforced by the car-following rule of
:mod:`agent.safety.supervisor`). The hold is kept until the non-cooperating vehicle has cleared the
point, stands still before entering it, or is gone (towed, left, or cooperating again); the
Kuramoto layer then moves the held vehicle to a later wave. A vehicle that can no longer stop
is not held (``too_late``: the vehicles' slots keep them apart unless the other left its slot).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from agent.arrays import FloatArray
from agent.counters import Counters
from agent.design.network import Network
from agent.safety.box_gate import conflict_zones, movement_between, occupancy_interval
from agent.safety.safe_following import SupervisorParams, stop_distance_m

HORIZON_STEPS = 80
"""Steps of the kinematic predictions of a non-cooperating vehicle."""


def predict_positions(
    s_m: float, v_mps: float, a_mps2: float, dt_s: float, steps: int, v_max_mps: float
) -> FloatArray:
    """Positions at ``t + k dt`` (``k = 1..steps``) holding the acceleration ``a_mps2``, the
    speed clipped to ``[0, v_max_mps]`` [m]."""
    k = np.arange(1, steps + 1, dtype=np.float64)
    v = np.clip(v_mps + a_mps2 * k * dt_s, 0.0, max(v_max_mps, v_mps))
    v_prev = np.concatenate([[v_mps], v[:-1]])
    return np.asarray(s_m + np.cumsum(0.5 * (v + v_prev) * dt_s), dtype=np.float64)


@dataclass(frozen=True)
class NonCooperating:
    """One non-cooperating vehicle as perceived: its box progress ``prog_m`` (distance past the
    stop line of the box it approaches or is in [m]), speed [m/s], acceleration [m/s^2] and the
    movement through that box (-1: none, e.g. on an exit segment)."""

    vehicle_id: str
    move: int
    prog_m: float
    v_mps: float
    a_mps2: float


def box_progress(
    net: Network, seg: int, s_m: float, from_seg: int, next_seg: int
) -> tuple[int, float]:
    """Movement and box progress [m] of a vehicle on ``seg`` at ``s_m``: inside the box into
    ``seg`` (came from ``from_seg``, ``s_m < -length``) or approaching the box after ``seg``
    (towards ``next_seg``); ``(-1, nan)`` when neither (an exit segment, past a box)."""
    length = float(net.length_m[seg])
    if from_seg >= 0 and s_m < -length:
        m = int(movement_between(net, np.array([from_seg]), np.array([seg]))[0])
        if m >= 0:
            return m, s_m + length + float(net.move_length_m[m])
    if next_seg >= 0:
        m = int(movement_between(net, np.array([seg]), np.array([next_seg]))[0])
        if m >= 0:
            return m, s_m
    return -1, math.nan


def occupancy_bounds(
    veh: NonCooperating, enter_m: float, leave_m: float, dt_s: float, v_max_mps: float
) -> tuple[float, float]:
    """Earliest entry and latest exit [s from now] of a non-cooperating vehicle's front in
    ``[enter_m, leave_m]`` (box progress); ``(-inf, -inf)`` once it has left, ``(inf, inf)``
    if it cannot reach the zone (standing still before it)."""
    early = predict_positions(veh.prog_m, veh.v_mps, max(veh.a_mps2, 0.0), dt_s,
                              HORIZON_STEPS, v_max_mps)
    late = predict_positions(veh.prog_m, veh.v_mps, min(veh.a_mps2, 0.0), dt_s,
                             HORIZON_STEPS, v_max_mps)
    t_in, _ = occupancy_interval(early, veh.prog_m, enter_m, leave_m, dt_s)
    _, t_out = occupancy_interval(late, veh.prog_m, enter_m, leave_m, dt_s)
    if t_in == -math.inf:
        return (-math.inf, -math.inf)
    return (t_in, t_out)


@dataclass
class YieldReport(Counters):
    """Counters of a :class:`YieldGate` over a run."""

    holds: int = 0
    """Steps the own vehicle was held for a non-cooperating vehicle."""
    yields: int = 0
    """Holds begun (one per non-cooperating vehicle and approach)."""
    too_late: int = 0
    """Steps with a conflict the own vehicle could no longer stop for."""
    vehicles: set[str] = field(default_factory=set)
    """Non-cooperating vehicles whose window met the own vehicle's passage."""


class YieldGate:
    """One cooperating vehicle's yield to the non-cooperating vehicles (see the module
    docstring): :meth:`step` says whether it must hold at its stop line this step."""

    def __init__(self, net: Network, params: SupervisorParams, length_m: float, width_m: float,
                 v_max_mps: float) -> None:
        self.net = net
        self.params = params
        self.v_max_mps = v_max_mps
        self.zones = conflict_zones(net, length_m, width_m, params.headway_m)
        self._yielding: set[str] = set()
        """Non-cooperating vehicles held for (kept until they cleared, stand or are gone)."""
        self.report = YieldReport()

    def _window(self, own_move: int, other: NonCooperating, dt_s: float
                ) -> list[tuple[int, float, float]]:
        """The other's (point, earliest entry, latest exit) at the points it shares with
        ``own_move``, for the points it has not left yet."""
        if other.move < 0 or other.move == own_move:
            return []
        net = self.net
        if net.movements[other.move].intersection != net.movements[own_move].intersection:
            return []
        mine = {z.point for z in self.zones[own_move]}
        out = []
        for z in self.zones[other.move]:
            if z.point not in mine:
                continue
            t_in, t_out = occupancy_bounds(other, z.enter_m, z.leave_m, dt_s, self.v_max_mps)
            if t_in != -math.inf:
                out.append((z.point, t_in, t_out))
        return out

    def step(
        self, own_move: int, own_s_m: float, own_v_mps: float, own_a_mps2: float,
        own_plan_m: FloatArray | None, others: list[NonCooperating], dt_s: float,
    ) -> bool:
        """Whether the own vehicle (approaching the box of ``own_move`` at ``own_s_m`` in its
        approach frame, with its planned positions ``own_plan_m`` at ``t + k dt``) must hold
        before its stop line for one of ``others``."""
        present = {o.vehicle_id for o in others}
        self._yielding &= present
        if own_move < 0 or own_s_m >= 0.0:
            self._yielding.clear()  # in or past the box: nothing to yield any more
            return False
        p = self.params
        d_em = float(stop_distance_m(np.array([own_v_mps]), np.array([own_a_mps2]),
                                     p.emergency_decel_mps2, p.emergency_jerk_mps3)[0])
        can_stop = own_s_m + d_em <= 0.0
        plan = own_plan_m
        if plan is None or plan.size < 2:
            plan = predict_positions(own_s_m, own_v_mps, 0.0, dt_s, HORIZON_STEPS, math.inf)
        zone = {z.point: z for z in self.zones[own_move]}
        hold = False
        for other in others:
            win = self._window(own_move, other, dt_s)
            if other.vehicle_id in self._yielding:
                # keep yielding while it can still come through a shared point
                if any(math.isfinite(t_in) for _pt, t_in, _t_out in win):
                    hold = True
                    continue
                self._yielding.discard(other.vehicle_id)
            for pt, b0, b1 in win:
                if not math.isfinite(b0):
                    continue  # stands before the point: cannot reach it
                z = zone[pt]
                a0, a1 = occupancy_interval(plan, own_s_m, z.enter_m, z.leave_m, dt_s)
                if a0 < b1 + p.gap_s and b0 < a1 + p.gap_s:
                    self.report.vehicles.add(other.vehicle_id)
                    if can_stop:
                        self._yielding.add(other.vehicle_id)
                        self.report.yields += 1
                        hold = True
                    else:
                        self.report.too_late += 1
                    break
        if hold:
            self.report.holds += 1
        return hold


__all__ = [
    "HORIZON_STEPS", "NonCooperating", "YieldGate", "YieldReport", "box_progress",
    "occupancy_bounds", "predict_positions",
]
