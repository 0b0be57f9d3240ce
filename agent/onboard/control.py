"""One vehicle's control step over received messages (:class:`AgentRun`); no zenoh.

Per plant step ``k``: :meth:`AgentRun.begin_step` selects the phase (eq. grDef on entering a
segment) and returns the phase *at* step ``k`` to publish; once the peers' phases of the step are
in (:meth:`AgentRun.take_phases`, :meth:`AgentRun.barrier_complete`), :meth:`AgentRun.finish_step`
forms the mean field over the peers the topology selects (or the roadside aggregates), applies the
spacing reset (eq. resetting) against every peer ahead on its segment and runs
:meth:`agent.controller.kuramoto.KuramotoController.step` for its vehicle (a batch of one, plus the
leader as a second row seeded with its broadcast phase and plan and its acceleration from the
state, so that the tracker predicts the leader as the in-process controller does). Peers,
aggregates, proxies: the ``agent.onboard`` modules of those names; latencies: ``metrics``."""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Sequence
from dataclasses import replace
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from agent import wire
from agent.controller import factory
from agent.coordination import phase as ph
from agent.coordination.communication import ALL_TO_ALL, mean_field
from agent.design.network_design import design
from agent.onboard.agent_report import agent_report
from agent.onboard.aggregate import AggregateView
from agent.onboard.control_rows import GHOST, SELF, ControlRows, control_rows
from agent.onboard.crest_grants import CrestGrants, box_hold_for
from agent.onboard.fault_beacon import lying_beacon
from agent.onboard.metrics import LoopCounters, Samples
from agent.onboard.peers import PeerSelection, PeerStore, next_intersection_id, peer_phase
from agent.onboard.plant_driven import PlantDriven
from agent.onboard.proxies import ProxyView
from agent.runtime.agent_settings import AgentSettings, agent_settings
from agent.safety.supervisor import FleetStep, Supervisor, scenario_supervisor_params
from agent.safety.wave_clock import slot_clock
from agent.tracker.batch import TrackerPath as CorePath

if TYPE_CHECKING:
    from agent.runtime.process_config import AgentConfig
    from agent.scenario.model import Scenario
    from agent.tracker.params import TrackerParams

__all__ = ["GHOST", "SELF", "AgentRun", "tracker_params"]

LOG = logging.getLogger("kv2x.agent")

DISRUPTED_SPEED_MPS = 1.0
"""Standing (below this speed) while a non-cooperating vehicle is announced: held up by it."""

STATE_TTL_NS = 1_000_000_000
"""A state stream with nothing accepted for this long (agent's monotonic clock) re-syncs [ns]."""
_PATH_TO_WIRE = {
    int(CorePath.ANALYTIC): wire.TrackerPath.QUINTIC, int(CorePath.QP): wire.TrackerPath.QP,
    int(CorePath.RELAXED): wire.TrackerPath.QP, int(CorePath.FALLBACK): wire.TrackerPath.FALLBACK,
}


def _clip(x: float, limit: float) -> float:
    """``x`` within ``[-limit, limit]`` (NaN stays NaN): ``np.clip`` without arrays for one."""
    return min(max(x, -limit), limit)


def tracker_params(scenario: Scenario) -> TrackerParams:
    """The simulator's tracker settings (:func:`agent.controller.factory.tracker_params`); a
    batch of one vehicle runs the numpy forms (:func:`agent.jit.compiled_for`)."""
    return factory.tracker_params(scenario)


class AgentRun:
    """The control loop's state (one vehicle); usable without zenoh.

    Per step: :meth:`begin_step` (phase selection, the phase to publish), then, once the peers'
    phases of the step are in (:meth:`take_phases`, :meth:`barrier_complete`),
    :meth:`finish_step` (mean field, spacing reset, tracker, command). :meth:`on_state` does
    both with the phases at hand.
    """

    def __init__(self, cfg: AgentSettings | AgentConfig, scenario: Scenario | None = None) -> None:
        cfg = agent_settings(cfg)  # the agent runs on the msgspec twin of its settings
        if scenario is None:  # the paper's
            from agent.scenario.model import PAPER
            scenario = PAPER
        self.cfg = cfg
        self.vid = wire.validate_id(cfg.vehicle, "vehicle id")
        self.scenario = scenario
        # kuramoto-slots: the half-wave clock, its crests granted (agent.onboard.crest_grants)
        slots = cfg.controller == "kuramoto-slots"
        base = design(scenario)
        self.dsg = slot_clock(scenario, base) if slots else base
        self.seg_index = {s.id: s.index for s in self.dsg.network.segments}
        self.dt_s = scenario.sim.dt_s
        self.dt_ns = round(self.dt_s * 1e9)
        self.selection = PeerSelection.parse(cfg.topology)
        self.ctrl = factory.grid_kuramoto(scenario, self.dsg, cfg.controller)
        age_ns = round((cfg.peer_timeout_s + cfg.latency_ms / 1000.0) * 1e9)
        # A peer may run one step ahead when this agent missed the plant's deadline.
        self.phase_filter = wire.ReceiveFilter(max_age_ns=age_ns, max_skew_ns=2 * self.dt_ns)
        # The plant's clock (simulation time) is authoritative for states: only seq order is
        # screened; a stream silent for STATE_TTL_NS of this process's clock re-syncs.
        self.state_filter = wire.ReceiveFilter(max_age_ns=None, stream_ttl_ns=STATE_TTL_NS)
        self.store = PeerStore(self.vid, age_ns, 2 * self.dt_ns)
        # the store's latest accepted phase per peer, and its last few lockstep phases by step
        self.peers, self.peer_steps = self.store.peers, self.store.steps
        self.aggregate = self.selection.kind == "aggregate"
        self.agg = AggregateView(self.dsg, cfg.aggregator_id)  # --topology aggregate
        self.epoch = wire.new_epoch()  # this process's session id, on every message it sends
        self.phase_seq = self.cmd_seq = self.steps = self.step_errors = self.resets = 0
        self.paths: dict[str, int] = {p.value: 0 for p in wire.TrackerPath}
        self.last_jerk = 0.0
        self.theta_next: float | None = None
        """The own phase after the last step's update (sent with the command)."""
        self.last_step = -1
        self.left, self.control_s = False, 0.0
        self.driven = PlantDriven(self.vid)
        """Whether the plant drives the vehicle (its orphan: out of the states' barrier)."""
        self.omega_rad_s = self.ctrl.params.omega_rad_s
        sup = scenario_supervisor_params(scenario, self.dsg)
        #: The supervisor's car-following rule for this vehicle (box admission and the merge
        #: projection need every vehicle's plan: in-process only, see agent/safety/supervisor.py).
        self.supervisor = None if sup is None else Supervisor(
            self.dsg.network, replace(sup, admission=False, merge_projection=False),
            scenario.vehicle.length_m, scenario.vehicle.width_m,
        )
        #: The non-cooperating vehicles the roadside's proxies announce, and yielding to them.
        self.px = ProxyView(
            self.vid, self.dsg, self.seg_index, sup, scenario.vehicle.length_m,
            scenario.vehicle.width_m, scenario.speed_limit_mps, stream_ttl_ns=STATE_TTL_NS,
        )
        self.peer_age_steps: dict[str, int] = {}
        """How old (in steps of simulation time) the peer phases used in mean fields were."""
        self.peer_last_step: dict[str, int] = {}
        """Last step at which each peer's phase entered this agent's mean field."""
        self.r_sum, self.peers_used_sum = 0.0, 0
        self.latency_ns = Samples()
        """Phase publish (sender wall clock) to this control loop taking it [ns]."""
        self.loop = LoopCounters()
        """The Zenoh loop's barrier, router link and latency counters."""
        self._own: wire.PhaseMsg | None = None
        self._theta0 = math.nan
        self.reports = wire.ReportScreen(f"agent {self.vid}", cfg.roadside_id)
        """The roadside's misbehaviour reports: reported vehicles are out of the mean field and
        the spacing reset; a reported leader is planned around from its perceived state."""
        self.excluded_peer_steps = 0
        """Peer phases of steps left out because their sender was reported."""
        self._frozen: float | None = None
        self.crests = CrestGrants(self.vid, cfg.roadside_id, self.dsg.omega_rad_s, self.seg_index,
                                  self.epoch, box_hold_for(scenario, self.dsg)) if slots else None
        """``kuramoto-slots``: the crests the slot scheduler granted this vehicle."""
        self.slot_request: wire.SlotRequestMsg | None = None
        """A re-grant request of the last step, to publish before its command."""
        if slots and self.supervisor is None:
            raise ValueError("controller 'kuramoto-slots' needs the supervisor (it holds a "
                             "vehicle without a granted crest): scenario supervisor.enabled")

    @property
    def agg_ids(self) -> tuple[str, ...]:
        """Intersections (and the exit) with one aggregate per step."""
        return self.agg.ids

    # ------------------------------------------------------------------ inputs
    def take_phases(
        self, items: Sequence[tuple[str, bytes]], now_ns: int, rx_wall_ns: int | None = None
    ) -> None:
        """Screen drained peer phases (and aggregates); keep them in the store.

        ``rx_wall_ns`` (wall clock of the drain) records the publish-to-loop latency of phases
        that carry ``wall_ns``.
        """
        for key, payload in items:
            msg = self.phase_filter.accept(key, payload, now_ns)
            if isinstance(msg, wire.AggregateMsg):
                self.agg.take(msg, rx_wall_ns)
                continue
            if not isinstance(msg, wire.PhaseMsg) or msg.vehicle_id == self.vid:
                continue
            if rx_wall_ns is not None and msg.wall_ns is not None:
                self.latency_ns.add(rx_wall_ns - msg.wall_ns)
            self.store.take(msg)

    def take_reports(self, items: Sequence[tuple[str, bytes]], rx_ns: int) -> None:
        """Screen drained misbehaviour reports (``rx_ns``: this process's monotonic clock);
        only the roadside's (``cfg.roadside_id``) count, others are dropped and counted."""
        self.reports.take(items, rx_ns, self.last_step)

    @property
    def excluded(self) -> dict[str, int]:
        """Vehicles the roadside reports now, with the step of the report."""
        return self.reports.excluded

    def take_proxies(self, items: Sequence[tuple[str, bytes]], rx_ns: int) -> None:
        """Screen drained proxy payloads (:meth:`agent.onboard.proxies.ProxyView.take`)."""
        self.px.take(items, rx_ns)

    def noncooperating(self, st: wire.StateMsg) -> list[wire.ProxyMsg]:
        """The proxies that apply to ``st`` (:meth:`agent.onboard.proxies.ProxyView.for_state`)."""
        return self.px.for_state(st)

    def local_intersections(self, segment_id: str | None) -> frozenset[str]:
        """``--topology aggregate``: the phase keys to subscribe to
        (:meth:`agent.onboard.aggregate.AggregateView.local_intersections`)."""
        return self.agg.local_intersections(segment_id)

    def take_state(self, key: str, payload: bytes, rx_ns: int) -> wire.StateMsg | None:
        """Screen one drained state payload (``rx_ns``: this process's monotonic clock [ns]);
        None if dropped or not this vehicle's."""
        msg = self.state_filter.accept(key, payload, rx_ns)
        if not isinstance(msg, wire.StateMsg) or msg.vehicle_id != self.vid:
            return None
        return msg

    def barrier_missing(self, st: wire.StateMsg) -> list[str]:
        """Peers of ``st.active_ids`` whose phase for ``st.step`` (or later) is not in yet
        (``--topology aggregate``: :meth:`agent.onboard.aggregate.AggregateView.missing`)."""
        if st.active_ids is None:
            return []
        if self.aggregate:
            return self.agg.missing(st, self._own, self.store)
        return self.store.missing(st.active_ids, st.step)

    def barrier_wanted(self, st: wire.StateMsg) -> int:
        """A lower bound of the messages the barrier of ``st`` still waits for (each missing
        peer, aggregate or leader phase is one at least), so that the loop sleeps until that
        many arrived (:meth:`agent.runtime.zenoh_inbox.PeerPhaseInbox.wait_for_count`)."""
        return len(self.barrier_missing(st))

    def barrier_complete(self, st: wire.StateMsg) -> bool:
        """True when every peer of ``st.active_ids`` sent its phase for ``st.step`` (or later)."""
        if st.active_ids is None:
            return True
        if self.aggregate:
            return not self.agg.missing(st, self._own, self.store)
        return self.store.complete(st.active_ids, st.step)

    # ------------------------------------------------------------------ control
    def _gather(
        self, st: wire.StateMsg, own: wire.PhaseMsg, now_ns: int
    ) -> tuple[list[float], list[tuple[float, float]]]:
        """Mean-field phases (the own in the plant's order); (theta, s) of same-segment peers."""
        vid, step, peers = self.vid, st.step, self.peers  # locals: loops over every peer
        if st.active_ids is not None:
            order = [v for v in st.active_ids if v == vid or v in peers]
            if vid not in order:
                order.append(vid)
        else:
            order = [vid, *sorted(peers)]
        excluded, for_step = self.excluded, self.store.for_step
        msgs: dict[str, wire.PhaseMsg] = {}
        for pid in order:
            if pid == vid:
                continue
            if pid in excluded:  # reported by the roadside: its claims are not used
                self.excluded_peer_steps += 1
                continue
            m = for_step(pid, step, now_ns)
            if m is None:
                peers.pop(pid, None)
                continue
            msgs[pid] = m
        chosen = self.selection.select(own, list(msgs.values()))
        phases: list[float] = []
        same_seg: list[tuple[float, float]] = []
        ages, last, dt_ns = self.peer_age_steps, self.peer_last_step, self.dt_ns
        for pid in order:
            if pid == vid:
                phases.append(self._theta0)
                continue
            m = msgs.get(pid)
            if m is None:
                continue
            if m.phase_unwrapped_rad is not None:
                th = m.phase_unwrapped_rad if m.step == step else peer_phase(m, now_ns, True)
                if m.segment_id == st.segment_id:
                    same_seg.append((th, m.s_m))
            else:
                th = peer_phase(m, now_ns)
            if pid not in chosen:
                continue
            age = str(round((now_ns - m.stamp_ns) / dt_ns) if dt_ns else 0)
            ages[age] = ages.get(age, 0) + 1
            last[pid] = step
            phases.append(th)
        return phases, same_seg

    def begin_step(self, st: wire.StateMsg) -> wire.PhaseMsg:
        """Phase selection for the state's step; the phase *at* this step, to publish."""
        dsg = self.dsg
        seg = self.seg_index[st.segment_id]
        off = float(dsg.offsets_rad[seg])
        crest = None if self.crests is None else self.crests.apply(st, st.t_s)
        if crest is not None:  # the granted crest (follow_grants of the in-process run)
            self.ctrl.set_phase(SELF, crest)
            self.ctrl.release_hold(SELF)
        theta0 = self.ctrl.phase_of(SELF)
        if self.driven.resync(st.active_ids):  # the plant drove it: off its slot (it yields)
            theta0 = math.nan
            self.px.mark_disrupted(st.segment_id)
        if st.entered_segment or math.isnan(theta0):
            lam = float(dsg.wavelengths_m[seg])  # lambda_p (== wavelength_m unless design.optimise)
            theta0 = float(ph.position_to_phase(np.array([st.s_m]), off, lam)[0])
        self._theta0 = theta0
        plan = self.ctrl.plan_of(SELF)
        has_xy = st.x_m is not None and st.y_m is not None
        msg = wire.PhaseMsg(
            sender_id=self.vid,
            epoch=self.epoch,
            seq=self.phase_seq,
            stamp_ns=round(st.t_s * 1e9),
            vehicle_id=self.vid,
            intersection_id=next_intersection_id(dsg, seg),
            segment_id=st.segment_id,
            phase_rad=theta0,
            phase_unwrapped_rad=theta0,
            omega_rad_s=_clip(self.omega_rad_s, wire.MAX_ABS_OMEGA_RAD_S),
            speed_mps=st.speed_mps,
            s_m=st.s_m,
            step=st.step,
            plan_s_m=None if plan is None else tuple(
                np.minimum(np.maximum(plan, -wire.MAX_ABS_S_M), wire.MAX_ABS_S_M).tolist()
            ),
            wall_ns=time.time_ns(),
            x_m=st.x_m if has_xy else None,
            y_m=st.y_m if has_xy else None,
        )
        self.phase_seq += 1
        self._own = msg
        if self.cfg.lies and st.t_s >= self.cfg.fault_start_s:
            lie, self._frozen = lying_beacon(msg, self.cfg.fault, self._frozen)
            return lie
        return msg

    def finish_step(self, st: wire.StateMsg) -> wire.CmdMsg:
        """Mean field, spacing reset, tracker and command for the step begun last.

        Never raises: a failure in the computation holds the previous command (``HOLD``).
        """
        t0 = time.perf_counter()
        now_ns = round(st.t_s * 1e9)
        self.steps += 1
        self.last_step = st.step
        self.theta_next = None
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
            epoch=self.epoch,
            seq=self.cmd_seq,
            stamp_ns=now_ns,
            vehicle_id=self.vid,
            step=st.step,
            jerk_mps3=jerk,
            tracker=path,
            phase_next_rad=self.theta_next,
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
        """The step begun last: mean field, spacing reset, the controller on the own row and
        the leader's ghost row, the supervisor; the jerk and the tracker path."""
        own = self._own
        assert own is not None and own.step == st.step, "finish_step without begin_step"
        seg = self.seg_index[st.segment_id]
        theta0 = self._theta0
        proxies = self._drop_proxied(st)
        phases, same_seg = self._gather(st, own, now_ns)
        r, psi = self._coupling(st, phases, theta0)
        self.r_sum += r
        self.ctrl.set_phase(SELF, self._spacing_reset(st, theta0, psi, same_seg))
        batch = self._batch_rows(st, seg, now_ns)
        try:
            out = self.ctrl.step(
                batch.ids, batch.segments, batch.rows,
                np.zeros(batch.n, dtype=bool),  # phase selected in begin_step
                batch.leader, batch.leader_s_m, batch.same_segment,
                mean_field=(r, psi), tracked=1,  # one field for all rows (as all-to-all)
            )  # the ghost row's command is not applied: no fallback roll-out for it
        finally:
            if batch.n > 1:
                self.ctrl.forget(GHOST)
        jerk_rows = self._supervise(st, seg, batch, out.jerk_mps3 if self.crests is None
                                    else self.crests.hold_box(st, out.jerk_mps3), proxies, now_ns)
        if self.crests is not None:
            self.slot_request = self.crests.next_request(st, out.slot_miss)
        theta1 = float(out.theta_rad[0])
        self.theta_next = theta1 if math.isfinite(theta1) else None
        if st.entry_phase_lag_rad:  # admitted behind its crest: back to it (as in-process)
            self.ctrl.set_phase(SELF, self.ctrl.phase_of(SELF) - st.entry_phase_lag_rad)
        jerk = float(jerk_rows[0])
        jerk = _clip(0.0 if math.isnan(jerk) else jerk, wire.MAX_ABS_JERK_MPS3)
        path = _PATH_TO_WIRE.get(int(out.path[0]), wire.TrackerPath.FALLBACK)
        self.omega_rad_s = (theta1 - theta0) / self.dt_s
        return jerk, path

    def _drop_proxied(self, st: wire.StateMsg) -> list[wire.ProxyMsg]:
        """The proxies that apply to ``st``; none of their vehicles' phases is used."""
        proxies = self.noncooperating(st)
        for pm in proxies:
            self.store.peers.pop(pm.vehicle_id, None)
            self.store.steps.pop(pm.vehicle_id, None)
            self.px.vehicles.add(pm.vehicle_id)
        self.px.vehicle_steps += len(proxies)
        return proxies

    def _coupling(
        self, st: wire.StateMsg, phases: list[float], theta0: float
    ) -> tuple[float, float]:
        """The mean field ``(r, Psi)``: the roadside's aggregates (coupling off without this
        step's: the phase advances at omega_n) or the gathered phases."""
        if self.aggregate:
            agg = self.agg.mean_field(st.step)
            if agg is None:
                self.agg.misses += 1
                return 0.0, theta0
            self.peers_used_sum += self.agg.vehicles(st.step) - 1
            return agg
        self.peers_used_sum += len(phases) - 1
        r, psi = mean_field(np.asarray(phases), ALL_TO_ALL)
        return float(r), float(psi)

    def _spacing_reset(
        self, st: wire.StateMsg, theta0: float, psi: float, same_seg: list[tuple[float, float]]
    ) -> float:
        """The own phase after the spacing reset (eq. resetting) against every vehicle ahead
        on the segment, as the batch does."""
        if not same_seg:
            return theta0
        th_all = np.asarray([theta0] + [t for t, _ in same_seg])
        s_all = np.asarray([st.s_m] + [s for _, s in same_seg])
        th_r, reset = ph.spacing_reset(  # one mean phase for all (as in _control)
            th_all, psi, np.zeros(th_all.size, dtype=np.int64), s_all,
            self.ctrl.params.reset_epsilon_rad,
        )
        if bool(reset[0]):
            self.resets += 1
        return float(th_r[0])

    def _batch_rows(self, st: wire.StateMsg, seg: int, now_ns: int) -> ControlRows:
        """The own row and the leader's ghost row (:func:`agent.onboard.control_rows.
        control_rows`), the ghost seeded with the leader's phase and plan of this step."""
        lp = None
        if st.leader_id is not None and st.leader_gap_m is not None:
            # a reported leader is planned around from its perceived state (the plant's
            # leader fields) alone: none of its claims (phase, plan) are used
            lp = (None if st.leader_id in self.excluded
                  else self.store.for_step(st.leader_id, st.step, now_ns))
        batch = control_rows(st, seg, len(self.dsg.network.segments),
                             self.scenario.vehicle.length_m, lp)
        if batch.n > 1 and lp is not None:
            if batch.seeded and lp.phase_unwrapped_rad is not None:
                self.ctrl.set_phase(GHOST, lp.phase_unwrapped_rad)
            if lp.plan_s_m is not None and lp.step == st.step:
                self.ctrl.seed_plan(GHOST, lp.plan_s_m)
        return batch

    def _supervise(
        self, st: wire.StateMsg, seg: int, batch: ControlRows, jerk_rows: NDArray[np.float64],
        proxies: list[wire.ProxyMsg], now_ns: int,
    ) -> NDArray[np.float64]:
        """The supervisor's car-following rule of the bundled run, towards the leader's state
        as the plant reports it (the same inputs, so the same jerk); held for an announced
        non-cooperating vehicle it must yield to."""
        if self.supervisor is None:
            return jerk_rows
        n = batch.n
        none = np.full(n, -1, dtype=np.int64)
        fleet = FleetStep(st.t_s, self.dt_s, batch.ids, batch.segments, none, none, batch.rows,
                          batch.leader, batch.leader_s_m, [None] * n)
        hold = np.zeros(n, dtype=bool)
        if self.crests is not None and self.crests.ungranted:  # no granted crest: wait
            hold[0] = True
            self.crests.count_hold()
        disrupted = self.px.note_disruption(st, proxies, DISRUPTED_SPEED_MPS)
        if (proxies or disrupted) and self.px.gate is not None:
            hold[0] = self.px.must_yield(st, seg, proxies, disrupted, now_ns, self.store,
                                         self.ctrl.plan_of(SELF), self.dt_s)
        jerk_rows, _held = self.supervisor.step(fleet, jerk_rows, hold)
        return jerk_rows

    def report(self) -> dict[str, Any]:
        """Counters for the run summary (:func:`agent.onboard.agent_report.agent_report`)."""
        return agent_report(self)
