"""What the grant-derived SPaT reads of the half-wave slot scheduler of ``kuramoto-slots``
(:class:`~agent.safety.wave_slot_reservation.WaveSlotReservation`), through its public
attributes only: the held box instants per intersection (:func:`held_instants`), the half-wave
clock (:func:`box_clocks`) and the timing (:func:`grant_timing`). Pure (no I/O).

The grid's signal groups are its approaches (:func:`~infrastructure.spat.plan.signal_specs`:
:data:`~infrastructure.spat.plan.GROUP_H`, :data:`~infrastructure.spat.plan.GROUP_V`); a grant
of a segment that ends at a box is an instant of that box held by the segment's group. The
specs come from the paper's design (service phases 0 and pi), the clock and timing from the
half-wave design the controller runs on.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Mapping, Sequence

import numpy as np

from agent.coordination.phase import TWO_PI
from agent.design.network import Network
from agent.design.network_design import Design
from agent.safety.wave_slot_reservation import WaveSlotReservation
from agent.scenario.model import Scenario
from infrastructure.spat.grant_windows import BoxClock, GrantTiming
from infrastructure.spat.plan import GROUP_H, GROUP_V, SpatNodeConfig

__all__ = [
    "box_clocks", "clocks_at", "grant_timing", "group_lags", "held_from_sequences", "held_instants",
    "segment_groups",
]


def segment_groups(network: Network) -> dict[int, tuple[str, int]]:
    """Approach segment -> (intersection id, signal group) of the box it ends at."""
    out: dict[int, tuple[str, int]] = {}
    for inter in network.intersections:
        out[inter.approach_h] = (inter.id, GROUP_H)
        out[inter.approach_v] = (inter.id, GROUP_V)
    return out


def held_instants(
    wave: WaveSlotReservation, network: Network
) -> dict[str, dict[int, int]]:
    """Per intersection id, the box instants granted now (past hops of vehicles still in the
    network included) -> the signal group of the approach that holds each.

    Raises ValueError if one box instant is held twice (the scheduler never grants that) or a
    grant's segment ends at a box but is none of its approaches."""
    return held_from_sequences(network, wave.grants.items(), wave.instant)


def held_from_sequences(
    network: Network,
    sequences: Iterable[tuple[object, Sequence[tuple[int, int]]]],
    instant: Callable[[int, int], int],
) -> dict[str, dict[int, int]]:
    """:func:`held_instants` of ``(vehicle, [(segment, slot), ...])`` sequences, the box
    instant of a slot given by ``instant(segment, slot)``."""
    groups = segment_groups(network)
    out: dict[str, dict[int, int]] = {i.id: {} for i in network.intersections}
    holder: dict[tuple[str, int], object] = {}
    for vid, seq in sequences:
        for seg, slot in seq:
            if network.segments[seg].downstream < 0:
                continue
            if seg not in groups:
                raise ValueError(f"vehicle {vid}: segment {seg} ends at a box it is no approach of")
            iid, gid = groups[seg]
            n = instant(seg, slot)
            other = holder.setdefault((iid, n), vid)
            if other != vid:
                raise ValueError(
                    f"{iid}: box instant {n} held by vehicles {other} and {vid} (limit: one)"
                )
            out[iid][n] = gid
    return out


def group_lags(
    network: Network, offsets_rad: Sequence[float] | np.ndarray
) -> dict[str, dict[int, float]]:
    """Per intersection id, each group's lag [rad]: its approach's half-wave offset folded to
    [-pi, pi] (:meth:`WaveSlotReservation.instant` rounds it to the nearest instant)."""
    out = {}
    for inter in network.intersections:
        lags = {}
        for seg, gid in ((inter.approach_h, GROUP_H), (inter.approach_v, GROUP_V)):
            off = float(offsets_rad[seg])
            lags[gid] = off - TWO_PI * round(off / TWO_PI)
        out[inter.id] = lags
    return out


def box_clocks(
    wave: WaveSlotReservation, network: Network, t_s: float
) -> dict[str, BoxClock]:
    """Per intersection id, the half-wave clock at ``t_s`` from the scheduler's mean phase
    (empty before it has observed one: no clock, the failsafe). The lag of a group is its
    approach's half-wave offset folded to (-pi, pi] (:meth:`WaveSlotReservation.instant`)."""
    return clocks_at(wave.psi_at(t_s), t_s, wave.omega_rad_s,
                     group_lags(network, wave.offsets_rad))


def clocks_at(
    psi_rad: float | None, t_s: float, omega_rad_s: float,
    lags: Mapping[str, Mapping[int, float]],
) -> dict[str, BoxClock]:
    """Per intersection id of ``lags`` (its groups' lags, :func:`group_lags`), the half-wave
    clock whose mean phase at ``t_s`` is ``psi_rad`` (empty when there is none yet)."""
    if psi_rad is None:
        return {}
    return {
        iid: BoxClock(psi_ref_rad=psi_rad, t_ref_s=float(t_s), omega_rad_s=omega_rad_s,
                      lag_rad=lg)
        for iid, lg in lags.items()
    }


def grant_timing(
    dsg_half: Design, scenario: Scenario, cfg: SpatNodeConfig, *, horizon_s: float = 60.0
) -> GrantTiming:
    """The grant windows' timing on the half-wave design ``dsg_half``: slot period
    ``2 pi / omega_h``, its speed, the scenario's safety distance, amber and minimum green of
    ``cfg``."""
    return GrantTiming(
        slot_period_s=TWO_PI / dsg_half.omega_rad_s,
        speed_mps=dsg_half.speed_mps,
        safety_distance_m=scenario.design.safety_distance_m,
        amber_s=cfg.amber_s,
        min_green_s=cfg.min_green_s,
        red_min_end_slack_s=cfg.red_min_end_slack_s,
        horizon_s=horizon_s,
    )

