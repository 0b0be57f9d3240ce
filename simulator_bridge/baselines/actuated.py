"""Vehicle-actuated two-phase lights (gap-out / max-out), vectorised over intersections.

Each intersection cycles through six phases

====  ==========================  =========================================================
 k    phase                       ends when
====  ==========================  =========================================================
 0    horizontal green            ``t >= min_green`` and (gap-out or ``t >= max_green``)
 1    horizontal amber            ``t >= amber_s``
 2    all-red                     ``t >= all_red_s``
 3    vertical green              as phase 0, on the vertical approach's detector
 4    vertical amber              ``t >= amber_s``
 5    all-red                     ``t >= all_red_s``
====  ==========================  =========================================================

(``t`` = time in the phase). One presence detector per approach, a point
``detector_distance_m`` upstream of the stop line: it is occupied while a vehicle body covers
that point (front bumper past it, rear bumper not yet). The serving approach's *gap* is the
time since its detector was last occupied; the green *gaps out* when the gap reaches the
passage time ``passage_s`` (SUMO's ``max-gap``), so a queue standing over the detector, or a
platoon with headways below the passage time, holds the green up to ``max_green_s``
(*max-out*). Like SUMO's gap-based ``actuated`` tlLogic (SUMO docs, "Traffic Lights",
actuated traffic lights based on time gaps), the green is not held when the crossing approach
has no call (no rest-in-green, no skipping). Every intersection starts in phase 0 at t = 0.

:func:`actuated_step` is the pure transition function (tested against hand-made detector
sequences); :class:`ActuatedLights` reads the detectors from the plant's observation and
offers the :class:`simulator_bridge.baselines.signalised.Lights` protocol.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import NDArray
from pydantic import BaseModel, ConfigDict, Field

from agent.arrays import BoolArray, FloatArray, IntArray
from agent.design.network import Network
from agent.scenario.model import Scenario
from simulator_bridge.baselines.lights import SignalState
from simulator_bridge.plant.grid import Observation

H_GREEN, H_AMBER, H_ALL_RED, V_GREEN, V_AMBER, V_ALL_RED = range(6)
_N_PHASES = 6
_EPS = 1e-9


class ActuatedTiming(BaseModel):
    """Timing parameters of the actuated controller [s] (from the scenario)."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    min_green_s: float = Field(gt=0)
    max_green_s: float = Field(gt=0)
    passage_s: float = Field(gt=0)
    amber_s: float = Field(ge=0)
    all_red_s: float = Field(ge=0)

    @classmethod
    def from_scenario(cls, scenario: Scenario) -> ActuatedTiming:
        """``scenario.actuated`` greens and passage, ``scenario.baseline`` amber and all-red."""
        greens = scenario.actuated.model_dump(include={"min_green_s", "max_green_s", "passage_s"})
        b = scenario.baseline
        return cls(**greens, amber_s=b.amber_s, all_red_s=b.all_red_s)


@dataclass(frozen=True)
class ActuatedState:
    """Controller state of ``I`` intersections."""

    phase: IntArray  # (I,) phase index 0..5 (module table)
    in_phase_s: FloatArray  # (I,) time spent in the current phase [s]
    gap_s: FloatArray  # (I, 2) time since each approach's detector was last occupied [s]
    green_total_s: FloatArray  # (I, 2) green given to each approach so far [s]
    greens_ended: IntArray  # (I, 2) completed greens per approach
    max_outs: IntArray  # (I, 2) greens that ended at max green


def initial_state(n_intersections: int) -> ActuatedState:
    """All intersections at the start of the horizontal green, gaps 0."""
    n = n_intersections
    return ActuatedState(
        phase=np.zeros(n, dtype=np.int64),
        in_phase_s=np.zeros(n),
        gap_s=np.zeros((n, 2)),
        green_total_s=np.zeros((n, 2)),
        greens_ended=np.zeros((n, 2), dtype=np.int64),
        max_outs=np.zeros((n, 2), dtype=np.int64),
    )


def actuated_step(
    state: ActuatedState, occupied: BoolArray, dt_s: float, timing: ActuatedTiming
) -> ActuatedState:
    """Advance ``dt_s`` with the detector occupancy ``occupied`` ``(I, 2)`` seen at the new time.

    Gaps reset to 0 where a detector is occupied, else grow by ``dt``; then each phase whose end
    condition holds (module table) moves to the next one with its phase time restarted at 0.
    Zero-length amber / all-red phases are passed through in the same step.
    """
    occ = np.asarray(occupied, dtype=bool)
    gap = np.where(occ, 0.0, state.gap_s + dt_s)
    phase = state.phase.copy()
    t_in = state.in_phase_s + dt_s
    rows = np.arange(phase.size)
    green_total = state.green_total_s.copy()
    is_green = (phase == H_GREEN) | (phase == V_GREEN)
    serving = np.where(phase < V_GREEN, 0, 1)
    green_total[rows[is_green], serving[is_green]] += dt_s
    ended = state.greens_ended.copy()
    max_outs = state.max_outs.copy()
    for _ in range(_N_PHASES):
        is_green = (phase == H_GREEN) | (phase == V_GREEN)
        is_amber = (phase == H_AMBER) | (phase == V_AMBER)
        serving = np.where(phase < V_GREEN, 0, 1)
        past_min = t_in >= timing.min_green_s - _EPS
        max_out = t_in >= timing.max_green_s - _EPS
        gap_out = gap[rows, serving] >= timing.passage_s - _EPS
        end_green = is_green & past_min & (gap_out | max_out)
        end_amber = is_amber & (t_in >= timing.amber_s - _EPS)
        end_red = ~is_green & ~is_amber & (t_in >= timing.all_red_s - _EPS)
        change = end_green | end_amber | end_red
        if not change.any():
            break
        g_rows = rows[end_green]
        ended[g_rows, serving[end_green]] += 1
        mo = end_green & max_out & ~gap_out
        max_outs[rows[mo], serving[mo]] += 1
        phase = np.where(change, (phase + 1) % _N_PHASES, phase)
        t_in = np.where(change, 0.0, t_in)
        # A phase entered in this pass has spent no time yet: only zero-length phases cascade.
    return replace(
        state,
        phase=phase,
        in_phase_s=t_in,
        gap_s=gap,
        green_total_s=green_total,
        greens_ended=ended,
        max_outs=max_outs,
    )


def detector_occupancy(
    net: Network,
    obs: Observation,
    detector_distance_m: float,
    vehicle_length_m: float,
) -> BoolArray:
    """``(I, 2)``: a vehicle body covers the detector point of the approach (module note)."""
    occ = np.zeros((len(net.intersections), 2), dtype=bool)
    if obs.ids.size == 0:
        return occ
    down = net.downstream
    d = down[obs.seg]
    s = obs.s_m
    on = (d >= 0) & (s >= -net.length_m[obs.seg]) & (s >= -detector_distance_m)
    on &= s - vehicle_length_m <= -detector_distance_m
    if on.any():
        occ[d[on], net.axis[obs.seg[on]]] = True
    return occ


class ActuatedLights:
    """Actuated controllers of every intersection, driven by the plant's observations."""

    def __init__(
        self,
        net: Network,
        timing: ActuatedTiming,
        detector_distance_m: float,
        vehicle_length_m: float,
    ) -> None:
        self.net = net
        self.timing_params = timing
        self.detector_distance_m = detector_distance_m
        self.vehicle_length_m = vehicle_length_m
        self.state = initial_state(len(net.intersections))
        self._t_s: float | None = None

    @property
    def t_s(self) -> float:
        """Time of the last update [s] (0 before the first)."""
        return 0.0 if self._t_s is None else self._t_s

    def update(self, obs: Observation) -> None:
        """Advance to ``obs.t_s`` reading the detectors from ``obs`` (once per time)."""
        if self._t_s is not None and obs.t_s <= self._t_s + _EPS:
            return
        dt = 0.0 if self._t_s is None else obs.t_s - self._t_s
        self._t_s = obs.t_s
        occ = detector_occupancy(self.net, obs, self.detector_distance_m, self.vehicle_length_m)
        if dt == 0.0:
            self.state = replace(self.state, gap_s=np.where(occ, 0.0, self.state.gap_s))
            return
        self.state = actuated_step(self.state, occ, dt, self.timing_params)

    def timing(self, t_s: float) -> tuple[NDArray[np.str_], FloatArray, FloatArray]:
        """States, time left (green: until max-out, an upper bound) and crossing-green times."""
        p = self.timing_params
        ph = self.state.phase
        t_in = self.state.in_phase_s
        n = ph.size
        state = np.full((n, 2), SignalState.RED.value, dtype="<U5")
        remaining = np.full((n, 2), np.inf)
        crossing = np.zeros((n, 2))
        for a, (g, y, r) in enumerate(
            ((H_GREEN, H_AMBER, H_ALL_RED), (V_GREEN, V_AMBER, V_ALL_RED))
        ):
            green, amber, red = ph == g, ph == y, ph == r
            state[green, a] = SignalState.GREEN.value
            state[amber, a] = SignalState.AMBER.value
            remaining[green, a] = np.maximum(p.max_green_s - t_in[green], 0.0)
            remaining[amber, a] = np.maximum(p.amber_s - t_in[amber], 0.0)
            remaining[red, a] = np.maximum(p.all_red_s - t_in[red], 0.0) + p.min_green_s
            crossing[amber, a] = np.maximum(p.amber_s - t_in[amber], 0.0) + p.all_red_s
            crossing[red, a] = np.maximum(p.all_red_s - t_in[red], 0.0)
        return state.astype(np.str_), remaining, crossing

    def mean_greens_s(self) -> tuple[FloatArray, float]:
        """Mean green per cycle ``(I, 2)`` [s] and the mean cycle [s] so far (NaN if none)."""
        st = self.state
        cycles = np.minimum(st.greens_ended[:, 0], st.greens_ended[:, 1]).astype(np.float64)
        elapsed = 0.0 if self._t_s is None else self._t_s
        with np.errstate(invalid="ignore", divide="ignore"):
            green = st.green_total_s / np.maximum(st.greens_ended, 1)
            cycle = float(np.nanmean(np.where(cycles > 0, elapsed / cycles, np.nan)))
        return green, cycle

    def stats(self) -> dict[str, object]:
        """JSON-ready counts: greens ended and max-outs per approach, mean greens and cycle."""
        green, cycle = self.mean_greens_s()
        st = self.state
        return {
            "mean_cycle_s": round(cycle, 3) if np.isfinite(cycle) else None,
            "intersections": {
                inter.id: {
                    "mean_green_h_s": round(float(green[k, 0]), 3),
                    "mean_green_v_s": round(float(green[k, 1]), 3),
                    "greens_h": int(st.greens_ended[k, 0]),
                    "greens_v": int(st.greens_ended[k, 1]),
                    "max_outs_h": int(st.max_outs[k, 0]),
                    "max_outs_v": int(st.max_outs[k, 1]),
                }
                for k, inter in enumerate(self.net.intersections)
            },
        }


__all__ = [
    "ActuatedLights",
    "ActuatedState",
    "ActuatedTiming",
    "actuated_step",
    "detector_occupancy",
    "initial_state",
]
