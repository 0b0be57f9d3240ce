"""The agent's view of the non-cooperating vehicles the roadside announces (proxies): screening
the proxy stream, which proxies apply to a step, and whether the own vehicle must hold at its
stop line for one of them (or, held up by one and so off its slot, for a crossing peer). No
zenoh."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from agent import wire
from agent.design.network_design import Design
from agent.onboard.peers import PeerStore
from agent.safety.noncooperative import NonCooperating, YieldGate, box_progress
from agent.safety.supervisor import SupervisorParams

#: A plant state's clock is authoritative; a proxy stream silent this long re-syncs [ns].
PROXY_TTL_NS = 2_000_000_000


class ProxyView:
    """Proxies of one agent (vehicle ``vid``) on the design ``dsg``.

    ``gate_params``: the supervisor's limits (None: no supervisor, so no yielding)."""

    def __init__(
        self, vid: str, dsg: Design, seg_index: dict[str, int],
        gate_params: SupervisorParams | None, length_m: float, width_m: float,
        speed_limit_mps: float, stream_ttl_ns: int = PROXY_TTL_NS,
    ) -> None:
        self.vid = vid
        self.dsg = dsg
        self.seg_index = seg_index
        self.filter = wire.ReceiveFilter(max_age_ns=None, stream_ttl_ns=stream_ttl_ns)
        self.latest: dict[str, wire.ProxyMsg] = {}
        """Latest screened proxy per non-cooperating vehicle."""
        self.ignored = {"active": 0, "foreign_sender": 0, "other_step": 0}
        """Proxies not used: for a vehicle in the barrier (a cooperating one: never taken out
        of the mean field by a proxy), from another sender than the states', or of another
        step than the state's."""
        self.vehicle_steps = 0
        """Vehicle-steps planned around a proxy."""
        self.vehicles: set[str] = set()
        self.disrupted_seg: str | None = None
        """Segment on which a non-cooperating vehicle held the own vehicle up (its leader, or
        it stood still while one was announced): off its slot, it yields at that segment's
        box to every crossing peer too (:meth:`must_yield`)."""
        self.disrupted_segments = 0
        #: Yielding to the non-cooperating vehicles (needs the supervisor's car-following rule
        #: to hold the vehicle at its line).
        self.gate = None if gate_params is None else YieldGate(
            dsg.network, gate_params, length_m, width_m, speed_limit_mps,
        )
        net = dsg.network
        #: per segment, the segment whose straight movement leads into it (-1: none)
        self.straight_from = np.full(len(net.segments), -1, dtype=np.int64)
        for mv in net.movements:
            if net.move_straight[mv.from_segment] == mv.index:
                self.straight_from[mv.to_segment] = mv.from_segment

    def take(self, items: Sequence[tuple[str, bytes]], rx_ns: int) -> None:
        """Screen drained proxy payloads (``rx_ns``: this process's monotonic clock [ns]);
        keep the latest per vehicle (used only with the state of the same step and sender,
        :meth:`for_state`)."""
        for key, payload in items:
            msg = self.filter.accept(key, payload, rx_ns)
            if not isinstance(msg, wire.ProxyMsg) or msg.vehicle_id == self.vid:
                continue
            old = self.latest.get(msg.vehicle_id)
            if old is None or msg.step >= old.step:
                self.latest[msg.vehicle_id] = msg

    def for_state(self, st: wire.StateMsg) -> list[wire.ProxyMsg]:
        """The proxies of ``st``'s step from ``st``'s sender (the plant) for vehicles outside
        its barrier list; the others are dropped and counted (:attr:`ignored`)."""
        if not self.latest:  # the usual step: no proxy announced (no set of the active ids)
            return []
        active = set(st.active_ids or ())
        out = []
        for vid, pm in sorted(self.latest.items()):
            if pm.step != st.step:
                if pm.step < st.step:
                    del self.latest[vid]  # no longer announced: towed, left or rejoined
                self.ignored["other_step"] += 1
            elif pm.sender_id != st.sender_id:
                self.ignored["foreign_sender"] += 1
                del self.latest[vid]
            elif vid in active:
                self.ignored["active"] += 1
                del self.latest[vid]
            else:
                out.append(pm)
        return out

    def note_disruption(self, st: wire.StateMsg, proxies: list[wire.ProxyMsg],
                        slow_mps: float) -> bool:
        """Whether the own vehicle is off its slot on its segment: held up by a proxied
        vehicle (its leader, or standing below ``slow_mps`` while one is announced)."""
        if proxies and (st.leader_id in {pm.vehicle_id for pm in proxies}
                        or st.speed_mps < slow_mps):
            self.mark_disrupted(st.segment_id)
        return self.disrupted_seg == st.segment_id

    def mark_disrupted(self, segment_id: str) -> None:
        """The own vehicle is off its slot on ``segment_id`` (held up by a proxied vehicle, or
        driven by the plant as its orphan): at that segment's box it yields to every crossing
        peer (:meth:`must_yield`)."""
        if self.disrupted_seg != segment_id:
            self.disrupted_segments += 1
        self.disrupted_seg = segment_id

    def must_yield(
        self, st: wire.StateMsg, seg: int, proxies: list[wire.ProxyMsg], disrupted: bool,
        now_ns: int, store: PeerStore, own_plan: object, dt_s: float,
    ) -> bool:
        """Whether the own vehicle must hold at its stop line for a non-cooperating vehicle
        (:class:`agent.safety.noncooperative.YieldGate`) or, ``disrupted`` (held up by one on
        this segment, so off its slot), for a crossing peer (each predicted at constant speed
        from its last phase message, a peer on the crossing approach or in the box taken as
        going straight)."""
        assert self.gate is not None
        net, idx = self.dsg.network, self.seg_index
        nxt = idx.get(st.next_segment_id, -1) if st.next_segment_id is not None else -1
        own_move, _prog = box_progress(net, seg, st.s_m, -1, nxt)
        others = []
        if disrupted and own_move >= 0:
            for pid in st.active_ids or ():
                m = None if pid == self.vid else store.for_step(pid, st.step, now_ns)
                if m is None or m.segment_id not in idx:
                    continue
                p_seg = idx[m.segment_id]
                frm = int(self.straight_from[p_seg])
                mv, prog = box_progress(net, p_seg, m.s_m, frm, int(net.next_straight[p_seg]))
                if mv >= 0:
                    others.append(NonCooperating(pid, mv, prog, m.speed_mps, 0.0))
        for pm in proxies:
            if pm.segment_id not in idx:
                continue
            frm = idx.get(pm.from_segment_id, -1) if pm.from_segment_id is not None else -1
            to = idx.get(pm.next_segment_id, -1) if pm.next_segment_id is not None else -1
            p_mv, prog = box_progress(net, idx[pm.segment_id], pm.s_m, frm, to)
            if p_mv >= 0:
                others.append(NonCooperating(pm.vehicle_id, p_mv, prog, pm.speed_mps,
                                             pm.accel_mps2))
        return self.gate.step(own_move, st.s_m, st.speed_mps, st.accel_mps2,
                              own_plan, others, dt_s)  # type: ignore[arg-type]

    def report(self) -> dict[str, object]:
        """The ``proxy`` block of the agent's report."""
        return {
            "vehicle_steps": self.vehicle_steps,
            "vehicles": sorted(self.vehicles),
            "ignored": dict(self.ignored),
            "disrupted_segments": self.disrupted_segments,
            "yield": None if self.gate is None else self.gate.report.as_dict(),
        }


__all__ = ["PROXY_TTL_NS", "ProxyView"]
