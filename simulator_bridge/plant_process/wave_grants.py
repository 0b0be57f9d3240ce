"""The plant node's half-wave slot manager of ``kv2x up --controller kuramoto-slots``: the
scheduler of the in-process run (:class:`~agent.safety.wave_slot_reservation.
WaveSlotReservation`) at the plant's entry gate, its grants sent to the agents as
:class:`~agent.wire.slot_msgs.SlotGrantMsg` and their re-grant requests
(:class:`~agent.wire.slot_msgs.SlotRequestMsg` with ``regrant``) answered; no zenoh here.

Per step ``k``, after the agents' commands of ``k`` are in and before the mean phase of ``k + 1``
is observed (the order of :func:`simulator_bridge.runs.kuramoto_episode.follow_grants`):

1. every vehicle that entered a segment at ``k`` moves to its next hop (``enter``);
2. every re-grant request of the step (the agent's slot check flagged a miss, sent before its
   command) is answered in the plant's vehicle order: the vehicle and those behind it on the
   lane get new slots (``regrant``);
3. each of these vehicles gets a grant: its whole sequence of ``(segment, slot)`` hops, the hop
   it is on (``take_hop``) and the scheduler's clock (its unwrapped mean phase at ``t_{k+1}``),
   so that its agent takes the phase ``Psi(t_{k+1}) - 2 pi slot`` before step ``k + 1``, as the
   in-process controller does.

Hops name segments: ``node`` = ``lane`` = the segment whose stop line the slot crosses,
``movement`` the movement into it (-1 on the entry segment); slots are crest counts of the
half-wave clock. The grants are sent ``confirmed``: the scheduler holds a grant for good (its
slots are instants; a slot in the past frees itself) and drops it when the vehicle leaves.

What it knows: each vehicle's route (the demand), the mean phase from the agents' commands
(``CmdMsg.phase_next_rad``), the segment entries it observes and the agents' requests.
"""

from __future__ import annotations

import logging
from collections.abc import Iterable, Mapping
from typing import Any

import numpy as np

from agent import wire
from agent.safety.wave_slot_reservation import WaveSlotReservation
from agent.tracker.params import TrackerParams
from agent.wire.slot_msgs import (
    MAX_SLOT_HOPS,
    MAX_SLOT_STEP,
    SlotGrantMsg,
    SlotHopWire,
    SlotRequestMsg,
)
from simulator_bridge.plant.demand import Demand
from simulator_bridge.plant.grid import GridPlant, Observation
from simulator_bridge.runs.kuramoto_episode import regrant_missed

__all__ = ["WaveGrantDesk"]

LOG = logging.getLogger("kv2x.plant")


class WaveGrantDesk:
    """The scheduler ``wave`` with its wire side (module docstring); ``vids``: the vehicle id of
    each plant index, ``plant_id``: the manager id (and sender) of the grants."""

    def __init__(
        self, wave: WaveSlotReservation, demand: Demand, vids: list[str], plant_id: str,
        tracker: TrackerParams,
    ) -> None:
        self.wave, self.demand, self.vids, self.plant_id = wave, demand, vids, plant_id
        self.tracker = tracker
        """The vehicles' tracker limits (a re-grant starts at the first crest it can reach)."""
        self.index = {v: i for i, v in enumerate(vids)}
        self.epoch = wire.new_epoch()
        self.seq = 0
        self.grant_id = 0
        self.last_grant: dict[int, int] = {}
        """Vehicle -> the id of the newest grant sent to it (on its states: ``grant_id``)."""
        self.request_filter = wire.ReceiveFilter(max_age_ns=None, stream_ttl_ns=10**18)
        self.counters: dict[str, int] = {
            "grants_sent": 0, "regrant_requests": 0, "regrants_served": 0, "resend_requests": 0,
            "requests_dropped": 0, "grants_unsendable": 0,
        }

    def attach(self, plant: GridPlant) -> None:
        """Gate the plant's entries through the scheduler (as the in-process run)."""
        dem, wave = self.demand, self.wave
        plant.entry_gate_vehicle = lambda v, t: wave.admit(
            v, dem.routes[v], dem.route_moves[v], t
        )

    def forget_one(self, vid: int) -> None:
        """The vehicle left the network: its records go."""
        self.wave.forget(int(vid))
        self.last_grant.pop(int(vid), None)

    def requests(
        self, items: Iterable[tuple[str, bytes]], now_ns: int
    ) -> dict[int, tuple[int, bool]]:
        """The screened requests: plant index -> (segment, ``regrant``): a re-grant after a
        slot miss there, or (``regrant`` false) the current grant sent again."""
        out: dict[int, tuple[int, bool]] = {}
        for key, payload in items:
            msg = self.request_filter.accept(key, payload, now_ns)
            if not isinstance(msg, SlotRequestMsg) or msg.manager_id != self.plant_id \
                    or msg.vehicle_id not in self.index:
                self.counters["requests_dropped"] += 1
                continue
            self.counters["regrant_requests" if msg.regrant else "resend_requests"] += 1
            vid = self.index[msg.vehicle_id]
            seen = out.get(vid)
            out[vid] = (int(msg.hops[0].lane), msg.regrant or (seen is not None and seen[1]))
        return out

    def step(
        self, obs: Observation, requests: Mapping[int, tuple[int, bool]]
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
        moves = self.demand.route_moves[vid]
        hops = tuple(
            SlotHopWire(
                node=s, movement=-1 if h == 0 else int(moves[h]), lane=s,
                min_step_slots=0 if h == 0 else 1, max_step_slots=0 if h == 0 else MAX_SLOT_STEP,
            )
            for h, (s, _k) in enumerate(seq)
        )
        self.grant_id += 1
        try:
            if take is None or len(hops) > MAX_SLOT_HOPS:
                raise ValueError(f"{len(hops)} hops, take_hop {take}")
            msg = SlotGrantMsg(
                sender_id=self.plant_id, epoch=self.epoch, seq=self.seq,
                stamp_ns=round(t_s * 1e9), vehicle_id=self.vids[vid], manager_id=self.plant_id,
                request_id=0, grant_id=self.grant_id, hops=hops,
                slots=tuple(k for _s, k in seq), issued_s=t_s, expires_s=t_s, confirmed=True,
                take_hop=take, clock_t_s=t_next, clock_psi_rad=psi,
            )
        except (ValueError, wire.InvalidMessageError) as exc:
            self.counters["grants_unsendable"] += 1
            LOG.warning("plant: grant of vehicle %s not sendable (%s); it holds", vid, exc)
            return None
        self.seq += 1
        self.counters["grants_sent"] += 1
        self.last_grant[vid] = self.grant_id
        return msg

    def report(self) -> dict[str, Any]:
        """The scheduler's counters and the desk's."""
        return {**self.wave.report(), "wire": dict(self.counters)}
