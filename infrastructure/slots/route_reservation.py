"""A vehicle's reservation of one route across several slot managers (pure, no I/O): the
agent's side of the slot protocol (:mod:`agent.wire.slot_msgs`).

Protocol (**route order, tentative then confirmed**, a two-phase reservation):

1. The route is cut into *legs*, maximal runs of consecutive hops owned by one manager (a
   manager owns a box or a region; a route may not come back to a manager it left: one grant
   per vehicle and manager).
2. The agent asks the first leg's manager for its slots (window ``[earliest, latest]``, the
   vehicle's lane key). On its grant (tentative) it asks the next leg's manager, the window of
   that leg's first hop being the continuity window from the last slot granted upstream
   (``slot + min_step .. slot + max_step``) and the lane key that slot (``lane_key_is_slot``:
   the lane between the two managers is recorded by the downstream one, which so checks the
   headway at both of its ends), and so on in route order.
3. When every leg is granted, the agent confirms every grant; the route is *held* once every
   manager has answered with its grant ``confirmed``.
4. A refusal or a revoke of any leg before that ends the attempt: the agent releases every
   grant it got (and a grant it could not release expires at its manager after the grant TTL
   anyway, so a crashed agent never holds slots for long). :attr:`RouteReservation.retry_from`
   is then the first slot worth asking for at the first leg next time (one after the first
   slot the failed attempt got there). A revoke of a held leg also releases the others: the
   vehicle plans anew.

Each manager stays correct on its own (conflicts and headways at its nodes against every grant
it holds); a sequence is held only if every leg is, so the route's sequence is feasible
everywhere. What the agent knows: its route, its legs' managers, its continuity windows and the
grants it got; it never sees other vehicles' grants.
"""

from __future__ import annotations

from collections.abc import Sequence
from enum import StrEnum
from typing import Any

from agent import wire

__all__ = ["Leg", "RouteReservation", "RouteState"]


class RouteState(StrEnum):
    """Where a reservation is."""

    IDLE = "idle"
    REQUESTING = "requesting"
    """Asking the legs' managers in route order."""
    CONFIRMING = "confirming"
    """Every leg granted; waiting for the confirmed grants."""
    HELD = "held"
    """Every leg's grant confirmed."""
    FAILED = "failed"
    """Refused or revoked; the grants obtained were released."""


class Leg:
    """The hops of one route owned by one manager."""

    def __init__(self, manager_id: str, hops: Sequence[wire.SlotHopWire]) -> None:
        self.manager_id = wire.validate_id(manager_id, "manager id")
        self.hops = tuple(hops)
        if not self.hops:
            raise ValueError(f"leg of manager {manager_id!r} has no hops")
        self.request_id: int | None = None
        self.grant: wire.SlotGrantMsg | None = None


class RouteReservation:
    """One vehicle's reservation of ``legs`` (route order; see module docstring).

    Feed it the screened answers (:meth:`take`); it returns the messages to send next."""

    def __init__(self, vehicle_id: str, legs: Sequence[Leg], *, epoch: int = 1) -> None:
        self.vehicle_id = wire.validate_id(vehicle_id, "vehicle id")
        self.legs = list(legs)
        if not self.legs:
            raise ValueError("a route needs at least one leg")
        names = [leg.manager_id for leg in self.legs]
        for i in range(1, len(names)):
            if names[i] == names[i - 1]:
                raise ValueError(f"legs {i - 1} and {i} have one manager {names[i]!r}: merge "
                                 "them into one leg")
        if len(set(names)) != len(names):
            raise ValueError(f"route managers {names} visit one manager twice (one grant per "
                             "vehicle and manager)")
        self.epoch = epoch
        self.state = RouteState.IDLE
        self.retry_from: int | None = None
        self.failure: wire.Message | None = None
        """The refusal or revoke that ended the last attempt."""
        self._seq: dict[tuple[str, str], int] = {}
        self._next_request = 0

    # -- driving -------------------------------------------------------------------------

    def start(self, earliest_slot: int, latest_slot: int, lane_key: float,
              t_s: float) -> list[wire.Message]:
        """Begin an attempt: the request to the first leg's manager."""
        if self.state in (RouteState.REQUESTING, RouteState.CONFIRMING, RouteState.HELD):
            raise RuntimeError(f"reservation is {self.state.value}: release it first")
        for leg in self.legs:
            leg.request_id, leg.grant = None, None
        self.state, self.failure, self.retry_from = RouteState.REQUESTING, None, None
        return [self._request(0, earliest_slot, latest_slot, float(lane_key), False, t_s)]

    def take(self, msg: wire.Message, t_s: float) -> list[wire.Message]:
        """The messages to send after the manager's answer ``msg`` (others are ignored)."""
        i = self._leg_of(msg)
        if i is None:
            return []
        leg = self.legs[i]
        if isinstance(msg, wire.SlotGrantMsg):
            if msg.request_id != leg.request_id:
                return []
            return self._granted(i, msg, t_s)
        if isinstance(msg, wire.SlotDenyMsg):
            if msg.request_id != leg.request_id or self.state is not RouteState.REQUESTING:
                return []
            return self._fail(msg, t_s)
        if isinstance(msg, wire.SlotRevokeMsg):
            if leg.grant is None or msg.grant_id != leg.grant.grant_id:
                return []
            leg.grant = None  # ended at the manager: nothing to release there
            if msg.reason is wire.SlotRevokeReason.RELEASED:
                return []
            return self._fail(msg, t_s)
        return []

    def release(self, t_s: float) -> list[wire.Message]:
        """Give every grant back (the vehicle passed its last box, or gives up)."""
        out: list[wire.Message] = [
            self._make(wire.SlotReleaseMsg, leg.manager_id, grant_id=leg.grant.grant_id,
                       t_s=t_s)
            for leg in self.legs if leg.grant is not None
        ]
        self.state = RouteState.IDLE
        return out

    def slots(self) -> list[tuple[wire.SlotHopWire, int]]:
        """The route's (hop, slot) pairs, once :attr:`state` is HELD."""
        if self.state is not RouteState.HELD:
            return []
        return [(h, s) for leg in self.legs if leg.grant is not None
                for h, s in zip(leg.grant.hops, leg.grant.slots, strict=True)]

    # -- internals -----------------------------------------------------------------------

    def _leg_of(self, msg: wire.Message) -> int | None:
        if getattr(msg, "vehicle_id", None) != self.vehicle_id:
            return None
        manager = getattr(msg, "manager_id", None)
        for i, leg in enumerate(self.legs):
            if leg.manager_id == manager and msg.sender_id == manager:
                return i
        return None

    def _granted(self, i: int, msg: wire.SlotGrantMsg, t_s: float) -> list[wire.Message]:
        leg = self.legs[i]
        if self.state is RouteState.REQUESTING and leg.grant is None and not msg.confirmed:
            leg.grant = msg
            if i + 1 < len(self.legs):
                last, hop = msg.slots[-1], self.legs[i + 1].hops[0]
                return [self._request(i + 1, last + hop.min_step_slots,
                                      last + hop.max_step_slots, float(last), True, t_s)]
            self.state = RouteState.CONFIRMING
            return [self._make(wire.SlotConfirmMsg, lg.manager_id, grant_id=lg.grant.grant_id,
                               t_s=t_s) for lg in self.legs if lg.grant is not None]
        if (self.state is RouteState.CONFIRMING and leg.grant is not None
                and msg.grant_id == leg.grant.grant_id and msg.confirmed):
            leg.grant = msg
            if all(lg.grant is not None and lg.grant.confirmed for lg in self.legs):
                self.state = RouteState.HELD
        return []

    def _fail(self, why: wire.Message, t_s: float) -> list[wire.Message]:
        first = self.legs[0].grant
        out = self.release(t_s)
        self.state, self.failure = RouteState.FAILED, why
        self.retry_from = first.slots[0] + 1 if first is not None else None
        return out

    def _request(self, i: int, earliest: int, latest: int, key: float,
                 key_is_slot: bool, t_s: float) -> wire.SlotRequestMsg:
        leg = self.legs[i]
        self._next_request += 1
        leg.request_id = self._next_request
        msg: wire.SlotRequestMsg = self._make(
            wire.SlotRequestMsg, leg.manager_id, request_id=leg.request_id, hops=leg.hops,
            earliest_slot=earliest, latest_slot=latest, t_s=t_s, lane_key=key,
            lane_key_is_slot=key_is_slot)
        return msg

    def _make(self, model: type[Any], manager_id: str, **fields: Any) -> Any:
        key = (model.__name__, manager_id)
        seq = self._seq.get(key, 0)
        self._seq[key] = seq + 1
        stamp_ns = round(float(fields["t_s"]) * 1e9)  # the agent's clock
        return model(sender_id=self.vehicle_id, epoch=self.epoch, seq=seq, stamp_ns=stamp_ns,
                     vehicle_id=self.vehicle_id, manager_id=manager_id, **fields)
