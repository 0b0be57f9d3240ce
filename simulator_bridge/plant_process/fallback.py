"""The vehicle-side fallback of the plant node: what a vehicle's low-level controller drives
when its agent's command of a step is late or missing (pure numpy, no Zenoh).

The plant node (:mod:`simulator_bridge.plant_process.node`) stands in for the vehicles'
low-level controllers. A step without a fresh :class:`~wire.CmdMsg` (a missed deadline, a
command lost on the way, or dropped on purpose with ``drop_command_share``) is driven by
:class:`FallbackLaw` instead of blindly holding the last jerk:

1. **The last granted plan, while it is valid**: for the first ``plan_valid_steps`` missed
   steps in a row the vehicle keeps its agent's last jerk (the agent may only be slow).
2. **Then braking towards the stop line**: a vehicle that can still stop comfortably before the
   stop line of its next box (``s + D_comfort(v, a) <= -hold_margin``) brakes to stop there
   (at most ``comfort_decel_mps2``, jerk within ``comfort_jerk_mps3``); a vehicle already
   committed to its box (it can no longer stop comfortably, or is inside the box, or is on an
   exit segment) holds its speed through it (acceleration to 0).
3. **Always**: the jerk of 1. or 2. is bounded by the supervisor's car-following law
   (:func:`agent.safety.safe_following.filter_jerk`): the vehicle keeps the stopping
   invariant ``s + D(v, a) <= X`` towards its leader's stop point ``X`` (and, in 2., towards
   the stop line), braking at the emergency profile at most. The same bound is laid over the
   orphan driver's jerk (:class:`~simulator_bridge.plant_process.orphans.Orphans`).

A vehicle orphaned for missed deadlines (its agent alive but slow) is driven by this law every
step until it rejoins (``orphan_steps``), with no plan held; nor is a rejoined vehicle's last
command before its orphaning held (:meth:`VehicleFallback.void_plan`).

Why this keeps vehicles apart: the invariant holds for every vehicle before the step (the
agents' supervisors keep it, and so does this law), no vehicle brakes harder than the
emergency profile the invariant assumes, and the filter's emergency floor always restores it
(see :mod:`agent.safety.supervisor`). A vehicle that is not committed never enters the box on
the fallback; a committed one crosses at its speed, as its agent's plan had it.

:class:`CommandDropper` is a fault for tests and benchmarks: it drops a seeded share of the
commands that did arrive, so the fallback runs on demand.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from agent.arrays import FloatArray, IntArray
from agent.design.network import Network
from agent.safety.safe_following import (
    SupervisorParams,
    filter_jerk,
    step_state,
    stop_distance_m,
)
from simulator_bridge.plant.grid import Observation

__all__ = ["CommandDropper", "FallbackLaw", "FallbackPolicy", "VehicleFallback", "leader_bounds"]


@dataclass(frozen=True)
class FallbackPolicy:
    """How long a vehicle's last command stays its plan, and the stop-line braking after it."""

    plan_valid_steps: int = 2
    """Missed steps in a row during which the last command is held (bounded by the law)."""
    stopped_mps: float = 0.05
    """At or below this speed a braking vehicle counts as stopped: it holds (accel -> 0)."""
    aim_m: float = 1.0
    """The braking aims at a stop this far before the held stop point (``hold_margin_m``
    before the line): the jerk ramp it leaves out is not taken from the emergency profile."""

    def __post_init__(self) -> None:
        if self.plan_valid_steps < 0:
            raise ValueError(
                f"FallbackPolicy.plan_valid_steps={self.plan_valid_steps} must be >= 0")
        for name in ("stopped_mps", "aim_m"):
            val = getattr(self, name)
            if not (math.isfinite(val) and val >= 0):
                raise ValueError(f"FallbackPolicy.{name}={val} must be finite and >= 0")


def leader_bounds(
    obs: Observation, rows: IntArray, params: SupervisorParams, dt_s: float
) -> tuple[FloatArray, FloatArray]:
    """The car-following bounds of ``rows`` as the supervisor computes them: each row's
    leader's stop point less the headway (``obstacle``) and the leader's least position after
    one step less the headway (``limit``); ``+inf`` without a leader."""
    obstacle = np.full(rows.size, math.inf)
    limit = np.full(rows.size, math.inf)
    lead = obs.leader[rows]
    has = lead >= 0
    if not has.any():
        return obstacle, limit
    lr = lead[has]
    s_hw = params.headway_m + params.headway_margin_m
    v_l, a_l = obs.v_mps[lr], obs.a_mps2[lr]
    s_l = obs.leader_s_m[rows[has]]
    dec, jk = params.emergency_decel_mps2, params.emergency_jerk_mps3
    obstacle[has] = s_l + stop_distance_m(v_l, a_l, dec, jk) - s_hw
    s1, _v1, _a1 = step_state(s_l, v_l, a_l, np.full(lr.size, -jk), dt_s)
    limit[has] = np.maximum(s1, s_l) - s_hw  # a stopped leader does not roll back
    return obstacle, limit


@dataclass(frozen=True)
class FallbackLaw:
    """The jerk of vehicles without a fresh command (see the module docstring)."""

    net: Network
    params: SupervisorParams
    dt_s: float
    policy: FallbackPolicy = FallbackPolicy()

    def committed(self, obs: Observation, rows: IntArray) -> NDArray[np.bool_]:
        """Rows that can no longer stop comfortably before their stop line, are inside the
        box, or are on an exit segment (no stop line ahead)."""
        p = self.params
        seg = obs.seg[rows]
        s = obs.s_m[rows]
        in_box = (obs.move[rows] >= 0) & (s < -self.net.length_m[seg])
        exit_seg = obs.next_seg[rows] < 0
        d = stop_distance_m(obs.v_mps[rows], obs.a_mps2[rows], p.comfort_decel_mps2,
                            p.comfort_jerk_mps3)
        return in_box | exit_seg | (s + d > -p.hold_margin_m)

    def braking_jerk(self, obs: Observation, rows: IntArray, commit: NDArray[np.bool_]
                     ) -> FloatArray:
        """The unfiltered jerk of step 2: towards a stop at the line (not committed) or towards
        zero acceleration (committed, or stopped)."""
        p = self.params
        s, v, a = obs.s_m[rows], obs.v_mps[rows], obs.a_mps2[rows]
        room = np.maximum(-p.hold_margin_m - self.policy.aim_m - s, 0.25)
        need = np.minimum(v * v / (2.0 * room), p.comfort_decel_mps2)
        target = np.where(commit | (v <= self.policy.stopped_mps), 0.0, -need)
        jk = p.comfort_jerk_mps3
        return np.clip((target - a) / self.dt_s, -jk, jk)

    def jerk(
        self, obs: Observation, rows: IntArray, held_jerk: FloatArray, misses_in_row: IntArray,
        braking: NDArray[np.bool_] | None = None,
    ) -> tuple[FloatArray, dict[str, Any]]:
        """The fallback jerk of ``rows`` (observation rows without a fresh command), given each
        one's last jerk and its missed steps in a row (this one included); ``braking``: rows
        already braking for the stop line of their segment (they stay uncommitted: a stop
        begun while comfortable is finished). With the masks ``held`` (plan still valid),
        ``committed``, ``braking`` and ``bounded`` (the law lowered the jerk)."""
        p = self.params
        held = misses_in_row <= self.policy.plan_valid_steps
        commit = self.committed(obs, rows)
        if braking is not None:
            commit &= ~braking
        u0 = np.where(held, held_jerk, self.braking_jerk(obs, rows, commit))
        obstacle, limit = leader_bounds(obs, rows, p, self.dt_s)
        stop_line = ~held & ~commit
        obstacle = np.where(stop_line, np.minimum(obstacle, -p.hold_margin_m), obstacle)
        state = np.column_stack([obs.s_m[rows], obs.v_mps[rows], obs.a_mps2[rows]])
        u, changed = filter_jerk(state, u0, obstacle, self.dt_s, p, position_limit_m=limit)
        return u, {"held": held, "committed": ~held & commit, "braking": stop_line,
                   "bounded": changed}

    def bound(self, obs: Observation, rows: IntArray, jerk: FloatArray
              ) -> tuple[FloatArray, NDArray[np.bool_]]:
        """``jerk`` of ``rows`` bounded by the car-following law alone (e.g. an orphan's)."""
        obstacle, limit = leader_bounds(obs, rows, self.params, self.dt_s)
        state = np.column_stack([obs.s_m[rows], obs.v_mps[rows], obs.a_mps2[rows]])
        return filter_jerk(state, jerk, obstacle, self.dt_s, self.params,
                           position_limit_m=limit)


@dataclass(eq=False)
class CommandDropper:
    """Fault injection: drop a seeded ``share`` of the commands that arrived (0: none)."""

    share: float = 0.0
    seed: int = 0
    dropped: int = 0
    _rng: np.random.Generator = field(init=False, repr=False)

    def __post_init__(self) -> None:
        if not (math.isfinite(self.share) and 0.0 <= self.share <= 1.0):
            raise ValueError(f"drop_command_share={self.share} must be within [0, 1]")
        self._rng = np.random.default_rng(self.seed)

    def drop(self, got: Mapping[str, Any]) -> dict[str, Any]:
        """``got`` without the dropped commands (drawn in vehicle order)."""
        if self.share <= 0.0 or not got:
            return dict(got)
        keys = sorted(got)
        keep = self._rng.random(len(keys)) >= self.share
        self.dropped += int((~keep).sum())
        return {k: got[k] for k, ok in zip(keys, keep, strict=True) if ok}


class VehicleFallback:
    """The plant node's fallback over a run: which vehicles of a step get the law, and the
    counts (per vehicle and in total) for the summary's ``fallback`` block."""

    def __init__(self, law: FallbackLaw, vids: list[str], dropper: CommandDropper) -> None:
        self.law = law
        self.vids = vids
        self.dropper = dropper
        self.per_vehicle: dict[str, int] = {}
        self.granted = np.zeros(len(vids))
        """The last jerk each vehicle's agent sent (its granted plan)."""
        self._void: set[int] = set()
        """Vehicles without a granted plan to hold: rejoined, no command applied since."""
        self._braking_on: dict[int, int] = {}
        """Vehicle -> the segment whose stop line it brakes for (until a command comes)."""
        self.counts = {"steps": 0, "held_plan_steps": 0, "braking_steps": 0,
                       "committed_steps": 0, "bounded_steps": 0, "orphan_steps": 0,
                       "orphan_bounded_steps": 0, "max_misses_in_row": 0}

    def void_plan(self, ids: list[int]) -> None:
        """Vehicles given back to their agent (:meth:`Orphans.mark
        <simulator_bridge.plant_process.orphans.Orphans.mark>`): their last command is no plan
        any more, so until a new one is applied a missed step goes to the law's braking."""
        self._void.update(ids)

    def drop(self, got: dict[str, Any], need: Mapping[str, int],
             counters: dict[str, Any]) -> dict[str, Any]:
        """The commands left after the fault; a dropped one counts as a missed deadline."""
        kept = self.dropper.drop(got)
        n = len(got) - len(kept)
        if n:
            counters["missed_deadlines"] += n
            counters["dropped_cmds"] = counters.get("dropped_cmds", 0) + n
            if len(got) == len(need):  # the gate saw no miss in this step
                counters["steps_with_miss"] += 1
        return kept

    def drive(
        self, obs: Observation, need: Mapping[str, int], got: Mapping[str, Any],
        orphaned: Mapping[int, int], jerk: np.ndarray, misses_in_row: np.ndarray,
        slow: frozenset[int] = frozenset(),
    ) -> None:
        """Replace ``jerk`` (indexed by vehicle; the commands of ``got`` already in it) of the
        vehicles of ``need`` without a command by the law's, and bound every orphan's (of
        ``orphaned``: the plant drives them) by the car-following law. ``slow``: the vehicles
        of ``need`` orphaned for missed deadlines (never in ``got``: their commands are not
        applied), counted as ``orphan_steps`` too."""
        row_of = {int(i): r for r, i in enumerate(obs.ids.tolist())}
        for v in got:
            self.granted[need[v]] = jerk[need[v]]
            self._braking_on.pop(need[v], None)
            self._void.discard(need[v])
        miss = sorted(i for v, i in need.items() if v not in got and i in row_of)
        if miss:
            ids = np.asarray(miss, dtype=np.int64)
            rows = np.asarray([row_of[i] for i in miss], dtype=np.int64)
            m = np.asarray(misses_in_row[ids], dtype=np.int64)
            void = np.asarray([i in self._void or i in slow for i in miss])
            m_law = np.where(void, np.maximum(m, self.law.policy.plan_valid_steps + 1), m)
            segs = obs.seg[rows]
            latched = np.asarray([self._braking_on.get(i) == int(sg)
                                  for i, sg in zip(miss, segs.tolist(), strict=True)])
            u, how = self.law.jerk(obs, rows, self.granted[ids], m_law, latched)
            jerk[ids] = u
            for i, sg, b in zip(miss, segs.tolist(), how["braking"].tolist(), strict=True):
                if b:
                    self._braking_on[i] = int(sg)
            c = self.counts
            c["steps"] += len(miss)
            c["orphan_steps"] += sum(1 for i in miss if i in slow)
            c["held_plan_steps"] += int(how["held"].sum())
            c["braking_steps"] += int(how["braking"].sum())
            c["committed_steps"] += int(how["committed"].sum())
            c["bounded_steps"] += int(how["bounded"].sum())
            c["max_misses_in_row"] = max(c["max_misses_in_row"], int(m.max()))
            for i in miss:
                vid = self.vids[i]
                self.per_vehicle[vid] = self.per_vehicle.get(vid, 0) + 1
        orph = sorted(i for i in orphaned if i in row_of)
        if orph:
            ids = np.asarray(orph, dtype=np.int64)
            rows = np.asarray([row_of[i] for i in orph], dtype=np.int64)
            u, changed = self.law.bound(obs, rows, jerk[ids])
            jerk[ids] = u
            self.counts["orphan_bounded_steps"] += int(changed.sum())

    def report(self) -> dict[str, Any]:
        """The summary's ``fallback`` block (``steps``: every vehicle step the law drove, of
        which ``orphan_steps`` of vehicles orphaned for missed deadlines)."""
        return {
            **self.counts,
            "vehicles": len(self.per_vehicle),
            "plan_valid_steps": self.law.policy.plan_valid_steps,
            "drop_command_share": self.dropper.share,
            "dropped_cmds": self.dropper.dropped,
            "per_vehicle": dict(sorted(self.per_vehicle.items(), key=lambda kv: int(kv[0]))),
        }
