"""The SPaT broadcaster's state, without Zenoh: its clocks (:class:`FeedClock`) and
:class:`SpatBroadcaster`, which turns the latest phase of every vehicle into one
:class:`wire.SpatWireMsg` per intersection each tick (see :mod:`infrastructure.spat.node`)."""

from __future__ import annotations

import logging
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any, Literal

from agent import wire
from agent.coordination.phase import order_parameter
from agent.wire.spat_model import FAILSAFE_STATUS, next_revision
from infrastructure.spat.build import build_spat, failsafe_spat
from infrastructure.spat.check import ConflictingGreensError, assert_no_conflicting_greens
from infrastructure.spat.windows import IntersectionSignalSpec, SpatTimingParams

LOG = logging.getLogger("kv2x.spat")
SpatWireMsg = wire.SpatWireMsg

# --------------------------------------------------------------------------------------------
# Clock
# --------------------------------------------------------------------------------------------


class FeedClock:
    """Two clocks of the broadcaster (see the module docstring, ``--clock``).

    :meth:`now_ns` is the *feed* time used for screening, latency compensation and the SPaT
    times: ``wall_ns()`` in ``wall`` mode; in ``sim`` mode the largest observed phase stamp (the
    wall clock until one is observed). :meth:`silence_ns` is the clock on which feed silence is
    measured: the feed time in ``wall`` mode, ``mono_ns()`` in ``sim`` mode (simulation time
    stops when the feed stops, so it cannot measure the silence)."""

    def __init__(
        self,
        mode: Literal["wall", "sim"] = "wall",
        wall_ns: Callable[[], int] = time.time_ns,
        mono_ns: Callable[[], int] = time.monotonic_ns,
    ) -> None:
        self.mode = mode
        self._wall_ns = wall_ns
        self._mono_ns = mono_ns
        self._stamp_ns: int | None = None

    def now_ns(self) -> int:
        if self.mode == "wall" or self._stamp_ns is None:
            return self._wall_ns()
        return self._stamp_ns

    def silence_ns(self, now_ns: int) -> int:
        """The silence clock, given the feed time ``now_ns`` just read."""
        return now_ns if self.mode == "wall" else self._mono_ns()

    def observe(self, stamp_ns: int) -> None:
        """A received stamp (sim mode: moves the feed time forward if later)."""
        if self.mode == "sim" and (self._stamp_ns is None or stamp_ns > self._stamp_ns):
            self._stamp_ns = stamp_ns


# --------------------------------------------------------------------------------------------
# Broadcaster state (no zenoh)
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class _Feed:
    r: float
    psi_rad: float
    n: int
    ok: bool
    reason: str


class SpatBroadcaster:
    """Mean field and SPaT messages from screened phases; usable without zenoh.

    Call :meth:`take_phases` with drained payloads, then :meth:`tick` once per period. Not
    locked: owned by the publishing loop's thread.
    """

    def __init__(
        self,
        specs: Sequence[IntersectionSignalSpec],
        timing: SpatTimingParams,
        *,
        feed_timeout_ns: int,
        max_skew_ns: int = 50_000_000,
        sender_id: str = "spat",
    ) -> None:
        if feed_timeout_ns <= 0:
            raise ValueError(f"feed_timeout_ns={feed_timeout_ns} must be > 0")
        self.specs = tuple(specs)
        self.timing = timing
        self.sender_id = wire.validate_id(sender_id, "sender id")
        self.feed_timeout_ns = feed_timeout_ns
        self.filter = wire.ReceiveFilter(max_age_ns=feed_timeout_ns, max_skew_ns=max_skew_ns)
        self.phases: dict[str, wire.PhaseMsg] = {}
        self.last_valid_ns: int | None = None
        """Silence clock when the last phase was accepted [ns]."""
        self.failsafe = True
        self.failsafe_reason = "no phase received yet"
        self.revision = {s.intersection_id: 0 for s in self.specs}
        self.seq = {s.intersection_id: 0 for s in self.specs}
        self.epoch = wire.new_epoch()
        self.counts: dict[str, int] = dict.fromkeys(
            ("ticks", "normal", "failsafe", "refused", "errors", "feed_lost", "feed_recovered"), 0
        )

    # ------------------------------------------------------------------ inputs
    def take_phases(
        self, items: Sequence[tuple[str, bytes]], now_ns: int, *, silence_ns: int | None = None
    ) -> int:
        """Screen payloads at feed time ``now_ns``; keep the latest accepted phase per vehicle.

        ``silence_ns`` (default ``now_ns``) is the time on the clock feed silence is measured
        on (:meth:`FeedClock.silence_ns`). Returns the number accepted."""
        accepted = 0
        for key, payload in items:
            msg = self.filter.accept(key, payload, now_ns)
            if not isinstance(msg, wire.PhaseMsg):
                continue
            accepted += 1
            old = self.phases.get(msg.vehicle_id)
            if old is None or msg.stamp_ns >= old.stamp_ns:
                self.phases[msg.vehicle_id] = msg
            self.last_valid_ns = now_ns if silence_ns is None else silence_ns
        return accepted

    def mean_field(self, now_ns: int) -> tuple[float, float, int]:
        """``(r, Psi wrapped to [0, 2pi), n)`` over the vehicles' phases moved to ``now_ns``.

        Phases older than the feed timeout (vehicles gone) are forgotten."""
        thetas = []
        for vid in list(self.phases):
            p = self.phases[vid]
            moved = wire.advance_phase(
                p.phase_rad,
                p.stamp_ns,
                now_ns,
                p.omega_rad_s,
                self.feed_timeout_ns,
                max_skew_ns=self.filter.max_skew_ns,
            )
            if moved is None:
                del self.phases[vid]
                continue
            thetas.append(moved)
        r, psi = order_parameter(thetas)
        return r, wire.wrap_phase(psi), len(thetas)

    def _feed(self, now_ns: int, silence_ns: int) -> _Feed:
        r, psi, n = self.mean_field(now_ns)
        if self.last_valid_ns is None:
            return _Feed(r, psi, n, False, "no phase received yet")
        silent_ns = silence_ns - self.last_valid_ns
        if n == 0 or silent_ns > self.feed_timeout_ns:
            return _Feed(
                r,
                psi,
                n,
                False,
                f"no valid phase for {silent_ns / 1e6:.0f} ms "
                f"(limit {self.feed_timeout_ns / 1e6:.0f} ms)",
            )
        if r < self.timing.min_coherence:
            return _Feed(
                r,
                psi,
                n,
                False,
                f"coherence r={r:.3f} below min_coherence={self.timing.min_coherence} "
                f"over {n} vehicles",
            )
        return _Feed(r, psi, n, True, "")

    # ------------------------------------------------------------------ output
    def tick(self, now_ns: int, *, silence_ns: int | None = None) -> list[SpatWireMsg]:
        """One message per intersection for feed time ``now_ns`` (checked; failsafe if needed).

        ``silence_ns`` as in :meth:`take_phases`."""
        self.counts["ticks"] += 1
        feed = self._feed(now_ns, now_ns if silence_ns is None else silence_ns)
        if feed.ok and self.failsafe:
            self.counts["feed_recovered"] += 1
            LOG.info(
                "phase feed recovered: r=%.3f Psi=%.3f rad over %d vehicles; broadcasting SPaT",
                feed.r,
                feed.psi_rad,
                feed.n,
            )
            self._bump_revisions()
        elif not feed.ok and (not self.failsafe or self.counts["ticks"] == 1):
            if not self.failsafe:
                self.counts["feed_lost"] += 1
                self._bump_revisions()
            LOG.warning("phase feed lost: %s; broadcasting flashing-red failsafe", feed.reason)
        self.failsafe = not feed.ok
        if not feed.ok:
            self.failsafe_reason = feed.reason
        now_s = now_ns * 1e-9
        out = []
        for spec in self.specs:
            iid = spec.intersection_id
            rev = self.revision[iid]
            failsafe = True
            msg = failsafe_spat([spec], now_s, rev)
            if feed.ok:
                try:
                    candidate = build_spat([spec], self.timing, feed.psi_rad, feed.r, now_s, rev)
                    assert_no_conflicting_greens(candidate, [spec])
                except ConflictingGreensError as exc:
                    self.counts["refused"] += 1
                    LOG.error("%s: refusing SPaT with conflicting greens (%s); failsafe", iid, exc)
                except Exception:  # the loop must keep broadcasting (the failsafe)
                    self.counts["errors"] += 1
                    LOG.exception("%s: SPaT derivation failed; failsafe", iid)
                else:
                    msg = candidate
                    failsafe = candidate.intersections[0].status == FAILSAFE_STATUS
            self.counts["failsafe" if failsafe else "normal"] += 1
            out.append(
                SpatWireMsg(
                    sender_id=self.sender_id,
                    epoch=self.epoch,
                    seq=self.seq[iid],
                    stamp_ns=now_ns,
                    intersection_id=iid,
                    failsafe=failsafe,
                    coherence_r=feed.r,
                    mean_phase_rad=feed.psi_rad,
                    n_phases=feed.n,
                    spat=msg,
                )
            )
            self.seq[iid] += 1
        return out

    def _bump_revisions(self) -> None:
        for iid in self.revision:
            self.revision[iid] = next_revision(self.revision[iid])

    def report(self) -> dict[str, Any]:
        """Counters for the process report."""
        return {
            "counts": dict(self.counts),
            "phase_rx": self.filter.summary(),
            "rx_drops_by_stream": {"phase": self.filter.stream_drops()},
            "failsafe": self.failsafe,
            "failsafe_reason": self.failsafe_reason if self.failsafe else None,
            "vehicles": len(self.phases),
        }
