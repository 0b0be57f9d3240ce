"""The half-wave slot scheduler of ``kuramoto-slots`` assembled from a scenario, and its
re-grant of a vehicle that missed its crest: one implementation for the in-process run
(:mod:`simulator_bridge.runs.kuramoto_episode` re-exports both) and the roadside wave-slot
manager (:mod:`infrastructure.slots.wave_node`). Pure (no I/O)."""

from __future__ import annotations

from typing import Protocol

import numpy as np
from numpy.typing import NDArray

from agent.coordination.phase import TWO_PI
from agent.design.network_design import Design
from agent.safety.wave_clock import scenario_lane_sep, slow_crossing_extra, speed_up_distance_m
from agent.safety.wave_link_spacing import scenario_link_spacing
from agent.safety.wave_slot_reservation import (
    WaveSlotReservation,
    scenario_link_waves,
    scenario_reach_accel_mps2,
)
from agent.scenario.model import Scenario
from agent.tracker.params import TrackerParams

__all__ = ["Rows", "regrant_missed", "wave_slot_reservation"]


class Rows(Protocol):
    """The fields of an observation the re-grant reads: per row the vehicle, its segment,
    position [m] (negative before the stop line) and speed [m/s], and the time [s]."""

    @property
    def t_s(self) -> float: ...

    @property
    def ids(self) -> NDArray[np.int64]: ...

    @property
    def seg(self) -> NDArray[np.int64]: ...

    @property
    def s_m(self) -> NDArray[np.float64]: ...

    @property
    def v_mps(self) -> NDArray[np.float64]: ...


def wave_slot_reservation(scenario: Scenario, dsg_half: Design) -> WaveSlotReservation:
    """The half-wave slot scheduler of ``scenario`` on its half-wave design ``dsg_half``: one
    vehicle per :func:`~agent.safety.wave_clock.scenario_lane_sep` crests on a lane, the
    scenario's link waves and reach acceleration (a scenario with a design gap has its own:
    :func:`~agent.safety.wave_slot_reservation.scenario_link_waves`) and the lane spacing kept
    all along a link (:func:`~agent.safety.wave_link_spacing.scenario_link_spacing`)."""
    return WaveSlotReservation(
        dsg_half.network, dsg_half.offsets_rad, dsg_half.wavelengths_m, dsg_half.omega_rad_s,
        scenario.sim.dt_s, lane_sep=scenario_lane_sep(scenario, dsg_half),
        max_link_waves=scenario_link_waves(scenario),
        admit_reach_accel_mps2=scenario_reach_accel_mps2(scenario),
        link_spacing=scenario_link_spacing(scenario, dsg_half),
    )


def regrant_missed(wave: WaveSlotReservation, tp: TrackerParams, obs: Rows, j: int) -> list[int]:
    """Re-grant the vehicle of row ``j`` of ``obs``, which missed its crest on its segment,
    from the first crest it can still reach (:meth:`WaveSlotReservation.earliest_slot`); the
    re-granted vehicles. The in-process run and the wave-slot manager both call it.

    A vehicle too close to its stop line to reach the design speed there (it stopped behind
    a slow leader: :func:`~agent.safety.wave_slot_reservation.speed_up_distance_m` at the
    tracker's limits) can never make the slot check; it is granted a slow crossing
    (:func:`~agent.safety.wave_slot_reservation.slow_crossing_extra` box instants more, the
    box and a headway to clear) and keeps it while it can reach its line by the next crest."""
    miss_seg = int(obs.seg[j])
    dist, v = -float(obs.s_m[j]), float(obs.v_mps[j])
    # what it can still reach: half its acceleration limit (jerk and comfort),
    # at most the tracker's top speed
    half = 0.5 * tp.a_max_mps2
    first = wave.earliest_slot(miss_seg, obs.t_s, dist, v, half, tp.v_max_mps)
    v_d = wave.design_speed_mps(miss_seg)
    if dist >= speed_up_distance_m(v, v_d, tp.a_max_mps2, tp.jerk_max_mps3):
        return wave.regrant(int(obs.ids[j]), miss_seg, first)
    clear_m = float(np.max(wave.move_length_m)) + tp.headway_m
    extra = slow_crossing_extra(dist, v, half, clear_m, v_d, TWO_PI / wave.omega_rad_s)
    reach = wave.earliest_slot(miss_seg, obs.t_s, dist, v, tp.a_max_mps2, tp.v_max_mps)
    return wave.regrant(int(obs.ids[j]), miss_seg, first, extra=extra, reach=reach)
