"""What one ``kv2x plant`` run drives, built from its settings before any Zenoh session opens:
the scenario cut to the run's vehicles (:func:`small_scenario`), its design and demand, the
bundled plant with its slot reservation, and the episode that steps it (:func:`plant_run`)."""

from __future__ import annotations

import logging
from dataclasses import dataclass

from agent.design.network_design import Design, design
from agent.runtime.process_config import PlantConfig
from agent.safety.slot_reservation import SlotReservation
from agent.safety.wave_slot_reservation import ADMIT_RULE
from agent.scenario.controllers import in_process_only_rules
from agent.scenario.model import PAPER, Scenario, load_scenario
from simulator_bridge.evaluation.episode import Episode
from simulator_bridge.evaluation.metrics import StopAndHopAccumulator
from simulator_bridge.evaluation.vehicle_outcomes import remaining_route_m
from simulator_bridge.plant.demand import Demand, generate_demand
from simulator_bridge.plant.fuel import SMALL_CAR_1L2_GASOLINE_LINE, SMALL_HATCHBACK_1L2
from simulator_bridge.plant.grid import GridPlant
from simulator_bridge.plant_process.lockstep import OrphanPolicy
from simulator_bridge.runs.kuramoto_episode import wave_slot_design, widen_entry_zone
from simulator_bridge.runs.result import RunResult
from simulator_bridge.runs.simulate import (
    attach_slot_reservation,
    entry_link_boundary,
    entry_link_charges,
    episode_result,
    grid_plant,
    scenario_episode,
)

__all__ = ["PlantRun", "complete_result", "plant_result", "plant_run", "plant_stops",
           "small_scenario"]

LOG = logging.getLogger("kv2x.plant")


def small_scenario(
    n_vehicles: int, drain_s: float = 200.0, scenario: Scenario = PAPER
) -> tuple[Scenario, Demand]:
    """``scenario`` (default the paper's) with its seeded demand cut to the first
    ``n_vehicles`` arrivals (generated over a longer horizon if it has fewer), its drain set
    to ``drain_s`` and its metrics counting every vehicle: what ``kv2x plant --vehicles N
    --drain-s D --scenario S`` runs."""
    if n_vehicles < 1:
        raise ValueError(f"n_vehicles={n_vehicles} must be >= 1")
    net = design(scenario).network
    duration = 1.0
    while True:
        dem = generate_demand(net, scenario.demand.model_copy(update={"duration_s": duration}))
        if dem.n >= n_vehicles or duration > 86_000:
            break
        duration *= 1.3
    n = min(n_vehicles, dem.n)
    dem = Demand(
        dem.arrival_s[:n], dem.entry[:n], dem.routes[:n], dem.route_moves[:n],
        dem.route_length_m[:n],
    )
    capped = scenario.model_copy(
        update={
            "demand": scenario.demand.model_copy(update={"duration_s": duration}),
            "sim": scenario.sim.model_copy(update={"drain_s": drain_s}),
            "metrics": scenario.metrics.model_copy(update={"first_vehicle": 1, "last_vehicle": n}),
        }
    )
    return capped, dem


@dataclass(frozen=True)
class PlantRun:
    """The parts of one lockstep run that need no Zenoh."""

    base: Scenario
    """The scenario as given (served on the design key with the run's cuts)."""
    scenario: Scenario
    """``base`` cut to the run's vehicles and drain (:func:`small_scenario`)."""
    demand: Demand
    design: Design
    plant: GridPlant
    reservation: SlotReservation | None
    """The route slot reservation gating the entries (``supervisor.slot_reservation``; None
    for ``kuramoto-slots``: its scheduler runs in the roadside wave-slot manager)."""
    vids: list[str]
    """The vehicle ids ``"0"..."N-1"``, one agent each."""
    orphan: OrphanPolicy
    episode: Episode
    clock_design: Design
    """The design the controllers run on: ``design``, or its half-wave clock
    (:func:`~simulator_bridge.runs.kuramoto_episode.wave_slot_design`) for ``kuramoto-slots``."""


def plant_run(
    opts: PlantConfig, orphan: OrphanPolicy | None = None, scenario: Scenario | None = None
) -> PlantRun:
    """The run of ``opts`` (``scenario`` default: ``opts.scenario`` loaded; ``orphan``
    default: from ``opts``); warns of the supervisor rules only the in-process simulator runs."""
    base = load_scenario(opts.scenario) if scenario is None else scenario
    slots = opts.controller == "kuramoto-slots"
    # the plant runs the slot reservation itself, except its deferral onto the entry road
    # (kuramoto-slots: its half-wave scheduler replaces it, as in kv2x simulate)
    missing = [r for r in in_process_only_rules(base.supervisor)
               if not (r == "slot_reservation" and (
                   slots or base.supervisor.slot_reservation_defer_waves == 0))]
    if missing:
        LOG.warning("plant: scenario %r turns on supervisor.%s, which only the in-process "
                    "simulator runs (kv2x simulate); this distributed run goes without",
                    base.name, ", supervisor.".join(missing))
    capped, dem = small_scenario(opts.vehicles, opts.drain_s, base)
    dsg = design(capped)
    dt = capped.sim.dt_s
    # kuramoto-slots runs on the half-wave clock, its plant's entry gates too (as in-process)
    clock = wave_slot_design(capped, dsg) if slots else dsg
    # the entry links of the in-process run (simulate.run): vehicles queue on the road
    plant = grid_plant(capped, clock, dem, entry_link=True)
    if slots and ADMIT_RULE != "crest":  # as in-process: ask for a head before it brakes
        widen_entry_zone(plant.entry_link, dt)
    # the route slot reservation (supervisor.slot_reservation) gates the entries as
    # in-process; it follows the mean phase from the agents' commands (CmdMsg.phase_next_rad).
    # kuramoto-slots: the roadside wave-slot manager's scheduler gates them (the node's
    # WaveLink, simulator_bridge.plant_process.wave_link)
    reservation = None if slots else attach_slot_reservation(plant, capped, dsg, dem)
    pol = OrphanPolicy(
        tow_after_s=opts.orphan_tow_after_s, cruise=opts.orphan_driver == "cruise"
    ) if orphan is None else orphan
    # the drain starts when the last vehicle reaches the network (as in-process)
    link_s = plant.entry_link.length_m / plant.entry_link.v_in if plant.entry_link else 0.0
    ep = scenario_episode(
        plant, capped, dsg, dem.n, SMALL_HATCHBACK_1L2, SMALL_CAR_1L2_GASOLINE_LINE,
        record=opts.trajectories is not None,
        queue_lengths=lambda: sum(plant.queue_lengths().values()), extra_s=link_s,
    )
    if opts.max_steps is not None:
        ep.n_steps = min(ep.n_steps, opts.max_steps)
    return PlantRun(base, capped, dem, dsg, plant, reservation, [str(i) for i in range(dem.n)],
                    pol, ep, clock)


def plant_stops(run: PlantRun) -> StopAndHopAccumulator:
    """The stop and hop counter of ``run`` (fed by
    :func:`simulator_bridge.runs.kuramoto_episode.counting_stops`, as in-process)."""
    dem = run.demand
    return StopAndHopAccumulator(dem.n, dem.routes.shape[1], run.scenario.sim.dt_s)


def plant_result(
    run: PlantRun, controller: str, path_counts: dict[str, int],
    stops: StopAndHopAccumulator, t0_wall: float,
) -> RunResult:
    """The result of ``run``'s finished episode, measured as
    :func:`simulator_bridge.runs.simulate.run` measures it: the entry links' charges and
    boundary, the remaining routes, the stops and hop times."""
    ep = run.episode
    idle_wait_s, link = entry_link_charges(ep, run.plant, run.demand)
    res = episode_result(
        ep, controller=controller, scenario=run.scenario, design=run.design, demand=run.demand,
        exit_s=run.plant.t_exit.copy(), admit_s=run.plant.t_admit.copy(),
        idle_wait_s=idle_wait_s, path_counts=path_counts, t0_wall=t0_wall,
    )
    complete_result(run, res, stops)
    entry_link_boundary(res, ep, run.plant, link, idle_wait_s, float(run.design.speed_mps))
    return res


def complete_result(run: PlantRun, res: RunResult, stops: StopAndHopAccumulator) -> None:
    """What :func:`simulator_bridge.runs.simulate.run` adds to the episode's result, added to
    ``res``: the unfinished vehicles' remaining route and speed (completed at the free speed in
    the metrics), the stops and the hop times (``entry_delay_s_mean``, ``stops_mean``)."""
    dem, plant, net = run.demand, run.plant, run.design.network
    res.end_remaining_m = remaining_route_m(
        dem.routes, dem.route_moves, plant.hop, plant.x[:, 0], net.length_m, net.move_length_m
    )
    res.end_speed_mps = plant.x[:, 1].copy()
    res.stops = stops.stops
    res.stopped_s = stops.stopped_s
    res.hop_time_s = stops.hop_time_s
