"""One vehicle's granted crests under ``--controller kuramoto-slots`` (no zenoh).

The slot scheduler (the roadside manager's, :mod:`infrastructure.slots.wave_node`) sends
the vehicle a :class:`~agent.wire.slot_msgs.SlotGrantMsg` whenever it enters a segment or its
slots change (a re-grant of its own or of a vehicle ahead on its lane): its ``(segment, slot)``
hops, the hop it is on and the scheduler's clock (unwrapped mean phase ``Psi`` at a time).
Before its next step the agent takes the granted crest there, the phase
``Psi(t) - 2 pi slot`` with ``Psi`` moved to its step at ``omega_n`` (:meth:`CrestGrants.apply`),
as :func:`simulator_bridge.runs.kuramoto_episode.follow_grants` does in-process.

When its controller's slot check flags a miss (it cannot make its crest and can still stop), the
agent asks for a re-grant (:meth:`CrestGrants.regrant_request`, a
:class:`~agent.wire.slot_msgs.SlotRequestMsg` with ``regrant``) and takes the new grant when it
arrives. Held for want of a grant, it asks for its current grant again now and then
(:meth:`CrestGrants.resend_request`).

Each state names the newest grant sent before it (``StateMsg.grant_id``): the agent waits for
that grant (at most its barrier timeout) before the step, so the lockstep run takes every grant
in the step the in-process run does, whatever the delivery order of the two subscriptions.

Safety without the messages: a vehicle rides only a crest it was granted. From the step after it
entered a segment, from a re-grant request on, and while its state names a grant it has not
received, until a grant for the segment it is on has been taken, :attr:`CrestGrants.ungranted`
is True and the agent holds the vehicle before its stop line (the supervisor's hold); a grant
lost for good leaves it standing there (counted in ``hold_steps``), never crossing on a crest
nobody granted. A grant for another segment than the
one it is on (late) is dropped and counted.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from agent import wire
from agent.coordination.phase import TWO_PI
from agent.safety.wave_slot_box import BoxHold
from agent.safety.wave_slot_reservation import box_hold_for
from agent.wire.slot_msgs import SlotGrantMsg, SlotHopWire, SlotRequestMsg

__all__ = ["REGRANT_WINDOW_SLOTS", "CrestGrants", "box_hold_for"]

REGRANT_WINDOW_SLOTS = 400
"""Crests after the missed one a re-grant may land in (the scheduler's own search bound)."""
RESEND_EVERY_STEPS = 10
"""A vehicle held for want of a grant asks for its grant again this often [steps] (a plain
request, ``regrant`` false: the manager sends its current grant once more)."""


class CrestGrants:
    """The grants of vehicle ``vid`` from manager ``manager_id`` and the crest it rides
    (module docstring); ``omega_rad_s``: the clock's natural frequency; ``seg_index``: segment
    id -> index (the hops' ``lane``)."""

    def __init__(
        self, vid: str, manager_id: str, omega_rad_s: float, seg_index: dict[str, int],
        epoch: int, hold: BoxHold | None = None,
    ) -> None:
        self.vid, self.manager_id, self.omega_rad_s = vid, manager_id, float(omega_rad_s)
        self.hold = hold
        """The box hold of the run's scheduler (:func:`~agent.safety.wave_slot_reservation.
        box_hold_for`; None: off), applied by :meth:`hold_box`."""
        self.seg_index, self.epoch = seg_index, epoch
        self.filter = wire.ReceiveFilter(max_age_ns=None, stream_ttl_ns=10**18)
        self.grant: SlotGrantMsg | None = None
        """The newest grant taken in."""
        self._pending: SlotGrantMsg | None = None
        self._visit: int | None = None
        """The segment (index) of the current visit."""
        self._granted: int | None = None
        """The segment whose granted crest the vehicle rides (None: none yet on this visit)."""
        self._entry_step = True
        self.newest_id = 0
        """The newest grant id received (0: none)."""
        self._asked_step: int | None = None
        self.request_seq = 0
        self.counters: dict[str, int] = {
            "grants": 0, "taken": 0, "stale": 0, "missing": 0, "regrant_requests": 0,
            "resend_requests": 0, "hold_steps": 0,
        }

    def take(self, items: Sequence[tuple[str, bytes]], now_ns: int) -> None:
        """Screen drained grant payloads; keep the newest of the own manager."""
        for key, payload in items:
            msg = self.filter.accept(key, payload, now_ns)
            if not isinstance(msg, SlotGrantMsg) or msg.vehicle_id != self.vid \
                    or msg.manager_id != self.manager_id or msg.take_hop is None:
                continue
            self.counters["grants"] += 1
            self.newest_id = max(self.newest_id, msg.grant_id)
            if self._pending is None or msg.grant_id > self._pending.grant_id:
                self._pending = msg

    def waiting_for(self, st: wire.StateMsg) -> bool:
        """The state names a newer grant (``st.grant_id``, sent before it) than any received."""
        return st.grant_id is not None and self.newest_id < st.grant_id

    def apply(self, st: wire.StateMsg, t_s: float) -> float | None:
        """At the start of the step of ``st`` (time ``t_s``): the phase of the granted crest to
        take now (segment frame, unwrapped), or None (no new grant for the segment it is on)."""
        seg = self.seg_index[st.segment_id]
        if st.entered_segment or self._visit != seg:  # a new visit (its entry state lost too)
            self._visit, self._granted = seg, None
        self._entry_step = st.entered_segment
        msg, self._pending = self._pending, None
        if self.waiting_for(st):  # a newer grant than any in is lost or late: not its crest
            self.counters["missing"] += 1
            self._granted = None
            return None
        if msg is None:
            return None
        assert msg.take_hop is not None and msg.clock_t_s is not None
        assert msg.clock_psi_rad is not None
        if msg.hops[msg.take_hop].lane != seg or st.entered_segment:
            self.counters["stale"] += 1  # for a segment it has left: late
            return None
        self.grant = msg
        self._granted = seg
        self.counters["taken"] += 1
        psi = msg.clock_psi_rad + self.omega_rad_s * (t_s - msg.clock_t_s)
        return psi - TWO_PI * msg.slots[msg.take_hop]

    def hold_box(self, st: wire.StateMsg, jerk_rows: NDArray[np.float64]) -> NDArray[np.float64]:
        """``jerk_rows`` with the own row (0) kept from decelerating while the vehicle crosses
        its box (the movement from ``st.from_segment_id`` into its segment), as the in-process
        run holds every vehicle (``simulator_bridge.runs.kuramoto_episode.kuramoto_control``),
        before the supervisor; unchanged without a hold."""
        h = self.hold
        if h is None or st.from_segment_id is None:
            return jerk_rows
        seg = self.seg_index[st.segment_id]
        move = h.movement(self.seg_index.get(st.from_segment_id, -1), seg)
        own = h.jerk(jerk_rows[:1], np.array([st.accel_mps2]), np.array([st.s_m]),
                     np.array([seg]), np.array([move]))
        return np.concatenate([own, jerk_rows[1:]])

    @property
    def ungranted(self) -> bool:
        """The vehicle rides no granted crest on its segment (past its entry step): hold it."""
        return not self._entry_step and self._granted != self._visit

    def count_hold(self) -> None:
        """One step held for want of a grant."""
        self.counters["hold_steps"] += 1

    def regrant_request(self, st: wire.StateMsg) -> SlotRequestMsg | None:
        """The re-grant request after a slot miss on the segment of ``st`` (None without a
        grant there: the vehicle holds anyway); the vehicle holds until the answer is taken."""
        seg = self.seg_index[st.segment_id]
        g = self.grant
        self._granted = None
        if g is None or g.take_hop is None or g.hops[g.take_hop].lane != seg:
            return None
        h = g.take_hop
        first = g.hops[h]
        hops = (SlotHopWire(node=first.node, movement=first.movement, lane=first.lane),
                *g.hops[h + 1:])
        missed = g.slots[h]
        msg = SlotRequestMsg(
            sender_id=self.vid, epoch=self.epoch, seq=self.request_seq,
            stamp_ns=round(st.t_s * 1e9), vehicle_id=self.vid, manager_id=self.manager_id,
            request_id=self.request_seq, hops=hops, earliest_slot=missed + 1,
            latest_slot=missed + REGRANT_WINDOW_SLOTS, t_s=max(0.0, st.t_s),
            lane_key=0.0, regrant=True,
        )
        self.request_seq += 1
        self.counters["regrant_requests"] += 1
        return msg

    def next_request(
        self, st: wire.StateMsg, slot_miss: NDArray[np.bool_] | None
    ) -> SlotRequestMsg | None:
        """After the step of ``st``: the re-grant request when the controller's slot check
        flagged its own row (0) a miss (:meth:`regrant_request`), else :meth:`resend_request`."""
        if slot_miss is not None and bool(slot_miss[0]):
            return self.regrant_request(st)
        return self.resend_request(st)

    def resend_request(self, st: wire.StateMsg) -> SlotRequestMsg | None:
        """While held for want of a grant, every :data:`RESEND_EVERY_STEPS` steps: ask the
        manager to send the current grant for the segment of ``st`` again (a grant lost, or an
        agent restarted mid-run); None otherwise."""
        if not self.ungranted or (self._asked_step is not None
                                  and st.step - self._asked_step < RESEND_EVERY_STEPS):
            return None
        self._asked_step = st.step
        seg = self.seg_index[st.segment_id]
        msg = SlotRequestMsg(
            sender_id=self.vid, epoch=self.epoch, seq=self.request_seq,
            stamp_ns=round(st.t_s * 1e9), vehicle_id=self.vid, manager_id=self.manager_id,
            request_id=self.request_seq, hops=(SlotHopWire(node=seg, movement=-1, lane=seg),),
            earliest_slot=0, latest_slot=0, t_s=max(0.0, st.t_s), lane_key=0.0,
        )
        self.request_seq += 1
        self.counters["resend_requests"] += 1
        return msg

    def report(self) -> dict[str, Any]:
        """The counters, for the agent's report."""
        return {**self.counters, "grant_rx": self.filter.summary(),
                "last_grant_id": None if self.grant is None else self.grant.grant_id,
                "omega_rad_s": self.omega_rad_s if math.isfinite(self.omega_rad_s) else None}
