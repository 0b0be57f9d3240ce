"""The slot manager's whole logic without zenoh: message in -> scheduler call -> message out.

:class:`SlotManagerCore` owns the slots of a set of nodes (one box, or a region) through one
:class:`~infrastructure.slots.wave_slots.WaveSlotScheduler`. It takes raw payloads with their
keys (:meth:`SlotManagerCore.take`: screened by a :class:`wire.ReceiveFilter`, so malformed,
oversized, spoofed, duplicated, out-of-order or hostile payloads are dropped and counted, never
raised) and answers with wire messages for the adapter to publish:

* :class:`wire.SlotRequestMsg` -> a tentative :class:`wire.SlotGrantMsg` (the scheduler's earliest
  feasible sequence, ``expires_s`` = now + the grant TTL) or a :class:`wire.SlotDenyMsg` naming
  the reason. A repeated request (same ``request_id``) gets the same answer again, the same grant
  while it is held (idempotent); a lower ``request_id`` is stale; a new one while the vehicle
  holds a grant here is refused (``already_holds``: release first).
* :class:`wire.SlotConfirmMsg` -> the grant again with ``confirmed`` true: held until released or
  revoked (a repeated confirm gets the same answer).
* :class:`wire.SlotReleaseMsg` -> a :class:`wire.SlotRevokeMsg` with reason ``released`` (the
  acknowledgement; its slots are free). A repeated release gets the same acknowledgement.
* :meth:`SlotManagerCore.tick` -> a revoke (``expired``) for every tentative grant past its
  ``expires_s`` and (``held_too_long``) for every confirmed grant held over ``max_hold_s``;
  :meth:`SlotManagerCore.agent_gone` -> a revoke (``agent_gone``) of that vehicle's grant.

Clock: the manager's clock [s] is what the caller says it is (:meth:`SlotManagerCore.advance`,
or ``now_s`` of :meth:`~SlotManagerCore.take` and :meth:`~SlotManagerCore.tick`; never
backwards): Unix time for a deployment (the agents' ``t_s`` on the same, e.g. GNSS-disciplined,
clock), or the plant's simulation time in a lockstep run (the adapter follows the plant's
states). A request older than ``max_request_age_s`` or more than ``max_skew_s`` ahead of the
clock, or one before the clock started, is refused as stale. The scheduler's grant times are on
the manager's clock, never the agent's.

What the manager knows: its nodes' slots and the grants on them (which vehicle holds which slot
at which node, each lane's order), and per vehicle its last request and answer. It knows nothing
of the vehicles' positions or speeds: the continuity windows (``min_step_slots``/
``max_step_slots``) and the lane key come from the request.
"""

from __future__ import annotations

from collections import Counter, OrderedDict
from collections.abc import Iterable
from dataclasses import dataclass
from typing import Any, Final

import msgspec

from agent import wire
from agent.wire.slot_msgs import MAX_DETAIL_LEN
from infrastructure.slots.wave_slots import SlotRequest, WaveSlotScheduler

__all__ = ["SlotManagerCore"]

_RECORDS_FACTOR: Final = 2
"""Vehicles remembered (their last request and answer) per vehicle allowed a grant."""


@dataclass
class _Vehicle:
    """What the manager remembers of one vehicle."""

    vid: int
    """The scheduler's integer id of the vehicle."""
    request_id: int = -1
    """Its last request id."""
    reply: wire.Message | None = None
    """The answer to that request (a grant or a refusal)."""
    grant: wire.SlotGrantMsg | None = None
    """The grant it holds here (tentative or confirmed), None if none."""
    ended: wire.SlotRevokeMsg | None = None
    """How its last grant ended."""


class SlotManagerCore:
    """One manager's request handling over a scheduler (module docstring); no I/O.

    ``nodes``: the node indices this manager owns (a request for any other node is refused);
    ``max_vehicles``: most vehicles holding a grant at once (then ``overloaded``).
    """

    def __init__(
        self,
        manager_id: str,
        nodes: Iterable[int],
        scheduler: WaveSlotScheduler,
        *,
        max_hold_s: float | None = None,
        max_request_age_s: float = 5.0,
        max_skew_s: float = 1.0,
        max_vehicles: int = 10_000,
        rx_filter: wire.ReceiveFilter | None = None,
        epoch: int | None = None,
    ) -> None:
        self.manager_id = wire.validate_id(manager_id, "manager id")
        self.nodes = frozenset(int(n) for n in nodes)
        if not self.nodes:
            raise ValueError("nodes must name at least one node index, got none")
        for name, value in (("max_request_age_s", max_request_age_s), ("max_skew_s", max_skew_s)):
            if not value >= 0.0 or value == float("inf"):
                raise ValueError(f"{name}={value!r} must be finite and >= 0")
        if max_hold_s is not None and not 0.0 < max_hold_s < float("inf"):
            raise ValueError(f"max_hold_s={max_hold_s!r} must be finite and > 0, or None")
        if max_vehicles < 1:
            raise ValueError(f"max_vehicles={max_vehicles} must be >= 1")
        self.scheduler = scheduler
        self.max_hold_s = max_hold_s
        self.max_request_age_s = float(max_request_age_s)
        self.max_skew_s = float(max_skew_s)
        self.max_vehicles = int(max_vehicles)
        # stamps are the senders' clocks, unrelated to ours: seq order per stream only
        self.filter = rx_filter or wire.ReceiveFilter(max_age_ns=None, stream_ttl_ns=60 * 10**9)
        self.epoch = wire.new_epoch() if epoch is None else int(epoch)
        self.now_s: float | None = None
        """The manager clock [s] (None until :meth:`advance` first ran)."""
        self._vehicles: OrderedDict[str, _Vehicle] = OrderedDict()
        self._names: dict[int, str] = {}
        self._next_vid = 1
        self._seq: dict[tuple[str, str], int] = {}
        self._holding: set[str] = set()
        self.counts: Counter[str] = Counter()
        self.last_error: str | None = None
        """The last exception a handler raised (counted as ``handler_errors``), for logs."""

    # -- input ---------------------------------------------------------------------------

    def advance(self, now_s: float) -> None:
        """Move the manager clock to ``now_s`` [s] (never backwards; a non-finite or negative
        time is ignored and counted)."""
        if not 0.0 <= now_s < float("inf"):
            self.counts["bad_clock"] += 1
            return
        self.now_s = max(self.now_s or 0.0, float(now_s))

    def take(self, key_expr: str, payload: bytes, *, now_s: float | None,
             stamp_ns: int) -> list[wire.Message]:
        """Screen one received payload and answer it (after :meth:`advance` to ``now_s`` if
        given); never raises (a bad payload is counted in :attr:`filter` or :attr:`counts` and
        answered with nothing). ``stamp_ns`` stamps the answers (and is the filter's clock)."""
        try:
            if now_s is not None:
                self.advance(now_s)
            msg = self.filter.accept(key_expr, payload, stamp_ns)
            if msg is None:
                return []
            return self.handle(msg, stamp_ns=stamp_ns)
        except Exception as exc:  # the manager's loop must never die on one message
            self.counts["handler_errors"] += 1
            self.last_error = f"{type(exc).__name__}: {exc}"
            return []

    def handle(self, msg: wire.Message, *, stamp_ns: int) -> list[wire.Message]:
        """Answer one screened message (see module docstring)."""
        if not isinstance(msg, wire.SlotRequestMsg | wire.SlotConfirmMsg | wire.SlotReleaseMsg):
            self.counts["not_for_manager"] += 1
            return []
        if msg.manager_id != self.manager_id:
            self.counts["wrong_manager"] += 1
            return []
        stale = self._stale(msg.t_s)
        if stale is not None:
            self.counts["stale"] += 1
            if isinstance(msg, wire.SlotRequestMsg):
                return [self._deny(msg, wire.SlotDenyReason.STALE_REQUEST, stale, stamp_ns,
                                   remember=False)]
            return []
        out = self._expire(stamp_ns)
        if isinstance(msg, wire.SlotRequestMsg):
            out.extend(self._request(msg, stamp_ns))
        elif isinstance(msg, wire.SlotConfirmMsg):
            out.extend(self._confirm(msg, stamp_ns))
        else:
            out.extend(self._release(msg, stamp_ns))
        return out

    def tick(self, *, now_s: float | None, stamp_ns: int) -> list[wire.Message]:
        """Advance the clock to ``now_s`` (if given) and end the grants whose time is up."""
        if now_s is not None:
            self.advance(now_s)
        return self._expire(stamp_ns) if self.now_s is not None else []

    def agent_gone(self, vehicle_id: str, *, stamp_ns: int) -> list[wire.Message]:
        """Revoke ``vehicle_id``'s grant (its agent disappeared); [] if it holds none."""
        rec = self._vehicles.get(vehicle_id)
        if rec is None or rec.grant is None:
            return []
        return [self._end(vehicle_id, rec, wire.SlotRevokeReason.AGENT_GONE, stamp_ns)]

    # -- queries -------------------------------------------------------------------------

    def grant_of(self, vehicle_id: str) -> wire.SlotGrantMsg | None:
        """The grant ``vehicle_id`` holds here (tentative or confirmed), None if none."""
        rec = self._vehicles.get(vehicle_id)
        return None if rec is None else rec.grant

    def held(self) -> dict[str, wire.SlotGrantMsg]:
        """Every grant held here, by vehicle."""
        out = {v: self._vehicles[v].grant for v in sorted(self._holding)}
        return {v: g for v, g in out.items() if g is not None}

    def report(self) -> dict[str, Any]:
        """JSON-ready counters: the manager's, the scheduler's and the receive filter's."""
        return {
            "manager_id": self.manager_id,
            "nodes": sorted(self.nodes),
            "held": len(self.held()),
            **dict(sorted(self.counts.items())),
            "scheduler": self.scheduler.counters.as_dict(),
            "rx": self.filter.summary(),
            "rx_drops_by_stream": self.filter.stream_drops(),
        }

    # -- clock ---------------------------------------------------------------------------

    def _now(self) -> float:
        return 0.0 if self.now_s is None else self.now_s

    def _stale(self, t_s: float) -> str | None:
        """Why a message stamped ``t_s`` is stale on the manager clock, None if fresh."""
        if self.now_s is None:
            return f"t_s={t_s}: the manager clock has not started"
        lo, hi = self.now_s - self.max_request_age_s, self.now_s + self.max_skew_s
        if not lo <= t_s <= hi:
            return f"t_s={t_s} outside [{lo}, {hi}] of the manager clock"
        return None

    # -- handlers ------------------------------------------------------------------------

    def _request(self, msg: wire.SlotRequestMsg, stamp_ns: int) -> list[wire.Message]:
        self.counts["requests"] += 1
        rec = self._vehicles.get(msg.vehicle_id)
        if rec is not None and msg.request_id == rec.request_id and rec.reply is not None:
            self.counts["duplicate_requests"] += 1
            if isinstance(rec.reply, wire.SlotGrantMsg) and rec.grant is None:
                return [self._deny(msg, wire.SlotDenyReason.GRANT_ENDED,
                                   f"grant {rec.reply.grant_id} ended: "
                                   f"{rec.ended.reason if rec.ended else 'unknown'}", stamp_ns,
                                   remember=False)]
            reply = rec.grant if isinstance(rec.reply, wire.SlotGrantMsg) else rec.reply
            assert reply is not None
            return [self._again(reply, stamp_ns)]
        if rec is not None and msg.request_id < rec.request_id:
            return [self._deny(msg, wire.SlotDenyReason.STALE_REQUEST,
                               f"request_id={msg.request_id} below the last one, "
                               f"{rec.request_id}", stamp_ns, remember=False)]
        foreign = sorted({h.node for h in msg.hops} - self.nodes)
        if foreign:
            return [self._deny(msg, wire.SlotDenyReason.NOT_MY_NODE,
                               f"hops nodes {foreign} are not among this manager's "
                               f"{len(self.nodes)} nodes", stamp_ns)]
        nodes = [h.node for h in msg.hops]
        if len(set(nodes)) != len(nodes):  # its lanes and slots are keyed once per route
            return [self._deny(msg, wire.SlotDenyReason.BAD_REQUEST,
                               f"hops nodes {nodes} visit a node twice: this manager takes a "
                               "route through each of its nodes once", stamp_ns)]
        if rec is not None and rec.grant is not None:
            return [self._deny(msg, wire.SlotDenyReason.ALREADY_HOLDS,
                               f"holds grant {rec.grant.grant_id}: release it first", stamp_ns)]
        if len(self._holding) >= self.max_vehicles:
            return [self._deny(msg, wire.SlotDenyReason.OVERLOADED,
                               f"holds {self.max_vehicles} grants, limit {self.max_vehicles}",
                               stamp_ns, remember=False)]
        rec = rec or self._record(msg.vehicle_id)
        cut = self.scheduler.counters.search_cut
        try:
            g = self.scheduler.request(_scheduler_request(rec.vid, msg, self._now()))
        except ValueError as exc:
            return [self._deny(msg, wire.SlotDenyReason.BAD_REQUEST, str(exc), stamp_ns)]
        if g is None:
            reason = (wire.SlotDenyReason.SEARCH_CUT if self.scheduler.counters.search_cut > cut
                      else wire.SlotDenyReason.NO_SLOTS)
            return [self._deny(msg, reason, f"no feasible sequence with the first slot in "
                               f"[{msg.earliest_slot}, {msg.latest_slot}]", stamp_ns)]
        grant = self._make(
            wire.SlotGrantMsg, msg.vehicle_id, stamp_ns, request_id=msg.request_id,
            grant_id=g.grant_id, hops=msg.hops, slots=g.slots, issued_s=g.issued_s,
            expires_s=g.expires_s, confirmed=False,
        )
        rec.request_id, rec.reply, rec.grant = msg.request_id, grant, grant
        self._holding.add(msg.vehicle_id)
        self.counts["granted"] += 1
        return [grant]

    def _confirm(self, msg: wire.SlotConfirmMsg, stamp_ns: int) -> list[wire.Message]:
        rec = self._vehicles.get(msg.vehicle_id)
        if rec is None or rec.grant is None or rec.grant.grant_id != msg.grant_id:
            return [self._unknown(msg, rec, stamp_ns)]
        if rec.grant.confirmed:
            self.counts["duplicate_confirms"] += 1
        else:
            if not self.scheduler.confirm(rec.vid, msg.grant_id):  # pragma: no cover - in step
                raise RuntimeError(f"scheduler lost grant {msg.grant_id} of {msg.vehicle_id}")
            rec.grant = msgspec.structs.replace(rec.grant, confirmed=True)
            self.counts["confirmed"] += 1
        return [self._again(rec.grant, stamp_ns)]

    def _release(self, msg: wire.SlotReleaseMsg, stamp_ns: int) -> list[wire.Message]:
        rec = self._vehicles.get(msg.vehicle_id)
        if rec is None or rec.grant is None or rec.grant.grant_id != msg.grant_id:
            return [self._unknown(msg, rec, stamp_ns)]
        return [self._end(msg.vehicle_id, rec, wire.SlotRevokeReason.RELEASED, stamp_ns)]

    def _unknown(self, msg: wire.SlotConfirmMsg | wire.SlotReleaseMsg, rec: _Vehicle | None,
                 stamp_ns: int) -> wire.Message:
        """The answer to a confirm or release of a grant the vehicle does not hold: how that
        grant ended, if it is the last one it held, else ``unknown_grant``."""
        if rec is not None and rec.ended is not None and rec.ended.grant_id == msg.grant_id:
            self.counts[f"repeated_{type(msg).__name__}"] += 1
            return self._again(rec.ended, stamp_ns)
        self.counts[f"unknown_grant_{type(msg).__name__}"] += 1
        return self._make(wire.SlotRevokeMsg, msg.vehicle_id, stamp_ns, grant_id=msg.grant_id,
                          reason=wire.SlotRevokeReason.UNKNOWN_GRANT, t_s=self._now())

    def _expire(self, stamp_ns: int) -> list[wire.Message]:
        now = self._now()
        out: list[wire.Message] = []
        for rev in self.scheduler.expire(now):
            name = self._names[rev.vehicle]
            out.append(self._end(name, self._vehicles[name], wire.SlotRevokeReason.EXPIRED,
                                 stamp_ns, in_scheduler=False))
        if self.max_hold_s is not None:
            limit = self.max_hold_s
            for name in sorted(self._holding):
                g = self._vehicles[name].grant
                if g is not None and g.confirmed and now - g.issued_s > limit:
                    out.append(self._end(name, self._vehicles[name],
                                         wire.SlotRevokeReason.HELD_TOO_LONG, stamp_ns))
        return out

    def _end(self, name: str, rec: _Vehicle, reason: wire.SlotRevokeReason, stamp_ns: int, *,
             in_scheduler: bool = True) -> wire.SlotRevokeMsg:
        """End ``rec``'s grant (its slots freed) and return the revoke that says so."""
        assert rec.grant is not None
        if in_scheduler:
            if reason is wire.SlotRevokeReason.RELEASED:
                self.scheduler.release(rec.vid, self._now())
            else:
                self.scheduler.revoke(rec.vid, reason.value, self._now())
        rev = self._make(wire.SlotRevokeMsg, name, stamp_ns, grant_id=rec.grant.grant_id,
                         reason=reason, t_s=self._now())
        rec.grant, rec.ended = None, rev
        self._holding.discard(name)
        self.counts[f"ended_{reason.value}"] += 1
        self._vehicles.move_to_end(name)
        return rev

    # -- messages ------------------------------------------------------------------------

    def _deny(self, msg: wire.SlotRequestMsg, reason: wire.SlotDenyReason, detail: str,
              stamp_ns: int, *, remember: bool = True) -> wire.SlotDenyMsg:
        """A refusal of ``msg``; remembered (a repeat gets it again) unless ``remember`` is
        false (refusals that do not depend on the slots: stale, overloaded, ended)."""
        self.counts[f"denied_{reason.value}"] += 1
        deny = self._make(wire.SlotDenyMsg, msg.vehicle_id, stamp_ns, request_id=msg.request_id,
                          reason=reason, detail=detail[:MAX_DETAIL_LEN],
                          t_s=self._now())
        if remember:
            rec = self._vehicles.get(msg.vehicle_id) or self._record(msg.vehicle_id)
            rec.request_id, rec.reply = msg.request_id, deny
        return deny

    def _make(self, model: type[Any], vehicle_id: str, stamp_ns: int, **fields: Any) -> Any:
        kind = model.__name__
        seq = self._seq.get((kind, vehicle_id), 0)
        self._seq[(kind, vehicle_id)] = seq + 1
        return model(sender_id=self.manager_id, epoch=self.epoch, seq=seq, stamp_ns=stamp_ns,
                     vehicle_id=vehicle_id, manager_id=self.manager_id, **fields)

    def _again(self, msg: Any, stamp_ns: int) -> Any:
        """``msg`` sent again: the same content under the stream's next ``seq``."""
        key = (type(msg).__name__, msg.vehicle_id)
        seq = self._seq.get(key, 0)
        self._seq[key] = seq + 1
        return msgspec.structs.replace(msg, seq=seq, stamp_ns=stamp_ns)

    def _record(self, vehicle_id: str) -> _Vehicle:
        rec = _Vehicle(self._next_vid)
        self._next_vid += 1
        self._vehicles[vehicle_id] = rec
        self._names[rec.vid] = vehicle_id
        limit = _RECORDS_FACTOR * self.max_vehicles
        if len(self._vehicles) > limit:  # forget the oldest vehicles that hold nothing
            for name in [n for n, r in self._vehicles.items() if r.grant is None]:
                if len(self._vehicles) <= limit:
                    break
                old = self._vehicles.pop(name)
                del self._names[old.vid]
                # its streams restart at seq 0: a receiver re-syncs them after its stream TTL
                for kind in ("SlotGrantMsg", "SlotDenyMsg", "SlotRevokeMsg"):
                    self._seq.pop((kind, name), None)
        return rec


def _scheduler_request(vid: int, msg: wire.SlotRequestMsg, now_s: float) -> SlotRequest:
    """The scheduler's request for ``msg`` (its times on the manager clock ``now_s``)."""
    return SlotRequest(
        vehicle=vid, hops=msg.hops, earliest_slot=msg.earliest_slot, latest_slot=msg.latest_slot,
        t_s=now_s, lane_key=msg.lane_key, lane_key_is_slot=msg.lane_key_is_slot,
        first_conflict_sep_slots=msg.first_conflict_sep_slots,
    )
