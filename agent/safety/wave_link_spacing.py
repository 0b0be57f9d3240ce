"""The lane spacing of link waits on the half-wave clock (pure python): two vehicles granted
one segment keep the lane's spacing all along it, not only at its stop lines (issue 22,
``kuramoto-slots``).

The lane rule of :class:`~agent.safety.wave_slot_book.WaveSlotBook` keeps two vehicles of a
segment ``lane_sep`` crests apart at its stop line and enters them ``lane_sep`` box instants
apart (:func:`~agent.safety.wave_clock.lane_separation`: ``k lambda/2 - length >= max(1 s, g)
v_d``). Both hold *at the design speed*. A vehicle granted ``w`` crests after its nominal one
on a link (a link wait) drives it as the tracker's minimum-jerk plan from cruise: entering at
``v_d`` at its entry instant ``e`` and reaching the stop line at ``v_d`` at its exit instant
``x`` it is at

    p(t) = v_d t - d (10 tau^3 - 15 tau^4 + 6 tau^5),  tau = t / T,  T = (x - e) P,
    d = v_d T - D

(``P`` the clock's period, ``D`` the hop from the last stop line to this one; closed form
checked against the tracker in tests/agent/tracker/test_tracker.py::
test_wait_from_cruise_is_the_closed_form_quintic), least speed ``v_d - 1.875 d / T``. Two
vehicles one crest apart that both wait three crests on a 90 m link (paper-safe: ``D`` = 100
m, ``P`` = 1.570 s) slow to 3.98 m/s, where one period is 6.3 m front to front: less than the
6 m headway plus a length, so the tracker's headway constraint and the supervisor's
car-following rule brake the follower, and the next one harder. On development seed 9 at
1,000 veh/h per entry ten vehicles in a row were granted three-crest waits on link 13; the
wave of braking they set off reached box 0 as vehicle 118 crossed into that link on its
instant: it braked 0.3 s before its stop line, crossed 2 % slow, left the conflict zone 22 ms
late and the crossing vehicle on the next instant kept 1.004 s of the 1.024 s its slot gives
(the mechanism of the 0.971 s on an evaluation seed; docs/results/over_capacity.md).

:func:`link_spacing_ok` is the rule the book adds: over the time both are on the hop, the
leader's plan stays ahead of the follower's by the lane's need at the follower's speed,
``max(headway, length + time_gap v)``, the rule of
:func:`~agent.safety.wave_clock.lane_separation` at every speed instead of at ``v_d`` alone.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from agent.arrays import FloatArray
from agent.coordination.phase import TWO_PI
from agent.safety.wave_clock import LANE_TIME_GAP_S

if TYPE_CHECKING:
    from agent.design.network_design import Design
    from agent.scenario.model import Scenario

#: Instants of the lane's plans sampled per check (both ends included)
SAMPLES = 17


@dataclass(frozen=True)
class LinkSpacing:
    """What the lane rule of a link wait needs: the clock's period ``period_s`` [s] (one box
    instant), per segment the design speed ``speed_mps`` [m/s] and the hop ``hop_m`` [m] from
    the stop line before the segment to its own (the segment and the longest movement into
    it), the vehicle length ``length_m`` [m], the bumper-to-bumper time gap ``time_gap_s``
    [s] and the front-to-front headway ``headway_m`` [m] of the lane."""

    period_s: float
    speed_mps: FloatArray
    hop_m: FloatArray
    length_m: float
    time_gap_s: float
    headway_m: float

    def __post_init__(self) -> None:
        for name in ("period_s", "length_m", "headway_m"):
            val = getattr(self, name)
            if not (math.isfinite(val) and val > 0):
                raise ValueError(f"{name} must be finite and > 0, got {val!r}")
        if not (math.isfinite(self.time_gap_s) and self.time_gap_s >= 0):
            raise ValueError(f"time_gap_s must be finite and >= 0, got {self.time_gap_s!r}")
        for name in ("speed_mps", "hop_m"):
            arr = np.asarray(getattr(self, name), dtype=np.float64)
            if arr.ndim != 1 or not (np.all(np.isfinite(arr)) and np.all(arr > 0)):
                raise ValueError(f"{name} must be one finite value > 0 per segment, got {arr!r}")

    def ok(self, segment: int, lead: tuple[float, float], follow: tuple[float, float]) -> bool:
        """:func:`link_spacing_ok` on ``segment`` for the (entry, exit) instants of the
        leader ``lead`` and the follower ``follow``."""
        return link_spacing_ok(
            lead, follow, period_s=self.period_s, speed_mps=float(self.speed_mps[segment]),
            hop_m=float(self.hop_m[segment]), length_m=self.length_m,
            time_gap_s=self.time_gap_s, headway_m=self.headway_m,
        )


def _plan(t: float, e_s: float, x_s: float, v: float, hop_m: float) -> tuple[float, float]:
    """Position [m] from the hop's start and speed [m/s] at ``t`` of the minimum-jerk plan
    entering at ``e_s`` and leaving at ``x_s`` (module docstring), at ``v`` outside it."""
    dur = x_s - e_s
    if dur <= 0.0:
        raise ValueError(f"exit {x_s!r} s must be after entry {e_s!r} s")
    d = v * dur - hop_m
    tau = min(1.0, max(0.0, (t - e_s) / dur))
    shape = tau * tau * tau * (10.0 - 15.0 * tau + 6.0 * tau * tau)
    rate = 30.0 * tau * tau * (1.0 - tau) * (1.0 - tau)
    return v * (t - e_s) - d * shape, v - d * rate / dur


def link_spacing_ok(
    lead: tuple[float, float], follow: tuple[float, float], *, period_s: float,
    speed_mps: float, hop_m: float, length_m: float, time_gap_s: float, headway_m: float,
) -> bool:
    """Whether the follower, entering a hop of ``hop_m`` at box instant ``follow[0]`` and
    reaching its stop line at ``follow[1]``, stays behind the leader's plan (``lead``, the
    same instants of the leader; one instant is ``period_s``) by the lane's need at its own
    speed, ``max(headway_m, length_m + time_gap_s v)``, over :data:`SAMPLES` instants of the
    time both are on the hop (module docstring). Raises ValueError unless the leader enters
    first and each leaves after it enters."""
    (e_l, x_l), (e_f, x_f) = lead, follow
    if not e_l < e_f:
        raise ValueError(f"the leader must enter first: lead {lead!r}, follow {follow!r}")
    if not (x_l > e_l and x_f > e_f):
        raise ValueError(f"each exit must be after its entry: lead {lead!r}, follow {follow!r}")
    t0, t1 = e_f * period_s, x_l * period_s
    if t1 <= t0:  # the leader has left before the follower enters
        return True
    v = speed_mps
    for i in range(SAMPLES):
        t = t0 + (t1 - t0) * i / (SAMPLES - 1)
        p_l, _ = _plan(t, e_l * period_s, x_l * period_s, v, hop_m)
        p_f, v_f = _plan(t, e_f * period_s, x_f * period_s, v, hop_m)
        if p_l - p_f < max(headway_m, length_m + time_gap_s * max(v_f, 0.0)) - 1e-9:
            return False
    return True


def scenario_link_spacing(scenario: Scenario, dsg_half: Design) -> LinkSpacing:
    """The :class:`LinkSpacing` of ``scenario`` on its half-wave clock ``dsg_half``: the
    need of :func:`~agent.safety.wave_clock.scenario_lane_sep` (the vehicle length, a time
    gap of ``max(LANE_TIME_GAP_S, g)``, the headway ``S``) on every segment's hop."""
    net = dsg_half.network
    hop = np.asarray(net.length_m, dtype=np.float64).copy()
    into = np.zeros_like(hop)
    for m in net.movements:
        into[m.to_segment] = max(into[m.to_segment], float(net.move_length_m[m.index]))
    return LinkSpacing(
        period_s=TWO_PI / dsg_half.omega_rad_s,
        speed_mps=dsg_half.omega_rad_s * np.asarray(dsg_half.wavelengths_m, dtype=np.float64)
        / TWO_PI,
        hop_m=hop + into,
        length_m=scenario.vehicle.length_m,
        time_gap_s=max(LANE_TIME_GAP_S, dsg_half.safety_gap_s),
        headway_m=scenario.design.safety_distance_m,
    )


__all__ = ["SAMPLES", "LinkSpacing", "link_spacing_ok", "scenario_link_spacing"]
