"""The grant book of the half-wave slot scheduler (pure python): who holds which slot of which
segment and which instant of which box, and the search for the earliest free sequence along a
route (:class:`WaveSlotBook`, the base of
:class:`~agent.safety.wave_slot_reservation.WaveSlotReservation`, whose module docstring states
the scheduler's rule).

A held slot is a lane record ``(order key, slot)`` on its segment (the order key says who is
ahead on a single lane: the admission count on an entry segment, the box instant at which the
vehicle enters any other segment) and, if the segment ends at a box, that box's instant.

The search (:meth:`WaveSlotBook._search`): **lexicographically earliest feasible sequence**,
depth first with backtracking. Hop ``h0`` tries its slots from ``lo`` to ``hi``; each next hop
tries ``incs[h]`` to ``incs[h] + max_link_waves`` crests after the hop before (the nominal
increment of the route at the design speed, and up to ``max_link_waves`` crests later by
slowing on the link); a slot is feasible when :meth:`WaveSlotBook.ok` holds (lane separation
and order on its segment, a free box instant); at most ``max_checks`` slots are tried.
"""

from __future__ import annotations

import numpy as np

from agent.safety.wave_clock import box_instant
from agent.safety.wave_link_spacing import LinkSpacing

#: Whether two vehicles entering one segment from its box must cross into it ``lane_sep``
#: box instants apart, as they do without link waits (a lane's slots ``lane_sep`` apart are
#: then its entry instants ``lane_sep`` apart). With link waits the slots alone allowed a
#: vehicle one instant behind another, from the crossing approach, into the same link: on the
#: paper preset (``lane_sep`` 2, lambda/2 = 10 m) it entered 16 m behind a leader slower than
#: ``v_d``, the car-following rule braked it at its stop line and it crossed late (least PET
#: 0.387 s against g = 0.4 s, development seed 0, three link waves; docs/results/
#: wave_slots.md). Where ``lane_sep`` is 1 (paper-safe) box instants are exclusive anyway.
SPACE_ENTRIES = True


class WaveSlotBook:
    """The held slots and box instants, and the search over them (module docstring). A mixin:
    the scheduler sets ``offsets_rad`` (per segment [rad], the half-wave clock's) and calls
    :meth:`_init_book`."""

    offsets_rad: np.ndarray

    def _init_book(
        self, downstream: np.ndarray, lane_sep: int, max_link_waves: int, max_checks: int,
        upstream: np.ndarray | None = None,
    ) -> None:
        """The empty book: ``downstream[seg]`` the box a segment ends at (-1: none), one
        vehicle per ``lane_sep`` crests on a lane, up to ``max_link_waves`` crests waited on
        a link, at most ``max_checks`` slots tried per search; ``upstream[seg]`` the box a
        segment starts at (-1: an entry segment), for :attr:`space_entries` (None: off)."""
        if lane_sep < 1:
            raise ValueError(f"lane_sep must be >= 1, got {lane_sep!r}")
        if max_link_waves < 0:
            raise ValueError(f"max_link_waves must be >= 0, got {max_link_waves!r}")
        self.lane_sep = int(lane_sep)
        self.max_link_waves = int(max_link_waves)
        self.max_checks = int(max_checks)
        self._downstream = np.asarray(downstream, dtype=np.int64)
        #: segments that start at a box (their order key is the box instant of entering)
        self._inner = (None if upstream is None
                       else np.asarray(upstream, dtype=np.int64) >= 0)
        #: :data:`SPACE_ENTRIES`
        self.space_entries = SPACE_ENTRIES
        #: the lane spacing along a segment entered from a box (:mod:`agent.safety.
        #: wave_link_spacing`; None: at the stop lines only). Set by the scheduler.
        self.link_spacing: LinkSpacing | None = None
        #: the segment a re-grant moves its vehicles on (they have entered it: their plans
        #: from the entry are past, so :meth:`_spaced_along` does not hold them to those)
        self.moving_segment: int | None = None
        #: segment -> (vehicle, hop) -> (order key, slot)
        self._lane: dict[int, dict[tuple[int, int], tuple[float, int]]] = {}
        #: (box, instant) -> (vehicle, hop)
        self._box: dict[tuple[int, int], tuple[int, int]] = {}
        #: (vehicle, hop) -> box instants it holds after its own (a slow crossing, :meth:`regrant`)
        self._extra: dict[tuple[int, int], int] = {}
        #: vehicle id -> its granted (segment, slot) sequence
        self.grants: dict[int, list[tuple[int, int]]] = {}
        #: vehicle id -> the nominal slot increments of its route (0 first)
        self._incs: dict[int, list[int]] = {}
        #: vehicle id -> the segments of its route
        self._segs: dict[int, list[int]] = {}
        #: vehicle id -> the hop of its route it is on (from :meth:`enter`)
        self._hop: dict[int, int] = {}

    def instant(self, segment: int, slot: int) -> int:
        """The box instant (crest count of the half-wave clock) at which slot ``slot`` of
        ``segment`` crosses its stop line."""
        return box_instant(float(self.offsets_rad[segment]), slot)

    @property
    def box_taken(self) -> set[tuple[int, int]]:
        """The held ``(box, instant)`` pairs."""
        return set(self._box)

    def slot_of(self, vehicle_id: int, segment: int) -> int | None:
        """The slot granted to the vehicle on ``segment`` at its current hop or the next visit
        of ``segment`` after it (a route may pass a segment twice; None if none)."""
        h = self._hop_on(int(vehicle_id), segment)
        return None if h is None else self.grants[int(vehicle_id)][h][1]

    def _hop_on(self, vid: int, segment: int) -> int | None:
        segs = self._segs.get(vid)
        if segs is None:
            return None
        start = self._hop.get(vid, 0)
        for h in range(start, len(segs)):
            if segs[h] == segment:
                return h if h < len(self.grants.get(vid, ())) else None
        return None

    def enter(self, vehicle_id: int, segment: int) -> None:
        """The vehicle entered ``segment``: its next hop (the entry segment is hop 0)."""
        vid = int(vehicle_id)
        segs = self._segs.get(vid)
        if segs is None:
            return
        h = 0 if vid not in self._hop else self._hop[vid] + 1
        while h < len(segs) and segs[h] != segment:  # never seen; stay on the route's count
            h += 1
        self._hop[vid] = min(h, len(segs) - 1)

    def ok(
        self, vehicle_id: int, segment: int, order: float, slot: int, extra: int = 0
    ) -> bool:
        """Whether ``slot`` on ``segment`` (entered with order key ``order``) keeps the lane
        rules (``lane_sep`` crests to every other vehicle, in order) and a free box instant
        (and the ``extra`` instants after it)."""
        sep = self.lane_sep
        spaced = (self.space_entries and self._inner is not None
                  and bool(self._inner[segment]))
        for (u, _h), (q_u, k_u) in self._lane.get(segment, {}).items():
            if u == vehicle_id:
                continue
            if q_u <= order:
                if k_u + sep > slot:
                    return False
            elif slot + sep > k_u:
                return False
            if spaced and abs(order - q_u) < sep:  # entering too close behind or ahead
                return False
        if not self._spaced_along(vehicle_id, segment, order, slot):
            return False
        b = int(self._downstream[segment])
        if b >= 0:
            at = self.instant(segment, slot)
            for i in range(extra + 1):
                holder = self._box.get((b, at + i))
                if holder is not None and holder[0] != vehicle_id:
                    return False
        return True

    def _spaced_along(self, vehicle_id: int, segment: int, order: float, slot: int) -> bool:
        """Whether ``slot`` on ``segment``, entered at box instant ``order``, keeps the lane's
        spacing all along the segment to every other vehicle granted it (:attr:`link_spacing`:
        both on their minimum-jerk plans between their entry and exit instants); True on an
        entry segment (its order key is no instant), on :attr:`moving_segment` or with no
        :attr:`link_spacing`."""
        spacing = self.link_spacing
        if spacing is None or self._inner is None or not bool(self._inner[segment]) \
                or segment == self.moving_segment:
            return True
        x = float(self.instant(segment, slot))
        if x <= order:
            return True  # never granted (an exit before the entry); the search goes on
        mine = (float(order), x)
        for (u, _h), (q_u, k_u) in self._lane.get(segment, {}).items():
            if u == vehicle_id or q_u == order:
                continue
            other = (float(q_u), float(self.instant(segment, k_u)))
            if other[1] <= other[0]:
                continue
            lead, follow = (other, mine) if q_u < order else (mine, other)
            if follow[0] > lead[1] or lead[0] > follow[1]:
                continue  # never on the segment together
            if not spacing.ok(segment, lead, follow):
                return False
        return True

    # ------------------------------------------------------------------ search
    def _search(
        self, vid: int, segs: list[int], incs: list[int], h0: int, lo: int, hi: int,
        order0: float, link_waves: int | None = None, extra0: int = 0,
    ) -> list[int] | None:
        """The lexicographically earliest slots of ``segs[h0:]``: hop ``h0`` in ``[lo, hi]``
        with order key ``order0`` (and ``extra0`` free box instants after its own), each next
        hop ``incs[h]`` to ``incs[h] + max_link_waves`` after the one before (depth first,
        backtracking, at most ``max_checks`` tries)."""
        seq: list[int] = []
        budget = [self.max_checks]
        extra = self.max_link_waves if link_waves is None else link_waves

        def dfs(h: int, a: int, b: int, order: float) -> bool:
            for k in range(a, b + 1):
                budget[0] -= 1
                if budget[0] < 0:
                    return False
                if not self.ok(vid, segs[h], order, k, extra0 if h == h0 else 0):
                    continue
                seq.append(k)
                if h == len(segs) - 1:
                    return True
                nxt = k + incs[h + 1]
                if dfs(h + 1, nxt, nxt + extra, float(self.instant(segs[h], k))):
                    return True
                seq.pop()
            return False

        return seq if dfs(h0, lo, hi, order0) else None

    def _least_cost(
        self, vid: int, segs: list[int], incs: list[int], lo: int, hi: int, order0: float,
        cost: float,
    ) -> list[int] | None:
        """The slots of the whole route whose entry shift (crests after ``lo``) plus ``cost``
        times the crests waited on its links is least, entry slot in ``[lo, hi]``: for each
        entry slot its lexicographically earliest completion (:meth:`_search`), the first of
        the least total kept (ties to the earlier entry slot); stops once the shift alone
        reaches the best total."""
        best: tuple[float, list[int]] | None = None
        for k in range(lo, hi + 1):
            if best is not None and k - lo >= best[0]:
                break
            slots = self._search(vid, segs, incs, 0, k, k, order0)
            if slots is None:
                continue
            waits = sum(b - a - i for a, b, i in zip(slots, slots[1:], incs[1:], strict=False))
            total = (k - lo) + cost * waits
            if best is None or total < best[0] - 1e-12:
                best = (total, slots)
        return None if best is None else best[1]

    def _take(
        self, vid: int, segs: list[int], slots: list[int], h0: int, order0: float,
        extra0: int = 0,
    ) -> None:
        grant = self.grants.get(vid, [])[:h0]
        for h in range(h0, len(segs)):
            seg, k = segs[h], slots[h - h0]
            order = order0 if h == h0 else float(self.instant(segs[h - 1], grant[-1][1]))
            self._lane.setdefault(seg, {})[(vid, h)] = (order, k)
            b, extra = int(self._downstream[seg]), extra0 if h == h0 else 0
            if extra:  # kept without a box too (an exit segment): regrant() reads it
                self._extra[(vid, h)] = extra
            for i in range(extra + 1 if b >= 0 else 0):
                self._box[(b, self.instant(seg, k) + i)] = (vid, h)
            grant.append((seg, k))
        self.grants[vid] = grant

    def _release_from(self, vid: int, h0: int) -> None:
        for h, (seg, k) in enumerate(self.grants.get(vid, [])):
            if h < h0:
                continue
            self._lane.get(seg, {}).pop((vid, h), None)
            b, at = int(self._downstream[seg]), self.instant(seg, k)
            for i in range(self._extra.pop((vid, h), 0) + 1):
                if b >= 0 and self._box.get((b, at + i)) == (vid, h):
                    del self._box[(b, at + i)]
        if vid in self.grants:
            self.grants[vid] = self.grants[vid][:h0]


__all__ = ["SPACE_ENTRIES", "WaveSlotBook"]
