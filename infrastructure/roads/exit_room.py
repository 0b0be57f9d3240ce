"""Room on the exit for a crossing of the yield rule (:meth:`infrastructure.roads.yield_rule.
FallbackYield.room`, pure floats).

A released vehicle is driven by the crossing profile (:func:`~infrastructure.roads.yield_rule.
crossing_step`) and its conflict-zone windows are checked on that profile, so the
car-following rule (:func:`agent.safety.safe_following.filter_jerk`: the stopping invariant
towards the leader's stop point and the position limit of its next step) must not slow it
before its front has left its last zone (``clear_m``). :func:`exit_room` walks the profile step
by step beside the leader's *worst case*: braking from its state now at the rule's emergency
limits (jerk ``-jerk`` down to ``-decel``, then ``-decel`` to a stand). A leader that brakes no
harder (one of ours, driven through the same rule) has at every step a stop point and a
least next position at least the worst case's, so the rule brakes the crossing no more than
against that worst case. A leader whose braking is not bounded (SUMO's driver) is taken as
standing where it is.

The margin :data:`ROOM_MARGIN_M` covers the plant's integration: SUMO's Euler step puts a
vehicle accelerating from a stand up to ``v dt / 2`` ahead of the exact integration (0.5 m
at 10 m/s and 0.1 s), and a braking leader up to the same behind it.

The test it replaces held a vehicle until its leader's *position* was the zones, the
stopping distance at ``v_cross``, the headway and a car length beyond the stop line, whatever
the leader's speed: a queue of yielding vehicles left one at a time, each once the one
before it had driven about 45 m (rand-seed11 at 300 veh/h: 60,108 of 69,077 evaluations of
the yield rule refused for room, issue 22).
"""

from __future__ import annotations

import math
from collections.abc import Callable

from agent.safety.safe_following import SupervisorParams
from agent.safety.stop_distance import stop_distance_one_m

#: One step of a crossing: ``(s, v, a) -> (s, v, a)`` [m, m/s, m/s^2].
Step = Callable[[float, float, float], tuple[float, float, float]]
#: Extra distance [m] the crossing keeps to the leader's worst case (module docstring).
ROOM_MARGIN_M = 1.5
#: Longest walk [steps] (past it: no room).
ROOM_STEPS = 600


def exit_room(
    state: tuple[float, float, float], step: Step, clear_m: float,
    leader: tuple[float, float, float], leader_bounded: bool, follow: SupervisorParams,
    dt_s: float,
) -> bool:
    """True if the crossing from ``state`` = ``(prog_m, v_mps, a_mps2)``, advanced by ``step``
    (a function ``(s, v, a) -> (s, v, a)`` of one step ``dt_s``), has its front past
    ``clear_m`` before the car-following rule of limits ``follow`` would brake it behind
    ``leader`` = ``(prog_m, v_mps, a_mps2)`` (box progress of its front; ``inf``: none) doing
    its worst (module docstring). ``leader_bounded``: the leader brakes no harder than
    ``follow``'s emergency limits (else it is taken as standing)."""
    ls, lv, la = leader
    if not math.isfinite(ls):
        return True
    dec, jk = follow.emergency_decel_mps2, follow.emergency_jerk_mps3
    gap = follow.headway_m + follow.headway_margin_m + ROOM_MARGIN_M
    if not leader_bounded:
        lv, la = 0.0, 0.0
    stop = ls + stop_distance_one_m(lv, la, dec, jk)
    if stop - gap < clear_m:  # it cannot even stand past its zones behind the leader
        return False
    s, v, a = state
    dt2, dt3 = dt_s * dt_s, dt_s**3
    for _ in range(ROOM_STEPS):
        # the rule's position limit of this step: the leader one step at -jerk, no further back
        lim = max(ls + lv * dt_s + 0.5 * la * dt2 - jk * dt3 / 6.0, ls) - gap
        s, v, a = step(s, v, a)
        if s > lim or s + stop_distance_one_m(v, a, dec, jk) > stop - gap:
            return False
        if s > clear_m:
            return True
        ls, lv, la = _worst_step(ls, lv, la, dec, jk, dt_s)
    return False


def _worst_step(s: float, v: float, a: float, decel: float, jerk: float, dt: float
                ) -> tuple[float, float, float]:
    """One step of the hardest brake at the emergency limits (the rule's floor: jerk
    ``-jerk``, the acceleration not below ``-decel``), standing once stopped."""
    if v <= 0.0:
        return s, 0.0, 0.0
    u = max(-jerk, min(0.0, (-decel - a) / dt))
    s1 = s + v * dt + 0.5 * a * dt * dt + u * dt**3 / 6.0
    v1 = v + a * dt + 0.5 * u * dt * dt
    if v1 <= 0.0:  # it stops within the step: not counted as moving on (the safe side)
        return s, 0.0, 0.0
    return max(s1, s), v1, a + u * dt


__all__ = ["ROOM_MARGIN_M", "ROOM_STEPS", "Step", "exit_room"]
