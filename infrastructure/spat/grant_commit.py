"""A green once shown is kept (pure): the grant windows of this tick
(:func:`~infrastructure.spat.grant_windows.grant_windows`) merged with the windows the lights
were already showing green or amber.

Grants are held until released or revoked, but a release (a vehicle that missed its crest is
re-granted a later one, :meth:`~agent.safety.wave_slot_reservation.WaveSlotReservation.regrant`)
or a jump of the clock can move or remove the window a driver is already entering on. Human
drivers need that green to end as announced, through its amber. :func:`hold_committed`
therefore, for every group whose committed window (the one shown at the last tick) has not
ended:

* keeps it whole when the grants no longer give a window overlapping it (``kept``);
* otherwise shows the union of the two, except that a window already in its amber never turns
  green again: the fresh window's later instants become a window of their own, after the
  clearance of :func:`~infrastructure.spat.grant_windows.grant_windows`;
* drops every window of a conflicting group that overlaps a committed one (``suppressed``):
  those vehicles are automated and follow their grants, the lights show their movement red; a
  non-zero count means the scheduler gave a conflicting movement an instant a human driver may
  be using, and is reported as such.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

from infrastructure.spat.grant_windows import BoxClock, GrantTiming, GrantWindow, window_bounds
from infrastructure.spat.windows import IntersectionSignalSpec

__all__ = ["STRETCH_TOL_S", "CommitCounts", "current_windows", "hold_committed"]

STRETCH_TOL_S = 0.01
"""A committed window moved by less than this [s] (the clock's tick-to-tick drift, far below
the 0.1 s TimeMark) is not counted as stretched."""


@dataclass
class CommitCounts:
    """What :func:`hold_committed` changed, summed over calls."""

    kept: int = 0
    """Committed windows shown although the grants no longer give them."""
    stretched: int = 0
    """Ticks on which the fresh grants would have ended a committed window more than
    :data:`STRETCH_TOL_S` earlier than shown."""
    max_stretch_s: float = 0.0
    """The most by which they would have [s]."""
    suppressed: int = 0
    """Windows of conflicting groups dropped because they overlap a committed one."""


def _overlaps(a: GrantWindow, b: GrantWindow) -> bool:
    return max(a.green_start_s, b.green_start_s) < min(a.red_start_s, b.red_start_s)


def _shown(
    spec: IntersectionSignalSpec, timing: GrantTiming, clock: BoxClock, cw: GrantWindow,
    fresh: tuple[GrantWindow, ...], now_s: float, counts: CommitCounts,
) -> list[GrantWindow]:
    """The group's windows with the committed ``cw`` held."""
    hit = [w for w in fresh if _overlaps(w, cw)]
    rest = [w for w in fresh if not _overlaps(w, cw)]
    if not hit:
        counts.kept += 1
        return sorted([*rest, cw], key=lambda w: w.green_start_s)
    lo = min([cw, *hit], key=lambda w: w.green_start_s)
    hi = max([cw, *hit], key=lambda w: w.red_start_s)
    short = cw.red_start_s - max(w.red_start_s for w in hit)
    if short > STRETCH_TOL_S:
        counts.stretched += 1
        counts.max_stretch_s = max(counts.max_stretch_s, short)
    out = list(rest)
    if now_s < cw.amber_start_s or hi is cw:  # still green: the union
        out.append(GrantWindow(
            signal_group_id=cw.signal_group_id, first_instant=lo.first_instant,
            last_instant=hi.last_instant, green_start_s=min(cw.green_start_s, lo.green_start_s),
            amber_start_s=hi.amber_start_s, red_start_s=hi.red_start_s,
        ))
    else:  # in amber: it ends as shown; the later instants get a window of their own
        out.append(cw)
        first = max(cw.last_instant + 1, min(w.first_instant for w in hit))
        if first <= hi.last_instant:
            start, end = window_bounds(spec, timing, clock, cw.signal_group_id, first,
                                       hi.last_instant)
            # a red of at least S / v after the amber (the clock may have moved)
            start = max(start, cw.red_start_s + timing.occupancy_s)
            if end - timing.amber_s > start:
                out.append(GrantWindow(
                    signal_group_id=cw.signal_group_id, first_instant=first,
                    last_instant=hi.last_instant, green_start_s=start,
                    amber_start_s=end - timing.amber_s, red_start_s=end,
                ))
    return sorted(out, key=lambda w: w.green_start_s)


def hold_committed(
    spec: IntersectionSignalSpec,
    timing: GrantTiming,
    clock: BoxClock,
    windows: Mapping[int, tuple[GrantWindow, ...]],
    committed: Mapping[int, GrantWindow],
    now_s: float,
    counts: CommitCounts,
) -> dict[int, tuple[GrantWindow, ...]]:
    """``windows`` (per group, this tick's) with the ``committed`` windows (per group, shown
    green or amber at the last tick) held as the module docstring says; ``counts`` is
    updated."""
    out = {gid: tuple(ws) for gid, ws in windows.items()}
    live = {gid: cw for gid, cw in committed.items() if cw.red_start_s > now_s and gid in out}
    for gid, cw in live.items():
        out[gid] = tuple(_shown(spec, timing, clock, cw, out[gid], now_s, counts))
    for gid, cw in live.items():
        held = next(w for w in out[gid] if _overlaps(w, cw))
        for q in spec.group(gid).conflicting_groups:
            keep = tuple(w for w in out[q] if not _overlaps(w, held))
            counts.suppressed += len(out[q]) - len(keep)
            out[q] = keep
    return out


def current_windows(
    windows: Mapping[int, tuple[GrantWindow, ...]], now_s: float
) -> dict[int, GrantWindow]:
    """Per group, the window shown green or amber at ``now_s`` (groups showing red: absent)."""
    out = {}
    for gid, ws in windows.items():
        for w in ws:
            if w.green_start_s <= now_s < w.red_start_s:
                out[gid] = w
    return out
