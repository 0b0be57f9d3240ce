"""The half-wave slot desk of ``kuramoto-slots``: the scheduler of the in-process run
(:class:`~agent.safety.wave_slot_reservation.WaveSlotReservation`) with its wire side, grants
sent to the agents as :class:`~agent.wire.slot_msgs.SlotGrantMsg` and their re-grant requests
(:class:`~agent.wire.slot_msgs.SlotRequestMsg` with ``regrant``) answered. Pure (no zenoh): the
roadside wave-slot manager (:mod:`infrastructure.slots.wave_node`) runs it, fed by the plant's
lockstep ticks and entry-gate questions (:class:`~agent.wire.slot_msgs.WaveTickMsg`,
:class:`~agent.wire.slot_msgs.WaveAdmitMsg`).

Per step ``k``, after the agents' commands of ``k`` are in and before the mean phase of ``k + 1``
is observed (the order of :func:`simulator_bridge.runs.kuramoto_episode.follow_grants`):

0. the vehicles that left the network in step ``k - 1`` are forgotten (``forget``);
1. every vehicle that entered a segment at ``k`` moves to its next hop (``enter``);
2. every re-grant request of the step (the agent's slot check flagged a miss, sent before its
   command) is answered in the plant's vehicle order: the vehicle and those behind it on the
   lane get new slots (``regrant``);
3. each of these vehicles gets a grant: its whole sequence of ``(segment, slot)`` hops, the hop
   it is on (``take_hop``) and the scheduler's clock (its unwrapped mean phase at ``t_{k+1}``),
   so that its agent takes the phase ``Psi(t_{k+1}) - 2 pi slot`` before step ``k + 1``, as the
   in-process controller does;
4. the mean phase of the step's commands at ``t_{k+1}`` is observed.

Then, in the plant's step to ``k + 1``, each head of an entry queue that passed the plant's
entry clearance is admitted or held (``admit``, in the plant's entry order).

Hops name segments: ``node`` = ``lane`` = the segment whose stop line the slot crosses,
``movement`` the movement into it (-1 on the entry segment); slots are crest counts of the
half-wave clock. The grants are sent ``confirmed``: the scheduler holds a grant for good (its
slots are instants; a slot in the past frees itself) and drops it when the vehicle leaves.

What it knows: each admitted vehicle's route (from the admission question), the mean phase of
the agents' commands (from the plant's tick), the plant's observation of every vehicle (its
segment, position and speed: the tick) and the agents' requests.
"""

from __future__ import annotations

import logging
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray

from agent import wire
from agent.safety.wave_slot_reservation import WaveSlotReservation
from agent.tracker.params import TrackerParams
from agent.wire.slot_msgs import (
    MAX_SLOT_HOPS,
    MAX_SLOT_STEP,
    SlotGrantMsg,
    SlotHopWire,
    SlotRequestMsg,
    WaveAckMsg,
    WaveAdmitMsg,
    WaveTickMsg,
)
from infrastructure.slots.wave_assembly import Rows, regrant_missed

__all__ = ["TickRows", "WaveDesk", "WaveRows"]

LOG = logging.getLogger("kv2x.slots")


class WaveRows(Rows, Protocol):
    """The fields of a plant observation the desk reads (one row per observed vehicle): the
    re-grant's :class:`~infrastructure.slots.wave_assembly.Rows` and whether each row entered
    its segment at this step."""

    @property
    def entered(self) -> NDArray[np.bool_]: ...


@dataclass(frozen=True)
class TickRows:
    """A :class:`~agent.wire.slot_msgs.WaveTickMsg` as the rows of an observation."""

    t_s: float
    ids: NDArray[np.int64]
    seg: NDArray[np.int64]
    entered: NDArray[np.bool_]
    s_m: NDArray[np.float64]
    v_mps: NDArray[np.float64]

    @classmethod
    def of(cls, msg: WaveTickMsg) -> TickRows:
        """The rows of ``msg`` (the floats exactly as the plant had them: JSON round trip)."""
        ids = np.asarray(msg.ids, dtype=np.int64)
        entered = np.isin(ids, np.asarray(msg.entered, dtype=np.int64))
        return cls(msg.t_s, ids, np.asarray(msg.seg, dtype=np.int64), entered,
                   np.asarray(msg.s_m, dtype=np.float64), np.asarray(msg.v_mps, dtype=np.float64))


class WaveDesk:
    """The scheduler ``wave`` with its wire side (module docstring); ``vids``: the vehicle id of
    each plant index, ``manager_id``: the manager id (and sender) of the grants."""

    def __init__(
        self, wave: WaveSlotReservation, vids: Sequence[str], manager_id: str,
        tracker: TrackerParams,
    ) -> None:
        self.wave, self.vids, self.manager_id = wave, list(vids), manager_id
        self.tracker = tracker
        """The vehicles' tracker limits (a re-grant starts at the first crest it can reach)."""
        self.index = {v: i for i, v in enumerate(self.vids)}
        self.epoch = wire.new_epoch()
        self.seq = 0
        self.grant_id = 0
        self.last_grant: dict[int, int] = {}
        """Vehicle -> the id of the newest grant sent to it (on its states: ``grant_id``)."""
        self._moves: dict[int, list[int]] = {}
        self.request_filter = wire.ReceiveFilter(max_age_ns=None, stream_ttl_ns=10**18)
        self.counters: dict[str, int] = {
            "grants_sent": 0, "regrant_requests": 0, "regrants_served": 0, "resend_requests": 0,
            "requests_dropped": 0, "grants_unsendable": 0, "requests_late": 0,
        }

    def moves_of(self, vid: int) -> Sequence[int]:
        """The movement into each segment of the vehicle's route (from its admission)."""
        return self._moves.get(vid, [])

    def admit(self, vid: int, route: Sequence[int], route_moves: Sequence[int], t_s: float
              ) -> bool:
        """The entry gate's question for the head ``vid`` of an entry queue: may it enter now?
        (:meth:`WaveSlotReservation.admit`; its route is remembered for its grants.)"""
        route_a = np.asarray(route, dtype=np.int64)
        moves_a = np.asarray(route_moves, dtype=np.int64)
        ok = self.wave.admit(int(vid), route_a, moves_a, t_s)
        if ok:
            self._moves[int(vid)] = [int(m) for m in moves_a.tolist()]
        return ok

    def forget_one(self, vid: int) -> None:
        """The vehicle left the network: its records go."""
        self.wave.forget(int(vid))
        self.last_grant.pop(int(vid), None)
        self._moves.pop(int(vid), None)

    def requests(
        self, items: Iterable[tuple[str, bytes]], now_ns: int
    ) -> dict[int, tuple[int, bool]]:
        """The screened requests: plant index -> (segment, ``regrant``): a re-grant after a
        slot miss there, or (``regrant`` false) the current grant sent again. ``now_ns``: the
        step's time; a request stamped earlier (sent at an earlier step, in only after that
        step's tick) is answered now and counted ``requests_late``."""
        out: dict[int, tuple[int, bool]] = {}
        for key, payload in items:
            msg = self.request_filter.accept(key, payload, now_ns)
            if not isinstance(msg, SlotRequestMsg) or msg.manager_id != self.manager_id \
                    or msg.vehicle_id not in self.index:
                self.counters["requests_dropped"] += 1
                continue
            self.counters["regrant_requests" if msg.regrant else "resend_requests"] += 1
            if msg.stamp_ns < now_ns:  # sent at an earlier step: in after that step's tick
                self.counters["requests_late"] += 1
            vid = self.index[msg.vehicle_id]
            seen = out.get(vid)
            out[vid] = (int(msg.hops[0].lane), msg.regrant or (seen is not None and seen[1]))
        return out

    def step(
        self, obs: WaveRows, requests: Mapping[int, tuple[int, bool]]
    ) -> list[tuple[str, SlotGrantMsg]]:
        """Steps 1-3 of the module docstring for the observation of step ``k``; the grants to
        send as ``(vehicle id, message)``. A request for a segment the vehicle is not on (late)
        is dropped: its agent holds it before the stop line until its next grant. A plain
        request (``regrant`` false) gets the current grant again."""
        wave = self.wave
        t_next = obs.t_s + self.wave.dt_s
        seg_of = dict(zip(obs.ids.tolist(), obs.seg.tolist(), strict=True))
        moved: list[int] = []
        for j in np.flatnonzero(obs.entered).tolist():
            wave.enter(int(obs.ids[j]), int(obs.seg[j]))
            moved.append(int(obs.ids[j]))
        for j, vid in enumerate(obs.ids.tolist()):  # the plant's order, as the slot-miss mask
            req = requests.get(int(vid))
            if req is None:
                continue
            seg, regrant = req
            if seg_of.get(int(vid)) != seg:
                self.counters["requests_dropped"] += 1
                continue
            if regrant:
                moved.extend(regrant_missed(wave, self.tracker, obs, j))
                self.counters["regrants_served"] += 1
            else:
                moved.append(int(vid))
        psi = wave.psi_at(t_next)
        out: list[tuple[str, SlotGrantMsg]] = []
        for vid in dict.fromkeys(moved):
            on = seg_of.get(vid)
            k = None if on is None else wave.slot_of(vid, on)
            if on is None or k is None or psi is None:
                continue
            msg = self._grant(vid, int(on), k, obs.t_s, t_next, psi)
            if msg is not None:
                out.append((self.vids[vid], msg))
        return out

    def _grant(
        self, vid: int, seg: int, slot: int, t_s: float, t_next: float, psi: float
    ) -> SlotGrantMsg | None:
        """The grant message of ``vid`` taking its ``slot`` on ``seg`` (None, counted, if its
        sequence does not fit the wire model: the agent then holds before its stop line)."""
        seq = self.wave.grants.get(vid, [])
        take = next((h for h, (s, k) in enumerate(seq) if s == seg and k == slot), None)
        moves = self.moves_of(vid)
        self.grant_id += 1
        try:
            hops = tuple(
                SlotHopWire(
                    node=s, movement=-1 if h == 0 else int(moves[h]), lane=s,
                    min_step_slots=0 if h == 0 else 1,
                    max_step_slots=0 if h == 0 else MAX_SLOT_STEP,
                )
                for h, (s, _k) in enumerate(seq)
            )
            if take is None or len(hops) > MAX_SLOT_HOPS:
                raise ValueError(f"{len(hops)} hops, take_hop {take}")
            msg = SlotGrantMsg(
                sender_id=self.manager_id, epoch=self.epoch, seq=self.seq,
                stamp_ns=round(t_s * 1e9), vehicle_id=self.vids[vid],
                manager_id=self.manager_id, request_id=0, grant_id=self.grant_id, hops=hops,
                slots=tuple(k for _s, k in seq), issued_s=t_s, expires_s=t_s, confirmed=True,
                take_hop=take, clock_t_s=t_next, clock_psi_rad=psi,
            )
        except (ValueError, IndexError, wire.InvalidMessageError) as exc:
            self.counters["grants_unsendable"] += 1
            LOG.warning("wave slots: grant of vehicle %s not sendable (%s); it holds", vid, exc)
            return None
        self.seq += 1
        self.counters["grants_sent"] += 1
        self.last_grant[vid] = self.grant_id
        return msg

    # ------------------------------------------------------------------ the plant's link
    def tick(
        self, msg: WaveTickMsg, request_items: Iterable[tuple[str, bytes]], now_ns: int
    ) -> tuple[list[tuple[str, SlotGrantMsg]], dict[str, Any]]:
        """One plant tick (steps 0-4 of the module docstring): the grants to send and the
        fields of its acknowledgement (:class:`~agent.wire.slot_msgs.WaveAckMsg`)."""
        for vid in msg.gone:
            self.forget_one(vid)
        rows = TickRows.of(msg)
        requests = self.requests(request_items, now_ns)
        grants = self.step(rows, requests)
        if msg.psi_rad is not None:
            self.wave.observe(msg.t_next_s, msg.psi_rad)
        seg_of = zip(rows.ids.tolist(), rows.seg.tolist(), strict=True)
        slots = tuple(self.wave.slot_of(v, s) for v, s in seg_of)
        granted = tuple((m.vehicle_id, m.grant_id) for _v, m in grants)
        clock_t, clock_psi = self.clock()
        return grants, {"granted": granted, "slots": slots, "clock_t_s": clock_t,
                        "clock_psi_rad": clock_psi}

    def clock(self) -> tuple[float | None, float | None]:
        """The scheduler's last observation ``(t_s, unwrapped Psi)`` (None before it)."""
        psi = self.wave._psi  # what psi_at extrapolates from (SlotReservation.observe)
        return (None, None) if psi is None else (float(self.wave._t_psi), float(psi))

    def ask(self, msg: WaveAdmitMsg) -> bool:
        """An entry gate's question (:class:`~agent.wire.slot_msgs.WaveAdmitMsg`)."""
        return self.admit(msg.vehicle, msg.route, msg.route_moves, msg.t_s)

    def ack(self, answered: WaveTickMsg | WaveAdmitMsg, seq: int, **fields: Any) -> WaveAckMsg:
        """The acknowledgement of ``answered`` (sequence ``seq`` of the ack stream)."""
        return WaveAckMsg(
            sender_id=self.manager_id, epoch=self.epoch, seq=seq, stamp_ns=answered.stamp_ns,
            manager_id=self.manager_id, plant_id=answered.plant_id, step=answered.step,
            reply_seq=answered.seq, admit=isinstance(answered, WaveAdmitMsg), **fields,
        )

    def report(self) -> dict[str, Any]:
        """The scheduler's counters and the desk's."""
        return {**self.wave.report(), "wire": dict(self.counters)}
