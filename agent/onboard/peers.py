"""The agent's view of its peers: which phases enter the mean field (:class:`PeerSelection`,
``--topology``), the store of received phases (:class:`PeerStore`: latest per peer and the
lockstep ones by step, the barrier's missing list) and latency compensation of a peer phase.
No zenoh; the control loop feeds it screened messages."""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass

from agent import wire
from agent.design.network_design import Design

__all__ = [
    "EXIT_ID", "HISTORY_STEPS", "PeerSelection", "PeerStore", "next_intersection_id",
    "peer_phase",
]

EXIT_ID = "exit"
"""Intersection id in the phase key of a vehicle on an exit segment."""
HISTORY_STEPS = 4
"""Lockstep phases kept per peer (the last steps)."""


def next_intersection_id(dsg: Design, seg: int) -> str:
    """Id of the intersection segment ``seg`` leads to (:data:`EXIT_ID` on an exit segment)."""
    down = dsg.network.segments[seg].downstream
    return dsg.network.intersections[down].id if down >= 0 else EXIT_ID


def peer_phase(msg: wire.PhaseMsg, now_ns: int, unwrapped: bool = False) -> float:
    """A peer's phase moved to ``now_ns`` along its own rate (forwards over latency, backwards
    for a phase stamped ahead) [rad]; wrapped to [0, 2pi) unless ``unwrapped``."""
    base = msg.phase_unwrapped_rad if unwrapped else msg.phase_rad
    assert base is not None
    moved = base + msg.omega_rad_s * ((now_ns - msg.stamp_ns) * 1e-9)
    return moved if unwrapped else wire.wrap_phase(moved)


@dataclass(frozen=True)
class PeerSelection:
    """Which received peer phases enter the mean field (``--topology``).

    ``all``: every peer; ``radius:R``: peers within R metres (Euclidean, from ``x_m``/``y_m``);
    ``knn:K``: the K nearest peers (ties by id); ``corridor``: peers on the same road segment or
    approaching the same next intersection; ``aggregate``: no peer phase enters the mean field,
    which comes from the roadside aggregates of every intersection (see
    :class:`agent.onboard.aggregate.AggregateView`). Peers without a position are not selected by
    the
    distance rules. The spacing reset always sees every peer on the own segment (they are the
    vehicles ahead in the lane), whatever the topology.
    """

    kind: str = "all"
    value: float = 0.0

    @classmethod
    def parse(cls, spec: str) -> PeerSelection:
        """Parse ``all``, ``radius:R`` (R > 0 [m]), ``knn:K`` (K >= 1), ``corridor`` or
        ``aggregate``."""
        name, _, arg = spec.partition(":")
        if name in ("all", "corridor", "aggregate") and not arg:
            return cls(name)
        try:
            val = float(arg)
        except ValueError:
            val = math.nan
        if name == "radius" and val > 0:
            return cls(name, val)
        if name == "knn" and val >= 1 and val == int(val):
            return cls(name, val)
        raise ValueError(
            f"topology {spec!r} is not one of all, radius:R (R > 0), knn:K (K >= 1), corridor,"
            " aggregate"
        )

    def __str__(self) -> str:
        if self.kind == "radius":
            return f"radius:{self.value:g}"
        if self.kind == "knn":
            return f"knn:{int(self.value)}"
        return self.kind

    def select(self, own: wire.PhaseMsg, peers: Sequence[wire.PhaseMsg]) -> set[str]:
        """Ids of the selected peers among ``peers``."""
        if self.kind == "all":
            return {p.vehicle_id for p in peers}
        if self.kind == "aggregate":
            return set()
        if self.kind == "corridor":
            return {
                p.vehicle_id for p in peers
                if p.segment_id == own.segment_id
                or (p.intersection_id == own.intersection_id and own.intersection_id != EXIT_ID)
            }
        if own.x_m is None or own.y_m is None:
            return set()
        dist = [
            (math.hypot(p.x_m - own.x_m, p.y_m - own.y_m), p.vehicle_id)
            for p in peers
            if p.x_m is not None and p.y_m is not None
        ]
        if self.kind == "radius":
            return {vid for d, vid in dist if d <= self.value}
        return {vid for _, vid in sorted(dist)[: int(self.value)]}


class PeerStore:
    """Received peer phases: the latest per peer (:attr:`peers`) and the last
    :data:`HISTORY_STEPS` lockstep ones by step (:attr:`steps`).

    A phase is *fresh* at ``now_ns`` while it is at most ``max_age_ns`` old and at most
    ``max_skew_ns`` ahead (the receive filter's limits).
    """

    def __init__(self, own_id: str, max_age_ns: int, max_skew_ns: int) -> None:
        self.own_id = own_id
        self.max_age_ns = max_age_ns
        self.max_skew_ns = max_skew_ns
        self.peers: dict[str, wire.PhaseMsg] = {}
        """Latest accepted phase per peer."""
        self.steps: dict[str, dict[int, wire.PhaseMsg]] = {}
        """The last few lockstep phases per peer, by step."""

    def take(self, msg: wire.PhaseMsg) -> None:
        """Keep a screened peer phase (the own vehicle's are ignored)."""
        if msg.vehicle_id == self.own_id:
            return
        old = self.peers.get(msg.vehicle_id)
        if old is None or msg.stamp_ns >= old.stamp_ns:
            self.peers[msg.vehicle_id] = msg
        if msg.step is not None:
            hist = self.steps.setdefault(msg.vehicle_id, {})
            hist[msg.step] = msg
            if len(hist) > HISTORY_STEPS:
                del hist[min(hist)]

    def fresh(self, msg: wire.PhaseMsg, now_ns: int) -> bool:
        """``msg`` is neither too old nor too far ahead at ``now_ns``."""
        age_ns = now_ns - msg.stamp_ns
        return age_ns <= self.max_age_ns and -age_ns <= self.max_skew_ns

    def for_step(self, pid: str, step: int, now_ns: int) -> wire.PhaseMsg | None:
        """The peer's phase for ``step`` if held, else its latest fresh one (None if stale)."""
        exact = self.steps.get(pid, {}).get(step)
        if exact is not None:
            return exact
        p = self.peers.get(pid)
        if p is None or not self.fresh(p, now_ns):
            return None  # left the network or silent for too long
        return p

    def missing(self, active_ids: Iterable[str], step: int) -> list[str]:
        """Peers of ``active_ids`` whose phase for ``step`` (or later) is not in yet: what the
        lockstep barrier still waits for."""
        out = []
        for pid in active_ids:
            if pid == self.own_id:
                continue
            hist = self.steps.get(pid)
            if not hist or max(hist) < step:
                out.append(pid)
        return out

    def complete(self, active_ids: Iterable[str], step: int) -> bool:
        """True when no peer of ``active_ids`` is :meth:`missing` (stops at the first one:
        the barrier asks after every arrival)."""
        own, steps = self.own_id, self.steps
        for pid in active_ids:
            if pid != own:
                hist = steps.get(pid)
                if not hist or max(hist) < step:
                    return False
        return True

    def count_at(self, intersection_id: str, step: int) -> int:
        """Peers whose phase of ``step`` approaches ``intersection_id``."""
        return sum(
            1 for pid, h in self.steps.items()
            if pid != self.own_id and (m := h.get(step)) is not None
            and m.intersection_id == intersection_id
        )
