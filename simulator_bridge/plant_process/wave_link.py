"""The plant node's side of ``kuramoto-slots``: the half-wave slot scheduler runs in the
roadside wave-slot manager (:mod:`infrastructure.slots.wave_node`), the plant keeps the
lockstep order with it over two questions, each answered by one
:class:`~agent.wire.slot_msgs.WaveAckMsg` that the plant waits for (``timeout_s``, counted):

* per step, once the agents' commands are in (:meth:`WaveLink.tick`): a
  :class:`~agent.wire.slot_msgs.WaveTickMsg` with the vehicles gone since the last one, every
  observed vehicle (segment, position, speed, segment entry) and the mean phase of the step's
  commands; the manager answers the step's re-grant requests, publishes the grants to the
  agents (before its answer, so before the plant's next states) and acknowledges with the
  grant ids (the plant's states name the newest one, ``StateMsg.grant_id``), each row's slot
  and its clock (the roadside misbehaviour check's granted phase, :meth:`expected_phase`);
* in the plant's step, for each head of an entry queue past the entry clearance
  (:meth:`WaveLink.admit`, the plant's ``entry_gate_vehicle``): a
  :class:`~agent.wire.slot_msgs.WaveAdmitMsg`; the head enters only on ``admitted``.

Safety first: an unanswered admission is a refusal (the head waits outside, counted), an
unanswered tick leaves the agents without the step's grants (each holds before its next stop
line until a grant for its segment arrives: :mod:`agent.onboard.crest_grants`). After
``lost_after`` unanswered questions in a row, or once the manager's liveliness token
(``alive/slots/<manager>``) is gone, the manager is *lost* for the rest of the run: the plant no
longer waits for it, admits nobody and counts the steps (a restarted manager would not know the
grants held; nothing is resumed).

The ticks and admissions travel on the agents' request lane (``INTERACTIVE_HIGH``, after every
request an agent sent before its command: FIFO through one router), the answers on the states'
(``REAL_TIME``, after the grants).
"""

from __future__ import annotations

import logging
import time
from collections.abc import Mapping
from typing import Any

import numpy as np

from agent import wire
from agent.coordination.phase import TWO_PI
from agent.wire.slot_msgs import MAX_WAVE_LINK_BYTES, WaveAckMsg, WaveAdmitMsg, WaveTickMsg
from simulator_bridge.plant.demand import Demand
from simulator_bridge.plant.grid import GridPlant, Observation

__all__ = ["WAVE_MANAGER_ROLE", "GrantMirror", "WaveLink", "admit_message", "tick_message"]

LOG = logging.getLogger("kv2x.plant")

WAVE_MANAGER_ROLE = "slots"
"""Liveliness role of the wave-slot manager (``alive/slots/<manager>``)."""


def admit_message(
    header: dict[str, Any], step: int, vid: int, route: np.ndarray, moves: np.ndarray,
    t_s: float,
) -> WaveAdmitMsg:
    """The entry gate's question for head ``vid`` of ``route`` (padded with -1) at ``t_s``;
    ``header``: the sender, epoch, seq, stamp and the two ids."""
    keep = route >= 0
    return WaveAdmitMsg(
        **header, step=step, t_s=t_s, vehicle=int(vid),
        route=tuple(int(x) for x in route[keep].tolist()),
        route_moves=tuple(int(x) for x in moves[keep].tolist()),
    )


def tick_message(
    header: dict[str, Any], obs: Observation, step: int, t_next_s: float,
    psi_rad: float | None, gone: list[int],
) -> WaveTickMsg:
    """Step ``step``'s tick: the vehicles ``gone`` since the last one, the rows of ``obs``
    (their floats as they are: JSON keeps them exactly) and the mean phase ``psi_rad`` of the
    step's commands at ``t_next_s``."""
    return WaveTickMsg(
        **header, step=step, t_s=obs.t_s, t_next_s=t_next_s, gone=tuple(gone),
        ids=tuple(obs.ids.tolist()), seg=tuple(obs.seg.tolist()), s_m=tuple(obs.s_m.tolist()),
        v_mps=tuple(obs.v_mps.tolist()), entered=tuple(obs.ids[obs.entered].tolist()),
        psi_rad=psi_rad,
    )


class GrantMirror:
    """What the plant keeps of the manager's answers to its ticks (pure): the newest grant id
    per vehicle (its states name it), the slot each vehicle holds on its segment and the
    manager's clock; ``omega_rad_s``: the half-wave clock's natural frequency."""

    def __init__(self, vids: list[str], omega_rad_s: float) -> None:
        self.index = {v: i for i, v in enumerate(vids)}
        self.omega_rad_s = omega_rad_s
        self.last_grant: dict[int, int] = {}
        """Vehicle -> the id of the newest grant the manager sent it."""
        self._slots: dict[int, tuple[int, int | None]] = {}
        self._clock: tuple[float, float] | None = None

    def clear_slots(self) -> None:
        """A new step: the slots of the last answer no longer hold."""
        self._slots = {}

    def take(self, ack: WaveAckMsg, ids: list[int], seg: list[int]) -> int:
        """Keep a tick's answer (``ids``, ``seg``: the tick's rows); the grants it names."""
        named = 0
        for vid, gid in ack.granted:
            if vid in self.index:
                self.last_grant[self.index[vid]] = gid
                named += 1
        if len(ack.slots) == len(ids):
            self._slots = {int(v): (int(s), k) for v, s, k in zip(ids, seg, ack.slots,
                                                                   strict=True)}
        if ack.clock_t_s is not None and ack.clock_psi_rad is not None:
            self._clock = (ack.clock_t_s, ack.clock_psi_rad)
        return named

    def expected_phase(self, vid: int, segment: int, t_s: float) -> float | None:
        """The unwrapped phase the vehicle's grant gives it on ``segment`` at ``t_s``
        (``Psi(t) - 2 pi slot``, with the manager's clock of the last answer, as
        :meth:`~agent.safety.wave_slot_reservation.WaveSlotReservation.phase`; None: no grant
        there, or not known from the last answer)."""
        held = self._slots.get(int(vid))
        if held is None or held[0] != segment or held[1] is None or self._clock is None:
            return None
        t_psi, psi = self._clock
        return psi + self.omega_rad_s * (t_s - t_psi) - TWO_PI * held[1]


class WaveLink:
    """The plant's questions to the wave-slot manager ``manager_id`` over ``node`` (module
    docstring); ``omega_rad_s``: the half-wave clock's natural frequency."""

    def __init__(
        self, node: Any, network: str, plant_id: str, manager_id: str, vids: list[str],
        omega_rad_s: float, timeout_s: float, lost_after: int = 3,
    ) -> None:
        import zenoh

        self.node, self.plant_id, self.manager_id, self.vids = node, plant_id, manager_id, vids
        self.omega_rad_s, self.timeout_s, self.lost_after = omega_rad_s, timeout_s, lost_after
        self.epoch = wire.new_epoch()
        self._seq = {"tick": 0, "admit": 0}
        lane: dict[str, Any] = {"congestion_control": zenoh.CongestionControl.BLOCK,
                                "priority": zenoh.Priority.INTERACTIVE_HIGH, "express": True}
        self.tick_pub = node.publisher(wire.wave_link_key(
            network, wire.KeyKind.WAVE_TICK, manager_id, plant_id), **lane)
        self.admit_pub = node.publisher(wire.wave_link_key(
            network, wire.KeyKind.WAVE_ADMIT, manager_id, plant_id), **lane)
        self.ack_box = node.inbox(wire.wave_link_key(
            network, wire.KeyKind.WAVE_ACK, manager_id, plant_id), keep_all=True)
        self.ack_filter = wire.ReceiveFilter(max_age_ns=None, stream_ttl_ns=10**18,
                                             max_bytes=MAX_WAVE_LINK_BYTES)
        self.presence = node.presence(wire.alive_subscription(network, WAVE_MANAGER_ROLE))
        self.mirror = GrantMirror(vids, omega_rad_s)
        self.last_grant = self.mirror.last_grant
        """Vehicle -> the id of the newest grant the manager sent it (its states name it)."""
        self._gone: list[int] = []
        self.first_unanswered_step: int | None = None
        self.step = 0
        self.lost = False
        self.lost_step: int | None = None
        self._unanswered_in_row = 0
        self.counters: dict[str, int] = {
            "ticks": 0, "admits": 0, "admitted": 0, "acks": 0, "ack_timeouts": 0,
            "admit_timeouts": 0, "stale_acks": 0, "steps_without_manager": 0,
            "admits_refused_manager_lost": 0, "grants_named": 0, "unsendable": 0,
        }
        self.ack_wait_s = 0.0

    # ------------------------------------------------------------------ startup
    def wait_ready(self, timeout_s: float) -> None:
        """Wait for the manager's liveliness token; TimeoutError after ``timeout_s``."""
        if not self.presence.wait_until(self._alive, timeout_s=timeout_s):
            raise TimeoutError(f"wave-slot manager {self.manager_id!r} not alive after "
                               f"{timeout_s} s (alive/{WAVE_MANAGER_ROLE}/{self.manager_id})")
        if not self.tick_pub.wait_matching(timeout_s) or \
                not self.admit_pub.wait_matching(timeout_s):
            raise TimeoutError(f"wave-slot manager {self.manager_id!r} does not subscribe to "
                               "the plant's ticks")

    def _alive(self, keys: frozenset[str]) -> bool:
        return any(k.rsplit("/", 1)[-1] == self.manager_id for k in keys)

    def attach(self, plant: GridPlant, demand: Demand) -> None:
        """Gate the plant's entries through the manager (:meth:`admit`)."""
        plant.entry_gate_vehicle = lambda v, t: self.admit(
            v, demand.routes[v], demand.route_moves[v], t)

    def forget_one(self, vid: int) -> None:
        """The vehicle left the network: the manager forgets it with the next tick."""
        self._gone.append(int(vid))
        self.last_grant.pop(int(vid), None)

    # ------------------------------------------------------------------ the questions
    def _check_lost(self) -> bool:
        if not self.lost and not self._alive(self.presence.alive()):
            self._lose("its liveliness token is gone")
        return self.lost

    def _lose(self, why: str) -> None:
        self.lost, self.lost_step = True, self.step
        LOG.error("plant: wave-slot manager %r lost at step %d (%s): no vehicle is admitted "
                  "from now on, the agents hold without grants", self.manager_id, self.step, why)

    def _ask(self, pub: Any, msg: WaveTickMsg | WaveAdmitMsg) -> WaveAckMsg | None:
        """Publish ``msg`` and wait for its answer (None: ``timeout_s`` passed)."""
        t0 = time.monotonic()
        pub.publish(msg)
        deadline = t0 + self.timeout_s
        admit = isinstance(msg, WaveAdmitMsg)
        answer: WaveAckMsg | None = None
        while answer is None:
            left = deadline - time.monotonic()
            if left <= 0 or not self.ack_box.wait_for_arrival(left):
                break
            for item in self.ack_box.drain():
                ack = self.ack_filter.accept(item.key_expr, item.payload, msg.stamp_ns)
                if isinstance(ack, WaveAckMsg) and ack.reply_seq == msg.seq \
                        and ack.admit == admit and ack.manager_id == self.manager_id:
                    answer = ack
                else:
                    self.counters["stale_acks"] += 1  # late answer, or screened out
        self.ack_wait_s += time.monotonic() - t0
        if answer is None:
            self.counters["admit_timeouts" if admit else "ack_timeouts"] += 1
            self._unanswered_in_row += 1
            if self.first_unanswered_step is None:
                self.first_unanswered_step = msg.step
            LOG.warning("plant: wave-slot manager %r did not answer %s of step %d within "
                        "%.3f s", self.manager_id, "admission" if admit else "tick", msg.step,
                        self.timeout_s)
            if self._unanswered_in_row >= self.lost_after:
                self._lose(f"{self._unanswered_in_row} questions unanswered in a row")
            return None
        self._unanswered_in_row = 0
        self.counters["acks"] += 1
        return answer

    def _header(self, kind: str, t_s: float) -> dict[str, Any]:
        seq = self._seq[kind]
        self._seq[kind] = seq + 1
        return {"sender_id": self.plant_id, "epoch": self.epoch, "seq": seq,
                "stamp_ns": round(t_s * 1e9), "manager_id": self.manager_id,
                "plant_id": self.plant_id}

    def admit(self, vid: int, route: np.ndarray, moves: np.ndarray, t_s: float) -> bool:
        """May the head ``vid`` of an entry queue enter now? (False: no answer in time, or
        the manager is lost.)"""
        if self._check_lost():
            self.counters["admits_refused_manager_lost"] += 1
            return False
        try:
            msg = admit_message(self._header("admit", t_s), self.step + 1, vid, route, moves,
                                t_s)
        except ValueError as exc:  # wire.InvalidMessageError too: the head waits outside
            self.counters["unsendable"] += 1
            LOG.warning("plant: admission of vehicle %d not sendable (%s); it waits", vid, exc)
            return False
        self.counters["admits"] += 1
        ack = self._ask(self.admit_pub, msg)
        ok = ack is not None and ack.admitted
        self.counters["admitted"] += int(ok)
        return ok

    def tick(self, obs: Observation, step: int, t_next_s: float, psi_rad: float | None) -> None:
        """Step ``step``'s tick (module docstring); the answer's grant ids, slots and clock
        are kept for the states and the misbehaviour check."""
        self.step = step
        self.mirror.clear_slots()
        if self._check_lost():
            self.counters["steps_without_manager"] += 1
            return
        gone, self._gone = self._gone, []
        try:
            msg = tick_message(self._header("tick", obs.t_s), obs, step, t_next_s, psi_rad,
                               gone)
        except ValueError as exc:  # wire.InvalidMessageError too: no grants this step
            self.counters["unsendable"] += 1
            self._gone = gone + self._gone  # forgotten with the next tick
            LOG.warning("plant: tick of step %d not sendable (%s); no grants", step, exc)
            return
        self.counters["ticks"] += 1
        ack = self._ask(self.tick_pub, msg)
        if ack is None:
            return
        self.counters["grants_named"] += self.mirror.take(ack, obs.ids.tolist(),
                                                          obs.seg.tolist())

    def expected_phase(self, vid: int, segment: int, t_s: float) -> float | None:
        """:meth:`GrantMirror.expected_phase` (the roadside misbehaviour check's)."""
        return self.mirror.expected_phase(vid, segment, t_s)

    @property
    def grant_ids(self) -> Mapping[int, int]:
        """Vehicle -> its newest grant id (``StateOutbox.grant_ids``)."""
        return self.last_grant

    def report(self) -> dict[str, Any]:
        """The plant's side of the link (the summary's ``slot_reservation.link``)."""
        return {**self.counters, "lost": self.lost, "lost_step": self.lost_step,
                "first_unanswered_step": self.first_unanswered_step,
                "manager_id": self.manager_id,
                "timeout_s": self.timeout_s, "ack_wait_s": round(self.ack_wait_s, 3)}
