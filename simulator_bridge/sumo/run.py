"""SUMO as the plant: the exported scenario run through libsumo (or TraCI), same metrics as ours.

:class:`~simulator_bridge.sumo.plant.SumoPlant` satisfies :class:`simulator_bridge.plant.grid.Plant`
(SUMO's vehicles in our segment frame, leaders by the bundled plant's rule; one SUMO step per
``apply``); :mod:`simulator_bridge.sumo.session` starts and finishes a run around it.

The controllers:

* ``baseline``: SUMO's own Krauss drivers under the exported fixed-time programs (the bundled
  baseline's plan, :func:`simulator_bridge.runs.tune_baseline.baseline_signal_plan`); ``apply()``
  with no command.
* ``actuated``: the same drivers under SUMO's own ``actuated`` programs with the bundled
  actuated controller's parameters (:func:`simulator_bridge.sumo.tls.actuated_tl_logics`).
* ``kuramoto``: the batched :class:`agent.controller.kuramoto.KuramotoController` drives every
vehicle
  through one bridge. Lights are switched ``off``; each tick the commanded jerk is integrated
  (triple integrator) to the speed at the end of the step, applied with
  ``vehicle.setSpeed`` under ``speedMode 0`` (SUMO's safe-speed, acceleration bounds and
  right-of-way checks all off: safety is the controller's, SUMO only detects collisions).

* ``aim``: the reservation competitor of the bundled plant
  (:mod:`simulator_bridge.competitors.aim_control`: FCFS reservation of the boxes' tiles in the
  style of Dresner & Stone, buffers keeping the design gap g, the same supervisor) drives every
  vehicle through the same bridge as ``kuramoto`` (lights off, speedMode 0); its counters are
  ``runs.aim.aim``. On an imported network (``--net``) it is
  :class:`simulator_bridge.sumo.net_aim.NetAimControl`.
* ``kuramoto-slots``: the half-wave slot scheduler of the in-process run (its clock, scheduler
  and controller stack unchanged) with SUMO's insertion gated by the scheduler
  (:mod:`simulator_bridge.sumo.slots`); grid only.

Metrics: per-vehicle travel time (SUMO arrival minus our demand's arrival, so SUMO's insertion
backlog counts like our entry queue), our fuel model (:func:`simulator_bridge.plant.fuel.
step_fuel_and_losses`) on SUMO's per-step speed and acceleration plus idle fuel during the
insertion delay, SUMO's HBEFA fuel from the emissions device (``fuel_abs`` [mg] of the
tripinfo output), SUMO collisions (``--collision.action warn``, junctions checked, physical
overlap only) and teleports, and our safety monitors on the observed states.
TraCI/libsumo is imported only inside functions (no import-time side effects).
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Unpack

import numpy as np

from agent.controller.factory import grid_controller
from agent.controller.factory import tracker_params as factory_tracker_params
from agent.controller.kuramoto import KuramotoController
from agent.scenario.model import Scenario
from simulator_bridge.evaluation.episode import Command
from simulator_bridge.runs.simulate import (
    RunResult,
    summarize,
)
from simulator_bridge.sumo.session import (
    SessionOptions,
    SumoRunResult,
    SumoSession,
    finish_session,
    raise_speed_limits,
    start_session,
)
from simulator_bridge.sumo.tls import ACTUATED_PROGRAM

SUMO_CONTROLLERS = ("baseline", "actuated", "kuramoto", "kuramoto-slots", "aim")


def run_sumo(
    scenario: Scenario,
    controller: str,
    out_dir: str | Path,
    *,
    progress: Callable[[float, float], None] | None = None,
    **options: Unpack[SessionOptions],
) -> SumoRunResult:
    """Export ``scenario`` to ``out_dir`` and run it in SUMO under ``controller``.

    ``options``: those of :func:`~simulator_bridge.sumo.session.start_session` (``record``: keep
    SUMO's trajectories in the result, for the plots).

    ``mixed`` (a share of Kuramoto agents among SUMO drivers under SPaT-driven lights) is
    :func:`simulator_bridge.sumo.mixed.run_mixed`."""
    if controller not in SUMO_CONTROLLERS:
        raise ValueError(f"controller must be one of {SUMO_CONTROLLERS}, got {controller!r}")
    from simulator_bridge.sumo.slots import insertion_gated

    ss = start_session(scenario, controller, out_dir,
                       gated=insertion_gated(scenario, controller), **options)
    mod, plant, dsg = ss.backend, ss.plant, ss.design
    try:
        kur: KuramotoController | None = None
        if controller == "actuated":
            for tls in mod.trafficlight.getIDList():
                mod.trafficlight.setProgram(tls, ACTUATED_PROGRAM)
        if controller == "kuramoto":
            plant.external_control = True
            for tls in mod.trafficlight.getIDList():
                mod.trafficlight.setProgram(tls, "off")  # unsignalised
            raise_speed_limits(mod, factory_tracker_params(scenario).v_max_mps, vehicle_type=True)
            # The same controller stack as the bundled run: the supervisor's car-following rule
            # (and box admission when the scenario turns it on) after the tracker.
            kur, sup = grid_controller(scenario, dsg, "kuramoto")  # refused over capacity
            # the scenario's entry meter and route slot reservation gate SUMO's insertion
            from simulator_bridge.sumo.slots import kuramoto_entry_gates

            gates = kuramoto_entry_gates(ss, scenario, kur, sup)
            k = kur

            def forget(vid: int) -> None:
                k.forget(vid)
                if sup is not None:
                    sup.forget(vid)

            ss.episode.run(
                gates.control, forget=forget, after_step=gates.after_step, progress=progress,
                t_end_s=ss.t_end_s,
            )
            ss.extra.update(gates.report())
        elif controller == "aim":
            _run_aim(ss, scenario, progress)
        elif controller == "kuramoto-slots":  # the half-wave slot scheduler (sumo/slots.py)
            from simulator_bridge.sumo.slots import run_kuramoto_slots

            run_kuramoto_slots(ss, scenario, progress)
        else:  # SUMO's own drivers: no commands
            ss.episode.run(lambda obs, step: Command(), progress=progress, t_end_s=ss.t_end_s)
    except BaseException:
        mod.close()
        raise
    out = finish_session(ss, with_paths=kur is not None or controller == "kuramoto-slots")
    if controller == "aim":
        out.result.extra["aim"] = ss.extra.get("aim", {})
    if controller in ("kuramoto", "kuramoto-slots"):
        from simulator_bridge.sumo.slots import slots_result_extra

        slots_result_extra(out.result, ss.extra)
    return out


def _run_aim(ss: SumoSession, scenario: Scenario,
             progress: Callable[[float, float], None] | None) -> None:
    """``aim`` on the SUMO grid: the bundled plant's AIM drivers and intersection manager
    (:func:`simulator_bridge.competitors.aim_control.aim_controller`, tiles of the grid's boxes,
    buffers keeping the design gap g) drive every vehicle through the same bridge as Kuramoto's
    (speedMode 0, lights off, the tracker's top speed); their counters go to ``extra.aim``."""
    from simulator_bridge.competitors.aim_control import aim_control, aim_controller

    mod, plant = ss.backend, ss.plant
    plant.external_control = True
    for tls in mod.trafficlight.getIDList():
        mod.trafficlight.setProgram(tls, "off")  # unsignalised: the manager runs the boxes
    raise_speed_limits(mod, factory_tracker_params(scenario).v_max_mps, vehicle_type=True)
    aim = aim_controller(scenario, ss.design)
    ss.episode.run(aim_control(aim), forget=aim.forget, progress=progress, t_end_s=ss.t_end_s)
    ss.extra["aim"] = aim.report()


def summarize_sumo(run: SumoRunResult) -> dict[str, object]:
    """``runs.<controller>`` of ``summary.json``: :func:`simulate.summarize` keys plus SUMO's.

    ``collisions`` is SUMO's own count (the plant's physics); ``monitor_collisions`` is our
    safety monitor's on the observed states (bodies overlapping on one path).
    """
    res = run.result
    out = summarize(res)
    out.update(sumo_keys(res, run.sumo_fuel_g, run.sumo_route_length_m, run.sumo_collisions,
                         run.teleports, run.collision_events))
    out["sumo_ssm"] = run.ssm
    out["backend"] = run.backend
    if "sumo_entry" in res.extra:  # kuramoto-slots: the scheduler's gate of SUMO's insertion
        out["sumo_entry"] = res.extra["sumo_entry"]
    if res.controller in ("baseline", "actuated"):
        out.update(_signal_blocks(run))
    return out


def sumo_keys(
    res: RunResult, sumo_fuel_g: np.ndarray, sumo_route_length_m: np.ndarray, collisions: int,
    teleports: int, collision_events: list[dict[str, object]],
) -> dict[str, object]:
    """The keys a SUMO run adds to :func:`simulate.summarize`'s: ``collisions`` is SUMO's own
    count (the plant's physics), ``monitor_collisions`` our safety monitor's on the observed
    states (bodies overlapping on one path), SUMO's HBEFA fuel and route length (means over the
    counted finished vehicles), teleports and the first collision events."""
    counted = res.counted & res.finished
    sf = sumo_fuel_g[counted]
    sf = sf[np.isfinite(sf)]
    rl = sumo_route_length_m[counted]
    rl = rl[np.isfinite(rl)]
    return {
        "monitor_collisions": res.safety.collisions,
        "collisions": collisions,
        "sumo_fuel_g_mean": round(float(sf.mean()), 4) if sf.size else None,
        "sumo_route_length_m_mean": round(float(rl.mean()), 4) if rl.size else None,
        "teleports": teleports,
        "sumo_collision_events": collision_events[:20],
        "plant": "sumo",
    }


def _signal_blocks(run: SumoRunResult) -> dict[str, object]:
    """``signal_plan`` / ``degree_of_saturation`` of a SUMO baseline run (the exported plan)."""
    from simulator_bridge.baselines.signal_plan import (
        SignalPlan,
        approach_flows_veh_h,
        degree_of_saturation,
    )

    res = run.result
    tls = run.export.report["tls"]
    assert isinstance(tls, dict)
    if res.controller == "baseline":
        plan = SignalPlan.model_validate(tls["plan"])
        assert res.design is not None
        flows = approach_flows_veh_h(res.design.network, res.scenario.demand)
        from simulator_bridge.baselines.plan_search import plan_summary, plan_timing_spec

        spec = plan_timing_spec(res.scenario.baseline, plan)
        return {
            "signal_plan": plan.as_dict(),
            "degree_of_saturation": degree_of_saturation(plan, flows, spec),
            "baseline_plan": plan_summary(plan),
        }
    return {
        "signal_plan": {"method": "SUMO actuated tlLogic", **tls["actuated"]},
        "degree_of_saturation": None,
    }


__all__ = [
    "SUMO_CONTROLLERS",
    "run_sumo",
    "summarize_sumo",
    "sumo_keys",
]
