"""Mixed traffic in SUMO: a share of Kuramoto agents among human drivers under SPaT lights.

``kv2x sumo run --controller mixed --penetration 0,0.25,0.5,0.75,1`` runs, for every
penetration ``P``, the same demand with a seeded share ``P`` of its vehicles driven by the
batched :class:`agent.controller.kuramoto.KuramotoController` (through :class:`SumoPlant`, as in the
``kuramoto`` run) and the rest left to SUMO's Krauss drivers, who obey traffic lights whose
state is set *every step* from the SPaT schedule of the mean phase
(:func:`infrastructure.spat.windows.derive_windows` of
:func:`infrastructure.spat.plan.signal_specs`).

Choices
-------
* **Who is an agent.** Vehicle ``i`` is an agent iff ``u_i < P`` with ``u = default_rng(seed)
  .random(n)``: the same demand at every ``P``, and the agents of a lower ``P`` stay agents at a
  higher one (common random numbers across the sweep).
* **Mean field.** Humans have no phase. The agents hear, and the lights show,
  ``r e^{i Psi} = (sum_agents e^{i theta_j} + W e^{i theta_RSU}) / (N_agents + W)``: the agents
  plus the roadside unit as a *pacemaker* oscillator ``theta_RSU = omega_n t`` of weight
  ``W = MixedConfig.pacemaker_weight``. Without it ``Psi`` is undefined while no agent is in the
  network (``P = 0``, or an empty network at low ``P``) and jumps whenever an off-beacon agent
  enters or the agent set empties; a jump of the light schedule shortens an amber a human has
  already committed to. ``W = 0`` is the agents-only mean field (the RSU clock is then used only
  while no agent is present). The largest per-step jump of ``Psi`` is reported.
* **Leaders.** The bridge's leaders come from :meth:`GridPlant.observe` on SUMO's state, humans
  included. A human leader of an agent is added to the controller's batch for that tick (phase
  taken from its position, as a vehicle entering; its command discarded; forgotten right after),
  so the agent's tracker keeps its headway behind it (the human predicted at constant
  acceleration, having no plan) and the spacing reset keeps the agent off the human's beacon.
* **Lights.** Group states come as :class:`~agent.wire.spat_model.MovementPhaseState` string
enums;
  SUMO's ``rugGyYoO`` letters are built here only (:data:`SUMO_LETTER`), one per SUMO link index
  from the approach axis of the link. Every state set is checked for two conflicting approaches
  both in a proceed letter and read back from SUMO. Agents ignore the lights (speedMode 0): they
  cross at their beacons, which are the centres of their approach's green.
* **SPaT timing.** Amber ``MixedConfig.amber_s`` (2 s: a driver at v_d = 10 m/s braking at
  3 m/s^2 needs 1.7 s to stop) inside the window ``(lambda/2 - S)/v_d``; the schedule needs
  ``lambda`` long enough for that (the paper's 20 m gives 0.4 s): see
  :data:`MIXED_SCENARIO_FILE` (lambda = 100 m, cycle 10 s, green + amber 4.4 s).

Safety: SUMO collisions and teleports, our :class:`SafetyMonitor`, and its collision and
conflict pairs split by class (agent-agent, agent-human, human-human).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Unpack, cast

import numpy as np
from numpy.typing import NDArray

from agent.controller.factory import grid_coordination, kuramoto_controller
from agent.controller.factory import tracker_params as factory_tracker_params
from agent.controller.kuramoto import KuramotoController
from agent.coordination import phase as ph
from agent.coordination.phase import FloatArray, order_parameter
from agent.scenario.model import Scenario
from simulator_bridge.evaluation.episode import Command
from simulator_bridge.plant.grid import Observation
from simulator_bridge.runs.simulate import RunResult
from simulator_bridge.sumo.lights import SpatLights
from simulator_bridge.sumo.mixed_config import BoolArray, MixedConfig, choose_agents, run_key
from simulator_bridge.sumo.run import (
    SumoRunResult,
    finish_session,
    raise_speed_limits,
    start_session,
    summarize_sumo,
)
from simulator_bridge.sumo.session import SessionOptions


def pacemaker_mean_field(
    theta_rad: FloatArray, pacemaker_rad: float, weight: float
) -> tuple[float, float]:
    """``(r, Psi)`` of the agents' phases plus a pacemaker of weight ``weight``.

    ``Psi`` is wrapped to (-pi, pi]; with no agent and ``weight == 0`` it is the pacemaker's
    phase and ``r = 0``."""
    theta = np.asarray(theta_rad, dtype=np.float64)
    z = np.exp(1j * theta).sum() + weight * np.exp(1j * pacemaker_rad)
    total = theta.size + weight
    if total <= 0.0:
        return 0.0, float(ph.wrap_pi(pacemaker_rad))
    z /= total
    if abs(z) < 1e-12:
        return 0.0, float(ph.wrap_pi(pacemaker_rad))
    return float(abs(z)), float(np.angle(z))


def _classify(pairs: set[tuple[int, int]], agent: BoolArray) -> dict[str, int]:
    out = {"agent_agent": 0, "agent_human": 0, "human_human": 0}
    for a, b in pairs:
        k = int(agent[a]) + int(agent[b])
        out[("human_human", "agent_human", "agent_agent")[k]] += 1
    return out


@dataclass
class MixedRunResult:
    """A mixed-traffic SUMO run: the SUMO run plus the agent mask and the light checks."""

    run: SumoRunResult
    config: MixedConfig
    agent: BoolArray
    lights: dict[str, object]
    light_changes: list[tuple[float, str, str]]
    link_axes: dict[str, list[int]]
    conflicts_by_class: dict[str, int]
    monitor_collisions_by_class: dict[str, int]
    sumo_collisions_by_class: dict[str, int]
    max_phase_jump_s: float
    agent_coherence_mean: float | None
    extra: dict[str, object] = field(default_factory=dict)


@dataclass
class _MixedControl:
    """The controller callback of a mixed run: the agents' mean field with the roadside
    pacemaker (its largest per-step jump kept), the lights set from it every step, and the
    agents stepped as one batch with their human leaders (counted in ``behind_human``)."""

    kur: KuramotoController
    lights: SpatLights
    mod: Any
    agent: BoolArray
    offsets: FloatArray
    lam: float
    omega: float
    dt: float
    weight: float
    psi_prev: float | None = field(default=None, init=False)
    max_jump: float = field(default=0.0, init=False)
    behind_human: int = field(default=0, init=False)

    def __call__(self, obs: Observation, step: int) -> Command:
        n = obs.ids.size
        rows_a = np.flatnonzero(self.agent[obs.ids]) if n else np.zeros(0, dtype=np.int64)
        r, psi = self._mean_field(obs, rows_a)
        self.lights.apply(self.mod, obs.t_s, psi)
        if not rows_a.size:
            return Command()
        return self._step_agents(obs, rows_a, r, psi)

    def _mean_field(self, obs: Observation, rows_a: NDArray[np.int64]) -> tuple[float, float]:
        """Mean field over the agents (phase of a new one taken from its position) + RSU."""
        theta_a = self.kur.phases(obs.ids[rows_a])
        theta_a = ph.select_phase_on_entry(
            theta_a,
            obs.entered[rows_a] | np.isnan(theta_a),
            obs.s_m[rows_a],
            self.offsets[obs.seg[rows_a]],
            self.lam,
        )
        r, psi = pacemaker_mean_field(theta_a, self.omega * obs.t_s, self.weight)
        if self.psi_prev is not None:
            jump = abs(float(ph.wrap_pi(psi - self.psi_prev - self.omega * self.dt)))
            self.max_jump = max(self.max_jump, jump)
        self.psi_prev = psi
        return r, psi

    def _step_agents(self, obs: Observation, rows_a: NDArray[np.int64], r: float,
                     psi: float) -> Command:
        """One controller step of the agents, each human leader of an agent in the batch for
        this tick only (its command discarded, forgotten right after)."""
        agent, kur = self.agent, self.kur
        n, na = obs.ids.size, rows_a.size
        lead = obs.leader[rows_a]
        has = lead >= 0
        hum = lead[has][~agent[obs.ids[lead[has]]]]
        rows_h = np.unique(hum)
        self.behind_human += int(hum.size)
        batch = np.concatenate([rows_a, rows_h])
        nb = batch.size
        pos = np.full(n, -1, dtype=np.int64)
        pos[batch] = np.arange(nb)
        leader_b = np.full(nb, -1, dtype=np.int64)
        leader_b[:na] = np.where(has, pos[np.where(has, lead, 0)], -1)
        leader_s_b = np.full(nb, np.inf)
        leader_s_b[:na] = obs.leader_s_m[rows_a]
        same_b = np.zeros(nb, dtype=bool)
        same_b[:na] = obs.leader_same_segment[rows_a]
        entered_b = np.ones(nb, dtype=bool)
        entered_b[:na] = obs.entered[rows_a]
        state = np.column_stack([obs.s_m, obs.v_mps, obs.a_mps2])[batch]
        ids_b = obs.ids[batch]
        res = kur.step(
            ids_b,
            obs.seg[batch],
            state,
            entered_b,
            leader_b,
            leader_s_b,
            same_b,
            mean_field=(np.full(nb, r), np.full(nb, psi)),
        )
        for h in ids_b[na:].tolist():
            kur.forget(h)  # a human has no phase and no plan beyond this tick
        jerk = np.full(n, np.nan)
        jerk[rows_a] = res.jerk_mps3[:na]
        r_agents = float(order_parameter(res.theta_rad[:na])[0])
        return Command(jerk_mps3=jerk, r=r_agents, path=res.path[:na])


def run_mixed(
    scenario: Scenario,
    mixed: MixedConfig,
    out_dir: str | Path,
    *,
    progress: Callable[[float, float], None] | None = None,
    **options: Unpack[SessionOptions],
) -> MixedRunResult:
    """Run ``scenario`` in SUMO with a share ``mixed.penetration`` of Kuramoto agents.

    ``options``: those of :func:`~simulator_bridge.sumo.session.start_session`."""
    name = run_key(mixed.penetration)
    ss = start_session(scenario, name, out_dir, **options)
    mod, plant, dsg = ss.backend, ss.plant, ss.design
    agent = choose_agents(ss.demand.n, mixed.penetration, mixed.seed)
    tls = cast("dict[str, Any]", ss.export.report["tls"])
    link_axes = cast("dict[str, list[int]]", tls["link_axes"])
    try:
        lights = SpatLights(dsg, scenario, link_axes, mixed)
        tracker = factory_tracker_params(scenario)
        plant.external_control = True
        plant.controlled = agent
        plant.controlled_max_speed_mps = tracker.v_max_mps + 1.0
        raise_speed_limits(mod, tracker.v_max_mps, vehicle_type=False)
        coord = grid_coordination(scenario, dsg)
        kur = kuramoto_controller(scenario, coord, dsg.offsets_rad)
        control = _MixedControl(kur, lights, mod, agent, dsg.offsets_rad, coord.wavelength_m,
                                coord.omega_rad_s, scenario.sim.dt_s, mixed.pacemaker_weight)
        ss.episode.run(control, forget=kur.forget, progress=progress, t_end_s=ss.t_end_s)
        conf_pairs = set(ss.monitor._conf_pairs)  # the monitor keeps every pair it counted
        coll_pairs = set(ss.monitor._coll_pairs)
    except BaseException:
        mod.close()
        raise
    sumo_pairs = {(int(a), int(b)) for a, b in plant.collision_pairs}
    run = finish_session(ss, with_paths=bool(agent.any()))
    coh = run.result.coherence
    coh = coh[np.isfinite(coh[:, 1]), 1] if coh.size else coh
    return MixedRunResult(
        run=run,
        config=mixed,
        agent=agent,
        lights=lights.report(),
        light_changes=lights.changes,
        link_axes=lights.link_axes,
        conflicts_by_class=_classify(conf_pairs, agent),
        monitor_collisions_by_class=_classify(coll_pairs, agent),
        sumo_collisions_by_class=_classify(sumo_pairs, agent),
        max_phase_jump_s=control.max_jump / coord.omega_rad_s,
        agent_coherence_mean=round(float(coh.mean()), 6) if coh.size else None,
        extra={"agent_steps_behind_human": control.behind_human},
    )


def _class_block(run: SumoRunResult, mask: BoolArray) -> dict[str, object]:
    res: RunResult = run.result
    sel = res.counted & res.finished & mask

    def mean(x: FloatArray) -> float | None:
        vals = x[sel]
        vals = vals[np.isfinite(vals)]
        return round(float(vals.mean()), 4) if vals.size else None

    return {
        "vehicles_counted": int(sel.sum()),
        "counted_unfinished": int((res.counted & ~res.finished & mask).sum()),
        "delay_s_per_km_mean": mean(res.delay_s_per_km),
        "travel_time_s_mean": mean(res.travel_time_s),
        "fuel_g_mean": mean(res.fuel_g),
        "sumo_fuel_g_mean": mean(run.sumo_fuel_g),
    }


def summarize_mixed(mr: MixedRunResult) -> dict[str, object]:
    """``runs.mixed_<P>``: :func:`summarize_sumo` keys plus per-class metrics and safety."""
    out = summarize_sumo(mr.run)
    out["penetration"] = mr.config.penetration
    out["agents_total"] = int(mr.agent.sum())
    out["humans_total"] = int((~mr.agent).sum())
    out["agents"] = _class_block(mr.run, mr.agent)
    out["humans"] = _class_block(mr.run, ~mr.agent)
    out["conflicts_by_class"] = mr.conflicts_by_class
    out["agent_human_conflicts"] = mr.conflicts_by_class["agent_human"]
    out["monitor_collisions_by_class"] = mr.monitor_collisions_by_class
    out["sumo_collisions_by_class"] = mr.sumo_collisions_by_class
    out["lights"] = mr.lights
    out["spat_max_phase_jump_s"] = round(mr.max_phase_jump_s, 4)
    out["agent_coherence_mean"] = mr.agent_coherence_mean
    out["agent_steps_behind_human"] = mr.extra.get("agent_steps_behind_human")
    out["controller"] = "mixed"
    return out


__all__ = [
    "MixedRunResult",
    "pacemaker_mean_field",
    "run_mixed",
    "summarize_mixed",
]
