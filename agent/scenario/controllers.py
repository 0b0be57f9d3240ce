"""The scenario's controller settings: the signalised baselines (fixed-time plan, actuated
lights) and the Kuramoto vehicles' safety supervisor (parts of
:class:`agent.scenario.model.Scenario`).
"""

from __future__ import annotations

from typing import Literal

from pydantic import Field

from agent.scenario.specs import FrozenSpec
from agent.scenario.supervisor_limits import (
    COMFORT_DECEL_MPS2,
    COMFORT_JERK_MPS3,
    EMERGENCY_DECEL_MPS2,
    EMERGENCY_JERK_MPS3,
    HOLD_MARGIN_M,
)


class BaselineSpec(FrozenSpec):
    """Signalised human-driver baselines: the fixed-time plan and its design inputs.

    ``plan = "webster"`` (default): cycle and splits from Webster's method for the scenario's
    demand, offsets searched on a calibration seed (:mod:`simulator_bridge.baselines.signal_plan`).
    ``plan = "paper"``: the paper's plan (``cycle_s``, ``green_s`` for both flows, offsets for a
    green wave along the horizontal roads only). ``amber_s``/``all_red_s`` serve both plans and
    the actuated controller.
    """

    plan: Literal["webster", "paper"] = Field(
        default="webster",
        description="webster: Webster cycle/splits + optimised offsets; paper: the paper's plan",
    )
    cycle_s: float = Field(default=60.0, gt=0, le=600, description="Paper plan: cycle [s]")
    green_s: float = Field(default=25.0, gt=0, le=300, description="Paper plan: green per flow [s]")
    amber_s: float = Field(default=3.0, ge=0, le=20, description="Amber after each green [s]")
    all_red_s: float = Field(default=2.0, ge=0, le=60, description="All-red after each amber [s]")
    saturation_flow_veh_h: float = Field(
        default=1800.0,
        gt=0,
        le=3600,
        description="Webster: saturation flow per lane [veh/h of green] (single-lane approaches)",
    )
    lost_time_per_phase_s: float = Field(
        default=4.0,
        ge=0,
        le=30,
        description=(
            "Webster: lost time per phase [s] (start-up + clearance loss; effective green = "
            "green + amber + all-red - lost time)"
        ),
    )
    min_cycle_s: float = Field(default=40.0, gt=0, le=600, description="Webster: shortest cycle")
    max_cycle_s: float = Field(
        default=120.0, gt=0, le=600, description="Webster: longest cycle (C0 is capped here)"
    )
    min_green_s: float = Field(
        default=7.0, gt=0, le=120, description="Webster: shortest green of a phase [s]"
    )
    search_min_cycle_s: float = Field(
        default=30.0, gt=0, le=600, description="Plan search: shortest cycle tried [s]"
    )
    search_max_cycle_s: float = Field(
        default=150.0,
        gt=0,
        le=600,
        description="Plan search: longest cycle tried [s] (an oversaturated demand runs it)",
    )
    search_cycle_step_s: float = Field(
        default=10.0, gt=0, le=120, description="Plan search: cycle grid step [s]"
    )
    offset_step_s: float = Field(
        default=0.0,
        ge=0,
        le=60,
        description="Offset search: grid step [s]; 0 = cycle / 12",
    )
    offset_sweeps: int = Field(
        default=2, ge=0, le=10, description="Offset search: coordinate-descent sweeps (0 = none)"
    )
    calibration_seed: int = Field(
        default=1_000_003,
        ge=0,
        description=(
            "Demand seed of the offset search; never an evaluation seed (a run with "
            "demand.seed equal to it is refused)"
        ),
    )
    calibration_seed_count: int = Field(
        default=4,
        ge=1,
        le=50,
        description=(
            "Plan search: calibration seeds per comparison (calibration_seed, +1, ...); as many "
            "again after them confirm the best candidates (held-out calibration seeds)"
        ),
    )
    calibration_duration_s: float | None = Field(
        default=None,
        gt=0,
        le=86400,
        description=(
            "Offset search: demand duration of each calibration run [s]; null = the "
            "scenario's demand.duration_s"
        ),
    )


class ActuatedSpec(FrozenSpec):
    """Vehicle-actuated two-phase lights (gap-out / max-out), bundled plant and SUMO.

    One detector per approach ``detector_distance_m`` upstream of the stop line. After
    ``min_green_s`` a green ends when no vehicle has crossed the detector for ``passage_s``
    (gap-out) or at ``max_green_s`` (max-out); then amber + all-red (``baseline.amber_s``,
    ``baseline.all_red_s``) and the other approach's green.
    """

    detector_distance_m: float = Field(
        default=30.0, gt=0, le=500, description="Detector distance upstream of the stop line [m]"
    )
    passage_s: float = Field(
        default=3.0, gt=0, le=20, description="Passage (gap-out) time, SUMO max-gap [s]"
    )
    min_green_s: float = Field(default=7.0, gt=0, le=120, description="Minimum green [s]")
    max_green_s: float = Field(default=45.0, gt=0, le=300, description="Maximum green [s]")


class SupervisorSpec(FrozenSpec):
    """The Kuramoto vehicles' safety supervisor (:mod:`agent.safety.supervisor`): box admission with
    the
    design gap and the car-following stopping invariant, with these braking limits."""

    enabled: bool = Field(default=True, description="Run the supervisor after the tracker")
    box_admission: bool = Field(
        default=False,
        description=(
            "Also admit vehicles into boxes by predicted occupancy (experimental: off by "
            "default, it congests the paper grid, see agent/safety/supervisor.py)"
        ),
    )
    emergency_decel_mps2: float = Field(
        default=EMERGENCY_DECEL_MPS2, gt=0, le=12, description="Emergency deceleration [m/s^2]"
    )
    emergency_jerk_mps3: float = Field(
        default=EMERGENCY_JERK_MPS3,
        gt=0,
        le=100,
        description="Jerk of an emergency brake application [m/s^3]",
    )
    comfort_decel_mps2: float = Field(
        default=COMFORT_DECEL_MPS2, gt=0, le=12,
        description="Deceleration of a comfortable hold [m/s^2]",
    )
    comfort_jerk_mps3: float = Field(
        default=COMFORT_JERK_MPS3, gt=0, le=100, description="Jerk of a comfortable hold [m/s^3]"
    )
    merge_projection: bool = Field(
        default=False,
        description="Project merging vehicles onto the exit lane (experimental, off by default)",
    )
    entry_metering: bool = Field(
        default=False,
        description=(
            "Admit a vehicle into the coordinated network only when a wave crest passes its "
            "entry point (agent.safety.entry_meter): one vehicle per wave from the start, the "
            "excess "
            "waits outside, its wait counted as delay and idle fuel (experimental, in-process "
            "only: off by default, it did not make paper-safe safe, see "
            "agent/safety/entry_meter.py)"
        ),
    )
    slot_reservation: bool = Field(
        default=False,
        description=(
            "Admit a vehicle at its entry only on a wave crest whose slots along its whole route "
            "are free (agent.safety.slot_reservation; in-process, the plant node and the SUMO "
            "grid)"
        ),
    )
    slot_reservation_defer_waves: int = Field(
        default=0,
        ge=0,
        le=5,
        description=(
            "slot_reservation: when a crest's route slots are taken, try them this many waves "
            "later (the vehicle enters now and falls back on its entry road)"
        ),
    )
    gap_s: float | None = Field(
        default=None, ge=0, le=10,
        description=(
            "Gap kept between occupancies of a crossing point [s] (None: the design gap less "
            "one control step, the resolution at which the monitor measures it)"
        ),
    )
    hold_margin_m: float = Field(
        default=HOLD_MARGIN_M, ge=0, le=10,
        description="A held vehicle stops this far before the line [m]",
    )


IN_PROCESS_ONLY: tuple[str, ...] = (
    "box_admission", "merge_projection", "entry_metering", "slot_reservation",
)
"""Supervisor rules that need every vehicle's plan or the entry queues in one place: the
in-process simulator (``kv2x simulate``, ``kv2x sweep``) runs them; of the distributed runtime,
the plant node runs the slot reservation (without its deferral); the SUMO grid run
(``kv2x sumo run``) runs the entry meter and the slot reservation through its entry gate
(:mod:`simulator_bridge.sumo.slots`), ``--net`` none of them."""


def in_process_only_rules(spec: SupervisorSpec) -> list[str]:
    """The rules of ``spec`` that are on and that only the in-process simulator runs
    (:data:`IN_PROCESS_ONLY`): ``kv2x up`` and ``kv2x sumo run`` say so when they run without
    them."""
    return [name for name in IN_PROCESS_ONLY if getattr(spec, name)] if spec.enabled else []

