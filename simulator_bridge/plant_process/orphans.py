"""The plant node's orphans: vehicles whose agent is gone or too slow (:class:`OrphanPolicy`),
their detection and rejoining, the plant's driver for an agentless vehicle
(:func:`orphan_jerk`) and towing (:class:`Orphans`). Pure: observation in, jerks out; no Zenoh.
"""

from __future__ import annotations

import logging
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from agent.design.network import Network
from agent.scenario.controllers import EMERGENCY_DECEL_MPS2, EMERGENCY_JERK_MPS3
from simulator_bridge.plant.grid import GridPlant, Observation

LOG = logging.getLogger("kv2x.plant")


@dataclass(frozen=True)
class OrphanPolicy:
    """What the plant does with a vehicle whose agent is gone (liveliness token withdrawn) or
    slow (``after_misses`` missed deadlines in a row): the vehicle is *orphaned*, out of the
    barrier list (``StateMsg.active_ids``, so the other agents drop it from their mean field in
    the same step) and announced by its proxy, until its agent answers again
    (:meth:`Orphans.mark`).

    A ``missed_deadlines`` orphan's agent is alive: every ``probe_every`` steps from its
    orphaning on (a *probe*) it is sent its vehicle's state (outside the barrier, so nobody
    waits for its phase) and its command is collected, not applied, and waited for only when
    no barrier agent is left to wait for. The vehicles' own fallback law drives it every step
    (braking to a stop before its next stop line unless committed to the box, within the
    car-following law: :mod:`~simulator_bridge.plant_process.fallback`, counted as fallback
    steps); it is never towed. It rejoins the barrier at step ``k + 1`` when the plant holds
    its agent's command for the probe ``k`` before it starts step ``k + 1`` (a met deadline:
    with ``--clock realtime``, within the step's period), and its agent goes on from the
    vehicle's state of ``k + 1``. If its agent's token goes, it becomes a ``liveliness``
    orphan.

    A ``liveliness`` orphan (no agent) gets no states; it rejoins once its agent's token is
    back (a restarted agent), and meanwhile the plant drives it:

    1. For ``hold_steps`` steps its last command is held (the agent may only be slow).
    2. Then jerk-limited (``jerk_mps3``) braking at ``brake_mps2`` to a stop
       before its next stop line; a vehicle that cannot stop before the line any more (or is in
       the intersection box, or on an exit segment) holds its speed (accel -> 0). On top, the
       leader rule: never less deceleration than needed to match the leader's speed before the
       gap closes to the headway, up to ``max_brake_mps2``.
    3. A vehicle stopped for ``tow_after_s`` is towed: removed from the network (not counted as
       finished), so the vehicles queued behind it can go on.

    ``cruise`` (fault injection, ``kv2x plant --orphan-driver cruise``): step 2 never brakes
    for a stop line; the vehicle keeps its speed through every box (the leader rule still
    applies), the worst non-cooperating vehicle the others must yield to.
    """

    hold_steps: int = 3
    after_misses: int = 10
    brake_mps2: float = 2.0
    max_brake_mps2: float = EMERGENCY_DECEL_MPS2
    jerk_mps3: float = EMERGENCY_JERK_MPS3
    tow_after_s: float = 1.0
    cruise: bool = False
    probe_every: int = 5
    """A ``missed_deadlines`` orphan's agent is sent its vehicle's state (and asked for a
    command) every this many steps from its orphaning on, not every step: overload sheds the
    slow agents' steps until one answers in time (1: every step)."""

    def __post_init__(self) -> None:
        if self.probe_every < 1:
            raise ValueError(f"OrphanPolicy.probe_every={self.probe_every} must be >= 1")


def orphan_jerk(
    obs: Observation,
    row: int,
    net: Network,
    veh_length_m: float,
    headway_m: float,
    dt_s: float,
    pol: OrphanPolicy,
) -> float:
    """Jerk of the plant's fallback driver for an orphaned vehicle (see :class:`OrphanPolicy`)."""
    seg = int(obs.seg[row])
    s, v, a = float(obs.s_m[row]), float(obs.v_mps[row]), float(obs.a_mps2[row])
    length = float(net.length_m[seg])
    in_box = s < -length and int(obs.move[row]) >= 0
    d_stop = v * v / (2.0 * pol.brake_mps2)
    exit_seg = net.segments[seg].downstream < 0
    committed = pol.cruise or in_box or exit_seg or s + d_stop > -1.0
    target = 0.0 if committed else -pol.brake_mps2
    if not committed and v <= 0.0:
        target = 0.0
    lead = int(obs.leader[row])
    if lead >= 0:
        room = float(obs.leader_s_m[row]) - s - veh_length_m - headway_m
        v_l = float(obs.v_mps[lead])
        if v > v_l:
            need = -(v * v - v_l * v_l) / (2.0 * max(room, 0.25))
            target = min(target, need)
    target = max(target, -pol.max_brake_mps2)
    return float(np.clip((target - a) / dt_s, -pol.jerk_mps3, pol.jerk_mps3))


@dataclass(eq=False, repr=False)
class Orphans:
    """The orphaned vehicles of a run (see :class:`OrphanPolicy`) and what happened to them."""

    pol: OrphanPolicy
    vids: list[str]
    net: Network
    veh_length_m: float
    headway_m: float
    dt_s: float
    step_of: dict[int, int] = field(default_factory=dict, init=False)
    """Vehicle -> the step it was orphaned at."""
    report: dict[str, dict[str, Any]] = field(default_factory=dict, init=False)
    misses_in_row: np.ndarray = field(init=False)
    answered: set[int] = field(default_factory=set, init=False)
    """``missed_deadlines`` orphans whose agent's command of the last step was in time."""
    probes: int = field(default=0, init=False)
    """Commands expected from slow orphans' agents (probes), and those in the collection."""
    answers: int = field(default=0, init=False)
    _stopped_since: dict[int, float] = field(default_factory=dict, init=False)

    def __post_init__(self) -> None:
        self.misses_in_row = np.zeros(len(self.vids), dtype=np.int64)

    def slow(self, i: int) -> bool:
        """Whether ``i`` is a ``missed_deadlines`` orphan (its agent alive, listened to)."""
        return i in self.step_of and self.report[self.vids[i]]["reason"] == "missed_deadlines"

    def probed(self, i: int, step: int) -> bool:
        """Whether slow orphan ``i``'s agent is sent its state of ``step`` (a probe)."""
        return self.slow(i) and (step - self.step_of[i]) % self.pol.probe_every == 0

    @property
    def silent(self) -> dict[int, int]:
        """The ``liveliness`` orphans (no agent: no states, the plant drives, may be towed)."""
        return {i: k for i, k in self.step_of.items() if not self.slow(i)}

    def mark(self, obs: Observation, alive: frozenset[str], step: int) -> list[int]:
        """Orphan the observed vehicles whose agent is not alive or missed too many deadlines;
        give an orphan back to its agent once the agent answers again (a restarted agent's
        token, or a slow agent's command in time: :attr:`answered`; :meth:`rejoin`); a slow
        orphan whose agent's token went is a ``liveliness`` orphan from now on. Returns the
        vehicles that rejoined."""
        back = []
        for i in obs.ids.tolist():
            vid = self.vids[i]
            if i in self.step_of:
                rep = self.report[vid]
                if rep["reason"] == "missed_deadlines" and vid not in alive:
                    rep["reason"] = "liveliness"
                    LOG.warning("plant: orphan %s lost its agent at step %d", vid, step)
                elif vid in alive and (rep["reason"] == "liveliness" or i in self.answered):
                    self.rejoin(i, step)
                    back.append(i)
                continue
            why = None
            if vid not in alive:
                why = "liveliness"
            elif self.misses_in_row[i] >= self.pol.after_misses:
                why = "missed_deadlines"
            if why is not None:
                self.step_of[i] = step
                rep = self.report.setdefault(vid, {"orphanings": 0, "rejoined_steps": []})
                rep.update(orphaned_step=step, orphaned_t_s=obs.t_s, reason=why, towed_step=None)
                rep["orphanings"] += 1
                LOG.warning("plant: vehicle %s orphaned at step %d (%s)", vid, step, why)
        return back

    def rejoin(self, i: int, step: int) -> None:
        """Vehicle ``i``'s agent is back: it is in the barrier again from ``step`` on and the
        plant stops driving it (its agent starts from the vehicle's state of that step)."""
        del self.step_of[i]
        self.misses_in_row[i] = 0
        self._stopped_since.pop(i, None)
        self.report[self.vids[i]]["rejoined_steps"].append(step)
        LOG.warning("plant: vehicle %s rejoined at step %d (its agent is back)", self.vids[i],
                    step)

    def count_misses(self, need: Mapping[str, int], got: Mapping[str, object]) -> None:
        """Missed deadlines in a row per vehicle (reset by an answer; a slow orphan's answer
        goes to :attr:`answered`)."""
        self.answered = set()
        for v, i in need.items():
            self.probes += i in self.step_of
            if v not in got:
                self.misses_in_row[i] += 1
            elif i in self.step_of:
                self.answered.add(i)
            else:
                self.misses_in_row[i] = 0
        self.answers += len(self.answered)

    def drive(self, obs: Observation, step: int, jerk: np.ndarray) -> None:
        """Set the fallback jerk (in ``jerk``, indexed by vehicle) of the ``liveliness``
        orphans past the hold (the slow ones get the vehicles' fallback law)."""
        for row in range(obs.ids.size):
            i = int(obs.ids[row])
            if i in self.step_of and step - self.step_of[i] >= self.pol.hold_steps \
                    and not self.slow(i):
                jerk[i] = orphan_jerk(
                    obs, row, self.net, self.veh_length_m, self.headway_m, self.dt_s, self.pol
                )

    def tow(self, plant: GridPlant, step: int) -> None:
        """Remove the ``liveliness`` orphans that stood still for ``tow_after_s`` (after step
        ``step``); a slow orphan's agent is alive, so it is never towed."""
        after = plant.observe()
        for row in range(after.ids.size):
            i = int(after.ids[row])
            if i not in self.step_of or self.slow(i):
                continue
            if after.v_mps[row] > 1e-3:
                self._stopped_since.pop(i, None)
                continue
            since = self._stopped_since.setdefault(i, plant.t_s)
            if plant.t_s - since >= self.pol.tow_after_s - 1e-9:
                plant.remove(i)
                self.report[self.vids[i]]["towed_step"] = step + 1
                LOG.warning("plant: orphaned vehicle %s towed at step %d", self.vids[i], step + 1)


__all__ = ["OrphanPolicy", "Orphans", "orphan_jerk"]
