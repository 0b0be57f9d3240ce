"""The safety check of a SPaT message: no two conflicting groups green or amber at once
(:func:`conflicting_green_pairs`, :func:`assert_no_conflicting_greens`). Pure."""

from __future__ import annotations

import math
from collections.abc import Sequence

from agent.wire.spat_model import (
    PROCEED_STATES,
    TIME_MARK_UNKNOWN,
    IntersectionState,
    MovementPhaseState,
    MovementState,
    SpatMessage,
)
from infrastructure.spat.frozen_model import _Frozen
from infrastructure.spat.windows import IntersectionSignalSpec

# --------------------------------------------------------------------------- safety check


class ConflictFinding(_Frozen):
    """Two conflicting groups announced in proceed states over the same interval.

    Times are seconds relative to the intersection's ``moy``/``time_stamp``."""

    intersection_id: int
    signal_group_a: int
    signal_group_b: int
    state_a: MovementPhaseState
    state_b: MovementPhaseState
    from_s: float
    to_s: float


class ConflictingGreensError(AssertionError):
    """Raised by :func:`assert_no_conflicting_greens`."""


def _message_tenths(ist: IntersectionState, msg: SpatMessage) -> int | None:
    moy = ist.moy if ist.moy is not None else msg.moy
    if moy is None or ist.time_stamp is None:
        return None
    return (moy % 60) * 600 + min(ist.time_stamp, 59999) // 100


def _relative_tenths(mark: int | None, now_tenths: int) -> float | None:
    """TimeMark relative to the message time [0.1 s] in [-18000, 18000); None if absent."""
    if mark is None:
        return None
    if mark == TIME_MARK_UNKNOWN:
        return math.inf
    return float((mark - now_tenths + 18000) % 36000 - 18000)


def _intervals(
    ms: MovementState, now_tenths: int | None, conservative: bool
) -> list[tuple[float, float, MovementPhaseState]]:
    """Announced ``[from, to)`` of each event [0.1 s from message time]."""
    out: list[tuple[float, float, MovementPhaseState]] = []
    prev_min = prev_likely = 0.0
    for i, ev in enumerate(ms.state_time_speed):
        t = ev.timing
        if now_tenths is None or t is None:
            end_likely = end_min = end_max = math.inf
        else:
            end_min = float(_relative_tenths(t.min_end_time, now_tenths) or 0.0)
            lik = _relative_tenths(t.likely_time, now_tenths)
            end_likely = end_min if lik is None else lik
            mx = _relative_tenths(t.max_end_time, now_tenths)
            end_max = end_likely if mx is None else mx
        if conservative:
            start = 0.0 if i == 0 else prev_min
            out.append((start, end_max, ev.event_state))
        else:
            start = 0.0 if i == 0 else prev_likely
            out.append((start, end_likely, ev.event_state))
        prev_min, prev_likely = end_min, end_likely
        if math.isinf(end_likely) and not conservative:
            break
    return out


def conflicting_green_pairs(
    msg: SpatMessage,
    specs: Sequence[IntersectionSignalSpec],
    *,
    conservative: bool = False,
    proceed_states: frozenset[MovementPhaseState] = PROCEED_STATES,
) -> list[ConflictFinding]:
    """Every interval (now or announced) in which two conflicting groups may both proceed.

    Intervals run from the previous event's likely end (``conservative``: earliest end) to
    this event's likely end (``conservative``: latest end); unknown ends extend to infinity.
    Intersections are matched to ``specs`` by J2735 id; unknown ones are skipped."""
    by_id = {s.j2735_id: s for s in specs}
    findings: list[ConflictFinding] = []
    for ist in msg.intersections:
        spec = by_id.get(ist.id.id)
        if spec is None:
            continue
        now_tenths = _message_tenths(ist, msg)
        ivs = {
            ms.signal_group: [
                iv for iv in _intervals(ms, now_tenths, conservative) if iv[2] in proceed_states
            ]
            for ms in ist.states
        }
        for g in spec.signal_groups:
            for c in g.conflicting_groups:
                if c <= g.signal_group_id or g.signal_group_id not in ivs or c not in ivs:
                    continue
                for a0, a1, sa in ivs[g.signal_group_id]:
                    for b0, b1, sb in ivs[c]:
                        lo, hi = max(a0, b0), min(a1, b1)
                        if lo < hi:
                            findings.append(
                                ConflictFinding(
                                    intersection_id=ist.id.id,
                                    signal_group_a=g.signal_group_id,
                                    signal_group_b=c,
                                    state_a=sa,
                                    state_b=sb,
                                    from_s=lo / 10.0,
                                    to_s=hi / 10.0,
                                )
                            )
    return findings


def assert_no_conflicting_greens(
    msg: SpatMessage, specs: Sequence[IntersectionSignalSpec], *, conservative: bool = False
) -> None:
    """Raise :class:`ConflictingGreensError` listing every conflict found."""
    found = conflicting_green_pairs(msg, specs, conservative=conservative)
    if found:
        lines = "; ".join(
            f"intersection {f.intersection_id}: groups {f.signal_group_a} ({f.state_a}) and "
            f"{f.signal_group_b} ({f.state_b}) from {f.from_s:+.1f} s to {f.to_s:+.1f} s"
            for f in found
        )
        raise ConflictingGreensError(lines)
