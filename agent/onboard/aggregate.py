"""``--topology aggregate``: the agent's side of roadside aggregation
(:mod:`infrastructure.roadside.aggregator`).

The agent subscribes to ``aggregate/*`` (one message per intersection and step, whatever the
number of vehicles) and to the phase keys of the intersections around it
(:meth:`AggregateView.local_intersections`). The barrier of step ``k`` waits for every
intersection's aggregate of ``k``, as many phases at the own intersection as its aggregate
counts and the leader's phase (:meth:`AggregateView.missing`); the mean field is the sum over
all intersections, own phase included, which is the paper's all-to-all mean field
(:meth:`AggregateView.mean_field`). No zenoh.
"""

from __future__ import annotations

import numpy as np

from agent import wire
from agent.coordination.communication import mean_field_from_sums
from agent.design.network_design import Design
from agent.onboard.metrics import Samples
from agent.onboard.peers import EXIT_ID, HISTORY_STEPS, PeerStore, next_intersection_id

__all__ = ["AggregateView"]


class AggregateView:
    """Accepted aggregates of the last steps, the aggregator's presence and the counters."""

    def __init__(self, dsg: Design, aggregator_id: str) -> None:
        self.dsg = dsg
        self.aggregator_id = aggregator_id
        self.seg_index = {s.id: s.index for s in dsg.network.segments}
        self.ids: tuple[str, ...] = (*(i.id for i in dsg.network.intersections), EXIT_ID)
        """Intersections (and the exit pseudo-intersection) with one aggregate per step."""
        self.by_step: dict[int, dict[str, wire.AggregateMsg]] = {}
        """Accepted aggregates by step and intersection (the last few steps)."""
        self.misses = 0
        """Steps computed without every intersection's aggregate (coupling off: open loop)."""
        self.incomplete = 0
        """Steps whose aggregates the aggregator published at its deadline (a phase missing)."""
        self.foreign = 0
        """Aggregates of another sender (or without a step), dropped."""
        self.alive = True
        """The aggregator's liveliness token is there; without it the barrier does not wait
        for aggregates (they cannot come) and the step runs open loop."""
        self.losses = 0
        """Times the aggregator's token disappeared."""
        self.latency = Samples()
        """Aggregate publish (aggregator's wall clock) to the control loop taking it [ns]."""
        down: dict[str, set[str]] = {i: set() for i in self.ids}
        for sg in dsg.network.segments:
            if sg.upstream >= 0:
                up_id = dsg.network.intersections[sg.upstream].id
                down[up_id].add(next_intersection_id(dsg, sg.index))
        self._down = {k: frozenset(v) for k, v in down.items()}

    def take(self, msg: wire.AggregateMsg, rx_wall_ns: int | None = None) -> None:
        """Keep a screened aggregate of the own aggregator (others count as foreign)."""
        if rx_wall_ns is not None and msg.wall_ns is not None:
            self.latency.add(rx_wall_ns - msg.wall_ns)
        if msg.sender_id != self.aggregator_id or msg.step is None:
            self.foreign += 1
            return
        self.by_step.setdefault(msg.step, {})[msg.intersection_id] = msg
        while len(self.by_step) > HISTORY_STEPS:
            del self.by_step[min(self.by_step)]

    def local_intersections(self, segment_id: str | None) -> frozenset[str]:
        """Intersections whose phase keys (``phase/<I>/*``) the agent subscribes to for the
        local terms (spacing reset, leader's phase and plan).

        On a segment towards ``I``: ``I`` (the vehicles ahead in the lane), the intersections
        after ``I`` (a leader on the next segment publishes there) and the ones after those,
        so that after the next segment change the keys needed are already subscribed. Before
        the vehicle enters (``None``): the intersections of every entry segment and the ones
        after them. The set depends on the road graph only, not on the number of vehicles.
        """
        if segment_id is None:
            first = {next_intersection_id(self.dsg, e) for e in self.dsg.network.entries}
            return frozenset(first.union(*(self._down[i] for i in first)))
        nxt = next_intersection_id(self.dsg, self.seg_index[segment_id])
        one = self._down[nxt]
        return frozenset({nxt, *one}.union(*(self._down[i] for i in one)))

    def missing(
        self, st: wire.StateMsg, own: wire.PhaseMsg | None, store: PeerStore
    ) -> list[str]:
        """What the barrier of step ``st.step`` still lacks: every intersection's aggregate
        (while the aggregator is alive), as many phases at the own intersection as its
        aggregate counts, the leader's phase."""
        got = self.by_step.get(st.step, {})
        out = [f"aggregate/{i}" for i in self.ids if i not in got and self.alive]
        if own is not None and own.intersection_id in got:
            need = got[own.intersection_id].n_vehicles
            have = 1 + store.count_at(own.intersection_id, st.step)
            if have < need:
                out.append(f"phase/{own.intersection_id} ({have} of {need})")
        lead = st.leader_id
        if (
            lead is not None and st.active_ids is not None and lead in st.active_ids
            and st.step not in store.steps.get(lead, {})
        ):
            out.append(f"leader {lead}")
        return out

    def mean_field(self, step: int) -> tuple[float, float] | None:
        """Network order parameter (r, Psi) of ``step`` from the aggregates of every
        intersection, own phase included (the aggregator sums every active vehicle's phase, as
        the paper's all-to-all mean field does); None unless every aggregate is in."""
        got = self.by_step.get(step, {})
        if any(i not in got for i in self.ids):
            return None
        msgs = [got[i] for i in self.ids]
        if not all(m.complete for m in msgs):
            self.incomplete += 1
        return mean_field_from_sums(
            np.asarray([m.sum_cos for m in msgs]),
            np.asarray([m.sum_sin for m in msgs]),
            np.asarray([m.n_vehicles for m in msgs], dtype=np.int64),
        )

    def vehicles(self, step: int) -> int:
        """Active vehicles the aggregates of ``step`` count (own included)."""
        return sum(m.n_vehicles for m in self.by_step.get(step, {}).values())
