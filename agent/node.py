"""Onboard agent process: one vehicle's Kuramoto controller over Zenoh (lockstep clock).

``kv2x agent --vehicle ID --connect tcp/HOST:PORT --network NAME [--latency-ms L] [--loss P]
[--seed S] [--report FILE.json] [--zenoh-config FILE.json5] [--config-file FILE.toml]
[--topology all|radius:R|knn:K|corridor|aggregate] [--aggregator-id rsu]``

The flags are the fields of :class:`runtime.process_config.AgentConfig`; every setting
may also come from ``KV2X_<FIELD>`` (``KV2X_VEHICLE``, ``KV2X_CONNECT``, ...) or a TOML/JSON5
file (``[agent]`` table), flags first (see :mod:`runtime.process_config`). Connecting
over plain ``tcp/`` without a certificate is logged as a warning (insecure).

``--zenoh-config`` starts the session config from a zenoh client config file (e.g. the
``vehicle-<id>.json5`` of ``kv2x pki init``, with the vehicle's certificate, key and the CA for
mutual TLS); ``--connect`` endpoints, if given, replace the file's (``tls/HOST:PORT`` for a TLS
router). Scouting stays off. See :func:`session_config`.

Per plant step ``k`` the agent

1. takes the plant's :class:`~wire.StateMsg` for its vehicle (``kv2x/<net>/state/<id>``);
   it carries ``active_ids``, the vehicles of step ``k`` whose agents are alive,
2. selects its phase (eq. grDef on entering a segment) and publishes it as the phase *at* step
   ``k`` (``PhaseMsg.step = k``, stamp ``t_k``, with its last plan and its position),
3. **barrier**: waits (on the inbox's condition, at most ``--barrier-ms``) until it holds every
   active peer's phase for step ``k``; a timeout is counted as a barrier miss and the peers'
   latest phases are used, moved by ``omega * (now - stamp)`` (latency compensation),
4. forms the mean field ``(r, Psi)`` over the own phase and the peers the topology selects
   (``--topology all|radius:R|knn:K|corridor``), in the plant's vehicle order, applies the
   spacing reset (eq. resetting) against every peer ahead on its segment, and runs
   :meth:`core.controller.KuramotoController.step` for its vehicle (a batch of one, plus the
   leader as a second row seeded with the leader's broadcast phase and plan, and the leader's
   acceleration from the state, so that the tracker predicts the leader as the in-process
   controller does),
5. publishes its :class:`~wire.CmdMsg` for the step.

``--topology aggregate`` (roadside aggregation, :mod:`infrastructure.aggregator`): the agent
subscribes to ``aggregate/*`` (one message per intersection and step, whatever the number of
vehicles) and to the phase keys of the intersections around it (:meth:`AgentRun.
local_intersections`: the vehicles ahead in its lane and its leader, for the spacing reset and
the leader's plan) instead of ``phase/**``. The barrier of step ``k`` waits for every
intersection's aggregate of ``k``, as many phases at the own intersection as its aggregate
counts and the leader's phase; the mean field is the sum over all intersections, own phase
included, which is the paper's all-to-all mean field (tested against the in-process run). A
step without every aggregate runs with the coupling off (open loop, ``aggregate_misses``).

Router loss: while the session has no router (``ZenohNode.connected``) no state arrives, so
the lockstep waits; the agent logs the loss and the reconnection (zenoh retries the endpoint
every 0.25-1 s and re-declares subscribers and tokens) and counts them in its report; it
exits on a vanished plant token only after ``plant_grace_s`` with the router connected.

Zenoh callbacks only enqueue (:class:`runtime.zenoh_io.PeerPhaseInbox`); this loop owns its
thread. The agent exits when its vehicle leaves the network, when the plant's liveliness token
disappears, or on SIGINT/SIGTERM, and writes a JSON report of its message counters.

Determinism: with the barrier every agent computes step ``k`` from exactly the phases, plans and
states the in-process simulator uses for that step, so ``kv2x up`` reproduces
:func:`simulator_bridge.simulate.run` on the same demand (tests/agent/test_node.py states the
tolerance). Without the barrier (``--barrier-ms 0``) or with injected loss, peers' phases may be
a step old (``peer_phase_age_steps``) and runs differ.
"""

from __future__ import annotations

import argparse
import logging
import math
import os
import sys
import threading
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

import wire
from core import phase as ph
from core.controller import CoordinationParams, KuramotoController
from core.design import Design, design
from core.scenario import PAPER, Scenario
from core.topology import ALL_TO_ALL, local_order_parameter, mean_field_from_sums
from core.tracker import TrackerParams
from core.tracker import TrackerPath as CorePath
from runtime.process import Absence, Subcommand, stop_on_signals, write_json_atomic
from runtime.process_config import (
    AgentConfig,
    ConfigError,
    SettingError,
    add_config_arguments,
    load_config,
)

__all__ = [
    "AgentOptions", "AgentRun", "PeerSelection", "build_parser", "main", "options",
    "register", "run_agent",
]
from runtime.session import session_config, warn_if_plaintext, zenoh_config_loads

LOG = logging.getLogger("kv2x.agent")
FloatArray = NDArray[np.float64]

SELF = 0
"""Controller-local id of the agent's own vehicle."""
GHOST = 1
"""Controller-local id of the leader row (forgotten after every step)."""

EXIT_ID = "exit"
"""Intersection id in the phase key of a vehicle on an exit segment."""

_PATH_TO_WIRE = {
    int(CorePath.ANALYTIC): wire.TrackerPath.QUINTIC,
    int(CorePath.QP): wire.TrackerPath.QP,
    int(CorePath.RELAXED): wire.TrackerPath.QP,
    int(CorePath.FALLBACK): wire.TrackerPath.FALLBACK,
}


@dataclass(frozen=True)
class AgentOptions:
    """Settings of one agent process."""

    vehicle_id: str
    connect: tuple[str, ...]
    network: str = "kv2x"
    latency_ms: float = 0.0
    """Injected receive latency on peer phases [ms] (wall clock)."""
    loss: float = 0.0
    """Injected receive loss probability on peer phases."""
    seed: int = 0
    peer_timeout_s: float = 0.35
    """A peer whose latest phase is older than this plus the injected latency (simulation
    time) is not counted: it left the network or its phases are lost [s]."""
    idle_timeout_s: float = 0.25
    """Wake-up period while no state arrives (to check stop and the plant's presence) [s]."""
    barrier_timeout_s: float = 0.3
    """Wait at most this long for the active peers' phases of a step [s, wall clock]; 0 turns
    the barrier off. Keep it below the plant's deadline."""
    topology: str = "all"
    """Peer selection for the mean field, see :class:`PeerSelection`."""
    zenoh_config: str | None = None
    """Zenoh client config file the session config starts from (certificates for mTLS)."""
    aggregator_id: str = "rsu"
    """``--topology aggregate``: the roadside aggregator whose aggregates are used (others are
    counted as ``foreign_aggregates`` and dropped)."""
    plant_grace_s: float = 3.0
    """The plant's liveliness token must stay away this long (while the router is connected)
    before the agent concludes the run is over [s]: after a router restart the plant's token
    comes back a moment after the agent's own reconnection."""
    aggregator_wait_s: float = 30.0
    """``--topology aggregate``: wait this long for the aggregator's liveliness token before
    declaring the agent's own (so the aggregator hears step 0) [s]."""
    report: str | None = None
    """Write the message counters here."""
    log_level: str = "WARNING"

    @classmethod
    def from_config(cls, cfg: AgentConfig) -> AgentOptions:
        """The options of a resolved :class:`~runtime.process_config.AgentConfig`."""
        return cls(
            vehicle_id=cfg.vehicle,
            connect=cfg.connect,
            network=cfg.network,
            latency_ms=cfg.latency_ms,
            loss=cfg.loss,
            seed=cfg.seed,
            barrier_timeout_s=cfg.barrier_ms / 1000.0,
            topology=str(PeerSelection.parse(cfg.topology)),
            aggregator_id=cfg.aggregator_id,
            zenoh_config=None if cfg.zenoh_config is None else str(cfg.zenoh_config),
            report=None if cfg.report is None else str(cfg.report),
            log_level=cfg.log_level,
        )


def _tracker_params(scenario: Scenario) -> TrackerParams:
    """The scenario's tracker settings with the design's safety distance and control step
    (as the in-process simulator builds them)."""
    data = scenario.tracker.model_dump()
    data["headway_m"] = scenario.design.safety_distance_m
    data["dt_s"] = scenario.sim.dt_s
    return TrackerParams.model_validate(data)


def _next_intersection_id(dsg: Design, seg: int) -> str:
    down = dsg.network.segments[seg].downstream
    return dsg.network.intersections[down].id if down >= 0 else EXIT_ID


@dataclass(frozen=True)
class PeerSelection:
    """Which received peer phases enter the mean field (``--topology``).

    ``all``: every peer; ``radius:R``: peers within R metres (Euclidean, from ``x_m``/``y_m``);
    ``knn:K``: the K nearest peers (ties by id); ``corridor``: peers on the same road segment or
    approaching the same next intersection; ``aggregate``: no peer phase enters the mean field,
    which comes from the roadside aggregates of every intersection (see
    :meth:`AgentRun.aggregate_mean_field`). Peers without a position are not selected by the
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


def _quantiles_ms(samples_ns: Sequence[int]) -> dict[str, float | int]:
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


_MAX_SAMPLES = 200_000
_HISTORY_STEPS = 4


class AgentRun:
    """The control loop's state (one vehicle); usable without zenoh.

    Per step: :meth:`begin_step` (phase selection, the phase to publish), then, once the peers'
    phases of the step are in (:meth:`take_phases`, :meth:`barrier_complete`),
    :meth:`finish_step` (mean field, spacing reset, tracker, command). :meth:`on_state` does
    both with the phases at hand.
    """

    def __init__(self, opts: AgentOptions, scenario: Scenario = PAPER) -> None:
        self.opts = opts
        self.vid = wire.validate_id(opts.vehicle_id, "vehicle id")
        self.scenario = scenario
        self.dsg = design(scenario)
        self.seg_index = {s.id: s.index for s in self.dsg.network.segments}
        self.dt_s = scenario.sim.dt_s
        self.dt_ns = round(self.dt_s * 1e9)
        self.selection = PeerSelection.parse(opts.topology)
        self.ctrl = KuramotoController(
            CoordinationParams.from_design(self.dsg, self.dt_s),
            _tracker_params(scenario),
            self.dsg.offsets_rad,
        )
        age_ns = round((opts.peer_timeout_s + opts.latency_ms / 1000.0) * 1e9)
        # A peer may run one step ahead when this agent missed the plant's deadline.
        self.phase_filter = wire.ReceiveFilter(max_age_ns=age_ns, max_skew_ns=2 * self.dt_ns)
        # The plant's clock is authoritative for states: only seq order is screened.
        self.state_filter = wire.ReceiveFilter(
            max_age_ns=wire.MAX_INT64 // 2, max_skew_ns=wire.MAX_INT64 // 2
        )
        self.peers: dict[str, wire.PhaseMsg] = {}
        """Latest accepted phase per peer."""
        self.peer_steps: dict[str, dict[int, wire.PhaseMsg]] = {}
        """The last few lockstep phases per peer, by step."""
        self.phase_seq = 0
        self.cmd_seq = 0
        self.steps = 0
        self.step_errors = 0
        self.resets = 0
        self.paths: dict[str, int] = {p.value: 0 for p in wire.TrackerPath}
        self.last_jerk = 0.0
        self.last_step = -1
        self.left = False
        self.control_s = 0.0
        self.omega_rad_s = self.ctrl.params.omega_rad_s
        self.barrier_misses = 0
        self.barrier_waits = 0
        self.peer_age_steps: dict[str, int] = {}
        """How old (in steps of simulation time) the peer phases used in mean fields were."""
        self.peer_last_step: dict[str, int] = {}
        """Last step at which each peer's phase entered this agent's mean field."""
        self.r_sum = 0.0
        self.peers_used_sum = 0
        self.latency_ns: list[int] = []
        """Phase publish (sender wall clock) to this control loop taking it [ns]."""
        self.loop_ns: list[int] = []
        """State taken to command published, barrier wait included [ns]."""
        self._own: wire.PhaseMsg | None = None
        self._theta0 = math.nan
        # roadside aggregation (--topology aggregate)
        self.aggregate = self.selection.kind == "aggregate"
        self.agg_ids: tuple[str, ...] = (
            *(i.id for i in self.dsg.network.intersections), EXIT_ID
        )
        """Intersections (and the exit pseudo-intersection) with one aggregate per step."""
        self.aggregates: dict[int, dict[str, wire.AggregateMsg]] = {}
        """Accepted aggregates by step and intersection (the last few steps)."""
        self.aggregate_misses = 0
        """Steps computed without every intersection's aggregate (coupling off: open loop)."""
        self.aggregate_incomplete = 0
        """Steps whose aggregates the aggregator published at its deadline (a phase missing)."""
        self.foreign_aggregates = 0
        self.aggregator_alive = True
        """The aggregator's liveliness token is there; without it the barrier does not wait
        for aggregates (they cannot come) and the step runs open loop."""
        self.aggregator_losses = 0
        self.aggregate_latency_ns: list[int] = []
        """Aggregate publish (aggregator's wall clock) to this control loop taking it [ns]."""
        self.router_losses = 0
        """Times the link to the router was lost (lockstep paused: no states arrive)."""
        self.reconnects = 0
        self.outage_s = 0.0
        """Wall time without a router [s]."""
        down: dict[str, set[str]] = {i: set() for i in self.agg_ids}
        for sg in self.dsg.network.segments:
            if sg.upstream >= 0:
                up_id = self.dsg.network.intersections[sg.upstream].id
                down[up_id].add(_next_intersection_id(self.dsg, sg.index))
        self._down = {k: frozenset(v) for k, v in down.items()}

    # ------------------------------------------------------------------ inputs
    def take_phases(
        self, items: Sequence[tuple[str, bytes]], now_ns: int, rx_wall_ns: int | None = None
    ) -> None:
        """Screen drained peer phases; keep the latest per peer and the lockstep ones by step.

        ``rx_wall_ns`` (wall clock of the drain) records the publish-to-loop latency of phases
        that carry ``wall_ns``.
        """
        for key, payload in items:
            msg = self.phase_filter.accept(key, payload, now_ns)
            if isinstance(msg, wire.AggregateMsg):
                if rx_wall_ns is not None and msg.wall_ns is not None:
                    if len(self.aggregate_latency_ns) < _MAX_SAMPLES:
                        self.aggregate_latency_ns.append(rx_wall_ns - msg.wall_ns)
                self._take_aggregate(msg)
                continue
            if not isinstance(msg, wire.PhaseMsg) or msg.vehicle_id == self.vid:
                continue
            if rx_wall_ns is not None and msg.wall_ns is not None:
                if len(self.latency_ns) < _MAX_SAMPLES:
                    self.latency_ns.append(rx_wall_ns - msg.wall_ns)
            old = self.peers.get(msg.vehicle_id)
            if old is None or msg.stamp_ns >= old.stamp_ns:
                self.peers[msg.vehicle_id] = msg
            if msg.step is not None:
                hist = self.peer_steps.setdefault(msg.vehicle_id, {})
                hist[msg.step] = msg
                if len(hist) > _HISTORY_STEPS:
                    del hist[min(hist)]

    def _take_aggregate(self, msg: wire.AggregateMsg) -> None:
        if msg.sender_id != self.opts.aggregator_id or msg.step is None:
            self.foreign_aggregates += 1
            return
        self.aggregates.setdefault(msg.step, {})[msg.intersection_id] = msg
        while len(self.aggregates) > _HISTORY_STEPS:
            del self.aggregates[min(self.aggregates)]

    def local_intersections(self, segment_id: str | None) -> frozenset[str]:
        """``--topology aggregate``: intersections whose phase keys (``phase/<I>/*``) the agent
        subscribes to for the local terms (spacing reset, leader's phase and plan).

        On a segment towards ``I``: ``I`` (the vehicles ahead in the lane), the intersections
        after ``I`` (a leader on the next segment publishes there) and the ones after those,
        so that after the next segment change the keys needed are already subscribed. Before
        the vehicle enters (``None``): the intersections of every entry segment and the ones
        after them. The set depends on the road graph only, not on the number of vehicles.
        """
        if segment_id is None:
            first = {
                _next_intersection_id(self.dsg, e) for e in self.dsg.network.entries
            }
            return frozenset(first.union(*(self._down[i] for i in first)))
        nxt = _next_intersection_id(self.dsg, self.seg_index[segment_id])
        one = self._down[nxt]
        return frozenset({nxt, *one}.union(*(self._down[i] for i in one)))

    def aggregate_missing(self, st: wire.StateMsg) -> list[str]:
        """``--topology aggregate`` barrier: what step ``st.step`` still lacks (every
        intersection's aggregate, as many phases at the own intersection as its aggregate
        counts, the leader's phase)."""
        got = self.aggregates.get(st.step, {})
        out = [f"aggregate/{i}" for i in self.agg_ids if i not in got and self.aggregator_alive]
        own = self._own
        if own is not None and own.intersection_id in got:
            need = got[own.intersection_id].n_vehicles
            have = 1 + sum(
                1 for pid, h in self.peer_steps.items()
                if pid != self.vid and (m := h.get(st.step)) is not None
                and m.intersection_id == own.intersection_id
            )
            if have < need:
                out.append(f"phase/{own.intersection_id} ({have} of {need})")
        lead = st.leader_id
        if (
            lead is not None and st.active_ids is not None and lead in st.active_ids
            and st.step not in self.peer_steps.get(lead, {})
        ):
            out.append(f"leader {lead}")
        return out

    def aggregate_mean_field(self, st: wire.StateMsg) -> tuple[float, float] | None:
        """Network order parameter (r, Psi) of step ``st.step`` from the aggregates of every
        intersection, own phase included (the aggregator sums every active vehicle's phase, as
        the paper's all-to-all mean field does); None unless every aggregate is in."""
        got = self.aggregates.get(st.step, {})
        if any(i not in got for i in self.agg_ids):
            return None
        msgs = [got[i] for i in self.agg_ids]
        if not all(m.complete for m in msgs):
            self.aggregate_incomplete += 1
        return mean_field_from_sums(
            np.asarray([m.sum_cos for m in msgs]),
            np.asarray([m.sum_sin for m in msgs]),
            np.asarray([m.n_vehicles for m in msgs], dtype=np.int64),
        )

    def take_state(self, key: str, payload: bytes) -> wire.StateMsg | None:
        """Screen one drained state payload; None if dropped or not this vehicle's."""
        msg = self.state_filter.accept(key, payload, 0)
        if not isinstance(msg, wire.StateMsg) or msg.vehicle_id != self.vid:
            return None
        return msg

    def barrier_missing(self, st: wire.StateMsg) -> list[str]:
        """Peers of ``st.active_ids`` whose phase for ``st.step`` (or later) is not in yet
        (``--topology aggregate``: :meth:`aggregate_missing`)."""
        if st.active_ids is None:
            return []
        if self.aggregate:
            return self.aggregate_missing(st)
        out = []
        for pid in st.active_ids:
            if pid == self.vid:
                continue
            hist = self.peer_steps.get(pid)
            if not hist or max(hist) < st.step:
                out.append(pid)
        return out

    def barrier_complete(self, st: wire.StateMsg) -> bool:
        """True when every peer of ``st.active_ids`` sent its phase for ``st.step`` (or later)."""
        return not self.barrier_missing(st)

    # ------------------------------------------------------------------ control
    def peer_phase(self, msg: wire.PhaseMsg, now_ns: int, unwrapped: bool = False) -> float:
        """A peer's phase moved to ``now_ns`` along its own rate (forwards over latency,
        backwards for a phase stamped ahead) [rad]; wrapped to [0, 2pi) unless ``unwrapped``."""
        base = msg.phase_unwrapped_rad if unwrapped else msg.phase_rad
        assert base is not None
        moved = base + msg.omega_rad_s * ((now_ns - msg.stamp_ns) * 1e-9)
        return moved if unwrapped else wire.wrap_phase(moved)

    def _peer_for_step(self, pid: str, step: int, now_ns: int) -> wire.PhaseMsg | None:
        """The peer's phase for ``step`` if held, else its latest fresh one (None if stale)."""
        exact = self.peer_steps.get(pid, {}).get(step)
        if exact is not None:
            return exact
        p = self.peers.get(pid)
        if p is None:
            return None
        age_ns = now_ns - p.stamp_ns
        if age_ns > self.phase_filter.max_age_ns or -age_ns > self.phase_filter.max_skew_ns:
            return None  # left the network or silent for too long
        return p

    def _gather(
        self, st: wire.StateMsg, own: wire.PhaseMsg, now_ns: int
    ) -> tuple[list[float], list[tuple[float, float]]]:
        """Mean-field phases (own first position as in the plant's order) and the
        (theta, s) of every peer on the own segment (for the spacing reset)."""
        if st.active_ids is not None:
            order = [v for v in st.active_ids if v == self.vid or v in self.peers]
            if self.vid not in order:
                order.append(self.vid)
        else:
            order = [self.vid, *sorted(self.peers)]
        msgs: dict[str, wire.PhaseMsg] = {}
        for pid in order:
            if pid == self.vid:
                continue
            m = self._peer_for_step(pid, st.step, now_ns)
            if m is None:
                self.peers.pop(pid, None)
                continue
            msgs[pid] = m
        chosen = self.selection.select(own, list(msgs.values()))
        phases: list[float] = []
        same_seg: list[tuple[float, float]] = []
        for pid in order:
            if pid == self.vid:
                phases.append(self._theta0)
                continue
            m = msgs.get(pid)
            if m is None:
                continue
            exact = m.step == st.step
            if m.phase_unwrapped_rad is not None:
                th = m.phase_unwrapped_rad if exact else self.peer_phase(m, now_ns, True)
            else:
                th = self.peer_phase(m, now_ns)
            if m.segment_id == st.segment_id and m.phase_unwrapped_rad is not None:
                same_seg.append((th, m.s_m))
            if pid not in chosen:
                continue
            age = round((now_ns - m.stamp_ns) / self.dt_ns) if self.dt_ns else 0
            self.peer_age_steps[str(age)] = self.peer_age_steps.get(str(age), 0) + 1
            self.peer_last_step[pid] = st.step
            phases.append(th)
        return phases, same_seg

    def mean_field(self, own_theta: float, now_ns: int) -> tuple[float, float]:
        """Order parameter over the own phase and the latest peers' phases moved to ``now_ns``
        (no barrier, every peer)."""
        phases = [own_theta]
        for pid in sorted(self.peers):
            p = self.peers[pid]
            age_ns = now_ns - p.stamp_ns
            if age_ns > self.phase_filter.max_age_ns or -age_ns > self.phase_filter.max_skew_ns:
                del self.peers[pid]
                continue
            phases.append(self.peer_phase(p, now_ns))
        return ph.order_parameter(np.asarray(phases))

    def begin_step(self, st: wire.StateMsg) -> wire.PhaseMsg:
        """Phase selection for the state's step; the phase *at* this step, to publish."""
        dsg = self.dsg
        seg = self.seg_index[st.segment_id]
        off = float(dsg.offsets_rad[seg])
        theta0 = float(self.ctrl.phases(np.array([SELF]))[0])
        if st.entered_segment or math.isnan(theta0):
            theta0 = float(ph.position_to_phase(np.array([st.s_m]), off, dsg.wavelength_m)[0])
        self._theta0 = theta0
        plan = self.ctrl.plan_of(SELF)
        has_xy = st.x_m is not None and st.y_m is not None
        msg = wire.PhaseMsg(
            sender_id=self.vid,
            seq=self.phase_seq,
            stamp_ns=round(st.t_s * 1e9),
            vehicle_id=self.vid,
            intersection_id=_next_intersection_id(dsg, seg),
            segment_id=st.segment_id,
            phase_rad=theta0,
            phase_unwrapped_rad=theta0,
            omega_rad_s=float(
                np.clip(self.omega_rad_s, -wire.MAX_ABS_OMEGA_RAD_S, wire.MAX_ABS_OMEGA_RAD_S)
            ),
            speed_mps=st.speed_mps,
            s_m=st.s_m,
            step=st.step,
            plan_s_m=None if plan is None else tuple(
                float(x) for x in np.clip(plan, -wire.MAX_ABS_S_M, wire.MAX_ABS_S_M)
            ),
            wall_ns=time.time_ns(),
            x_m=st.x_m if has_xy else None,
            y_m=st.y_m if has_xy else None,
        )
        self.phase_seq += 1
        self._own = msg
        return msg

    def finish_step(self, st: wire.StateMsg) -> wire.CmdMsg:
        """Mean field, spacing reset, tracker and command for the step begun last.

        Never raises: a failure in the computation holds the previous command (``HOLD``).
        """
        t0 = time.perf_counter()
        now_ns = round(st.t_s * 1e9)
        self.steps += 1
        self.last_step = st.step
        try:
            jerk, path = self._control(st, now_ns)
        except Exception:  # the control loop must never die on one step
            self.step_errors += 1
            LOG.exception("agent %s: control step %d failed; holding command", self.vid, st.step)
            jerk, path = self.last_jerk, wire.TrackerPath.HOLD
        self.paths[path.value] += 1
        self.last_jerk = jerk
        cmd = wire.CmdMsg(
            sender_id=self.vid,
            seq=self.cmd_seq,
            stamp_ns=now_ns,
            vehicle_id=self.vid,
            step=st.step,
            jerk_mps3=jerk,
            tracker=path,
        )
        self.cmd_seq += 1
        self.control_s += time.perf_counter() - t0
        return cmd

    def on_state(self, st: wire.StateMsg) -> tuple[wire.PhaseMsg | None, wire.CmdMsg]:
        """One whole control step with the peer phases at hand; the phase and command to
        publish."""
        phase_msg = self.begin_step(st)
        return phase_msg, self.finish_step(st)

    def _control(self, st: wire.StateMsg, now_ns: int) -> tuple[float, wire.TrackerPath]:
        dsg = self.dsg
        p = self.ctrl.params
        own = self._own
        assert own is not None and own.step == st.step, "finish_step without begin_step"
        seg = self.seg_index[st.segment_id]
        theta0 = self._theta0
        phases, same_seg = self._gather(st, own, now_ns)
        if self.aggregate:
            agg = self.aggregate_mean_field(st)
            if agg is None:
                # no aggregate of this step: coupling off, the phase advances at omega_n
                self.aggregate_misses += 1
                r, psi = 0.0, theta0
            else:
                r, psi = agg
                got = self.aggregates[st.step]
                self.peers_used_sum += sum(m.n_vehicles for m in got.values()) - 1
        else:
            r_a, psi_a = local_order_parameter(np.asarray(phases), ALL_TO_ALL)
            r, psi = float(r_a[0]), float(psi_a[0])
            self.peers_used_sum += len(phases) - 1
        self.r_sum += r
        # 3. spacing reset against every vehicle ahead on the segment (as the batch does)
        theta = theta0
        if same_seg:
            th_all = np.asarray([theta0] + [t for t, _ in same_seg])
            s_all = np.asarray([st.s_m] + [s for _, s in same_seg])
            th_r, reset = ph.spacing_reset(
                th_all, np.full(th_all.size, psi), np.zeros(th_all.size, dtype=np.int64), s_all,
                p.reset_epsilon_rad,
            )
            theta = float(th_r[0])
            if bool(reset[0]):
                self.resets += 1
        self.ctrl.set_phase(SELF, theta)

        ids = [SELF]
        segs = [seg]
        rows = [(st.s_m, st.speed_mps, st.accel_mps2)]
        leader = [-1]
        leader_s = [math.inf]
        same = [False]
        if st.leader_id is not None and st.leader_gap_m is not None:
            if st.leader_s_m is not None:
                lead_s = st.leader_s_m
            else:
                lead_s = st.s_m + st.leader_gap_m + self.scenario.vehicle.length_m
            lp = self._peer_for_step(st.leader_id, st.step, now_ns)
            lead_v = st.leader_speed_mps
            if lead_v is None:
                lead_v = lp.speed_mps if lp is not None else st.speed_mps
            lead_a = st.leader_accel_mps2 if st.leader_accel_mps2 is not None else 0.0
            on_seg = (
                st.leader_same_segment if st.leader_same_segment is not None
                else lp is not None and lp.segment_id == st.segment_id
            )
            seeded = (
                on_seg and lp is not None and lp.step == st.step
                and lp.phase_unwrapped_rad is not None
            )
            ids.append(GHOST)
            # The ghost row takes part in the controller's spacing reset only with its true
            # phase; the reset against all vehicles ahead was done above.
            segs.append(seg if seeded else (seg + 1) % len(dsg.network.segments))
            rows.append((lead_s, lead_v, lead_a))
            leader[0] = 1
            leader_s[0] = lead_s
            same[0] = bool(on_seg)
            leader.append(-1)
            leader_s.append(math.inf)
            same.append(False)
            if seeded and lp is not None and lp.phase_unwrapped_rad is not None:
                self.ctrl.set_phase(GHOST, lp.phase_unwrapped_rad)
            if lp is not None and lp.plan_s_m is not None and lp.step == st.step:
                self.ctrl.seed_plan(GHOST, lp.plan_s_m)
        n = len(ids)
        try:
            out = self.ctrl.step(
                np.asarray(ids, dtype=np.int64),
                np.asarray(segs, dtype=np.int64),
                np.asarray(rows, dtype=np.float64),
                np.zeros(n, dtype=bool),  # phase selected in begin_step
                np.asarray(leader, dtype=np.int64),
                np.asarray(leader_s, dtype=np.float64),
                np.asarray(same, dtype=bool),
                mean_field=(np.full(n, r), np.full(n, psi)),
            )
        finally:
            if n > 1:
                self.ctrl.forget(GHOST)
        theta1 = float(out.theta_rad[0])
        jerk = float(np.clip(np.nan_to_num(out.jerk_mps3[0]), -wire.MAX_ABS_JERK_MPS3,
                             wire.MAX_ABS_JERK_MPS3))
        path = _PATH_TO_WIRE.get(int(out.path[0]), wire.TrackerPath.FALLBACK)
        self.omega_rad_s = (theta1 - theta0) / self.dt_s
        return jerk, path

    def report(self) -> dict[str, Any]:
        """Counters for the run summary."""
        return {
            "vehicle_id": self.vid,
            "topology": str(self.selection),
            "steps": self.steps,
            "last_step": self.last_step,
            "left_network": self.left,
            "phases_sent": self.phase_seq,
            "cmds_sent": self.cmd_seq,
            "step_errors": self.step_errors,
            "spacing_resets": self.resets,
            "tracker_paths": dict(self.paths),
            "control_s": round(self.control_s, 4),
            "barrier_waits": self.barrier_waits,
            "barrier_misses": self.barrier_misses,
            "r_used_mean": round(self.r_sum / self.steps, 6) if self.steps else None,
            "peers_used_mean": round(self.peers_used_sum / self.steps, 3) if self.steps else None,
            "peer_last_step": dict(sorted(self.peer_last_step.items())),
            "aggregate_misses": self.aggregate_misses,
            "aggregate_incomplete": self.aggregate_incomplete,
            "foreign_aggregates": self.foreign_aggregates,
            "aggregator_losses": self.aggregator_losses,
            "router_losses": self.router_losses,
            "reconnects": self.reconnects,
            "outage_s": round(self.outage_s, 3),
            "peer_phase_age_steps": dict(sorted(self.peer_age_steps.items())),
            "phase_latency_ms": _quantiles_ms(self.latency_ns),
            "aggregate_latency_ms": _quantiles_ms(self.aggregate_latency_ns),
            "loop_latency_ms": _quantiles_ms(self.loop_ns),
            "phase_rx": self.phase_filter.summary(),
            "state_rx": self.state_filter.summary(),
        }


def run_agent(opts: AgentOptions, stop: threading.Event) -> dict[str, Any]:
    """Run the agent until its vehicle leaves, the plant disappears or ``stop`` is set."""
    import zenoh

    from runtime.zenoh_io import LinkImpairment, ZenohNode

    agent = AgentRun(opts)
    net, vid = opts.network, agent.vid
    impairment = None
    if opts.latency_ms > 0 or opts.loss > 0:
        impairment = LinkImpairment(
            fixed_latency_ns=round(opts.latency_ms * 1e6), loss_prob=opts.loss, seed=opts.seed
        )
    inbox_counts: dict[str, Any] = {}
    exit_reason = "stopped"
    pause = threading.Event()  # never set: bounded waits for impaired (delayed) phases
    with ZenohNode(session_config(opts.connect, opts.zenoh_config)) as node:
        state_box = node.inbox(wire.state_key(net, vid))
        local: frozenset[str] = frozenset()
        if agent.aggregate:
            # O(1) in N: every intersection's aggregate, plus the phases of the intersections
            # around the vehicle for the local terms (re-subscribed on segment changes)
            phase_box = node.inbox(wire.aggregate_subscription(net), impairment=impairment)

            def follow(segment_id: str | None) -> None:
                nonlocal local
                want = agent.local_intersections(segment_id)
                for inter in sorted(want - local):
                    phase_box.subscribe(node.session, wire.phase_subscription(net, inter))
                for inter in sorted(local - want):
                    phase_box.unsubscribe(wire.phase_subscription(net, inter))
                local = want

            follow(None)
            roadside = node.presence(wire.alive_subscription(net, "rsu"))
            if not roadside.wait_until(
                lambda keys: any(k.endswith("/" + opts.aggregator_id) for k in keys),
                timeout_s=opts.aggregator_wait_s,
            ):
                LOG.warning("agent %s: roadside aggregator %r not alive after %.1f s; mean "
                            "field off until its aggregates arrive", vid, opts.aggregator_id,
                            opts.aggregator_wait_s)
        else:
            phase_box = node.inbox(wire.phase_subscription(net), impairment=impairment)

        def watch_aggregator() -> None:
            """Follow the aggregator's token (a vanished aggregator's steps run open loop)."""
            if not agent.aggregate:
                return
            alive = opts.aggregator_id in roadside.alive_ids("rsu")
            if agent.aggregator_alive and not alive:
                agent.aggregator_losses += 1
                LOG.warning("agent %s: roadside aggregator %r gone at step %d; coupling off "
                            "(open loop at omega_n) until it is back", vid, opts.aggregator_id,
                            agent.last_step)
            elif alive and not agent.aggregator_alive:
                LOG.warning("agent %s: roadside aggregator %r back at step %d", vid,
                            opts.aggregator_id, agent.last_step)
            agent.aggregator_alive = alive

        plant = node.presence(wire.alive_subscription(net, "plant"))
        cmd_pub = node.publisher(
            wire.cmd_key(net, vid),
            congestion_control=zenoh.CongestionControl.BLOCK,
            priority=zenoh.Priority.INTERACTIVE_HIGH,
            express=True,
        )
        # One publisher per phase key, declared up front: a publisher declared on the fly when
        # the vehicle moves to the next intersection can deliver its first sample late.
        # With the barrier a lost phase costs every peer a timeout, so phases block under
        # congestion (lockstep); without it they are beacons that drop (a newer one follows).
        def phase_publisher(key: str) -> Any:
            if opts.barrier_timeout_s > 0:
                return node.publisher(
                    key,
                    congestion_control=zenoh.CongestionControl.BLOCK,
                    priority=zenoh.Priority.REAL_TIME,
                    express=True,
                )
            return node.phase_publisher(key)

        phase_pubs: dict[str, Any] = {}
        for inter in [*(i.id for i in agent.dsg.network.intersections), EXIT_ID]:
            key = wire.phase_key(net, inter, vid)
            phase_pubs[key] = phase_publisher(key)
        node.token(wire.alive_key(net, "agent", vid))
        plant_presence = Absence(opts.plant_grace_s)
        lost_at: float | None = None

        def router_ok() -> bool:
            """Track the link to the router; log a loss and a reconnection once each."""
            nonlocal lost_at
            up = node.connected()
            if not up and lost_at is None:
                lost_at = time.monotonic()
                agent.router_losses += 1
                LOG.warning("agent %s: lost the router at step %d; no states, so the lockstep "
                            "waits (held phase, it advances at omega_n once steps resume); "
                            "reconnecting", vid, agent.last_step)
            elif up and lost_at is not None:
                gone = time.monotonic() - lost_at
                agent.outage_s += gone
                agent.reconnects += 1
                lost_at = None
                plant_presence.restart()
                LOG.warning("agent %s: reconnected to the router after %.2f s", vid, gone)
            return up

        def take(now_ns: int) -> None:
            drained = phase_box.drain()
            if drained:
                agent.take_phases(
                    [(i.key_expr, i.payload) for i in drained], now_ns, rx_wall_ns=time.time_ns()
                )

        while not stop.is_set():
            if not state_box.wait_for_arrival(opts.idle_timeout_s):
                if not router_ok():
                    continue
                if plant_presence.update(bool(plant.alive_ids("plant"))):
                    exit_reason = "plant_gone"
                    break
                continue
            router_ok()
            st: wire.StateMsg | None = None
            for item in state_box.drain():
                st = agent.take_state(item.key_expr, item.payload) or st
            if st is None:
                continue
            t_loop = time.perf_counter_ns()
            plant_presence.seen = True
            if st.left_network:
                agent.left = True
                exit_reason = "left_network"
                break
            now_ns = round(st.t_s * 1e9)
            if agent.aggregate:
                follow(st.segment_id)
                watch_aggregator()
            phase_msg = agent.begin_step(st)
            key = wire.key_for(net, phase_msg)
            pub = phase_pubs.get(key)
            if pub is None:
                pub = phase_pubs[key] = phase_publisher(key)
            pub.publish(phase_msg)
            take(now_ns)
            if opts.barrier_timeout_s > 0 and st.active_ids is not None:
                # lockstep barrier: wait for every active peer's phase of this step
                agent.barrier_waits += 1
                end = time.monotonic() + opts.barrier_timeout_s
                while not agent.barrier_complete(st) and not stop.is_set():
                    left = end - time.monotonic()
                    if left <= 0:
                        agent.barrier_misses += 1
                        LOG.info("agent %s: barrier timeout at step %d, missing %s", vid,
                                 st.step, agent.barrier_missing(st))
                        break
                    if impairment is not None and phase_box.pending():
                        pause.wait(min(left, 0.001))  # delayed items are not signalled
                    else:
                        phase_box.wait_for_arrival(left)
                    take(now_ns)
            cmd = agent.finish_step(st)
            cmd_pub.publish(cmd)
            if len(agent.loop_ns) < _MAX_SAMPLES:
                agent.loop_ns.append(time.perf_counter_ns() - t_loop)
        inbox_counts = {
            "phase_subscriptions": sorted(local) if agent.aggregate else ["**"],
            "phase_inbox": dict(phase_box.counts),
            "state_inbox": dict(state_box.counts),
        }
    rep = agent.report()
    rep.update(inbox_counts)
    rep["exit_reason"] = exit_reason
    return rep


def _add_arguments(p: argparse.ArgumentParser) -> None:
    add_config_arguments(p, AgentConfig)  # the flags are AgentConfig's fields


def _topology(cfg: AgentConfig) -> None:
    try:
        PeerSelection.parse(cfg.topology)
    except ValueError as exc:
        raise SettingError("topology", str(exc)) from None


def options(args: argparse.Namespace | None, env: Mapping[str, str]) -> AgentOptions:
    """Resolve the agent's settings (flags > ``KV2X_*`` > file > defaults, see
    :mod:`runtime.process_config`) into :class:`AgentOptions`; ConfigError naming a bad
    one."""
    cfg = load_config(AgentConfig, cli=args, env=env, checks=(_topology, zenoh_config_loads))
    return AgentOptions.from_config(cfg)


def _run(args: argparse.Namespace) -> int:
    try:
        opts = options(args, os.environ)
    except ConfigError as exc:
        print(f"kv2x agent: error: {exc}", file=sys.stderr)
        return 2
    logging.basicConfig(
        level=opts.log_level, format="%(asctime)s %(name)s %(levelname)s %(message)s"
    )
    warn_if_plaintext("agent", opts.connect, opts.zenoh_config)
    with stop_on_signals() as stop:
        rep = run_agent(opts, stop)
    if opts.report is not None:
        write_json_atomic(opts.report, rep)
    return 0


COMMAND = Subcommand(
    "agent", "Run one vehicle's onboard agent.",
    "run one vehicle's onboard agent (Zenoh client)",
    _add_arguments, _run,
)
build_parser, register, main = COMMAND.build_parser, COMMAND.register, COMMAND.main


if __name__ == "__main__":
    sys.exit(main())
