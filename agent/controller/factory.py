"""The one factory from a scenario to its Kuramoto controller and safety supervisor.

``kv2x simulate``, the SUMO runners (grid, ``--net``, mixed traffic) and the agent process all
build their controller here, so that a setting is read in one place: a coupling of ``0.0`` is a
coupling of zero (only ``None`` means "the natural frequency"), and the supervisor keeps the
rule of :func:`agent.safety.supervisor.scenario_supervisor_params`.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np

from agent.controller.kuramoto import CoordinationParams, KuramotoController
from agent.design.network_design import Design, DesignError, design
from agent.safety.supervisor import Supervisor, scenario_supervisor
from agent.safety.wave_clock import slot_arrival_tolerance_s
from agent.scenario.canonical import scenario_tracker_params

if TYPE_CHECKING:
    from agent.scenario.model import Scenario
    from agent.tracker.params import TrackerParams


def coupling_rad_s(scenario: Scenario, omega_rad_s: float) -> float:
    """The scenario's coupling gain K [rad/s]: ``design.coupling_rad_s`` when set (0.0 included),
    else the natural frequency ``omega_n``."""
    k = scenario.design.coupling_rad_s
    return float(omega_rad_s) if k is None else float(k)


def grid_coordination(scenario: Scenario, dsg: Design) -> CoordinationParams:
    """The coordination parameters of a grid design (``dsg.coupling_rad_s`` already follows
    :func:`coupling_rad_s`)."""
    return CoordinationParams.from_design(dsg, scenario.sim.dt_s)


def road_coordination(
    scenario: Scenario,
    *,
    wavelength_m: float,
    speed_mps: float,
    omega_rad_s: float,
    segment_wavelengths_m: Sequence[float] | np.ndarray | None = None,
) -> CoordinationParams:
    """The coordination parameters of a road-network design (``kv2x sumo run --net``):
    per-segment wavelengths only where they differ from ``wavelength_m``."""
    dt = scenario.sim.dt_s
    lams = None
    if segment_wavelengths_m is not None:
        arr = np.asarray(segment_wavelengths_m, dtype=np.float64)
        if not bool(np.all(arr == wavelength_m)):
            lams = tuple(float(x) for x in arr)
    return CoordinationParams(
        wavelength_m, speed_mps, coupling_rad_s(scenario, omega_rad_s), dt,
        scenario.design.reset_epsilon_rad, slot_tolerance_s=dt, segment_wavelengths_m=lams,
    )


def tracker_params(scenario: Scenario) -> TrackerParams:
    """The scenario's tracker settings, the same for the simulator and the onboard agent (which
    kernel form runs is chosen by batch size: :func:`agent.jit.compiled_for`)."""
    return scenario_tracker_params(scenario)


def kuramoto_controller(
    scenario: Scenario,
    coord: CoordinationParams,
    offsets_rad: np.ndarray,
) -> KuramotoController:
    """The Kuramoto controller of ``scenario`` with coordination parameters ``coord``."""
    return KuramotoController(coord, tracker_params(scenario), offsets_rad)


def refuse_over_capacity(dsg: Design) -> None:
    """DesignError if ``dsg`` is over capacity (:attr:`Design.over_capacity`), for the paper's
    method (``kuramoto``): its entry admission does not keep the crossing flows apart there (a
    conflict, PET -0.02 s, at paper-safe 1,000 veh/h per entry, development seed 3; 4
    collisions at the paper's 1,700 veh/h), so it is refused; ``kuramoto-slots`` (its wave-slot
    admission held the excess back at the entry, 0 unsafe events, on the same seed), ``aim``
    and the signal baselines run."""
    if dsg.over_capacity:
        raise DesignError(f"kuramoto is refused over capacity: {dsg.over_capacity_note}; "
                          "kuramoto-slots, aim and the signal baselines run at this demand")


def kuramoto_refusal(scenario: Scenario) -> str | None:
    """Why ``kuramoto`` cannot run ``scenario`` (:func:`refuse_over_capacity`), None if it can;
    a design error of the scenario itself is left to the run, which reports it."""
    try:
        dsg = design(scenario)
    except DesignError:
        return None
    try:
        refuse_over_capacity(dsg)
    except DesignError as err:
        return str(err)
    return None


#: The grid methods built here: the paper's method and the half-wave slot scheduler's clock.
GRID_METHODS = ("kuramoto", "kuramoto-slots")


def grid_kuramoto(scenario: Scenario, dsg: Design, method: str) -> KuramotoController:
    """The Kuramoto controller of ``scenario`` on its grid design ``dsg`` for ``method`` (one of
    :data:`GRID_METHODS`); the paper's method (``kuramoto``) is refused over capacity
    (:func:`refuse_over_capacity`, a DesignError), here, so that every caller (the in-process
    run, the SUMO grid, the onboard agent of ``kv2x up``) refuses it alike."""
    if method not in GRID_METHODS:
        raise ValueError(f"method must be one of {GRID_METHODS}, got {method!r}")
    if method == "kuramoto":
        refuse_over_capacity(dsg)
    coord = grid_coordination(scenario, dsg)
    if method == "kuramoto-slots" and scenario.design.target_gap_s is not None:
        coord = dataclasses.replace(coord, slot_tolerance_s=slots_slot_tolerance_s(dsg))
    return kuramoto_controller(scenario, coord, dsg.offsets_rad)


def slots_slot_tolerance_s(dsg_half: Design) -> float:
    """The slot check's time tolerance [s] of ``kuramoto-slots`` on its half-wave clock
    ``dsg_half`` for a scenario with a design gap: the scheduler's own arrival budget
    (:func:`~agent.safety.wave_clock.slot_arrival_tolerance_s`, 2.5 ms on paper-safe), not
    one control step. With a step (0.1 s: a plan 1 m off its line passed) a head admitted
    onto a crest it could not reach ran its entry at the top speed on the relaxed plan,
    crossed 35 ms late and the crossing vehicle on the next instant kept 0.980 s
    (development seed 33, 1,000 veh/h per entry, after the lane spacing along links); flagged,
    it is re-granted from the crest it can reach (issue 22, docs/results/over_capacity.md)."""
    return slot_arrival_tolerance_s(dsg_half.wavelength_m, dsg_half.safety_distance_m,
                                    dsg_half.speed_mps, dsg_half.safety_gap_s)


def grid_controller(
    scenario: Scenario, dsg: Design, method: str
) -> tuple[KuramotoController, Supervisor | None]:
    """The controller (:func:`grid_kuramoto`) and supervisor of ``scenario`` on its grid
    design ``dsg`` for ``method``."""
    return grid_kuramoto(scenario, dsg, method), scenario_supervisor(scenario, dsg)


__all__ = [
    "GRID_METHODS", "coupling_rad_s", "grid_controller", "grid_coordination", "grid_kuramoto",
    "kuramoto_controller",
    "kuramoto_refusal",
    "refuse_over_capacity", "road_coordination", "slots_slot_tolerance_s", "tracker_params",
]
