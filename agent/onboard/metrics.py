"""Latency samples of the agent (bounded) and their quantiles for the report; the counters of
its Zenoh loop (:class:`LoopCounters`)."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

__all__ = ["MAX_SAMPLES", "LoopCounters", "Samples", "quantiles_ms"]

MAX_SAMPLES = 200_000
"""Samples kept per series (later ones are not recorded)."""


def quantiles_ms(samples_ns: Sequence[int]) -> dict[str, float | int]:
    """Count, p50, p90, p99 and max of ``samples_ns`` in milliseconds (``{"n": 0}`` if none)."""
    if not samples_ns:
        return {"n": 0}
    a = np.asarray(samples_ns, dtype=np.float64) / 1e6
    return {
        "n": int(a.size),
        "p50": round(float(np.percentile(a, 50)), 4),
        "p90": round(float(np.percentile(a, 90)), 4),
        "p99": round(float(np.percentile(a, 99)), 4),
        "max": round(float(a.max()), 4),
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
