"""Mixed traffic in SUMO: a share of Kuramoto agents among human drivers under SPaT lights.

``kv2x sumo run --controller mixed --penetration 0,0.25,0.5,0.75,1`` runs, for every
penetration ``P``, the same demand with a seeded share ``P`` of its vehicles driven by the
batched :class:`core.controller.KuramotoController` (through :class:`SumoPlant`, as in the
``kuramoto`` run) and the rest left to SUMO's Krauss drivers, who obey traffic lights whose
state is set *every step* from the SPaT schedule of the mean phase
(:func:`core.spat.derive_windows` of :func:`core.spat_plan.signal_specs`).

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
* **Lights.** Group states come as :class:`~core.spat.MovementPhaseState` string enums;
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

import json
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from types import ModuleType
from typing import Any, cast

import numpy as np
from numpy.typing import NDArray
from pydantic import BaseModel, ConfigDict, Field

from core import phase as ph
from core.controller import CoordinationParams, KuramotoController
from core.design import Design
from core.network import Axis
from core.phase import order_parameter
from core.scenario import Scenario
from core.spat import (
    AMBER,
    GREEN,
    RED,
    STATE_BY_CODE,
    GroupWindow,
    MovementPhaseState,
    SpatTimingParams,
    derive_windows,
    state_codes,
)
from core.spat_plan import GROUP_H, GROUP_V, SpatNodeConfig, signal_specs, timing_params
from simulator_bridge.demand import Demand
from simulator_bridge.episode import Command
from simulator_bridge.fuel import (
    SMALL_CAR_1L2_GASOLINE_LINE,
    SMALL_HATCHBACK_1L2,
    FuelModel,
    VehicleBodyParams,
)
from simulator_bridge.plant import Observation
from simulator_bridge.simulate import RunResult, make_tracker_params
from simulator_bridge.sumo_export import SumoError, SumoExportConfig
from simulator_bridge.sumo_run import (
    SumoRunResult,
    finish_session,
    raise_speed_limits,
    start_session,
    summarize_sumo,
)

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]

#: The mixed-traffic scenario (lambda = 100 m), default of the penetration sweep.
MIXED_SCENARIO_FILE = Path(__file__).with_name("scenarios") / "mixed.toml"
DEFAULT_PENETRATIONS = (0.0, 0.25, 0.5, 0.75, 1.0)
#: Our signal states -> SUMO link letters (built here only, never leave the bridge).
SUMO_LETTER: dict[MovementPhaseState, str] = {GREEN: "G", AMBER: "y", RED: "r"}
#: SUMO letters in which a vehicle may enter the junction.
SUMO_PROCEED = frozenset("GgyYs")
_GROUP_OF_AXIS = {int(Axis.HORIZONTAL): GROUP_H, int(Axis.VERTICAL): GROUP_V}


class MixedConfig(BaseModel):
    """Choices of a mixed-traffic run that the scenario does not fix."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    penetration: float = Field(ge=0.0, le=1.0, description="Share of Kuramoto agents [-]")
    seed: int = Field(default=0, ge=0, description="Seed of the agent draw")
    pacemaker_weight: float = Field(
        default=10.0,
        ge=0.0,
        le=1e6,
        description="Weight W of the roadside pacemaker in the mean field (0: agents only)",
    )
    amber_s: float = Field(default=2.0, gt=0.0, le=10.0, description="Amber duration [s]")
    min_green_s: float = Field(default=1.0, ge=0.0, le=60.0, description="Minimum green [s]")


def run_key(penetration: float) -> str:
    """``runs`` key of a penetration in ``summary.json``: ``mixed_0``, ``mixed_0.25``, ..."""
    return f"mixed_{penetration:g}"


def choose_agents(n: int, penetration: float, seed: int) -> BoolArray:
    """Agent mask of ``n`` vehicles: ``u_i < penetration`` with ``u ~ U[0, 1)`` seeded (nested
    across penetrations)."""
    if not 0.0 <= penetration <= 1.0:
        raise ValueError(f"penetration={penetration!r} outside [0, 1]")
    u = np.random.default_rng(seed).random(n)
    return u < penetration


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


class SpatLights:
    """SUMO signal states from the SPaT windows of the mean phase (one string per tls)."""

    def __init__(
        self,
        dsg: Design,
        scenario: Scenario,
        link_axes: dict[str, list[int]],
        cfg: MixedConfig,
    ) -> None:
        node_cfg = SpatNodeConfig(amber_s=cfg.amber_s, min_green_s=cfg.min_green_s)
        self.timing: SpatTimingParams = timing_params(dsg, scenario, node_cfg)
        self.specs = signal_specs(dsg)
        self.windows: dict[str, dict[int, GroupWindow]] = {}
        for spec in self.specs:
            try:
                wins = derive_windows(spec, self.timing)
            except ValueError as err:
                raise SumoError(
                    f"no SPaT usable by human drivers for this design (lambda = "
                    f"{dsg.wavelength_m} m, green + amber = (lambda/2 - S)/v_d = "
                    f"{self.timing.safety_gap_s:.2f} s, amber {cfg.amber_s} s): {err}; use a "
                    f"longer wavelength, e.g. {MIXED_SCENARIO_FILE}"
                ) from None
            self.windows[spec.intersection_id] = {w.signal_group_id: w for w in wins}
        self.link_axes = {k: list(v) for k, v in link_axes.items()}
        missing = set(self.windows) - set(self.link_axes)
        if missing:
            raise SumoError(f"SUMO has no traffic light for intersections {sorted(missing)}")
        self.sets = 0
        self.conflicting_sets = 0
        self.readback_mismatches = 0
        self.changes: list[tuple[float, str, str]] = []
        self._last: dict[str, str] = {}

    def group_states(self, psi_rad: float) -> dict[str, dict[int, MovementPhaseState]]:
        """State of every signal group of every intersection at mean phase ``psi_rad``."""
        return {
            iid: {g: STATE_BY_CODE[int(state_codes(w, psi_rad))] for g, w in wins.items()}
            for iid, wins in self.windows.items()
        }

    def sumo_states(self, psi_rad: float) -> dict[str, str]:
        """SUMO ``rugGyYoO`` state string of every tls at mean phase ``psi_rad``."""
        out = {}
        for iid, groups in self.group_states(psi_rad).items():
            out[iid] = "".join(SUMO_LETTER[groups[_GROUP_OF_AXIS[a]]] for a in self.link_axes[iid])
        return out

    def conflicting(self, tls: str, state: str) -> bool:
        """True if links of both axes of ``tls`` are in a proceed letter in ``state``."""
        axes = {a for a, c in zip(self.link_axes[tls], state, strict=True) if c in SUMO_PROCEED}
        return len(axes) > 1

    def apply(self, mod: ModuleType, t_s: float, psi_rad: float) -> None:
        """Set every tls to the state of ``psi_rad`` (checked, read back, changes logged)."""
        tl = mod.trafficlight
        for tls, state in self.sumo_states(psi_rad).items():
            self.sets += 1
            if self.conflicting(tls, state):
                self.conflicting_sets += 1
            tl.setRedYellowGreenState(tls, state)
            if tl.getRedYellowGreenState(tls) != state:
                self.readback_mismatches += 1
            if self._last.get(tls) != state:
                self._last[tls] = state
                self.changes.append((round(t_s, 3), tls, state))

    def report(self) -> dict[str, object]:
        """Timing of the schedule and the checks of the states set."""
        tm = self.timing
        w = next(iter(self.windows.values()))[GROUP_H]
        omega = tm.omega_rad_s
        return {
            "cycle_s": round(tm.cycle_s, 4),
            "green_s": round(w.green_rad / omega, 4),
            "amber_s": round(w.amber_rad / omega, 4),
            "red_s": round(w.red_rad / omega, 4),
            "all_red_s": round((w.red_rad - w.green_rad - w.amber_rad) / omega / 2.0, 4),
            "states_set": self.sets,
            "conflicting_states_set": self.conflicting_sets,
            "readback_mismatches": self.readback_mismatches,
            "state_changes": len(self.changes),
        }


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


def run_mixed(
    scenario: Scenario,
    mixed: MixedConfig,
    out_dir: str | Path,
    *,
    cfg: SumoExportConfig | None = None,
    demand: Demand | None = None,
    sumo_home_dir: str | Path | None = None,
    backend: str = "libsumo",
    body: VehicleBodyParams = SMALL_HATCHBACK_1L2,
    fuel_model: FuelModel = SMALL_CAR_1L2_GASOLINE_LINE,
    progress: Callable[[float, float], None] | None = None,
) -> MixedRunResult:
    """Run ``scenario`` in SUMO with a share ``mixed.penetration`` of Kuramoto agents."""
    name = run_key(mixed.penetration)
    ss = start_session(
        scenario,
        name,
        out_dir,
        cfg=cfg,
        demand=demand,
        sumo_home_dir=sumo_home_dir,
        backend=backend,
        body=body,
        fuel_model=fuel_model,
    )
    mod, plant, dsg = ss.backend, ss.plant, ss.design
    dt = scenario.sim.dt_s
    agent = choose_agents(ss.demand.n, mixed.penetration, mixed.seed)
    tls = cast("dict[str, Any]", ss.export.report["tls"])
    link_axes = cast("dict[str, list[int]]", tls["link_axes"])
    try:
        lights = SpatLights(dsg, scenario, link_axes, mixed)
        tracker = make_tracker_params(scenario)
        plant.external_control = True
        plant.controlled = agent
        plant.controlled_max_speed_mps = tracker.v_max_mps + 1.0
        raise_speed_limits(mod, tracker.v_max_mps, vehicle_type=False)
        coord = CoordinationParams.from_design(dsg, dt)
        kur = KuramotoController(coord, tracker, dsg.offsets_rad)
        omega, lam, offsets = coord.omega_rad_s, coord.wavelength_m, dsg.offsets_rad
        w = mixed.pacemaker_weight
        psi_prev: float | None = None
        max_jump = 0.0
        behind_human = 0

        def control(obs: Observation, step: int) -> Command:
            nonlocal psi_prev, max_jump, behind_human
            n = obs.ids.size
            rows_a = np.flatnonzero(agent[obs.ids]) if n else np.zeros(0, dtype=np.int64)
            na = rows_a.size
            # Mean field over the agents (phase of a new one taken from its position) + RSU.
            theta_a = kur.phases(obs.ids[rows_a])
            theta_a = ph.select_phase_on_entry(
                theta_a,
                obs.entered[rows_a] | np.isnan(theta_a),
                obs.s_m[rows_a],
                offsets[obs.seg[rows_a]],
                lam,
            )
            r, psi = pacemaker_mean_field(theta_a, omega * obs.t_s, w)
            if psi_prev is not None:
                jump = abs(float(ph.wrap_pi(psi - psi_prev - omega * dt)))
                max_jump = max(max_jump, jump)
            psi_prev = psi
            lights.apply(mod, obs.t_s, psi)
            if not na:
                return Command()
            lead = obs.leader[rows_a]
            has = lead >= 0
            hum = lead[has][~agent[obs.ids[lead[has]]]]
            rows_h = np.unique(hum)
            behind_human += int(hum.size)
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
        max_phase_jump_s=max_jump / omega,
        agent_coherence_mean=round(float(coh.mean()), 6) if coh.size else None,
        extra={"agent_steps_behind_human": behind_human},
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


def parse_penetrations(text: str) -> list[float]:
    """``"0,0.25,1"`` -> ``[0.0, 0.25, 1.0]`` (each in [0, 1], no duplicates)."""
    vals = []
    for part in text.split(","):
        part = part.strip()
        if not part:
            continue
        v = float(part)
        if not 0.0 <= v <= 1.0 or not math.isfinite(v):
            raise ValueError(f"penetration {part!r} outside [0, 1]")
        vals.append(v)
    if not vals:
        raise ValueError(f"no penetration in {text!r}")
    if len(set(vals)) != len(vals):
        raise ValueError(f"duplicate penetrations in {text!r}")
    return vals


def penetration_sweep(
    scenario: Scenario,
    penetrations: Sequence[float],
    out_dir: str | Path,
    *,
    cfg: SumoExportConfig | None = None,
    base: MixedConfig | None = None,
    sumo_home_dir: str | Path | None = None,
    backend: str = "libsumo",
) -> dict[str, dict[str, object]]:
    """:func:`run_mixed` at every penetration (same demand); ``runs`` of ``summary.json``."""
    base = base or MixedConfig(penetration=0.0)
    runs: dict[str, dict[str, object]] = {}
    for p in penetrations:
        mr = run_mixed(
            scenario,
            base.model_copy(update={"penetration": float(p)}),
            out_dir,
            cfg=cfg,
            sumo_home_dir=sumo_home_dir,
            backend=backend,
        )
        runs[run_key(p)] = summarize_mixed(mr)
        changes = Path(out_dir) / f"lights_{run_key(p)}.json"
        changes.write_text(
            json.dumps({"link_axes": mr.link_axes, "changes": mr.light_changes}) + "\n"
        )
    return runs


def plot_penetration(runs: dict[str, dict[str, object]], path: str | Path) -> Path:
    """Delay and fuel (all, agents, humans) against the penetration, as a PNG."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = sorted(runs.values(), key=lambda r: float(r["penetration"]))  # type: ignore[arg-type]
    pen = [float(r["penetration"]) for r in rows]  # type: ignore[arg-type]

    def series(key: str, cls: str | None) -> list[float]:
        out = []
        for r in rows:
            src = r if cls is None else r[cls]
            v = src.get(key)  # type: ignore[attr-defined]
            out.append(math.nan if v is None else float(v))
        return out

    fig, axes = plt.subplots(1, 2, figsize=(10, 4))
    for ax, key, label in (
        (axes[0], "delay_s_per_km_mean", "delay [s/km]"),
        (axes[1], "fuel_g_mean", "fuel per vehicle [g]"),
    ):
        ax.plot(pen, series(key, None), "o-", label="all")
        ax.plot(pen, series(key, "agents"), "s--", label="Kuramoto agents")
        ax.plot(pen, series(key, "humans"), "^--", label="human drivers")
        ax.set_xlabel("penetration of Kuramoto agents P")
        ax.set_ylabel(label)
        ax.grid(True, alpha=0.3)
        ax.legend()
    fig.suptitle("Mixed traffic in SUMO: SPaT lights from the Kuramoto mean phase")
    fig.tight_layout()
    out = Path(path)
    fig.savefig(out, dpi=120)
    plt.close(fig)
    return out


__all__ = [
    "DEFAULT_PENETRATIONS",
    "MIXED_SCENARIO_FILE",
    "SUMO_LETTER",
    "MixedConfig",
    "MixedRunResult",
    "SpatLights",
    "choose_agents",
    "pacemaker_mean_field",
    "parse_penetrations",
    "penetration_sweep",
    "plot_penetration",
    "run_key",
    "run_mixed",
    "summarize_mixed",
]
