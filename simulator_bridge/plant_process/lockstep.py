"""The parts of the plant node's lockstep (:mod:`simulator_bridge.plant_process.node`), each alone.

* :class:`StateOutbox`: the :class:`~wire.StateMsg` of every active vehicle of a step and the
  goodbyes of the vehicles that left (pure: observation in, messages out),
* :class:`~simulator_bridge.plant_process.orphans.Orphans` (its own module, re-exported here):
  vehicles whose agent is gone or too slow, their rejoining, the plant's driver and towing,
* :class:`ProxyOutbox`: the roadside's :class:`~wire.ProxyMsg` of every orphan (what the other
  agents plan around: a non-cooperating vehicle),
* :class:`CommandGate`: the wait for one step's :class:`~wire.CmdMsg` (deadline, counters),
* :class:`StepClock`: the wall-clock pacing of ``--pace-hz`` / ``--clock realtime``.

The Zenoh session and the episode loop stay with the node; nothing here opens a session.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable, Iterable, Mapping
from typing import Any, Protocol

import numpy as np

from agent import wire
from agent.design.network import Network
from agent.wire.units import MAX_ABS_PHASE_RAD
from simulator_bridge.plant.grid import Observation
from simulator_bridge.plant_process.orphans import OrphanPolicy, Orphans, orphan_jerk


def clip(x: float, lim: float, lo: float | None = None) -> float:
    """``x`` clipped to ``[lo, lim]`` (``lo`` defaults to ``-lim``): the wire's field bounds."""
    return float(min(max(x, -lim if lo is None else lo), lim))


class StateOutbox:
    """Builds the plant's state messages: sequence numbers, first sightings, last states."""

    def __init__(self, net: Network, vids: list[str], plant_id: str, veh_length_m: float):
        self.net = net
        self.vids = vids
        self.plant_id = plant_id
        self.veh_length_m = veh_length_m
        self.seq = 0
        """States sent (all vehicles)."""
        self.epoch = wire.new_epoch()
        self._seq: dict[str, int] = {}
        """Next seq per vehicle: each ``state/<vehicle>`` stream counts 0, 1, 2, ..."""
        self.grant_ids: Mapping[int, int] = {}
        """Vehicle -> the id of the newest slot grant sent to it (``kuramoto-slots``; carried
        on its states as ``grant_id``)."""
        self.entry_phase_lag: Callable[[int, int, float, float], float] | None = None
        """``(vehicle, segment, s_m, t_s)`` of a vehicle's first state -> the entry links'
        phase lag of the just admitted vehicle, taken once
        (:meth:`simulator_bridge.plant_process.roadside_monitor.EntryLags.take`; carried on its
        first state as ``entry_phase_lag_rad``); None: no entry links."""
        self._seen: set[int] = set()
        self._last: dict[int, tuple[int, float, float]] = {}

    def _msg(self, **kw: Any) -> wire.StateMsg:
        vid = kw["vehicle_id"]
        seq = self._seq.get(vid, 0)
        msg = wire.StateMsg(sender_id=self.plant_id, epoch=self.epoch, seq=seq, **kw)
        self._seq[vid] = seq + 1
        self.seq += 1
        return msg

    def goodbyes(
        self, gone: Iterable[int], step: int, t_s: float
    ) -> list[tuple[int, wire.StateMsg]]:
        """A last state (``left_network=True``) for each vehicle of ``gone``, in id order."""
        out = []
        for vid in sorted(gone):
            seg_l, s_l, v_l = self._last[vid]
            out.append(
                (
                    vid,
                    self._msg(
                        stamp_ns=round(t_s * 1e9),
                        vehicle_id=self.vids[vid],
                        step=step,
                        t_s=t_s,
                        segment_id=self.net.segments[seg_l].id,
                        s_m=clip(s_l, wire.MAX_ABS_S_M),
                        speed_mps=clip(v_l, wire.MAX_SPEED_MPS, 0.0),
                        accel_mps2=0.0,
                        left_network=True,
                    ),
                )
            )
        return out

    def states(
        self, obs: Observation, step: int, barrier: tuple[str, ...], skip: Mapping[int, int]
    ) -> list[tuple[int, wire.StateMsg]]:
        """The state of every observed vehicle not in ``skip`` (agentless orphans), in row order."""
        n = obs.ids.size
        xy = self.net.xy(obs.seg, obs.s_m, obs.move) if n else np.zeros((0, 2))
        now_ns = round(obs.t_s * 1e9)
        vids, out = self.vids, []
        for row in range(n):
            vid = int(obs.ids[row])
            lead = int(obs.leader[row])
            kw: dict[str, Any] = {}
            if lead >= 0:
                gap = float(obs.leader_s_m[row] - obs.s_m[row] - self.veh_length_m)
                kw = {
                    "leader_id": vids[int(obs.ids[lead])],
                    "leader_gap_m": clip(gap, wire.MAX_GAP_M, 0.0),
                    "leader_speed_mps": clip(float(obs.v_mps[lead]), wire.MAX_SPEED_MPS, 0.0),
                    "leader_s_m": clip(float(obs.leader_s_m[row]), wire.MAX_ABS_S_M),
                    "leader_accel_mps2": clip(float(obs.a_mps2[lead]), wire.MAX_ABS_ACCEL_MPS2),
                    "leader_same_segment": bool(obs.leader_same_segment[row]),
                }
            first = vid not in self._seen
            self._seen.add(vid)
            seg = int(obs.seg[row])
            self._last[vid] = (seg, float(obs.s_m[row]), float(obs.v_mps[row]))
            if vid in skip:
                continue  # nobody listens; the plant drives it
            if first and self.entry_phase_lag is not None:
                lag = self.entry_phase_lag(vid, seg, float(obs.s_m[row]), obs.t_s)
                if lag:
                    kw["entry_phase_lag_rad"] = clip(lag, MAX_ABS_PHASE_RAD)
            out.append(
                (
                    vid,
                    self._msg(
                        stamp_ns=now_ns,
                        vehicle_id=vids[vid],
                        step=step,
                        t_s=obs.t_s,
                        segment_id=self.net.segments[seg].id,
                        s_m=clip(float(obs.s_m[row]), wire.MAX_ABS_S_M),
                        speed_mps=clip(float(obs.v_mps[row]), wire.MAX_SPEED_MPS, 0.0),
                        accel_mps2=clip(float(obs.a_mps2[row]), wire.MAX_ABS_ACCEL_MPS2),
                        entered_network=first,
                        entered_segment=bool(obs.entered[row]) or first,
                        next_segment_id=(
                            self.net.segments[int(obs.next_seg[row])].id
                            if int(obs.next_seg[row]) >= 0 else None
                        ),
                        from_segment_id=(  # the movement into seg (kuramoto-slots' box hold)
                            self.net.segments[self.net.movements[int(obs.move[row])]
                                              .from_segment].id
                            if int(obs.move[row]) >= 0 else None
                        ),
                        x_m=clip(float(xy[row, 0]), wire.MAX_ABS_S_M),
                        y_m=clip(float(xy[row, 1]), wire.MAX_ABS_S_M),
                        active_ids=barrier,
                        grant_id=self.grant_ids.get(vid),
                        **kw,
                    ),
                )
            )
        return out


class ProxyOutbox:
    """The roadside's :class:`~wire.ProxyMsg` of every orphaned vehicle of a step (pure:
    observation and orphans in, messages out), with its counters."""

    def __init__(self, net: Network, vids: list[str], plant_id: str) -> None:
        self.net = net
        self.vids = vids
        self.plant_id = plant_id
        self.epoch = wire.new_epoch()
        self._seq: dict[str, int] = {}
        self.steps: dict[str, int] = {}
        """Vehicle -> steps it was published for (a proxy per orphan and step)."""

    def proxies(
        self, obs: Observation, step: int, orphaned: Mapping[int, int],
        reasons: Mapping[str, str],
    ) -> list[tuple[int, wire.ProxyMsg]]:
        """A proxy for every observed vehicle of ``orphaned`` (vehicle -> step orphaned)."""
        segs = self.net.segments
        out = []
        for row in range(obs.ids.size):
            i = int(obs.ids[row])
            if i not in orphaned:
                continue
            vid = self.vids[i]
            seq = self._seq.get(vid, 0)
            seg = int(obs.seg[row])
            mv = int(obs.move[row])
            nxt = int(obs.next_seg[row])
            out.append((i, wire.ProxyMsg(
                sender_id=self.plant_id, epoch=self.epoch, seq=seq,
                stamp_ns=round(obs.t_s * 1e9), vehicle_id=vid, step=step, t_s=obs.t_s,
                segment_id=segs[seg].id, s_m=clip(float(obs.s_m[row]), wire.MAX_ABS_S_M),
                speed_mps=clip(float(obs.v_mps[row]), wire.MAX_SPEED_MPS, 0.0),
                accel_mps2=clip(float(obs.a_mps2[row]), wire.MAX_ABS_ACCEL_MPS2),
                from_segment_id=(
                    segs[self.net.movements[mv].from_segment].id if mv >= 0 else None
                ),
                next_segment_id=segs[nxt].id if nxt >= 0 else None,
                reason=wire.ProxyReason(reasons[vid]), orphaned_step=orphaned[i],
            )))
            self._seq[vid] = seq + 1
            self.steps[vid] = self.steps.get(vid, 0) + 1
        return out

    def report(self) -> dict[str, Any]:
        """The summary's ``proxy`` block."""
        return {
            "published": sum(self.steps.values()),
            "vehicles": len(self.steps),
            "steps_per_vehicle": dict(sorted(self.steps.items())),
        }


class _Inbox(Protocol):
    def wait_for_arrival(self, timeout_s: float) -> bool: ...
    def drain(self) -> list[Any]: ...


class CommandGate:
    """Collects the commands of one step from the ``cmd/*`` inbox, with the lockstep counters."""

    def __init__(self, inbox: _Inbox, counters: dict[str, Any]) -> None:
        self.inbox = inbox
        self.counters = counters
        self.filter = wire.ReceiveFilter(max_age_ns=round(10 * 1e9), max_skew_ns=round(1e9))
        self.wait_s_total = 0.0
        self.by_step: dict[str, list[int]] = {"step": [], "cmds_expected": [], "missed": []}
        """Per collected step: its number, the commands it needed and those it missed (a
        benchmark's measured window: bench/bench_runtime.py ``--warmup-steps``)."""

    def collect(
        self,
        step: int,
        need: Mapping[str, int],
        waitable: set[str],
        now_ns: int,
        timeout_s: float,
        stop: threading.Event,
    ) -> dict[str, wire.CmdMsg]:
        """The step's commands of the vehicles in ``need``, waiting until every one of
        ``waitable`` answered, ``timeout_s`` passed or ``stop`` is set."""
        got: dict[str, wire.CmdMsg] = {}
        lock = self.counters
        t_wait = time.monotonic()
        deadline = t_wait + timeout_s
        while not waitable.issubset(got) and not stop.is_set():
            left = deadline - time.monotonic()
            if left <= 0:
                break
            if not self.inbox.wait_for_arrival(left):
                continue
            for item in self.inbox.drain():
                msg = self.filter.accept(item.key_expr, item.payload, now_ns)
                if not isinstance(msg, wire.CmdMsg):
                    continue
                if msg.vehicle_id not in need:
                    lock["foreign_cmds"] += 1
                elif msg.step != step:
                    lock["late_cmds"] += 1
                else:
                    got[msg.vehicle_id] = msg
        self.wait_s_total += time.monotonic() - t_wait
        missing = len(need) - len(got)
        lock["cmds_expected"] += len(need)
        for key, val in zip(self.by_step, (step, len(need), missing), strict=True):
            self.by_step[key].append(val)
        if missing:
            lock["missed_deadlines"] += missing
            lock["steps_with_miss"] += 1
        return got


    def take_late(self, step: int, slow: Mapping[str, int], now_ns: int) -> set[int]:
        """Before the states of ``step + 1`` go out: the vehicles of ``slow`` (orphans listened
        to; vehicle id -> index) whose command of ``step`` is in now, after the collection of
        ``step`` ended but within its period (in time for the rejoin rule, a missed deadline in
        the counts: the step was applied without it; ``orphan_late_answers``). Every other
        command drained is late (``late_cmds``), as the next collection would count it."""
        out: set[int] = set()
        for item in self.inbox.drain():
            msg = self.filter.accept(item.key_expr, item.payload, now_ns)
            if not isinstance(msg, wire.CmdMsg):
                continue
            if msg.vehicle_id in slow and msg.step == step:
                out.add(slow[msg.vehicle_id])
            else:
                self.counters["late_cmds"] += 1
        self.counters["orphan_late_answers"] = self.counters.get("orphan_late_answers", 0) + len(
            out)
        return out


class StepClock:
    """Wall-clock start of the steps: ``rate_hz`` > 0 paces them (0: as fast as answered);
    ``realtime`` counts a step that starts more than half a period late as an overrun."""

    def __init__(self, rate_hz: float, realtime: bool) -> None:
        self.rate_hz = rate_hz
        self.realtime = realtime
        self.t0 = time.perf_counter()
        self.overruns = 0
        self._pace = threading.Event()  # never set: timed waits to the tick of a step

    def start(self) -> None:
        """Step 0 starts now."""
        self.t0 = time.perf_counter()

    def shift(self, pause_s: float) -> None:
        """Resume where the clock stopped after a pause of ``pause_s``."""
        self.t0 += pause_s

    def wait_for(self, step: int) -> None:
        """Wait for the start of ``step`` (no wait without a rate)."""
        if self.rate_hz > 0:
            late = self.t0 + step / self.rate_hz - time.perf_counter()
            self._pace.wait(max(0.0, late))
            if self.realtime and late < -0.5 / self.rate_hz:
                self.overruns += 1

    def cmd_timeout_s(self, step: int, deadline_s: float) -> float:
        """How long the commands of ``step`` may be waited for from now: ``deadline_s``, and in
        realtime never beyond the start of the next step."""
        if not self.realtime:
            return deadline_s
        return min(deadline_s, self.t0 + (step + 1) / self.rate_hz - time.perf_counter())


__all__ = [
    "CommandGate",
    "OrphanPolicy",
    "Orphans",
    "ProxyOutbox",
    "StateOutbox",
    "StepClock",
    "clip",
    "orphan_jerk",
]
