"""Queue-discharge test of the human drivers in the plant: saturation flow and lost time.

A signal plan is only as good as the saturation flow ``s`` and the lost time ``l`` it assumes.
This module measures both for the plant's own Gipps drivers
(:class:`simulator_bridge.baselines.signalised.BaselineController`, the speed-factor distribution of
:func:`simulator_bridge.plant.gipps.driver_speed_factors`) in the bundled plant itself
(:class:`simulator_bridge.plant.grid.GridPlant`), under a fixed-time plan run by the same compiled
kernels as the baseline.

The test (one *repetition*):

1. ``queue_vehicles`` vehicles arrive at t = 0 at the first horizontal entry of the network,
   all going straight; the plant admits them as the entry clears (``demand.entry_clearance_m``).
2. The approach's light is red until ``red_s``: the vehicles stop in a standing queue.
3. Green for ``green_s``, then the scenario's amber and all-red, then red again. Every other
   approach of the vehicles' route stays green.
4. The time each vehicle's front bumper crosses the stop line is interpolated within the step
   (constant acceleration over a step, as the plant integrates it).

Only the vehicles standing (``v < STANDING_MPS``) on the approach at the green onset count.
With ``t_1 < t_2 < ...`` their crossing times and ``t_0`` the green onset, the headways are
``h_i = t_i - t_{i-1}`` (the first from the green onset). Following the usual definitions
(e.g. the Highway Capacity Manual's signalised-intersection chapter; Webster and Cobbe, 1966,
"Traffic signals", Road Research Technical Paper 56):

* saturation headway ``h_s``: mean of ``h_i`` for ``i > HEADWAY_FROM - 1`` (from the 5th
  vehicle on) over all repetitions, and ``s = 3600 / h_s`` [veh/h of green];
* start-up lost time ``l_1 = sum_{i < HEADWAY_FROM} (h_i - h_s)`` (the first four vehicles);
* lost time per phase ``l``: the green + amber + all-red the phase gives minus its effective
  green ``n h_s``, where ``n`` vehicles of the still-standing queue cross the line before the
  crossing approach's green (end of the all-red): ``l = G + A + AR - n h_s``. ``n`` is an
  integer, so ``green_s`` varies over the repetitions (``green_s + k``, ``k = 0, 1, ...``) and
  ``l`` is their mean. Webster's effective green is ``g = G + A + AR - l``
  (:mod:`simulator_bridge.baselines.signal_plan`), so this ``l`` is exactly the quantity it needs.

Repetition ``k`` draws its drivers' speed factors from ``seeds[k]`` (the calibration seed and
its successors, never an evaluation seed).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from agent.arrays import FloatArray
from agent.design.network import Axis, Network
from agent.design.network_design import Design, design
from agent.scenario.model import Scenario
from simulator_bridge.baselines.signal_plan import FixedTimeLights, SignalPlan
from simulator_bridge.baselines.signalised import BaselineController
from simulator_bridge.plant.demand import Demand
from simulator_bridge.plant.gipps import driver_speed_factors

__all__ = [
    "HEADWAY_FROM",
    "DischargeResult",
    "discharge_from_crossings",
    "discharge_run",
    "measure_discharge",
]

#: Headways from this vehicle on (1-based) are saturation headways (the 5th vehicle on).
HEADWAY_FROM = 5
#: A vehicle slower than this at the green onset stands in the queue [m/s].
STANDING_MPS = 0.1
#: The test plan's cycle [s] (long enough that the test ends within one cycle).
_TEST_CYCLE_S = 600.0


@dataclass(frozen=True)
class DischargeResult:
    """Saturation flow and lost times measured by queue-discharge runs."""

    saturation_flow_veh_h: float
    saturation_headway_s: float
    startup_lost_time_s: float
    lost_time_per_phase_s: float
    headways_s: tuple[tuple[float, ...], ...]  # per repetition, h_1, h_2, ... [s]
    served: tuple[int, ...]  # per repetition, standing vehicles across before the crossing green
    greens_s: tuple[float, ...]  # per repetition, the displayed green [s]
    seeds: tuple[int, ...]
    details: dict[str, object] = field(default_factory=dict)

    def as_dict(self) -> dict[str, object]:
        """JSON-ready block (``summary.json`` ``baseline_plan``)."""
        return {
            "saturation_flow_veh_h_measured": round(self.saturation_flow_veh_h, 1),
            "saturation_headway_s_measured": round(self.saturation_headway_s, 4),
            "startup_lost_time_s_measured": round(self.startup_lost_time_s, 3),
            "lost_time_s_measured": round(self.lost_time_per_phase_s, 3),
            "discharge_test": {
                "method": (
                    "standing queue at a red light in the plant turned green, the scenario's "
                    f"Gipps drivers; s = 3600 / mean headway from vehicle {HEADWAY_FROM} on; "
                    "start-up lost time = sum of the first headways' excess over it; lost time "
                    "per phase = G + A + AR - (vehicles across before the crossing green) * h_s "
                    "(simulator_bridge/baselines/discharge.py)"
                ),
                "seeds": list(self.seeds),
                "greens_s": list(self.greens_s),
                "served": list(self.served),
                "headways_s": [[round(h, 3) for h in hs] for hs in self.headways_s],
                **self.details,
            },
        }


def discharge_from_crossings(
    crossings_s: list[FloatArray],
    green_onsets_s: list[float],
    greens_s: list[float],
    amber_s: float,
    all_red_s: float,
) -> tuple[float, float, float, list[FloatArray], list[int]]:
    """``(h_s, l_1, l, headways, served)`` from each repetition's stop-line crossing times.

    ``crossings_s[k]``: crossing times [s] of the vehicles standing at the green onset
    ``green_onsets_s[k]``, in queue order (NaN: never crossed). A repetition whose whole queue
    crossed before the crossing green (so ``n`` is not capacity-limited) is left out of ``l``.
    """
    heads: list[FloatArray] = []
    served: list[int] = []
    lost: list[float] = []
    sat: list[float] = []
    for t, t0, g in zip(crossings_s, green_onsets_s, greens_s, strict=True):
        t = np.asarray(t, dtype=np.float64)
        end = t0 + g + amber_s + all_red_s
        crossed = t[np.isfinite(t) & (t < end)]
        h = np.diff(np.concatenate([[t0], crossed]))
        heads.append(h)
        served.append(int(crossed.size))
        sat.extend(h[HEADWAY_FROM - 1 :].tolist())
    if not sat:
        raise ValueError(
            f"no headway from vehicle {HEADWAY_FROM} on was measured: the queue is too short "
            "or the green too short"
        )
    h_s = float(np.mean(sat))
    starts = [h[: HEADWAY_FROM - 1] for h in heads if h.size >= HEADWAY_FROM - 1]
    l1 = float(np.mean([np.sum(h - h_s) for h in starts])) if starts else math.nan
    for t, n, g in zip(crossings_s, served, greens_s, strict=True):
        if n < np.asarray(t).size:  # the queue outlasted the phase: n is its capacity
            lost.append(g + amber_s + all_red_s - n * h_s)
    l_phase = float(np.mean(lost)) if lost else math.nan
    return h_s, l1, l_phase, heads, served


def _test_route(net: Network) -> tuple[int, list[int], list[int], float]:
    """The first horizontal entry and its straight route (segments, movements, length [m])."""
    entries = [int(e) for e in net.entries if net.segments[int(e)].axis == Axis.HORIZONTAL]
    if not entries:
        raise ValueError("the network has no horizontal entry for the discharge test")
    e = entries[0]
    segs, moves = [e], [-1]
    total = float(net.length_m[e])
    while int(net.next_straight[segs[-1]]) >= 0:
        s = segs[-1]
        moves.append(int(net.move_straight[s]))
        segs.append(int(net.next_straight[s]))
        total += float(net.move_length_m[moves[-1]] + net.length_m[segs[-1]])
    if net.segments[e].downstream < 0:
        raise ValueError("the test entry has no stop line")
    return e, segs, moves, total


def _test_plan(
    net: Network, inter: int, red_s: float, green_s: float, scenario: Scenario
) -> SignalPlan:
    """Horizontal red at ``inter`` until ``red_s``, green ``green_s``, then amber, all-red and
    red; every other intersection's horizontal approach green throughout the test."""
    b = scenario.baseline
    c = _TEST_CYCLE_S
    inter_s = 2.0 * (b.amber_s + b.all_red_s)
    n = len(net.intersections)
    gh = [c - inter_s - 1.0] * n
    gv = [1.0] * n
    off = [0.0] * n
    gh[inter] = green_s
    gv[inter] = c - inter_s - green_s
    off[inter] = red_s
    return SignalPlan(
        cycle_s=c,
        amber_s=b.amber_s,
        all_red_s=b.all_red_s,
        intersections=tuple(i.id for i in net.intersections),
        green_h_s=tuple(gh),
        green_v_s=tuple(gv),
        offsets_s=tuple(off),
        method="discharge test",
    )


def discharge_run(
    scenario: Scenario,
    dsg: Design,
    desired_speed_mps: FloatArray,
    *,
    red_s: float,
    green_s: float,
    return_positions: bool = False,
) -> tuple[FloatArray, float] | tuple[FloatArray, float, FloatArray]:
    """One repetition: stop-line crossing times [s] of the vehicles standing at the green onset
    (queue order, NaN if they never crossed), and the green onset [s] (= ``red_s``); with
    ``return_positions`` also their positions [m] (front bumper, from the line, < 0) then.

    ``desired_speed_mps``: ``V_n`` [m/s] of the ``queue_vehicles`` drivers in entry order."""
    from simulator_bridge.plant.build import grid_plant
    from simulator_bridge.plant.gipps import human_gipps

    net = dsg.network
    n = int(desired_speed_mps.size)
    e, segs, moves, length = _test_route(net)
    hops = len(segs)
    dem = Demand(
        arrival_s=np.zeros(n),
        entry=np.full(n, e, dtype=np.int64),
        routes=np.tile(np.asarray(segs, dtype=np.int64), (n, 1)).reshape(n, hops),
        route_moves=np.tile(np.asarray(moves, dtype=np.int64), (n, 1)).reshape(n, hops),
        route_length_m=np.full(n, length),
    )
    plant = grid_plant(scenario, dsg, dem)
    inter = int(net.segments[e].downstream)
    plan = _test_plan(net, inter, red_s, green_s, scenario)
    dt = scenario.sim.dt_s
    ctrl = BaselineController(
        net, human_gipps(scenario), FixedTimeLights(plan), desired_speed_mps,
        scenario.vehicle.width_m, dt,
    )
    b = scenario.baseline
    t_end = red_s + green_s + b.amber_s + b.all_red_s + 5.0
    crossing = np.full(n, math.nan)
    standing: NDArray[np.int64] | None = None
    standing_s = np.zeros(0)
    while plant.t_s < t_end - 1e-9:
        obs = plant.observe()
        if standing is None and plant.t_s >= red_s - 1e-9:
            on = (obs.seg == e) & (obs.v_mps < STANDING_MPS)
            order = np.argsort(-obs.s_m[on])
            standing = obs.ids[on][order]
            standing_s = obs.s_m[on][order]
        acc = ctrl.step(obs) if obs.ids.size else np.zeros(0)
        before = (obs.seg == e) & (obs.s_m < 0.0)
        ids, s0, v0, a0 = obs.ids[before], obs.s_m[before], obs.v_mps[before], acc[before]
        t0 = plant.t_s
        plant.apply(accel_mps2=acc)
        gone = (plant.seg[ids] != e) | (plant.x[ids, 0] >= 0.0)
        for vid, s, v, a in zip(ids[gone], s0[gone], v0[gone], a0[gone], strict=True):
            crossing[vid] = t0 + _time_to_reach(-s, v, a, dt)
    if standing is None:
        raise ValueError(f"red_s={red_s} is beyond the test's end")
    if return_positions:
        return crossing[standing], red_s, standing_s
    return crossing[standing], red_s


def _time_to_reach(d: float, v: float, a: float, dt: float) -> float:
    """Time [s] within a step of ``dt`` at which ``v t + a t^2 / 2`` reaches ``d`` >= 0."""
    if abs(a) < 1e-12:
        return min(d / max(v, 1e-12), dt)
    disc = v * v + 2.0 * a * d
    if disc < 0.0:
        return dt
    return float(min(max((-v + math.sqrt(disc)) / a, 0.0), dt))


def measure_discharge(
    scenario: Scenario,
    *,
    repetitions: int = 8,
    queue_vehicles: int | None = None,
    red_s: float = 120.0,
    green_s: float = 20.0,
    seeds: tuple[int, ...] | None = None,
) -> DischargeResult:
    """Saturation flow, start-up and per-phase lost time of ``scenario``'s drivers (module note).

    Repetition ``k`` uses green ``green_s + k`` and the speed factors of ``seeds[k]`` (default:
    ``baseline.calibration_seed + k``). ``queue_vehicles``: vehicles sent to the entry (default:
    as many as the approach holds standing, plus two)."""
    if repetitions < 1:
        raise ValueError(f"repetitions must be >= 1, got {repetitions}")
    dsg = design(scenario)
    net = dsg.network
    e, _, _, _ = _test_route(net)
    from simulator_bridge.plant.gipps import human_gipps

    g = human_gipps(scenario)
    room = float(net.length_m[e]) - scenario.demand.entry_clearance_m
    n = queue_vehicles or int(room // g.effective_size_m) + 3
    if seeds is None:
        seeds = tuple(scenario.baseline.calibration_seed + k for k in range(repetitions))
    if len(seeds) != repetitions:
        raise ValueError(f"seeds has {len(seeds)} values, expected repetitions={repetitions}")
    crossings, onsets, greens = [], [], []
    for k, seed in enumerate(seeds):
        v_des = scenario.speed_limit_mps * driver_speed_factors(seed, n)
        t, t0 = discharge_run(scenario, dsg, v_des, red_s=red_s, green_s=green_s + k)[:2]
        crossings.append(t)
        onsets.append(t0)
        greens.append(green_s + k)
    b = scenario.baseline
    h_s, l1, l_phase, heads, served = discharge_from_crossings(
        crossings, onsets, greens, b.amber_s, b.all_red_s
    )
    if not math.isfinite(l_phase):
        raise ValueError(
            "every repetition's queue crossed before the crossing green: the lost time per phase "
            f"is not measurable (queue of {n} vehicles, green_s={green_s})"
        )
    return DischargeResult(
        saturation_flow_veh_h=3600.0 / h_s,
        saturation_headway_s=h_s,
        startup_lost_time_s=l1,
        lost_time_per_phase_s=l_phase,
        headways_s=tuple(tuple(float(x) for x in h) for h in heads),
        served=tuple(served),
        greens_s=tuple(greens),
        seeds=tuple(seeds),
        details={
            "queue_standing": [int(np.asarray(c).size) for c in crossings],
            "red_s": red_s,
            "approach": net.segments[e].id,
        },
    )
