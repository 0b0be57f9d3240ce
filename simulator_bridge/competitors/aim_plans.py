"""The AIM vehicles' settings and plans: driver limits from the scenario, the intersection
manager of a design, a reserved plan and the minimum-jerk arrival's first jerk."""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from agent.arrays import FloatArray
from agent.design.network_design import Design
from agent.scenario.model import Scenario, scenario_tracker_params
from simulator_bridge.competitors.aim_law_kernel import (
    bounded_k,
    free_rollout_k,
    min_jerk_u0_k,
    speed_law_k,
)
from simulator_bridge.competitors.aim_manager import AimParams, ReservationManager, TileMap

#: ``(x0, x1, x2) = A^-1 (da, dv / T, ds / T^2)`` with ``u(t) = x0/T + x1 t/T^2 + x2 t^2/T^3``:
#: the minimum-jerk plan's jerk as a quadratic in t for fixed initial and final states.
_MIN_JERK_A = np.array([[1.0, 1 / 2, 1 / 3], [1 / 2, 1 / 6, 1 / 12], [1 / 6, 1 / 24, 1 / 60]])
MIN_JERK_ROW0: tuple[float, float, float] = tuple(np.linalg.inv(_MIN_JERK_A)[0].tolist())


class AimDriverParams(BaseModel):
    """Settings of the AIM driver agents (vehicle bounds come from the scenario)."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    dt_s: float = Field(gt=0, le=1, description="Control step [s]")
    cruise_speed_mps: float = Field(gt=0, le=40, description="Desired speed [m/s]")
    v_max_mps: float = Field(gt=0, le=40, description="Speed bound [m/s]")
    a_min_mps2: float = Field(lt=0, description="Acceleration bound, braking [m/s^2]")
    a_max_mps2: float = Field(gt=0, description="Acceleration bound [m/s^2]")
    jerk_min_mps3: float = Field(lt=0, description="Jerk bound [m/s^3]")
    jerk_max_mps3: float = Field(gt=0, description="Jerk bound [m/s^3]")
    comfort_decel_mps2: float = Field(gt=0, description="Braking curve to a stop line [m/s^2]")
    comfort_jerk_mps3: float = Field(gt=0, description="Jerk of the braking curve [m/s^3]")
    emergency_decel_mps2: float = Field(gt=0, description="Supervisor's emergency braking")
    emergency_jerk_mps3: float = Field(gt=0, description="Supervisor's emergency jerk")
    headway_m: float = Field(gt=0, description="Front-to-front safety distance S [m]")
    headway_margin_m: float = Field(default=0.3, ge=0, description="Kept on top of S in plans")
    hold_margin_m: float = Field(gt=0, description="A held vehicle stops this far before [m]")
    request_distance_m: float = Field(default=60.0, gt=0, description="Ask from here on [m]")
    retry_s: float = Field(default=0.5, gt=0, description="Back-off after a refusal [s]")
    recheck_s: float = Field(
        default=0.5, gt=0, description="A granted plan is re-checked this often before the line [s]"
    )
    accel_plan_mps2: float = Field(default=1.5, gt=0, description="Planned acceleration [m/s^2]")
    speed_gain_per_s: float = Field(default=1.0, gt=0, description="Speed law gain [1/s]")
    accel_gain_per_s: float = Field(default=3.0, gt=0, description="Acceleration law gain [1/s]")
    horizon_s: float = Field(default=40.0, gt=0, description="Longest trajectory rolled out [s]")
    deviation_m: float = Field(default=0.05, gt=0, description="Off its plan beyond this [m]")
    box_min_speed_mps: float = Field(
        default=3.0, ge=0, description="A plan may not slow down in the box below this [m/s]"
    )

    @cached_property
    def bounds(self) -> tuple[float, float, float, float, float, float]:
        """The bounded jerk's settings, in :mod:`~simulator_bridge.competitors.aim_law_kernel`'s
        order."""
        return (self.dt_s, self.a_min_mps2, self.a_max_mps2, self.v_max_mps,
                self.jerk_min_mps3, self.jerk_max_mps3)

    @cached_property
    def law(self) -> tuple[float, float, float]:
        """The speed law's gains and braking, in the kernels' order."""
        return (self.speed_gain_per_s, self.accel_gain_per_s, self.comfort_decel_mps2)

    @cached_property
    def brake(self) -> tuple[float, float, float, float, float]:
        """The free roll-out's braking settings, in the kernels' order."""
        return (self.comfort_decel_mps2 / self.comfort_jerk_mps3, self.emergency_decel_mps2,
                self.emergency_jerk_mps3, self.cruise_speed_mps, self.dt_s**3 / 6.0)

    @cached_property
    def roll(self) -> tuple[float, float, float, float, float, float]:
        """A request's roll-out settings (cruise and least box speed, ``dt**3 / 6``, the
        minimum-jerk plan's first row), in the kernels' order."""
        return (self.cruise_speed_mps, self.box_min_speed_mps, self.dt_s**3 / 6.0,
                *MIN_JERK_ROW0)

    @cached_property
    def rollout_steps(self) -> int:
        """Steps of the longest roll-out (the horizon)."""
        return int(math.ceil(self.horizon_s / self.dt_s))


#: The driver's fields that are the tracker's bounds of the same names.
_TRACKER_BOUNDS = ("v_max_mps", "a_min_mps2", "a_max_mps2", "jerk_min_mps3", "jerk_max_mps3")
#: The driver's fields that are the supervisor's limits of the same names.
_SUPERVISOR_LIMITS = (
    "comfort_decel_mps2", "comfort_jerk_mps3", "emergency_decel_mps2", "emergency_jerk_mps3",
    "hold_margin_m",
)


def aim_driver_params(scenario: Scenario) -> AimDriverParams:
    """The driver settings of ``scenario``: the tracker's bounds (``v_max`` = speed limit), the
    supervisor's braking limits and hold margin, the design's safety distance."""
    tp = scenario_tracker_params(scenario)
    sup = scenario.supervisor
    same_named = {k: getattr(tp, k) for k in _TRACKER_BOUNDS}
    same_named.update({k: getattr(sup, k) for k in _SUPERVISOR_LIMITS})
    return AimDriverParams(
        dt_s=scenario.sim.dt_s,
        cruise_speed_mps=tp.v_max_mps,
        headway_m=scenario.design.safety_distance_m,
        accel_plan_mps2=min(1.5, tp.a_max_mps2),
        **same_named,
    )


def aim_manager(scenario: Scenario, dsg: Design) -> ReservationManager:
    """The reservation manager of ``scenario``: the design's conflict gap ``g``, the time
    buffer one plant step (the safety monitor samples occupancy once per step)."""
    veh = scenario.vehicle
    params = AimParams(
        gap_s=dsg.safety_gap_s, time_buffer_s=scenario.sim.dt_s,
        length_m=veh.length_m, width_m=veh.width_m,
    )
    return ReservationManager(TileMap(dsg.network, params))


@dataclass
class Plan:
    """A granted trajectory: jerk per step from ``step0`` and the states it leads to (the
    approach's frame: progress past its stop line) [m, m/s, m/s^2]."""

    step0: int
    intersection: int
    move: int
    approach: int
    jerk: FloatArray  # (K,)
    s: FloatArray  # (K + 1,)
    v: FloatArray
    a: FloatArray
    #: last plan index at which the vehicle can still stop comfortably before its stop line
    #: (its re-check point; -1: committed when granted)
    k_commit: int = -1


def min_jerk_u0(s: float, v: float, a: float, t_go: float, v_f: float, a_f: float) -> float:
    """Initial jerk of the minimum-jerk plan from ``(s, v, a)`` to ``(0, v_f, a_f)`` in
    ``t_go`` [s] (the closed form of :func:`agent.tracker.plan.solve_min_jerk`)."""
    return float(min_jerk_u0_k(MIN_JERK_ROW0, s, v, a, t_go, v_f, a_f))


def bounded_f(p: AimDriverParams, v: float, a: float, u: float) -> float:
    """Jerk ``u`` clipped so that the next acceleration and speed stay inside the bounds of
    ``p`` (speed >= 0, <= ``v_max``), one vehicle in float arithmetic."""
    return float(bounded_k(p.bounds, v, a, u))


def speed_law_f(p: AimDriverParams, v: float, a: float, v_ref: float) -> float:
    """The jerk-limited speed law towards ``v_ref`` (one vehicle, float)."""
    return float(speed_law_k(p.bounds, p.law, v, a, v_ref))


def free_v_ref(p: AimDriverParams, s: FloatArray, v: FloatArray, x_stop: FloatArray) -> FloatArray:
    """Reference speed of a vehicle without a plan: the cruise speed, capped by the braking
    curve to its stop point ``x_stop`` [m] (+inf: none) less the distance covered while the
    braking builds up (the law reaches the comfortable deceleration in about its jerk time)."""
    lag_s = p.comfort_decel_mps2 / p.comfort_jerk_mps3
    room = np.where(np.isfinite(x_stop), np.maximum(x_stop - s - v * lag_s, 0.0), 1e9)
    return np.minimum(p.cruise_speed_mps, np.sqrt(2.0 * p.comfort_decel_mps2 * room))


def rollout_taken(out: FloatArray, k: int) -> tuple[FloatArray, FloatArray, FloatArray,
                                                     FloatArray] | None:
    """A roll-out kernel's result (``out`` (4, n + 1), K steps; -1: none) as jerk (K,) and
    s, v, a (K + 1,) of their own, or None."""
    if k < 0:
        return None
    return out[0, :k].copy(), out[1, :k + 1].copy(), out[2, :k + 1].copy(), out[3, :k + 1].copy()


def free_rollout(
    p: AimDriverParams, s: float, v: float, a: float, x_stop: float, n: int,
    x_hard: FloatArray | None = None,
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """``n`` states (the first is ``(s, v, a)``) of a vehicle driving the law of a vehicle
    without a plan on the plant's step (as :meth:`AimController.control` drives it): towards
    ``min(x_stop, x_hard[k])`` [m] (its line; per step its leader's stop point less the
    headway, or its held stop line), and where that would take its emergency stop point past
    ``x_hard`` it brakes with the emergency profile, as the supervisor would make it."""
    hard = np.empty(0) if x_hard is None else np.ascontiguousarray(x_hard, dtype=np.float64)
    out = np.empty((3, n))
    free_rollout_k(p.bounds, p.law, p.brake, float(s), float(v), float(a), float(x_stop), hard,
                   x_hard is not None, out)
    return out[0], out[1], out[2]
