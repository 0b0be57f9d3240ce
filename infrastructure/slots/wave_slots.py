"""Wave slots as a resource: an earliest-feasible-sequence scheduler (pure python, no I/O).

The Kuramoto lock is the network's clock: the mean phase ``Psi`` turns at ``omega_n``. At each
node (a box, or the virtual stop line at the end of an exit segment) the instants half a wave
apart are its *slots*: slot ``j`` of node ``b`` is the instant the unwrapped clock reads
``Phi_b + j pi``. The paper's servicing offsets (0 for one road, pi for the crossing one) are one
fixed assignment of these slots (even slots to one approach, odd ones to the other); here they
are a resource that vehicles ask for and a scheduler grants, so one flow may take consecutive
slots while the crossing flow is idle.

A vehicle asks for one slot per node along its route (:class:`SlotRequest`, one
:class:`agent.wire.slot_msgs.SlotHopWire` per node, the hop type of the wire and of the
scheduler). Continuity between nodes is a window on the slot increment: a vehicle granted slot
``k`` at one node is granted ``k + n`` at the next with
``min_step_slots <= n <= max_step_slots``, the increments of the travel times its speed bounds allow
(computed by the caller: ``core.wave_slot_admission`` on the grid, branch h7-integration).
The scheduler keeps

* **conflict**: two grants of *conflicting* movements at one node (the crossing straight flows
  of a box) at least ``conflict_sep_slots`` slots apart (the caller chooses it so that the
  post-encroachment time is at least the design gap ``g``);
* **headway**: the vehicles of one lane (the segment that ends at a node) keep their order (no
  overtaking on a single lane) and are at least ``headway_sep_slots`` slots apart at both of its
  ends: at its stop line, and at the box where they entered it (two movements merging into one
  exit lane; at an entry segment the plant's entry clearance orders them, and the request's
  ``lane_key`` says where the vehicle is in the lane's order).

Algorithm: **earliest feasible sequence**, first come first served. For each request, in the
order they arrive, the lexicographically earliest slot sequence (earliest slot at the first node,
then the earliest at the second given the first, ...) that satisfies every constraint against the
grants already held, found by depth-first search over each hop's continuity window with
backtracking; a failed ``(hop, slot, slot at the hop before)`` is remembered (what a hop admits
depends on the slot before it only), so each triple is expanded at most once and the search is
polynomial (``max_checks`` bounds it; beyond that the request is refused). Grants
are never moved to make room for a newcomer.

Lifecycle: :meth:`WaveSlotScheduler.request` returns a :class:`Grant` (or None: no feasible
sequence in the window). A grant not confirmed (:meth:`~WaveSlotScheduler.confirm`) before its
``expires_s`` is dropped by :meth:`~WaveSlotScheduler.expire` (called on every request too), and
its slots are free again. :meth:`~WaveSlotScheduler.release` (the vehicle's side: it left, or asks
anew) and :meth:`~WaveSlotScheduler.revoke` (the manager's side) free the slots and return the
record of it. The records are plain frozen dataclasses with a schema version (their hops the
wire's); the wire messages are built from them elsewhere.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass

from agent.counters import Counters
from agent.wire.slot_msgs import SlotHopWire, check_hops, check_slot_window

#: Schema version of the request / grant / release / revoke records.
SCHEMA_VERSION = 1


@dataclass(frozen=True, kw_only=True)
class _Record:
    """Base of the scheduler's records: the schema version, keyword-only (after every field)."""

    version: int = SCHEMA_VERSION


@dataclass(frozen=True)
class SlotRequest(_Record):
    """A vehicle's request for one slot per hop. The first hop's slot lies in
    ``[earliest_slot, latest_slot]``; ``lane_key`` orders the vehicle on the first hop's lane
    (larger: further back), a slot index of the lane's upstream node when ``lane_key_is_slot``
    (a request from a vehicle already on an inner lane), else e.g. its entry time."""

    vehicle: int
    hops: tuple[SlotHopWire, ...]
    earliest_slot: int
    latest_slot: int
    t_s: float
    lane_key: float
    lane_key_is_slot: bool = False
    #: Conflict separation [slots] at the first hop when the vehicle crosses it slower than
    #: designed (its occupancy of the conflict zone is longer); None: the scheduler's.
    first_conflict_sep_slots: int | None = None


@dataclass(frozen=True)
class Grant(_Record):
    """Slots granted to ``vehicle``: ``slots[i]`` at ``hops[i]``. Held until released or
    revoked; dropped at ``expires_s`` unless confirmed first."""

    grant_id: int
    vehicle: int
    hops: tuple[SlotHopWire, ...]
    slots: tuple[int, ...]
    lane_key: float
    lane_key_is_slot: bool
    issued_s: float
    expires_s: float
    first_conflict_sep_slots: int | None = None


@dataclass(frozen=True)
class _GrantEvent(_Record):
    """Base of the records that end a grant: whose grant."""

    vehicle: int
    grant_id: int


@dataclass(frozen=True)
class SlotRelease(_GrantEvent):
    """The vehicle gave its grant back (it left the network, or asks anew)."""

    t_s: float


@dataclass(frozen=True)
class SlotRevoke(_GrantEvent):
    """The scheduler took a grant back (``reason``: e.g. ``"expired"``, ``"slot missed"``)."""

    reason: str
    t_s: float


@dataclass
class _Held:
    grant: Grant
    confirmed: bool


@dataclass
class SchedulerCounters(Counters):
    """What the scheduler did, for a run's summary."""

    granted: int = 0
    refused: int = 0
    search_cut: int = 0
    released: int = 0
    revoked: int = 0
    expired: int = 0


class WaveSlotScheduler:
    """Earliest-feasible-sequence slot scheduler (module docstring).

    ``conflicting``: unordered pairs of movement indices that must not share a node's slots
    (within ``conflict_sep_slots``); ``headway_sep_slots``: least slot distance of two vehicles of
    one lane at either end of it; ``grant_ttl_s``: how long a grant waits for its confirmation.
    """

    def __init__(
        self,
        conflicting: Iterable[tuple[int, int]],
        conflict_sep_slots: int,
        headway_sep_slots: int,
        grant_ttl_s: float,
        max_checks: int = 20_000,
    ) -> None:
        if conflict_sep_slots < 1:
            raise ValueError(f"conflict_sep_slots must be >= 1, got {conflict_sep_slots!r}")
        if headway_sep_slots < 1:
            raise ValueError(f"headway_sep_slots must be >= 1, got {headway_sep_slots!r}")
        if not (math.isfinite(grant_ttl_s) and grant_ttl_s > 0):
            raise ValueError(f"grant_ttl_s must be finite and > 0, got {grant_ttl_s!r}")
        if max_checks < 1:
            raise ValueError(f"max_checks must be >= 1, got {max_checks!r}")
        self._conf: dict[int, set[int]] = {}
        for a, b in conflicting:
            self._conf.setdefault(int(a), set()).add(int(b))
            self._conf.setdefault(int(b), set()).add(int(a))
        self.conflict_sep_slots = int(conflict_sep_slots)
        self.headway_sep_slots = int(headway_sep_slots)
        self.grant_ttl_s = float(grant_ttl_s)
        self.max_checks = int(max_checks)
        #: node -> slot -> [(vehicle, movement, conflict separation of that grant)]
        self._nodes: dict[int, dict[int, list[tuple[int, int, int]]]] = {}
        self._max_sep = self.conflict_sep_slots
        #: lane -> vehicle -> (order key, key is a slot, slot at the lane's stop line)
        self._lanes: dict[int, dict[int, tuple[float, bool, int]]] = {}
        self._held: dict[int, _Held] = {}
        self._next_id = 1
        self.counters = SchedulerCounters()

    # -- queries --------------------------------------------------------------------------

    def grant_of(self, vehicle: int) -> Grant | None:
        """The grant ``vehicle`` holds, if any."""
        h = self._held.get(int(vehicle))
        return None if h is None else h.grant

    def is_confirmed(self, vehicle: int) -> bool:
        """Whether ``vehicle`` holds a confirmed grant."""
        h = self._held.get(int(vehicle))
        return h is not None and h.confirmed

    def holders(self, node: int, slot: int) -> list[tuple[int, int]]:
        """``(vehicle, movement)`` of every grant of ``slot`` at ``node``."""
        return [(v, m) for v, m, _c in self._nodes.get(int(node), {}).get(int(slot), ())]

    def lane_members(self, lane: int) -> list[tuple[int, float, int]]:
        """``(vehicle, order key, stop-line slot)`` of the grants on ``lane``, front first."""
        items = self._lanes.get(int(lane), {})
        return sorted(((v, k, b) for v, (k, _s, b) in items.items()), key=lambda x: x[1])

    # -- requests ------------------------------------------------------------------------

    def request(self, req: SlotRequest) -> Grant | None:
        """Grant ``req`` the earliest feasible slot sequence (module docstring), or None.
        A vehicle holds one grant at a time: it releases the old one before asking anew."""
        _check_request(req)
        vid = int(req.vehicle)
        if vid in self._held:
            raise ValueError(
                f"vehicle {vid} already holds grant {self._held[vid].grant.grant_id}: "
                "release it before asking anew"
            )
        self.expire(req.t_s)
        slots = self._search(req)
        if slots is None:
            self.counters.refused += 1
            return None
        g = Grant(
            grant_id=self._next_id, vehicle=vid, hops=req.hops, slots=tuple(slots),
            lane_key=float(req.lane_key), lane_key_is_slot=bool(req.lane_key_is_slot),
            issued_s=float(req.t_s), expires_s=float(req.t_s) + self.grant_ttl_s,
            first_conflict_sep_slots=req.first_conflict_sep_slots,
        )
        self._next_id += 1
        self._take(g)
        self._held[vid] = _Held(g, confirmed=False)
        self.counters.granted += 1
        return g

    def confirm(self, vehicle: int, grant_id: int) -> bool:
        """The vehicle took its grant: it is held until released or revoked. False if the
        vehicle holds no grant ``grant_id`` (e.g. it expired)."""
        h = self._held.get(int(vehicle))
        if h is None or h.grant.grant_id != int(grant_id):
            return False
        h.confirmed = True
        return True

    def release(self, vehicle: int, t_s: float) -> SlotRelease | None:
        """Free the slots of ``vehicle``'s grant (None if it holds none)."""
        h = self._held.pop(int(vehicle), None)
        if h is None:
            return None
        self._free(h.grant)
        self.counters.released += 1
        return SlotRelease(int(vehicle), h.grant.grant_id, float(t_s))

    def revoke(self, vehicle: int, reason: str, t_s: float) -> SlotRevoke | None:
        """Take ``vehicle``'s grant back and free its slots (None if it holds none)."""
        h = self._held.pop(int(vehicle), None)
        if h is None:
            return None
        self._free(h.grant)
        self.counters.revoked += 1
        return SlotRevoke(int(vehicle), h.grant.grant_id, str(reason), float(t_s))

    def expire(self, t_s: float) -> list[SlotRevoke]:
        """Drop every grant not confirmed by ``t_s`` (its ``expires_s`` reached)."""
        out: list[SlotRevoke] = []
        for vid in [v for v, h in self._held.items()
                    if not h.confirmed and h.grant.expires_s <= t_s]:
            h = self._held.pop(vid)
            self._free(h.grant)
            self.counters.expired += 1
            out.append(SlotRevoke(vid, h.grant.grant_id, "expired", float(t_s)))
        return out

    # -- internals -----------------------------------------------------------------------

    def _take(self, g: Grant) -> None:
        for i, (hop, j) in enumerate(zip(g.hops, g.slots, strict=True)):
            sep = self._sep(g.first_conflict_sep_slots, i)
            self._max_sep = max(self._max_sep, sep)
            self._nodes.setdefault(hop.node, {}).setdefault(j, []).append(
                (g.vehicle, hop.movement, sep)
            )
            key, is_slot = (g.lane_key, g.lane_key_is_slot) if i == 0 else (
                float(g.slots[i - 1]), True)
            self._lanes.setdefault(hop.lane, {})[g.vehicle] = (key, is_slot, j)

    def _free(self, g: Grant) -> None:
        for hop, j in zip(g.hops, g.slots, strict=True):
            at = self._nodes.get(hop.node, {})
            lst = at.get(j)
            if lst is not None:
                lst[:] = [x for x in lst if x[0] != g.vehicle]
                if not lst:
                    del at[j]
            lane = self._lanes.get(hop.lane)
            if lane is not None:
                lane.pop(g.vehicle, None)

    def _sep(self, first: int | None, i: int) -> int:
        """Conflict separation of hop ``i`` of a request whose first hop asks ``first``."""
        return max(self.conflict_sep_slots, first) if (i == 0 and first is not None) else (
            self.conflict_sep_slots)

    def _feasible(self, hop: SlotHopWire, j: int, key: float, key_is_slot: bool,
                  sep: int) -> bool:
        """Slot ``j`` at ``hop`` against every grant held (conflict and lane rules)."""
        foes = self._conf.get(hop.movement)
        if foes:
            at = self._nodes.get(hop.node)
            if at:
                c = max(sep, self._max_sep)
                for jj in range(j - c + 1, j + c):
                    for _v, mv, sep_o in at.get(jj, ()):
                        if mv in foes and abs(jj - j) < max(sep, sep_o):
                            return False
        lane = self._lanes.get(hop.lane)
        if lane:
            h = self.headway_sep_slots
            for k_o, o_is_slot, b_o in lane.values():
                if key_is_slot and o_is_slot and abs(key - k_o) < h:
                    return False  # merging into the lane too close to one already on it
                if key >= k_o:  # behind it on the lane: after it at the stop line
                    if j < b_o + h:
                        return False
                elif j > b_o - h:  # ahead of it: before it
                    return False
        return True

    def _search(self, req: SlotRequest) -> list[int] | None:
        hops = req.hops
        n = len(hops)
        out = [0] * n
        # (hop, slot, slot at the hop before): the sub-search below a hop depends on these only
        failed: set[tuple[int, int, int]] = set()
        checks = 0
        # Explicit depth-first stack of (hop index, next candidate slot, last candidate slot).
        stack: list[list[int]] = [[0, req.earliest_slot, req.latest_slot]]
        while stack:
            top = stack[-1]
            i, j, hi = top
            if j > hi:
                stack.pop()
                if stack:
                    pi_ = stack[-1][0]
                    failed.add((pi_, stack[-1][1] - 1, out[pi_ - 1] if pi_ else 0))
                continue
            top[1] = j + 1
            memo = (i, j, out[i - 1] if i else 0)
            if memo in failed:
                continue
            checks += 1
            if checks > self.max_checks:
                self.counters.search_cut += 1
                return None
            key, is_slot = (req.lane_key, req.lane_key_is_slot) if i == 0 else (
                float(out[i - 1]), True)
            if not self._feasible(hops[i], j, key, is_slot,
                                  self._sep(req.first_conflict_sep_slots, i)):
                failed.add(memo)
                continue
            out[i] = j
            if i == n - 1:
                return out
            nxt = hops[i + 1]
            stack.append([i + 1, j + nxt.min_step_slots, j + nxt.max_step_slots])
        return None


def _check_request(req: SlotRequest) -> None:
    """Bad requests raise ``ValueError`` naming the field, the value and the limit."""
    if req.version != SCHEMA_VERSION:
        raise ValueError(f"request.version must be {SCHEMA_VERSION}, got {req.version!r}")
    if not req.hops:
        raise ValueError("request.hops must hold at least one hop, got 0")
    check_slot_window(req.earliest_slot, req.latest_slot, "request.")
    if not math.isfinite(req.t_s):
        raise ValueError(f"request.t_s must be finite, got {req.t_s!r}")
    if not math.isfinite(req.lane_key):
        raise ValueError(f"request.lane_key must be finite, got {req.lane_key!r}")
    if req.first_conflict_sep_slots is not None and req.first_conflict_sep_slots < 1:
        raise ValueError(
            f"request.first_conflict_sep_slots must be >= 1, got {req.first_conflict_sep_slots}"
        )
    check_hops(req.hops, "request.")


__all__ = [
    "SCHEMA_VERSION",
    "Grant",
    "SchedulerCounters",
    "SlotRelease",
    "SlotRequest",
    "SlotRevoke",
    "WaveSlotScheduler",
]
