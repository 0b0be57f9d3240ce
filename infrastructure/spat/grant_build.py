"""SPaT messages that follow the slot grants (:mod:`infrastructure.spat.grant_windows`): the
message of one instant (:func:`build_grant_spat`, pure) and :class:`GrantSpatBroadcaster`, the
broadcaster's state for ``kuramoto-slots`` without Zenoh: each tick one checked
:class:`wire.SpatWireMsg` per intersection, re-checked by the audit
(:class:`~infrastructure.spat.audit.SpatAudit`) as a receiver would.

Times: the clock's seconds (the simulation time in-process) plus ``utc_offset_s`` are the UTC
seconds of the TimeMarks (as the ``sim`` clock of ``kv2x spat`` reads simulation time as
seconds after the Unix epoch).
"""

from __future__ import annotations

import dataclasses
import logging
import math
from collections.abc import Mapping, Sequence
from typing import Any

from agent import wire
from agent.wire.spat_model import (
    FAILSAFE_STATUS,
    NORMAL_STATUS,
    IntersectionState,
    SpatMessage,
    dsecond,
    minute_of_year,
)
from infrastructure.spat.audit import SpatAudit
from infrastructure.spat.build import _intersection_state, failsafe_spat, movement_state
from infrastructure.spat.check import ConflictingGreensError, assert_no_conflicting_greens
from infrastructure.spat.grant_commit import CommitCounts, current_windows, hold_committed
from infrastructure.spat.grant_windows import (
    BoxClock,
    GrantTiming,
    GrantWindow,
    check_disjoint,
    grant_events,
    grant_schedule,
    grant_windows,
)
from infrastructure.spat.windows import IntersectionSignalSpec, ScheduledEvent

LOG = logging.getLogger("kv2x.spat")

__all__ = ["GrantSpatBroadcaster", "build_grant_spat"]


def build_grant_spat(
    specs: Sequence[IntersectionSignalSpec],
    timing: GrantTiming,
    held: Mapping[str, Mapping[int, int]],
    clock: Mapping[str, BoxClock],
    now_s: float,
    revision: int,
    *,
    utc_offset_s: float = 0.0,
) -> SpatMessage:
    """SPaT of every intersection of ``specs`` at ``now_s`` from its held instants
    (``held[intersection_id]``: instant -> signal group; missing: none held) on its clock
    (``clock[intersection_id]``; missing: the failsafe for that intersection)."""
    utc = now_s + utc_offset_s
    out: list[IntersectionState] = []
    for spec in specs:
        iid = spec.intersection_id
        if iid not in clock:
            out.extend(failsafe_spat([spec], utc, revision).intersections)
            continue
        sched = grant_schedule(spec, timing, held.get(iid, {}), clock[iid], now_s)
        out.extend(_spat_of(spec, sched, now_s, utc_offset_s, revision).intersections)
    return SpatMessage(moy=minute_of_year(utc), intersections=tuple(out))


def _spat_of(
    spec: IntersectionSignalSpec, sched: Mapping[int, Sequence[ScheduledEvent]], now_s: float,
    utc_offset_s: float, revision: int = 0,
) -> SpatMessage:
    """The message of one intersection from its schedule."""
    utc = now_s + utc_offset_s
    moy, ts = minute_of_year(utc), dsecond(utc)
    states = tuple(
        movement_state(sched[g.signal_group_id], g.approach, None, utc_offset_s)
        for g in spec.signal_groups
    )
    return SpatMessage(
        moy=moy,
        intersections=(_intersection_state(spec, revision, NORMAL_STATUS, moy, ts, states),),
    )


class GrantSpatBroadcaster:
    """Grant-derived SPaT of every intersection, one :class:`wire.SpatWireMsg` each per tick.

    A green or amber already shown is held to its end (:func:`hold_committed`, counted in
    ``commit``). Each candidate message is checked (:func:`assert_no_conflicting_greens`); one
    that fails, or whose derivation raises, is refused (counted) and replaced by the
    flashing-red failsafe, as :class:`~infrastructure.spat.broadcast.SpatBroadcaster` does.
    Every published payload is encoded, decoded again and counted by a :class:`SpatAudit`
    (``audit``)."""

    def __init__(
        self,
        specs: Sequence[IntersectionSignalSpec],
        timing: GrantTiming,
        *,
        network: str = "grid",
        sender_id: str = "spat",
        utc_offset_s: float = 0.0,
    ) -> None:
        if not math.isfinite(utc_offset_s):
            raise ValueError(f"utc_offset_s={utc_offset_s!r} must be finite")
        self.specs = tuple(specs)
        self.timing = timing
        self.network = wire.validate_id(network, "network")
        self.sender_id = wire.validate_id(sender_id, "sender id")
        self.utc_offset_s = float(utc_offset_s)
        self.epoch = wire.new_epoch()
        self.seq = {s.intersection_id: 0 for s in self.specs}
        self.audit = SpatAudit(self.specs)
        self.counts: dict[str, int] = dict.fromkeys(
            ("ticks", "normal", "failsafe", "refused", "errors"), 0
        )
        self.first_error: str | None = None
        #: intersection id -> signal group -> the events of the last normal message
        self.last_schedule: dict[str, dict[int, tuple[ScheduledEvent, ...]]] = {}
        #: intersection id -> signal group -> the window shown green or amber at the last tick
        self.committed: dict[str, dict[int, GrantWindow]] = {}
        self.commit = CommitCounts()

    def tick(
        self,
        now_s: float,
        held: Mapping[str, Mapping[int, int]],
        clock: Mapping[str, BoxClock],
        *,
        coherence_r: float = 1.0,
    ) -> list[wire.SpatWireMsg]:
        """The checked, audited messages of every intersection at ``now_s`` (clock seconds)."""
        self.counts["ticks"] += 1
        utc = now_s + self.utc_offset_s
        stamp_ns = max(0, int(round(utc * 1e9)))
        out = []
        for spec in self.specs:
            iid = spec.intersection_id
            msg = failsafe_spat([spec], utc, 0)
            psi = 0.0
            if iid in clock:
                c = clock[iid]
                psi = c.psi_ref_rad + c.omega_rad_s * (now_s - c.t_ref_s)
                try:
                    sched, shown = self._schedule(spec, held.get(iid, {}), c, now_s)
                    cand = _spat_of(spec, sched, now_s, self.utc_offset_s)
                    assert_no_conflicting_greens(cand, [spec])
                except ConflictingGreensError as exc:
                    self.counts["refused"] += 1
                    self._note(f"{iid} at {now_s:.2f} s: refused, conflicting greens ({exc})")
                except Exception as exc:  # the loop keeps broadcasting (the failsafe)
                    self.counts["errors"] += 1
                    self._note(f"{iid} at {now_s:.2f} s: derivation failed: {exc}")
                else:
                    msg = cand
                    self.last_schedule[iid] = sched
                    self.committed[iid] = current_windows(shown, now_s)
            if msg.intersections[0].status == FAILSAFE_STATUS:
                self.committed.pop(iid, None)  # flashing red: nothing shown is held
            failsafe = msg.intersections[0].status == FAILSAFE_STATUS
            self.counts["failsafe" if failsafe else "normal"] += 1
            wmsg = wire.SpatWireMsg(
                sender_id=self.sender_id, epoch=self.epoch, seq=self.seq[iid],
                stamp_ns=stamp_ns, intersection_id=iid, failsafe=failsafe,
                coherence_r=min(1.0, max(0.0, coherence_r)),
                mean_phase_rad=wire.wrap_phase(psi), n_phases=0, spat=msg,
            )
            self.seq[iid] += 1
            self.audit.record(wire.spat_key(self.network, iid), wire.encode(wmsg))
            out.append(wmsg)
        return out

    def _schedule(
        self, spec: IntersectionSignalSpec, held: Mapping[int, int], clock: BoxClock,
        now_s: float,
    ) -> tuple[dict[int, tuple[ScheduledEvent, ...]], dict[int, tuple[GrantWindow, ...]]]:
        """The events of every group and the windows shown (the committed ones held)."""
        wins = grant_windows(spec, self.timing, held, clock)
        committed = self.committed.get(spec.intersection_id, {})
        if committed:
            wins = hold_committed(spec, self.timing, clock, wins, committed, now_s, self.commit)
            check_disjoint(spec, wins)
        sched = {
            g.signal_group_id: grant_events(
                spec, self.timing, held, clock, g.signal_group_id, wins[g.signal_group_id], now_s
            )
            for g in spec.signal_groups
        }
        return sched, wins

    def _note(self, text: str) -> None:
        LOG.error("grant SPaT %s; failsafe", text)
        if self.first_error is None:
            self.first_error = text

    def report(self) -> dict[str, Any]:
        """Counters and the audit (JSON-ready)."""
        return {"counts": dict(self.counts), "first_error": self.first_error,
                "commit": dataclasses.asdict(self.commit), "audit": self.audit.report()}
