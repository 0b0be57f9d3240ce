"""The plant's orphans (:mod:`simulator_bridge.plant_process.orphans`): a vehicle whose agent
misses ``after_misses`` deadlines in a row is orphaned, held by the vehicles' fallback law and
never towed while its agent is alive, and given back to its agent once the agent's command of a
step is in time; an agentless orphan is towed once it stands. Vehicles on the paper grid's
first entry segment (``H0-0``, its stop line at ``s = 0``), standing unless said otherwise."""

from __future__ import annotations

from typing import Any

import numpy as np

from agent.design.network_design import design
from agent.safety.safe_following import SupervisorParams
from agent.scenario.model import PAPER
from simulator_bridge.plant.grid import Observation
from simulator_bridge.plant_process.fallback import CommandDropper, FallbackLaw, VehicleFallback
from simulator_bridge.plant_process.orphans import OrphanPolicy, Orphans

NET = design(PAPER).network
DT = 0.1
SEG = 0  # H0-0, next segment 1
VIDS = ["0", "1"]
ALIVE = frozenset(VIDS)
POL = OrphanPolicy(after_misses=10, tow_after_s=1.0)


def _obs(s: list[float], v: list[float], t_s: float = 0.0) -> Observation:
    """Vehicles in one lane of segment SEG, row 0 ahead; each one's leader the row before."""
    n = len(s)
    s_a = np.asarray(s, dtype=float)
    leader = np.arange(-1, n - 1, dtype=np.int64)
    return Observation(
        t_s=t_s, ids=np.arange(n, dtype=np.int64), seg=np.full(n, SEG, np.int64),
        move=np.full(n, -1, np.int64), s_m=s_a, v_mps=np.asarray(v, dtype=float),
        a_mps2=np.zeros(n), entered=np.zeros(n, bool), leader=leader,
        leader_s_m=np.where(leader >= 0, s_a[np.maximum(leader, 0)], np.inf),
        leader_same_segment=leader >= 0, next_seg=np.full(n, 1, np.int64),
    )


class _Plant:
    """What :meth:`Orphans.tow` uses of the grid plant: the observation, the clock, removal."""

    def __init__(self, obs: Observation) -> None:
        self.obs, self.t_s, self.removed = obs, obs.t_s, []

    def observe(self) -> Observation:
        keep = ~np.isin(self.obs.ids, self.removed)
        o = self.obs
        return Observation(
            t_s=self.t_s, ids=o.ids[keep], seg=o.seg[keep], move=o.move[keep],
            s_m=o.s_m[keep], v_mps=o.v_mps[keep], a_mps2=o.a_mps2[keep],
            entered=o.entered[keep], leader=o.leader[keep], leader_s_m=o.leader_s_m[keep],
            leader_same_segment=o.leader_same_segment[keep], next_seg=o.next_seg[keep])

    def remove(self, i: int) -> None:
        self.removed.append(i)


def _step(orph: Orphans, obs: Observation, step: int, answer: set[str],
          alive: frozenset[str] = ALIVE) -> tuple[list[int], dict[str, int]]:
    """One plant step as the node runs it: mark, the commands expected (the barrier's and the
    slow orphans'), those of ``answer`` in time; the rejoined vehicles and the expected."""
    back = orph.mark(obs, alive, step)
    expect = {v: i for i, v in enumerate(VIDS)
              if i not in orph.step_of or orph.probed(i, step)}
    orph.count_misses(expect, {v: object() for v in answer if v in expect})
    return back, expect


def test_a_slow_agents_vehicle_is_held_not_towed_and_rejoins_when_the_agent_answers() -> None:
    """Vehicle 0's agent misses 10 deadlines: orphaned (``missed_deadlines``) at step 10; every
    ``probe_every`` (5) steps from then on its agent is sent its state and its command is
    expected. Standing for 5 s (five times the tow time) it is not towed; its agent's command
    of step 60 (a probe) is in time, so it rejoins at step 61 with its miss count cleared.
    (Before: only liveliness orphans rejoined and every standing orphan was towed.)"""
    orph = Orphans(POL, VIDS, NET, 4.5, 6.0, DT)
    obs = _obs([-3.0, -15.0], [0.0, 0.0])
    plant = _Plant(obs)
    for k in range(10):
        back, expect = _step(orph, obs, k, {"1"})
        assert back == [] and orph.step_of == {}
    for k in range(10, 60):
        back, expect = _step(orph, obs, k, {"1"})
        assert orph.step_of == {0: 10} and orph.slow(0) and orph.silent == {}
        probe = (k - 10) % POL.probe_every == 0  # its command is listened for on a probe
        assert set(expect) == ({"0", "1"} if probe else {"1"})
        plant.t_s = k * DT
        orph.tow(plant, k)  # type: ignore[arg-type]
    assert plant.removed == [] and orph.report["0"]["towed_step"] is None
    back, _ = _step(orph, obs, 60, {"0", "1"})
    assert back == [] and orph.answered == {0}
    back, expect = _step(orph, obs, 61, {"0", "1"})
    assert back == [0] and orph.step_of == {} and set(expect) == {"0", "1"}
    assert orph.misses_in_row[0] == 0
    rep = orph.report["0"]
    assert rep["reason"] == "missed_deadlines" and rep["rejoined_steps"] == [61]
    assert rep["orphanings"] == 1 and "1" not in orph.report


def test_a_slow_orphan_whose_agent_dies_is_agentless_and_towed() -> None:
    """The slow orphan's agent's token goes: it becomes a ``liveliness`` orphan (no states,
    the plant's driver), is towed once it has stood for ``tow_after_s``, and an answer
    counted before the token went does not give it back."""
    orph = Orphans(POL, VIDS, NET, 4.5, 6.0, DT)
    obs = _obs([-3.0, -15.0], [0.0, 0.0])
    plant = _Plant(obs)
    for k in range(15):
        _step(orph, obs, k, {"1"})
    assert orph.slow(0)
    _step(orph, obs, 15, {"0", "1"})  # an answer to the probe of step 15 ...
    assert orph.answered == {0}
    back, expect = _step(orph, obs, 16, {"1"}, alive=frozenset({"1"}))  # ... then the token goes
    assert back == [] and orph.report["0"]["reason"] == "liveliness"
    assert not orph.slow(0) and orph.silent == {0: 10} and set(expect) == {"1"}
    for k in range(16, 30):
        plant.t_s = k * DT
        orph.tow(plant, k)  # type: ignore[arg-type]
    assert plant.removed == [0] and orph.report["0"]["towed_step"] == 27


def test_the_law_drives_a_slow_orphan_and_a_rejoined_vehicle_holds_no_stale_plan() -> None:
    """A slow orphan's step is a fallback step (``orphan_steps``): braking for the stop line,
    not its agent's last command (+3 m/s^3 here). After it rejoins, a missed first step again
    brakes instead of holding that stale command, until a command of its agent is applied."""
    law = FallbackLaw(NET, SupervisorParams(headway_m=6.0), DT)
    fb = VehicleFallback(law, ["0"], CommandDropper())
    obs = _obs([-80.0], [12.0])
    need = {"0": 0}
    jerk = np.array([3.0])
    fb.drive(obs, need, {"0": object()}, {}, jerk, np.zeros(1, np.int64))  # +3 granted
    fb.drive(obs, need, {}, {}, jerk, np.array([11]), frozenset({0}))  # a slow orphan
    assert jerk[0] < 0.0
    assert fb.counts["steps"] == 1 and fb.counts["orphan_steps"] == 1
    assert fb.counts["braking_steps"] == 1 and fb.counts["held_plan_steps"] == 0
    fb.void_plan([0])  # rejoined; its first step after it missed (misses in a row: 1)
    jerk[0] = 3.0
    fb.drive(obs, need, {}, {}, jerk, np.array([1]))
    assert jerk[0] < 0.0 and fb.counts["held_plan_steps"] == 0
    assert fb.counts["orphan_steps"] == 1 and fb.report()["per_vehicle"] == {"0": 2}
    cmd: dict[str, Any] = {"0": object()}
    jerk[0] = 2.0
    fb.drive(obs, need, cmd, {}, jerk, np.zeros(1, np.int64))  # a command applied: a plan
    fb.drive(obs, need, {}, {}, jerk, np.array([1]))
    assert jerk[0] == 2.0 and fb.counts["held_plan_steps"] == 1


def test_a_slow_orphans_command_in_before_the_next_step_counts_as_an_answer() -> None:
    """:meth:`CommandGate.take_late`, before the states of step 6: a slow orphan's command of
    step 5 that came after step 5's collection is an answer (in time for the rejoin rule);
    one of step 4, and another vehicle's of step 5, are late commands."""
    from agent import wire
    from simulator_bridge.plant_process.lockstep import CommandGate

    def cmd(vid: str, step: int, seq: int) -> Any:
        msg = wire.CmdMsg(sender_id=vid, epoch=1, seq=seq, stamp_ns=step * 100_000_000,
                          vehicle_id=vid, step=step, jerk_mps3=0.0,
                          tracker=wire.TrackerPath.QUINTIC)
        return type("Item", (), {"key_expr": wire.key_for("n", msg),
                                 "payload": wire.encode(msg)})()

    class Inbox:
        items = [cmd("0", 4, 0), cmd("0", 5, 1), cmd("1", 5, 0)]

        def wait_for_arrival(self, timeout_s: float) -> bool:
            return bool(self.items)

        def drain(self) -> list[Any]:
            out, self.items = self.items, []
            return out

    counters: dict[str, Any] = {"late_cmds": 0}
    gate = CommandGate(Inbox(), counters)
    assert gate.take_late(5, {"0": 0}, 500_000_000) == {0}
    assert counters == {"late_cmds": 2, "orphan_late_answers": 1}
    assert gate.take_late(5, {"0": 0}, 500_000_000) == set()  # drained


def test_probe_every_must_be_positive() -> None:
    import pytest

    with pytest.raises(ValueError, match="probe_every=0 must be >= 1"):
        OrphanPolicy(probe_every=0)
