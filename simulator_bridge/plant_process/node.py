"""The bundled grid plant as a Zenoh node, lockstep: ``kv2x plant``.

``kv2x plant --connect tcp/HOST:PORT --network NAME --vehicles N [--summary FILE.json]
[--deadline-ms D] [--startup-timeout-s T] [--zenoh-config FILE.json5] [--wait-spat]``

The flags are the fields of :class:`agent.runtime.process_config.PlantConfig`; each may also
come from ``KV2X_<FIELD>`` (``KV2X_VEHICLES``, ``KV2X_CONNECT``, ...) or a TOML/JSON5 file
(``--config-file``, ``[plant]`` table), flags first (:mod:`agent.runtime.process_config`).

``--zenoh-config`` starts the session config from a zenoh client config file (e.g. the
``plant.json5`` of ``kv2x pki init``: the plant's certificate for mutual TLS); ``--connect``, if
given, replaces its endpoints (:func:`agent.runtime.session.session_config`).

The node owns the scenario (``--scenario paper|FILE``, with its demand cut to the first ``N``
vehicles, ids ``"0"..."N-1"``, and ``--drain-s``: :func:`small_scenario`) and serves it on the
``design`` queryable with its content hash, which every other process checks before its first
step (:mod:`agent.runtime.design_check`). It waits until ``N`` agents are alive (liveliness
``alive/agent/*``; with ``--wait-spat`` also a SPaT broadcaster, ``alive/spat/*``, which
declares its phase subscription before its token, so it hears the feed from step 0) and every
state publisher has a subscriber, then per step ``k``:

1. publishes a :class:`~wire.StateMsg` for every active vehicle on ``state/<vehicle>``
   (and a last one with ``left_network=True`` for vehicles that left in step ``k-1``),
2. waits (on a condition, no sleeps) until it holds every active vehicle's
   :class:`~wire.CmdMsg` with ``step == k`` or the deadline passes (orphans are not waited
   for: :class:`~simulator_bridge.plant_process.orphans.OrphanPolicy`); a missing command is a
   *missed deadline* and the vehicle's own fallback law drives it (its last command while
   valid, then braking towards its next stop line unless committed to the box, within the
   car-following law: :mod:`~simulator_bridge.plant_process.fallback`; the summary's
   ``fallback``). With ``--clock realtime`` step ``k`` starts at
   ``k / rate`` on the wall clock (``--rate-hz``, default ``1 / dt``) and the wait ends at the
   start of the next step at the latest (``--deadline-ms`` still caps it): the plant never waits
   beyond the step period, a late step is counted as an ``overrun``,
3. runs the :class:`~simulator_bridge.evaluation.safety.SafetyMonitor` and advances the plant.

``--controller kuramoto-slots``: the plant runs on the half-wave clock; the half-wave slot
scheduler runs in the roadside wave-slot manager (``python -m infrastructure.slots.wave_node``,
manager id = ``--plant-id``), which the plant waits for at startup and asks, in lockstep
(:mod:`simulator_bridge.plant_process.wave_link`): its entry gate asks for each head of an entry
queue, and in step 2, once the commands are in, a tick lets the manager move the vehicles that
entered a segment to their next hop, answer the re-grant requests and publish the new grants
(``slot_grant/<manager>/<vehicle>``) before the plant's next states, which name the newest grant
(``StateMsg.grant_id``). An unanswered question is counted and refused (safety first).

At the end it writes the same metrics as :func:`simulator_bridge.runs.simulate.summarize` plus the
lockstep counters to ``--summary``.
"""

from __future__ import annotations

import argparse
import logging
import os
import threading
import time
from typing import Any

import numpy as np

from agent import wire
from agent.coordination.phase import order_parameter
from agent.design.network_design import Design, design
from agent.runtime.process import Subcommand
from agent.runtime.process_config import PlantConfig, add_config_arguments
from agent.safety.slot_reservation import SlotReservation
from agent.scenario.model import Scenario
from simulator_bridge.evaluation.episode import Command
from simulator_bridge.plant.grid import GridPlant, Observation
from simulator_bridge.plant_process.agent_lifecycle import AgentRequests
from simulator_bridge.plant_process.lockstep import (
    CommandGate,
    OrphanPolicy,
    Orphans,
    ProxyOutbox,
    StateOutbox,
    StepClock,
)
from simulator_bridge.plant_process.plant_run import (
    PlantRun,
    plant_result,
    plant_run,
    plant_stops,
    small_scenario,
)
from simulator_bridge.plant_process.roadside_monitor import EntryLags, RoadsideMonitor
from simulator_bridge.plant_process.settings import (
    check_misbehaviour,
    check_rate,
    misbehaviour_params,
    options,
    vehicle_fallback,
)
from simulator_bridge.plant_process.wave_link import WaveLink
from simulator_bridge.runs.kuramoto_episode import counting_stops
from simulator_bridge.runs.result import RunResult
from simulator_bridge.runs.simulate import summarize

__all__ = ["OrphanPolicy", "build_parser", "check_misbehaviour", "check_rate", "main", "options",
           "register", "run_plant", "small_scenario"]

LOG = logging.getLogger("kv2x.plant")


class _Lockstep:
    """The plant's side of one lockstep run: the episode callbacks (``before_step``,
    ``control``, ``after_step``) over a Zenoh node whose publishers and inboxes are open."""

    def __init__(
        self, opts: PlantConfig, stop: threading.Event, node: Any, pubs: dict[str, Any],
        scenario: Scenario, plant: GridPlant, vids: list[str], orphan: OrphanPolicy,
        proxy_pubs: dict[str, Any] | None = None, clock_design: Design | None = None,
        link: WaveLink | None = None,
    ) -> None:
        # the design the controllers run on (kuramoto-slots: the half-wave clock)
        dsg = design(scenario) if clock_design is None else clock_design
        net = dsg.network
        dt = scenario.sim.dt_s
        veh = scenario.vehicle
        self.opts, self.stop, self.node = opts, stop, node
        self.pubs, self.plant, self.vids = pubs, plant, vids
        self.reservation: SlotReservation | None = None
        """The route slot reservation whose mean phase :meth:`control` keeps up to date."""
        self.link = link
        """``kuramoto-slots``: the questions to the roadside wave-slot manager."""
        self.agents = node.presence(wire.alive_subscription(opts.network, "agent"))
        self.lifecycle = None if opts.agent_requests is None else AgentRequests(
            plant, vids, opts.agent_requests)  # agents on demand: none waited for at start
        self.spats = node.presence(wire.alive_subscription(opts.network, "spat"))
        # keep_all: every payload reaches the receive filter (a forged one cannot replace a
        # genuine one of the step unseen)
        self.phase_box = node.inbox(wire.phase_subscription(opts.network), keep_all=True)
        self.counters: dict[str, Any] = {
            "missed_deadlines": 0, "late_cmds": 0, "foreign_cmds": 0, "steps_with_miss": 0,
            "cmds_expected": 0, "overruns": 0, "router_losses": 0, "outage_s": 0.0,
            "orphan_late_answers": 0,
        }
        self.cmd_box = node.inbox(f"kv2x/{opts.network}/cmd/*", keep_all=True)
        self.gate = CommandGate(self.cmd_box, self.counters)
        self.phase_filter = wire.ReceiveFilter(
            max_age_ns=round(1e9), max_skew_ns=round(2 * dt * 1e9)
        )
        self.phases: dict[str, wire.PhaseMsg] = {}
        self.monitor: RoadsideMonitor | None = None
        self.mb_pubs: dict[str, Any] = {}
        # the entry links' phase lags, handed to the agents on their first states
        lags = None if plant.entry_link is None else EntryLags(
            plant.entry_link.take_phase_lag, dsg)
        if opts.misbehaviour_detection:
            import zenoh

            # kuramoto-slots: a granted vehicle's honest claim is its granted crest; kuramoto:
            # on its entry segment the crest of its entry lag (or the whole waves behind it that a
            # hold and the resets it is seen to make allow)
            self.monitor = RoadsideMonitor(
                dsg, vids, misbehaviour_params(opts, scenario), dt, opts.plant_id,
                expected_phase=None if link is None else link.expected_phase,
                entry_crest=None if lags is None or link is not None else lags.expected_phase,
                entry_lag=None if lags is None else lags.lag_at,
            )
            self.mb_pubs = {
                v: node.publisher(wire.misbehaviour_key(opts.network, v),
                                  congestion_control=zenoh.CongestionControl.BLOCK)
                for v in vids
            }
        self.paths: dict[str, int] = {p.value: 0 for p in wire.TrackerPath}
        self.outbox = StateOutbox(net, vids, opts.plant_id, veh.length_m)
        if link is not None:
            self.outbox.grant_ids = link.last_grant
        if lags is not None:
            self.outbox.entry_phase_lag = lags.take
        self.proxy_pubs = proxy_pubs
        """Proxy publisher per vehicle (None: ``proxies`` off, orphans are not announced)."""
        self.proxy_out = ProxyOutbox(net, vids, opts.plant_id)
        self.orphans = Orphans(
            orphan, vids, net, veh.length_m, scenario.design.safety_distance_m, dt
        )
        self.fallback = vehicle_fallback(opts, scenario, dsg, vids)
        """The vehicles' own law for a step without a fresh command (late, lost, dropped)."""
        realtime = opts.clock == "realtime"
        self.clock = StepClock((opts.rate_hz or 1.0 / dt) if realtime else opts.pace_hz, realtime)
        self.last_jerk = np.zeros(len(vids))
        self.active_prev: set[int] = set()
        self.alive_prev: frozenset[str] = frozenset()
        self.step_wall_ms: list[float] = []
        self._t_step0 = 0.0

    def _tick_manager(
        self, obs: Observation, step: int, got: dict[str, wire.CmdMsg], need: dict[str, int]
    ) -> None:
        """``kuramoto-slots``: the step's tick to the wave-slot manager with the mean phase
        after this step's update, in the plant's order (as in-process), before that mean phase
        of the next step is observed (:meth:`WaveLink.tick`)."""
        assert self.link is not None
        ph = [x for x in (got[v].phase_next_rad for v in need if v in got) if x is not None]
        psi = float(order_parameter(np.asarray(ph))[1]) if ph else None
        self.link.tick(obs, step, obs.t_s + self.plant.dt_s, psi)

    def wait_for_peers(self) -> None:
        """Wait for every agent (and with ``wait_spat`` a SPaT broadcaster) and for a
        subscriber on every state key; :class:`TimeoutError` after ``startup_timeout_s``."""
        opts, agents = self.opts, self.agents
        n_v = len(self.vids) if self.lifecycle is None else 0
        deadline0 = time.monotonic() + opts.startup_timeout_s
        if not agents.wait_until(lambda keys: len(keys) >= n_v, timeout_s=opts.startup_timeout_s):
            raise TimeoutError(
                f"only {len(agents.alive())} of {n_v} agents alive after "
                f"{opts.startup_timeout_s} s"
            )
        if opts.wait_spat and not self.spats.wait_until(
            lambda keys: len(keys) >= 1, timeout_s=max(0.1, deadline0 - time.monotonic())
        ):
            raise TimeoutError(f"no SPaT broadcaster alive after {opts.startup_timeout_s} s")
        for v, pub in self.pubs.items() if self.lifecycle is None else ():
            if not pub.wait_matching(max(0.1, deadline0 - time.monotonic())):
                raise TimeoutError(f"no subscriber on {pub.key_expr!r} (agent {v})")
        if self.link is not None:
            self.link.wait_ready(max(0.1, deadline0 - time.monotonic()))
        self.clock.start()

    def _pause_for_router(self, step: int) -> None:
        """Roadside router lost: pause the lockstep (no states, no orphaning) until it is back
        and the agents alive before have re-declared themselves."""
        opts, node, agents = self.opts, self.node, self.agents
        t_lost = time.monotonic()
        self.counters["router_losses"] += 1
        LOG.warning("plant: lost the router before step %d; lockstep paused", step)
        pause = threading.Event()  # never set: timed waits between probes
        while not node.connected() and not self.stop.is_set():
            if time.monotonic() - t_lost > opts.router_outage_s:
                raise TimeoutError(f"router lost for more than {opts.router_outage_s} s")
            pause.wait(0.05)
        want = {v for v in self.alive_prev if int(v) not in self.orphans.step_of}

        def back(keys: frozenset[str]) -> bool:
            return want <= {k.rsplit("/", 1)[-1] for k in keys}

        agents.wait_until(back, timeout_s=opts.reconnect_wait_s)
        end_m = time.monotonic() + opts.reconnect_wait_s
        for v in sorted(want & agents.alive_ids("agent")):
            self.pubs[v].wait_matching(max(0.05, end_m - time.monotonic()))
        gone = time.monotonic() - t_lost
        self.counters["outage_s"] = round(float(self.counters["outage_s"]) + gone, 3)
        self.clock.shift(gone)  # a paced/realtime clock resumes where it stopped
        LOG.warning("plant: router back after %.2f s; resuming at step %d with %d of %d"
                    " agents", gone, step, len(want & agents.alive_ids("agent")), len(want))

    def before_step(self, step: int) -> bool:
        """Wait out a router outage, then for the wall-clock start of ``step``."""
        if not self.node.connected():
            self._pause_for_router(step)
        if self.lifecycle is not None:
            self.lifecycle.before_step(self.agents, self.pubs, self.opts.startup_timeout_s,
                                       self.stop.is_set)
        self.clock.wait_for(step)
        self._t_step0 = time.perf_counter()
        return True

    def control(self, obs: Observation, step: int) -> Command:
        """Publish the step's states, collect the agents' commands, drive the orphans."""
        vids, orphans = self.vids, self.orphans
        now_ns = round(obs.t_s * 1e9)
        # orphans: agents gone or not answering, back once they answer (orphans.OrphanPolicy)
        alive = self.alive_prev = self.agents.alive_ids("agent")
        orphans.answered |= self.gate.take_late(  # the slow orphans' answers in by now
            step - 1, {vids[i]: i for i in orphans.step_of if orphans.slow(i)}, now_ns)
        self.fallback.void_plan(orphans.mark(obs, alive, step))
        barrier = tuple(vids[i] for i in obs.ids.tolist() if i not in orphans.step_of)
        # 1. states (and goodbyes for vehicles that left in the last step), encoded first
        # and then put back to back, so no agent can answer before every state is out
        # the proxies of the orphans first: the agents hold them when their state arrives
        # (one publisher session, one priority lane: FIFO)
        if self.proxy_pubs is not None and orphans.step_of:
            reasons = {v: r["reason"] for v, r in orphans.report.items()}
            for vid, proxy in self.proxy_out.proxies(obs, step, orphans.step_of, reasons):
                self.proxy_pubs[vids[vid]].publish(proxy)
        gone = self.active_prev - set(obs.ids.tolist())
        slow = frozenset(i for i in obs.ids.tolist() if orphans.slow(i))
        probed = {vids[i]: i for i in sorted(slow) if orphans.probed(i, step)}
        silent = orphans.silent  # no agent; a slow orphan's agent gets the probes' states
        skip = {i: k for i, k in orphans.step_of.items() if vids[i] not in probed}
        outbox = self.outbox.goodbyes(gone, step, obs.t_s)
        outbox += self.outbox.states(obs, step, barrier, skip)
        payloads = [(self.pubs[vids[vid]], wire.encode(msg)) for vid, msg in outbox]
        for pub, payload in payloads:
            pub.put(payload)
        # 2. commands for this step: waited for from the barrier's live agents (from the probed
        # slow orphans' if none), taken (not applied) from the probed slow orphans' agents
        need = {vids[int(i)]: int(i) for i in obs.ids if int(i) not in orphans.step_of}
        expect = {**need, **probed}
        waitable = {v for v in need if v in alive} or set(probed)
        timeout = self.clock.cmd_timeout_s(step, self.opts.deadline_ms / 1000.0)
        got = self.gate.collect(step, expect, waitable, now_ns, timeout, self.stop)
        got = self.fallback.drop(got, expect, self.counters)  # fault injection (0: none)
        orphans.count_misses(expect, got)
        got = {v: msg for v, msg in got.items() if v in need}
        for v, msg in got.items():
            self.last_jerk[need[v]] = msg.jerk_mps3
            self.paths[msg.tracker.value] += 1
        if self.link is not None:
            self._tick_manager(obs, step, got, need)
        elif self.reservation is not None and (ph := [  # after this step's update, in order
                x for x in (got[v].phase_next_rad for v in need if v in got) if x is not None]):
            psi = float(order_parameter(np.asarray(ph))[1])  # as in-process
            self.reservation.observe(obs.t_s + self.plant.dt_s, psi)
        # the plant's driver for agentless orphans (bounded by the car-following law), the
        # vehicles' fallback law for every missing command (slow orphans' included)
        orphans.drive(obs, step, self.last_jerk)
        self.fallback.drive(obs, {**need, **{vids[i]: i for i in slow}}, got, silent,
                            self.last_jerk, orphans.misses_in_row, slow)
        # coherence over this step's phases (the barrier's), in the plant's order
        claims: list[wire.PhaseMsg] = []
        for item in self.phase_box.drain():
            pm = self.phase_filter.accept(item.key_expr, item.payload, now_ns)
            if isinstance(pm, wire.PhaseMsg):
                self.phases[pm.vehicle_id] = pm
                claims.append(pm)
        if self.monitor is not None:
            # the roadside's check of every claim against what it perceived at the claim's step
            self.monitor.perceive(obs, step, gone)
            for rep in [*self.monitor.check(claims), *self.monitor.repeats(step, obs.t_s)]:
                self.mb_pubs[rep.vehicle_id].publish(rep)
        # a vehicle the roadside reports is out of r, as it is out of every agent's mean field
        liars = self.monitor.flagged() if self.monitor is not None else set()
        th = [
            self.phases[v].phase_rad for v in need
            if v in self.phases and self.phases[v].step in (None, step) and v not in liars
        ]
        r = float(order_parameter(np.asarray(th))[0]) if th else None
        self.active_prev = set(obs.ids.tolist())
        jerk = self.last_jerk[obs.ids] if obs.ids.size else np.zeros(0)
        return Command(jerk_mps3=jerk, r=r)

    def after_step(self, step: int) -> None:
        """Tow the orphans that stand still; time the step."""
        self.orphans.tow(self.plant, step)
        self.step_wall_ms.append(1000.0 * (time.perf_counter() - self._t_step0))

    def say_goodbye(self, step: int) -> None:
        """Goodbyes for the vehicles that left in the last step."""
        obs = self.plant.observe()
        gone = self.active_prev - set(obs.ids.tolist())
        for vid, msg in self.outbox.goodbyes(gone, step, obs.t_s):
            self.pubs[self.vids[vid]].publish(msg)

    def report(self, step: int, loop_s: float, cmd_inbox: dict[str, Any]) -> dict[str, Any]:
        """The ``lockstep`` block of the summary."""
        lock = self.counters
        lock["overruns"] = self.clock.overruns
        sw = np.asarray(self.step_wall_ms) if self.step_wall_ms else np.zeros(1)
        return {
            **lock,
            "deadline_s": self.opts.deadline_ms / 1000.0, "pace_hz": self.opts.pace_hz,
            "clock": self.opts.clock, "rate_hz": self.clock.rate_hz,
            "orphan_probes": self.orphans.probes, "orphan_answers": self.orphans.answers,
            "missed_deadline_fraction": round(
                lock["missed_deadlines"] / lock["cmds_expected"], 6
            ) if lock["cmds_expected"] else 0.0,
            "loop_wall_s": round(loop_s, 3),
            "step_wall_ms_mean": round(1000 * loop_s / max(step, 1), 3),
            "step_wall_ms_p50": round(float(np.percentile(sw, 50)), 3),
            "step_wall_ms_p99": round(float(np.percentile(sw, 99)), 3),
            "cmd_wait_s_total": round(self.gate.wait_s_total, 3),
            "by_step": self.gate.by_step,
            "states_sent": self.outbox.seq,
            "cmd_rx": self.gate.filter.summary(),
            "phase_rx": self.phase_filter.summary(),
            "rx_drops_by_stream": {"cmd": self.gate.filter.stream_drops(),
                                   "phase": self.phase_filter.stream_drops()},
            "cmd_inbox": cmd_inbox,
            "stopped_early": self.stop.is_set(),
        }


def run_plant(
    opts: PlantConfig, stop: threading.Event, *, orphan: OrphanPolicy | None = None,
    scenario: Scenario | None = None,
) -> dict[str, Any]:
    """Run the lockstep loop; return the summary (``summarize`` keys plus ``lockstep``).

    ``scenario`` (default: ``opts.scenario`` loaded) is capped to ``opts.vehicles`` and
    ``opts.drain_s`` (:func:`small_scenario`); the plant serves it on the design key
    (:mod:`agent.runtime.design_check`) from before its token until the end."""
    from agent.runtime.design_check import design_msg, serve_design
    from agent.runtime.session import session_config
    from agent.runtime.zenoh_io import ZenohNode

    t_wall0 = time.perf_counter()
    run = plant_run(opts, orphan, scenario)
    with ZenohNode(session_config(opts.connect, opts.zenoh_config)) as node:
        pubs, proxy_pubs = _state_publishers(node, opts, run.vids)
        design_q = serve_design(node.session, opts.network, design_msg(  # noqa: F841 (kept)
            run.base, vehicles=opts.vehicles, drain_s=opts.drain_s, sender_id=opts.plant_id))
        link = _wave_link(opts, node, run)
        ls = _Lockstep(opts, stop, node, pubs, run.scenario, run.plant, run.vids, run.orphan,
                       proxy_pubs, run.clock_design, link)
        ls.reservation = run.reservation
        node.token(wire.alive_key(opts.network, "plant", opts.plant_id))
        ls.wait_for_peers()
        ep = run.episode
        forget = None if link is None else link.forget_one
        stops = plant_stops(run)
        control = counting_stops(ls.control, stops, lambda ids: run.plant.hop[ids])
        ep.run(control, before_step=ls.before_step, after_step=ls.after_step, stop=stop,
               forget=forget)
        loop_s = time.perf_counter() - ls.clock.t0
        ls.say_goodbye(ep.step)
        cmd_inbox = dict(ls.cmd_box.counts)
    res = plant_result(run, f"{opts.controller}-zenoh", ls.paths, stops, t_wall0)
    if opts.trajectories is not None and res.trajectories:
        opts.trajectories.parent.mkdir(parents=True, exist_ok=True)
        np.savez(opts.trajectories, **res.trajectories)  # type: ignore[arg-type]
    out = summarize(res)
    out.update(_lockstep_summary(opts, run, ls, res))
    out["lockstep"] = ls.report(ep.step, loop_s, cmd_inbox)
    return out


def _wave_link(opts: PlantConfig, node: Any, run: PlantRun) -> WaveLink | None:
    """``kuramoto-slots``: the link to the wave-slot manager (its id: ``plant_id``), the
    plant's entry gate through it; its answers are waited for at most ``deadline_ms``."""
    if opts.controller != "kuramoto-slots":
        return None
    link = WaveLink(node, opts.network, opts.plant_id, opts.plant_id, run.vids,
                    run.clock_design.omega_rad_s, opts.deadline_ms / 1000.0)
    link.attach(run.plant, run.demand)
    return link


def _state_publishers(
    node: Any, opts: PlantConfig, vids: list[str]
) -> tuple[dict[str, Any], dict[str, Any] | None]:
    """One state publisher per vehicle, and one proxy publisher each (None: proxies off)."""
    import zenoh

    pubs = {
        v: node.publisher(
            wire.state_key(opts.network, v),
            congestion_control=zenoh.CongestionControl.BLOCK,
            # same priority as phases: one FIFO lane, so a state never overtakes the
            # phases the peers made before answering the previous step
            priority=zenoh.Priority.REAL_TIME,
            express=True,
        )
        for v in vids
    }
    proxy_pubs = {
        v: node.publisher(
            wire.proxy_key(opts.network, v),
            congestion_control=zenoh.CongestionControl.BLOCK,
            priority=zenoh.Priority.REAL_TIME,  # the states' lane: ahead of them
            express=True,
        )
        for v in vids
    } if opts.proxies else None
    return pubs, proxy_pubs


def _lockstep_summary(
    opts: PlantConfig, run: PlantRun, ls: _Lockstep, res: RunResult
) -> dict[str, Any]:
    """The blocks the distributed run adds to :func:`summarize`'s (``lockstep`` aside)."""
    out: dict[str, Any] = {"orphans": ls.orphans.report, "fallback": ls.fallback.report()}
    if ls.monitor is not None:
        out["misbehaviour"] = ls.monitor.report()
    out["proxy"] = {"enabled": opts.proxies, **ls.proxy_out.report()}
    if ls.lifecycle is not None:
        out["agent_lifecycle"] = ls.lifecycle.report
    if ls.link is not None:  # the scheduler's counters are the manager's (its report)
        out["slot_reservation"] = {"link": ls.link.report()}
    elif run.reservation is not None:
        out["slot_reservation"] = run.reservation.report()
    # every 10th step: [t_s, r] over the step's phases (the barrier's); NaN rows: steps whose
    # phases trailed their commands (other priority lane)
    out["coherence_over_time"] = [
        [round(float(t), 2), round(float(r), 5)] for t, r in res.coherence[::10]
        if np.isfinite(r)
    ]
    return out


def _add_arguments(p: argparse.ArgumentParser) -> None:
    add_config_arguments(p, PlantConfig)  # the flags are PlantConfig's fields


def _run(args: argparse.Namespace) -> int:
    from agent.runtime.node_main import run_node

    return run_node(
        "plant", "plant", lambda: options(args, os.environ), run_plant,
        report_path=lambda cfg: cfg.summary, fatal=(TimeoutError,),
        exit_code=lambda summary: 1 if summary["lockstep"]["stopped_early"] else 0,
    )


COMMAND = Subcommand(
    "plant", "Run the grid plant as a Zenoh node.",
    "run the grid plant as a lockstep Zenoh node",
    _add_arguments, _run, fast_exit=True,
)
build_parser, register, main = COMMAND.entry_points(__name__)
