"""Worst-case occupancy of a conflict zone by a foe of the yield rule (issue 22, pure maths).

:mod:`infrastructure.roads.yield_rule` keeps ``gap_s`` between a released vehicle's crossing
and every window in which a foe can occupy a shared zone. A window that is not a bound lets the
two meet closer than ``gap_s``; this module gives bounds that hold for every admissible
behaviour of the foe:

* **latest exit** (:func:`latest_exit_s`): the foe's *slowest* admissible progress is the
  hardest jerk-limited brake: jerk ``-jerk`` from its acceleration now until it reaches
  ``-decel``, then ``-decel`` until it stands (the profile of
  :func:`agent.safety.safe_following.stop_distance_m`). If that stop ends before the zone's
  far end the foe may stand inside: its exit is unbounded (``inf``). Otherwise it leaves no
  later than along that profile. A foe whose braking is not bounded (``decel = inf``: one of
  SUMO's drivers, which has no jerk limit and brakes up to its type's emergency
  deceleration, or more in a collision) occupies the zone until it has cleared it. Holding the
  foe's current deceleration (the rule before) is no bound: a foe that brakes harder a moment
  later leaves later than it said.
* **exit already made** (:func:`left_at_least_s`): a foe whose front is past the zone left it
  at least ``(prog - leave) / v_max`` ago (it cannot have been faster than ``v_max``); a
  crossing must still keep ``gap_s`` after that instant. Dropping a foe as soon as it has
  left (the rule before) released a vehicle a few metres before the zone, at speed, a few
  tenths of a second behind it.
"""

from __future__ import annotations

import math

#: Bisection steps of :func:`latest_exit_s` (the time resolution is ``t_stop / 2**steps``).
BISECT_STEPS = 40


def brake_profile_m(t_s: float, v_mps: float, a_mps2: float, decel_mps2: float,
                    jerk_mps3: float) -> float:
    """Distance [m] covered in ``t_s`` under the hardest jerk-limited brake from ``(v, a)``
    (module docstring); the vehicle stays standing once stopped."""
    a0 = max(a_mps2, -decel_mps2)
    t1 = (a0 + decel_mps2) / jerk_mps3  # until the acceleration is -decel
    if t_s <= t1:
        v_t = v_mps + a0 * t_s - 0.5 * jerk_mps3 * t_s * t_s
        if v_t >= 0.0:
            return v_mps * t_s + 0.5 * a0 * t_s**2 - jerk_mps3 * t_s**3 / 6.0
        return _stop_in_phase1_m(v_mps, a0, jerk_mps3)
    v1 = v_mps + a0 * t1 - 0.5 * jerk_mps3 * t1 * t1
    if v1 <= 0.0:
        return _stop_in_phase1_m(v_mps, a0, jerk_mps3)
    x1 = v_mps * t1 + 0.5 * a0 * t1 * t1 - jerk_mps3 * t1**3 / 6.0
    tau = min(t_s - t1, v1 / decel_mps2)
    return x1 + v1 * tau - 0.5 * decel_mps2 * tau * tau


def _stop_in_phase1_m(v: float, a0: float, jerk: float) -> float:
    ts = (a0 + math.sqrt(max(a0 * a0 + 2.0 * jerk * v, 0.0))) / jerk
    return max(v * ts + 0.5 * a0 * ts * ts - jerk * ts**3 / 6.0, 0.0)


def brake_stop(v_mps: float, a_mps2: float, decel_mps2: float, jerk_mps3: float
               ) -> tuple[float, float]:
    """Time [s] and distance [m] of the hardest jerk-limited stop from ``(v, a)``."""
    v = max(v_mps, 0.0)
    a0 = max(a_mps2, -decel_mps2)
    t1 = (a0 + decel_mps2) / jerk_mps3
    v1 = v + a0 * t1 - 0.5 * jerk_mps3 * t1 * t1
    if v1 > 0.0:
        t = t1 + v1 / decel_mps2
    else:
        t = (a0 + math.sqrt(max(a0 * a0 + 2.0 * jerk_mps3 * v, 0.0))) / jerk_mps3
    return t, brake_profile_m(t, v, a_mps2, decel_mps2, jerk_mps3)


def latest_exit_s(prog_m: float, v_mps: float, a_mps2: float, leave_m: float,
                  decel_mps2: float, jerk_mps3: float) -> float:
    """Latest time [s from now] at which a foe at box progress ``prog_m`` with ``(v, a)``
    passes ``leave_m``, over every admissible behaviour: the hardest brake (``decel``,
    ``jerk``) is the slowest progress; ``inf`` if it can stop before ``leave_m`` (or its
    braking is unbounded, ``decel = inf``); 0 if it is past already."""
    d = leave_m - prog_m
    if d <= 0.0:
        return 0.0
    if not (math.isfinite(decel_mps2) and math.isfinite(jerk_mps3)):
        return math.inf
    v = max(v_mps, 0.0)
    t_stop, x_stop = brake_stop(v, a_mps2, decel_mps2, jerk_mps3)
    if x_stop <= d:
        return math.inf
    lo, hi = 0.0, t_stop
    for _ in range(BISECT_STEPS):
        mid = 0.5 * (lo + hi)
        if brake_profile_m(mid, v, a_mps2, decel_mps2, jerk_mps3) < d:
            lo = mid
        else:
            hi = mid
    return hi


def left_at_least_s(prog_m: float, leave_m: float, v_max_mps: float) -> float:
    """How long ago [s] a foe whose front is at ``prog_m`` passed ``leave_m`` at the least
    (it was never faster than ``v_max_mps``); ``-inf`` while it has not."""
    if prog_m < leave_m:
        return -math.inf
    return (prog_m - leave_m) / v_max_mps


__all__ = ["BISECT_STEPS", "brake_profile_m", "brake_stop", "latest_exit_s", "left_at_least_s"]
