"""Safety supervisor: the layer between the Kuramoto tracker and the actuator that makes the
safety margins a guarantee instead of a hope (pure numpy, no I/O).

The tracker plans for comfort and for the slot; it brakes at most ``a_min`` and may miss. These
rules sit after it:

* **Car following** (:func:`filter_jerk`): every vehicle keeps the *stopping invariant* towards
  the obstacle ahead of it, ``s + D(v, a) <= X``: if the leader (or a held stop line) started an
  emergency stop now, the vehicle could stop behind it with the headway ``S`` to spare. ``D`` is
  the distance of a jerk-limited emergency stop (:func:`stop_distance_m`), the leader's stop point
  ``X = s_l + D(v_l, a_l) - S`` is the least position its front can ever reach (no vehicle brakes
  harder than the emergency profile). The commanded jerk is the largest one, at most the tracker's,
  that keeps the invariant after one step; the emergency jerk always does (following the profile
  leaves the stop point unchanged, and the leader's stop point can only move forward). This is the
  responsibility-sensitive-safety distance with equal braking capability on both vehicles.
* **Box admission** (:class:`BoxGate`): before the last point at which a vehicle can still stop
  comfortably before its stop line, it asks for its passage through every conflict point of the
  box (the crossing point of two straight flows; the merge point of a right turn into the crossing
  road). Its occupancy interval, predicted from its own plan, must keep at least the design gap
  ``g`` to the intervals of the vehicles already admitted at that point, and its leader's stop
  point must lie beyond the box (a vehicle never waits inside a box: no spill-back). Otherwise it is
  held: a virtual obstacle at the stop line, enforced by the car-following rule, and the Kuramoto
  layer moves it to a later wave. Admission is first come (earliest predicted entry), once per
  vehicle and box.

* **Merges** (:func:`merge_projection`, optional, off by default): a right turn and the
  straight movement into the same exit are projected onto the exit lane before they meet, and
  the one behind follows the one ahead by the car-following rule. Without it a turning vehicle
  already sees the exit lane's last vehicle as its leader (the plant reports it), but a straight
  vehicle meets a turner ahead only when the turner's body reaches its lane.

What is guaranteed and what is not: the car-following invariant holds for any leader behaviour
within the emergency profile (proved above; the bundled plant has no other disturbance), so no
two vehicles of one lane (or of a merge) come closer than the headway. Crossing conflicts are
prevented by the Kuramoto design (servicing) and the slot check, not by this module, unless box
admission is switched on (``SupervisorSpec.box_admission``); admission is exact for the vehicles'
plans, an admitted vehicle slowed afterwards shifts its interval, and on the paper grid it
congested the network (holds cascade: 308 s/km instead of 30 over 600 s), so it is off by
default and experimental. The monitors (:mod:`simulator_bridge.evaluation.safety`) measure every
run.
"""

from __future__ import annotations

import math
from types import ModuleType
from typing import TYPE_CHECKING

import numpy as np

from agent.arrays import BoolArray, FloatArray, IntArray
from agent.design.network import Network
from agent.design.network_design import Design
from agent.jit import compiled_for
from agent.safety.box_gate import BoxGate, FleetStep, GateReport, GateStep, merge_projection
from agent.safety.safe_following import (
    FILTER_ITERATIONS,
    SupervisorParams,
    filter_jerk,
    step_state,
    stop_distance_m,
)

if TYPE_CHECKING:
    from agent.scenario.model import Scenario


class Supervisor:
    """Box admission plus the car-following rule for one batch of vehicles per step."""

    def __init__(self, net: Network, params: SupervisorParams, length_m: float, width_m: float):
        self.params = params
        self.net = net
        self.length_m = length_m
        self.gate = BoxGate(net, params, length_m, width_m)

    @property
    def report(self) -> GateReport:
        """The run's counters."""
        return self.gate.report

    def forget(self, vehicle_id: int) -> None:
        """Drop a vehicle that left the network."""
        self.gate.forget(vehicle_id)

    def step(
        self, fleet: FleetStep, jerk_mps3: FloatArray, hold: BoolArray | None = None
    ) -> tuple[FloatArray, BoolArray]:
        """The supervised jerk and the held mask of one step (see the module docstring);
        ``hold``: rows held at their stop line on top of box admission (e.g. yielding to a
        non-cooperating vehicle, :class:`agent.safety.noncooperative.YieldGate`)."""
        p = self.params
        dt_s = fleet.dt_s
        gs = self.gate.step(fleet) if p.admission else None
        held = np.zeros(fleet.ids.size, dtype=bool) if gs is None else gs.held
        if hold is not None:
            held = held | hold
        # A fleet runs the car-following rule as compiled loops (agent.safety.safe_following_
        # kernel, equal to the bit to the numpy form); one vehicle numpy (no numba import).
        kernel: ModuleType | None = None
        if compiled_for(fleet.ids.size):
            from agent.safety import safe_following_kernel as kernel
        state, obstacle, limit = self._leader_bounds(fleet, kernel)
        gs = self._with_merge_projection(fleet, state, gs, held)
        if gs is not None and gs.merge_follower.size:
            self._bound_by_merge_leaders(gs, state, dt_s, obstacle, limit)
        if np.count_nonzero(held):
            obstacle[held] = np.minimum(obstacle[held], -p.hold_margin_m)
        if kernel is not None:  # filter_jerk's compiled form without its argument checks
            jerk, changed = kernel.filter_jerk_rows(
                state, np.asarray(jerk_mps3, dtype=np.float64), obstacle, limit, dt_s, dt_s**3,
                p.emergency_decel_mps2, p.emergency_jerk_mps3, FILTER_ITERATIONS,
            )
        else:
            jerk, changed = filter_jerk(state, jerk_mps3, obstacle, dt_s, p, position_limit_m=limit)
        self.gate.report.interventions += int(np.count_nonzero(changed))
        return jerk, held

    def _least_next(
        self, state: FloatArray, lr: IntArray, lead_s: FloatArray, dt_s: float
    ) -> FloatArray:
        """A leader's least position after one step (braking with the emergency jerk)."""
        s1, _v1, _a1 = step_state(
            lead_s, state[lr, 1], state[lr, 2],
            np.full(lr.size, -self.params.emergency_jerk_mps3), dt_s,
        )
        return np.maximum(s1, lead_s)  # a stopped vehicle does not roll back

    def _leader_bounds(
        self, fleet: FleetStep, kernel: ModuleType | None
    ) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Each row's stop point of its plant leader less the headway (``obstacle``) and the
        leader's least position after one step less the headway (``limit``), inf without a
        leader; with the state the car-following rule reads (contiguous for ``kernel``)."""
        p = self.params
        dt_s, state, leader, leader_s_m = fleet.dt_s, fleet.state, fleet.leader, fleet.leader_s_m
        s_hw = p.headway_m + p.headway_margin_m
        if kernel is not None:
            state = np.ascontiguousarray(state, dtype=np.float64)
            obstacle, limit = kernel.leader_bounds(
                state,
                np.ascontiguousarray(leader, dtype=np.int64),
                np.ascontiguousarray(leader_s_m, dtype=np.float64),
                p.emergency_decel_mps2, p.emergency_jerk_mps3, s_hw, dt_s, dt_s**3,
            )
            return state, obstacle, limit
        obstacle = np.full(fleet.ids.size, math.inf)
        limit = np.full(fleet.ids.size, math.inf)
        has = leader >= 0
        if has.any():
            lr = leader[has]
            d_l = stop_distance_m(
                state[lr, 1], state[lr, 2], p.emergency_decel_mps2, p.emergency_jerk_mps3
            )
            obstacle[has] = leader_s_m[has] + d_l - s_hw
            limit[has] = self._least_next(state, lr, leader_s_m[has], dt_s) - s_hw
        return state, obstacle, limit

    def _with_merge_projection(
        self, fleet: FleetStep, state: FloatArray, gs: GateStep | None, held: BoolArray
    ) -> GateStep | None:
        """The gate's step with the merge projection's pairs added (when it is on)."""
        p = self.params
        if not p.merge_projection:
            return gs
        fr_p, lr_p, pos_p = merge_projection(
            self.net, self.gate._merge_at, fleet.seg, fleet.move, fleet.next_seg, state[:, 0],
            fleet.leader, p.merge_window_m, p.headway_m + self.length_m,
        )
        if not fr_p.size:
            return gs
        if gs is None:
            return GateStep(held, fr_p, lr_p, pos_p)
        return GateStep(
            gs.held,
            np.concatenate([gs.merge_follower, fr_p]),
            np.concatenate([gs.merge_leader, lr_p]),
            np.concatenate([gs.merge_leader_s_m, pos_p]),
        )

    def _bound_by_merge_leaders(
        self, gs: GateStep, state: FloatArray, dt_s: float, obstacle: FloatArray,
        limit: FloatArray,
    ) -> None:
        """Lower ``obstacle`` and ``limit`` (in place) of each merge follower to its
        leader-to-be's stop point and least next position, less the headway."""
        p = self.params
        s_hw = p.headway_m + p.headway_margin_m
        fr, lr = gs.merge_follower, gs.merge_leader
        d_l = stop_distance_m(
            state[lr, 1], state[lr, 2], p.emergency_decel_mps2, p.emergency_jerk_mps3
        )
        np.minimum.at(obstacle, fr, gs.merge_leader_s_m + d_l - s_hw)
        np.minimum.at(limit, fr, self._least_next(state, lr, gs.merge_leader_s_m, dt_s) - s_hw)


def scenario_supervisor_params(scenario: Scenario, dsg: Design) -> SupervisorParams | None:
    """The supervisor limits of ``scenario`` on ``dsg`` (None when the scenario turns the
    supervisor off); the gap kept at crossing points is the design gap less one control step
    unless the scenario names one."""
    spec = scenario.supervisor
    if not spec.enabled:
        return None
    return SupervisorParams(
        emergency_decel_mps2=spec.emergency_decel_mps2,
        emergency_jerk_mps3=spec.emergency_jerk_mps3,
        comfort_decel_mps2=spec.comfort_decel_mps2,
        comfort_jerk_mps3=spec.comfort_jerk_mps3,
        headway_m=scenario.design.safety_distance_m,
        gap_s=max(0.0, dsg.safety_gap_s - scenario.sim.dt_s) if spec.gap_s is None else spec.gap_s,
        hold_margin_m=spec.hold_margin_m,
        admission=spec.box_admission,
        merge_projection=spec.merge_projection,
    )


def scenario_supervisor(scenario: Scenario, dsg: Design) -> Supervisor | None:
    """The safety supervisor of ``scenario`` on ``dsg`` (None when the scenario turns it off)."""
    params = scenario_supervisor_params(scenario, dsg)
    if params is None:
        return None
    veh = scenario.vehicle
    return Supervisor(dsg.network, params, veh.length_m, veh.width_m)


__all__ = [
    "FleetStep", "Supervisor", "SupervisorParams", "scenario_supervisor",
    "scenario_supervisor_params",
]
