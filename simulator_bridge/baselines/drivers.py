"""Build the human-driver baselines of a scenario: Gipps drivers at the speed limit under signals.

``baseline``: fixed-time lights with the plan of
:func:`simulator_bridge.runs.tune_baseline.baseline_signal_plan` (Webster + tuned offsets, or the
paper's plan). ``actuated``: :class:`simulator_bridge.baselines.actuated.ActuatedLights` with
``scenario.actuated``. Drivers: ``V_n = speed_limit_mps * f_n`` with the per-driver factors of
:func:`simulator_bridge.plant.gipps.driver_speed_factors` (demand seed, own stream).

:func:`human_controller` also returns a callable giving, after the run, the blocks
``signal_plan`` and ``degree_of_saturation`` of ``summary.json["runs"][c]``.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from agent.design.network_design import Design
from agent.scenario.model import Scenario
from simulator_bridge.baselines.actuated import ActuatedLights, ActuatedTiming
from simulator_bridge.baselines.signal_plan import (
    FixedTimeLights,
    SignalPlan,
    approach_flows_veh_h,
    degree_of_saturation,
    paper_plan,
)
from simulator_bridge.baselines.signalised import BaselineController
from simulator_bridge.plant.demand import Demand
from simulator_bridge.plant.gipps import (
    desired_speeds_mps,
    human_gipps,
)

__all__ = ["HUMAN_CONTROLLERS", "desired_speeds_mps", "human_controller", "human_gipps"]

HUMAN_CONTROLLERS = ("baseline", "actuated")


def human_controller(
    scenario: Scenario,
    controller: str,
    dsg: Design,
    demand: Demand,
    *,
    plan: SignalPlan | None = None,
) -> tuple[BaselineController, Callable[[], dict[str, object]]]:
    """The controller of ``baseline`` or ``actuated`` and its post-run summary blocks.

    ``plan``: the fixed-time plan of ``baseline`` (the scenario's, looked up by
    :func:`simulator_bridge.runs.simulate.scenario_baseline_plan`, or a tuning candidate).
    """
    if controller not in HUMAN_CONTROLLERS:
        raise ValueError(f"controller must be one of {HUMAN_CONTROLLERS}, got {controller!r}")
    net = dsg.network
    spec = scenario.baseline
    flows = approach_flows_veh_h(net, scenario.demand)
    v_des = desired_speeds_mps(scenario, demand.n)
    gipps = human_gipps(scenario)
    dt = scenario.sim.dt_s
    if controller == "baseline":
        if plan is None:
            raise ValueError("human_controller('baseline') needs its signal plan "
                             "(simulator_bridge.runs.simulate.scenario_baseline_plan)")
        fixed = plan
        from simulator_bridge.baselines.plan_search import plan_summary, plan_timing_spec

        def fixed_extra() -> dict[str, object]:
            return {
                "signal_plan": fixed.as_dict(),
                "degree_of_saturation": degree_of_saturation(
                    fixed, flows, plan_timing_spec(spec, fixed)
                ),
                "baseline_plan": plan_summary(fixed),
            }

        ctrl = BaselineController(
            net, gipps, FixedTimeLights(fixed), v_des, scenario.vehicle.width_m, dt
        )
        return ctrl, fixed_extra
    a = scenario.actuated
    lights = ActuatedLights(
        net,
        ActuatedTiming.from_scenario(scenario),
        a.detector_distance_m,
        scenario.vehicle.length_m,
    )

    def actuated_extra() -> dict[str, object]:
        stats = lights.stats()
        green, _ = lights.mean_greens_s()
        st = lights.state
        cycles = np.minimum(st.greens_ended[:, 0], st.greens_ended[:, 1]).astype(float)
        t_end = lights.t_s
        cyc = np.where(cycles > 0, t_end / np.maximum(cycles, 1.0), np.nan)
        # A plan with the controller's amber/all-red only carries ids and clearance times.
        ref = paper_plan(net, spec, np.zeros(len(net.intersections)))
        dos = degree_of_saturation(ref, flows, spec, green_s=green, cycle_s=cyc)
        dos["note"] = "actuated: mean green per cycle and mean cycle of each intersection"
        return {
            "signal_plan": {
                "method": (
                    "vehicle-actuated, gap-out/max-out (simulator_bridge.baselines.actuated); "
                    "detector "
                    f"{a.detector_distance_m} m upstream of the stop line"
                ),
                "detector_distance_m": a.detector_distance_m,
                "passage_s": a.passage_s,
                "min_green_s": a.min_green_s,
                "max_green_s": a.max_green_s,
                "amber_s": spec.amber_s,
                "all_red_s": spec.all_red_s,
                **stats,
            },
            "degree_of_saturation": dos,
        }

    ctrl = BaselineController(net, gipps, lights, v_des, scenario.vehicle.width_m, dt)
    return ctrl, actuated_extra
