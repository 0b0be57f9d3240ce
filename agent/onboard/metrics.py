"""Latency samples of the agent (bounded) and their quantiles for the report; the counters of
its Zenoh loop (:class:`LoopCounters`)."""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

__all__ = ["MAX_SAMPLES", "LoopCounters", "Samples", "percentile", "quantiles_ms"]

MAX_SAMPLES = 200_000
"""Samples kept per series (later ones are not recorded)."""


def percentile(ordered: Sequence[float], q: float) -> float:
    """The ``q``-th percentile (0..100) of the ascending ``ordered``, interpolated linearly
    between the two nearest ranks: ``numpy.percentile``'s default method, to the bit (the same
    virtual index ``q / 100 * (n - 1)`` and the same two-sided interpolation). Pure Python:
    ``numpy.percentile`` imports ``numpy.ma`` (about 1 MB and 30 ms more for every agent at its
    report)."""
    if not ordered:
        raise ValueError("percentile of no samples")
    if not 0.0 <= q <= 100.0:
        raise ValueError(f"percentile q={q} must be in [0, 100]")
    last = len(ordered) - 1
    virtual = (q / 100.0) * last
    lo = min(max(math.floor(virtual), 0), last)
    hi = min(lo + 1, last)
    t = virtual - lo
    a, b = ordered[lo], ordered[hi]
    d = b - a
    return b - d * (1.0 - t) if t >= 0.5 else a + d * t


def quantiles_ms(samples_ns: Sequence[int]) -> dict[str, float | int]:
    """Count, p50, p90, p99 and max of ``samples_ns`` in milliseconds (``{"n": 0}`` if none)."""
    if not samples_ns:
        return {"n": 0}
    a = sorted(x / 1e6 for x in samples_ns)
    return {
        "n": len(a),
        "p50": round(percentile(a, 50), 4),
        "p90": round(percentile(a, 90), 4),
        "p99": round(percentile(a, 99), 4),
        "max": round(a[-1], 4),
    }


class Samples(list[int]):
    """A series of durations [ns], at most :data:`MAX_SAMPLES` long."""

    def add(self, value_ns: int) -> None:
        """Record ``value_ns`` unless the series is full."""
        if len(self) < MAX_SAMPLES:
            self.append(value_ns)

    def quantiles_ms(self) -> dict[str, float | int]:
        """:func:`quantiles_ms` of the series."""
        return quantiles_ms(self)


@dataclass
class LoopCounters:
    """What the agent's Zenoh loop (:mod:`agent.onboard.node`) counts: the lockstep barrier,
    the link to the router and the loop's latency."""

    barrier_waits: int = 0
    barrier_misses: int = 0
    router_losses: int = 0
    """Times the link to the router was lost (lockstep paused: no states arrive)."""
    reconnects: int = 0
    outage_s: float = 0.0
    """Wall time without a router [s]."""
    loop_ns: Samples = field(default_factory=Samples)
    """State taken to command published, barrier wait included [ns]."""
    cpu_start_s: float | None = None
    """Process CPU time (user + system, all threads) when the first step began [s]: imports,
    session, subscriptions, design check."""
    cpu_steps_s: float = 0.0
    """Process CPU time from the first step's start to the last step's end [s]: the steps, the
    waits between them and whatever the Zenoh threads did meanwhile."""
    thread_start_s: float = 0.0
    thread_steps_s: float = 0.0
    """CPU time of the loop's own thread over the same span [s] (the rest of
    :attr:`cpu_steps_s` is Zenoh's threads: transport and the inboxes' callbacks)."""

    def step_began(self) -> None:
        """Mark the start of a step (the first one starts the CPU accounting)."""
        if self.cpu_start_s is None:
            self.cpu_start_s = time.process_time()
            self.thread_start_s = time.thread_time()

    def step_ended(self) -> None:
        """Mark the end of a step (the CPU accounting runs to the last one)."""
        if self.cpu_start_s is not None:
            self.cpu_steps_s = time.process_time() - self.cpu_start_s
            self.thread_steps_s = time.thread_time() - self.thread_start_s

    def cpu_report(self, steps: int) -> dict[str, Any]:
        """The CPU accounting for the report: start-up CPU [s], CPU per step [ms] (process
        and loop thread) over the steps run."""
        per = 1e3 / steps if steps else float("nan")
        return {
            "cpu_start_s": None if self.cpu_start_s is None else round(self.cpu_start_s, 4),
            "cpu_steps_s": round(self.cpu_steps_s, 4),
            "cpu_ms_per_step": round(self.cpu_steps_s * per, 4) if steps else None,
            "loop_thread_cpu_ms_per_step": round(self.thread_steps_s * per, 4) if steps else None,
        }
