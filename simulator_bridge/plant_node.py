"""The bundled grid plant as a Zenoh node, lockstep: ``kv2x plant``.

``kv2x plant --connect tcp/HOST:PORT --network NAME --vehicles N [--summary FILE.json]
[--deadline-ms D] [--startup-timeout-s T] [--zenoh-config FILE.json5] [--wait-spat]``

The flags are the fields of :class:`runtime.process_config.PlantConfig`; each may also
come from ``KV2X_<FIELD>`` (``KV2X_VEHICLES``, ``KV2X_CONNECT``, ...) or a TOML/JSON5 file
(``--config-file``, ``[plant]`` table), flags first (:mod:`runtime.process_config`).

``--zenoh-config`` starts the session config from a zenoh client config file (e.g. the
``plant.json5`` of ``kv2x pki init``: the plant's certificate for mutual TLS); ``--connect``, if
given, replaces its endpoints (:func:`runtime.session.session_config`).

The node owns the scenario (``--scenario paper|FILE``, with its demand cut to the first ``N``
vehicles, ids ``"0"..."N-1"``, and ``--drain-s``: :func:`small_scenario`) and serves it on the
``design`` queryable with its content hash, which every other process checks before its first
step (:mod:`runtime.design_check`). It waits until ``N`` agents are alive (liveliness
``alive/agent/*``; with ``--wait-spat`` also a SPaT broadcaster, ``alive/spat/*``, which
declares its phase subscription before its token, so it hears the feed from step 0) and every
state publisher has a subscriber, then per step ``k``:

1. publishes a :class:`~wire.StateMsg` for every active vehicle on ``state/<vehicle>``
   (and a last one with ``left_network=True`` for vehicles that left in step ``k-1``),
2. waits (on a condition, no sleeps) until it holds every active vehicle's
   :class:`~wire.CmdMsg` with ``step == k`` or the deadline passes (vehicles whose agent's
   liveliness token is gone are not waited for); a missing command is a *missed deadline* and
   the vehicle's previous command is held. With ``--clock realtime`` step ``k`` starts at
   ``k / rate`` on the wall clock (``--rate-hz``, default ``1 / dt``) and the wait ends at the
   start of the next step at the latest (``--deadline-ms`` still caps it): the plant never waits
   beyond the step period, a late step is counted as an ``overrun``,
3. runs the :class:`~simulator_bridge.safety.SafetyMonitor` and advances the plant.

At the end it writes the same metrics as :func:`simulator_bridge.simulate.summarize` plus the
lockstep counters to ``--summary``.
"""

from __future__ import annotations

import argparse
import logging
import math
import os
import sys
import threading
import time
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

import wire
from core.design import design
from core.network import Network
from core.phase import order_parameter
from core.scenario import PAPER, Scenario, load_scenario
from runtime.process import Subcommand, stop_on_signals, write_json_atomic
from runtime.process_config import (
    ConfigError,
    PlantConfig,
    SettingError,
    add_config_arguments,
    load_config,
)
from simulator_bridge.demand import Demand, generate_demand
from simulator_bridge.fuel import (
    SMALL_CAR_1L2_GASOLINE_LINE,
    SMALL_HATCHBACK_1L2,
    step_fuel_and_losses,
)
from simulator_bridge.plant import GridPlant, Observation
from simulator_bridge.safety import SafetyMonitor
from simulator_bridge.simulate import RunResult, TrajectoryRecorder, summarize

__all__ = [
    "OrphanPolicy", "build_parser", "main", "register", "run_plant",
    "small_scenario",
]

LOG = logging.getLogger("kv2x.plant")


@dataclass(frozen=True)
class OrphanPolicy:
    """What the plant does with a vehicle whose agent is gone (liveliness token withdrawn, or
    ``after_misses`` missed deadlines in a row): the vehicle is *orphaned* for good.

    1. For ``hold_steps`` steps its last command is held (the agent may only be slow).
    2. Then the plant drives it: jerk-limited (``jerk_mps3``) braking at ``brake_mps2`` to a stop
       before its next stop line; a vehicle that cannot stop before the line any more (or is in
       the intersection box, or on an exit segment) holds its speed (accel -> 0). On top, the
       leader rule: never less deceleration than needed to match the leader's speed before the
       gap closes to the headway, up to ``max_brake_mps2``.
    3. A vehicle stopped for ``tow_after_s`` is towed: removed from the network (not counted as
       finished), so the vehicles queued behind it can go on.

    Orphans leave the barrier list (``StateMsg.active_ids``) at once, so the other agents drop
    them from their mean field in the same step.
    """

    hold_steps: int = 3
    after_misses: int = 10
    brake_mps2: float = 2.0
    max_brake_mps2: float = 6.0
    jerk_mps3: float = 10.0
    tow_after_s: float = 1.0


def small_scenario(
    n_vehicles: int, drain_s: float = 200.0, scenario: Scenario = PAPER
) -> tuple[Scenario, Demand]:
    """``scenario`` (default the paper's) with its seeded demand cut to the first
    ``n_vehicles`` arrivals (generated over a longer horizon if it has fewer), its drain set
    to ``drain_s`` and its metrics counting every vehicle: what ``kv2x plant --vehicles N
    --drain-s D --scenario S`` runs."""
    if n_vehicles < 1:
        raise ValueError(f"n_vehicles={n_vehicles} must be >= 1")
    net = design(scenario).network
    duration = 1.0
    while True:
        dem = generate_demand(net, scenario.demand.model_copy(update={"duration_s": duration}))
        if dem.n >= n_vehicles or duration > 86_000:
            break
        duration *= 1.3
    n = min(n_vehicles, dem.n)
    dem = Demand(
        dem.arrival_s[:n], dem.entry[:n], dem.routes[:n], dem.route_moves[:n],
        dem.route_length_m[:n],
    )
    capped = scenario.model_copy(
        update={
            "demand": scenario.demand.model_copy(update={"duration_s": duration}),
            "sim": scenario.sim.model_copy(update={"drain_s": drain_s}),
            "metrics": scenario.metrics.model_copy(update={"first_vehicle": 1, "last_vehicle": n}),
        }
    )
    return capped, dem


def _clip(x: float, lim: float, lo: float | None = None) -> float:
    return float(min(max(x, -lim if lo is None else lo), lim))


def _orphan_jerk(
    obs: Observation, row: int, net: Network, veh_length_m: float, headway_m: float,
    dt_s: float, pol: OrphanPolicy,
) -> float:
    """Jerk of the plant's fallback driver for an orphaned vehicle (see :class:`OrphanPolicy`)."""
    seg = int(obs.seg[row])
    s, v, a = float(obs.s_m[row]), float(obs.v_mps[row]), float(obs.a_mps2[row])
    length = float(net.length_m[seg])
    in_box = s < -length and int(obs.move[row]) >= 0
    d_stop = v * v / (2.0 * pol.brake_mps2)
    exit_seg = net.segments[seg].downstream < 0
    committed = in_box or exit_seg or s + d_stop > -1.0
    target = 0.0 if committed else -pol.brake_mps2
    if not committed and v <= 0.0:
        target = 0.0
    lead = int(obs.leader[row])
    if lead >= 0:
        room = float(obs.leader_s_m[row]) - s - veh_length_m - headway_m
        v_l = float(obs.v_mps[lead])
        if v > v_l:
            need = -(v * v - v_l * v_l) / (2.0 * max(room, 0.25))
            target = min(target, need)
    target = max(target, -pol.max_brake_mps2)
    return float(np.clip((target - a) / dt_s, -pol.jerk_mps3, pol.jerk_mps3))


def run_plant(
    opts: PlantConfig, stop: threading.Event, *, orphan: OrphanPolicy | None = None,
    scenario: Scenario | None = None,
) -> dict[str, Any]:
    """Run the lockstep loop; return the summary (``summarize`` keys plus ``lockstep``).

    ``scenario`` (default: ``opts.scenario`` loaded) is capped to ``opts.vehicles`` and
    ``opts.drain_s`` (:func:`small_scenario`); the plant serves it on the design key
    (:mod:`runtime.design_check`) from before its token until the end."""
    import zenoh

    from runtime.design_check import design_msg, serve_design
    from runtime.session import session_config
    from runtime.zenoh_io import ZenohNode

    t_wall0 = time.perf_counter()
    base = load_scenario(opts.scenario) if scenario is None else scenario
    scenario, dem = small_scenario(opts.vehicles, opts.drain_s, base)
    dsg = design(scenario)
    net = dsg.network
    dt = scenario.sim.dt_s
    veh = scenario.vehicle
    headway = scenario.design.safety_distance_m
    plant = GridPlant(
        net, dem, dt_s=dt, speed_mps=dsg.speed_mps,
        entry_clearance_m=scenario.demand.entry_clearance_m,
        headway_m=headway, vehicle_width_m=veh.width_m,
    )
    monitor = SafetyMonitor(net, veh.length_m, veh.width_m, headway)
    pol = OrphanPolicy() if orphan is None else orphan
    n_v = dem.n
    vids = [str(i) for i in range(n_v)]
    fuel, brake, drag, roll = (np.zeros(n_v) for _ in range(4))
    last_jerk = np.zeros(n_v)
    t_end = scenario.demand.duration_s + scenario.sim.drain_s
    n_steps_max = int(math.ceil(t_end / dt))
    if opts.max_steps is not None:
        n_steps_max = min(n_steps_max, opts.max_steps)
    coherence = np.full((n_steps_max + 1, 2), np.nan)
    queue = np.zeros((n_steps_max + 1, 2))
    paths: dict[str, int] = {p.value: 0 for p in wire.TrackerPath}
    lock = {"missed_deadlines": 0, "late_cmds": 0, "foreign_cmds": 0, "steps_with_miss": 0,
            "cmds_expected": 0, "overruns": 0, "router_losses": 0, "outage_s": 0.0}
    realtime = opts.clock == "realtime"
    rate_hz = (opts.rate_hz or 1.0 / dt) if realtime else opts.pace_hz
    cmd_filter = wire.ReceiveFilter(max_age_ns=round(10 * 1e9), max_skew_ns=round(1e9))
    phase_filter = wire.ReceiveFilter(max_age_ns=round(1e9), max_skew_ns=round(2 * dt * 1e9))
    phases: dict[str, wire.PhaseMsg] = {}
    rec = TrajectoryRecorder() if opts.trajectories is not None else None
    step_wall_ms: list[float] = []
    wait_s_total = 0.0
    step = 0
    vehicle_steps = 0
    state_seq = 0
    seen: set[int] = set()
    last_state: dict[int, tuple[int, float, float]] = {}
    misses_in_row = np.zeros(n_v, dtype=np.int64)
    orphan_step: dict[int, int] = {}
    stopped_since: dict[int, float] = {}
    orphans: dict[str, dict[str, Any]] = {}
    conf = session_config(opts.connect, opts.zenoh_config)
    with ZenohNode(conf) as node:
        cmd_box = node.inbox(f"kv2x/{opts.network}/cmd/*")
        phase_box = node.inbox(wire.phase_subscription(opts.network))
        agents = node.presence(wire.alive_subscription(opts.network, "agent"))
        spats = node.presence(wire.alive_subscription(opts.network, "spat"))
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
        design_q = serve_design(node.session, opts.network, design_msg(  # noqa: F841 (kept)
            base, vehicles=opts.vehicles, drain_s=opts.drain_s, sender_id=opts.plant_id))
        node.token(wire.alive_key(opts.network, "plant", opts.plant_id))
        deadline0 = time.monotonic() + opts.startup_timeout_s
        if not agents.wait_until(
            lambda keys: len(keys) >= n_v, timeout_s=opts.startup_timeout_s
        ):
            raise TimeoutError(
                f"only {len(agents.alive())} of {n_v} agents alive after "
                f"{opts.startup_timeout_s} s"
            )
        if opts.wait_spat and not spats.wait_until(
            lambda keys: len(keys) >= 1, timeout_s=max(0.1, deadline0 - time.monotonic())
        ):
            raise TimeoutError(f"no SPaT broadcaster alive after {opts.startup_timeout_s} s")
        for v, pub in pubs.items():
            if not pub.wait_matching(max(0.1, deadline0 - time.monotonic())):
                raise TimeoutError(f"no subscriber on {pub.key_expr!r} (agent {v})")
        t_loop0 = time.perf_counter()
        pace = threading.Event()  # never set: timed waits to the wall-clock tick of a step
        active_prev: set[int] = set()
        alive_prev: frozenset[str] = frozenset()
        while step < n_steps_max and not (plant.finished and step > 0) and not stop.is_set():
            if not node.connected():
                # roadside router lost: pause the lockstep (no states, no orphaning) until
                # it is back and the agents alive before have re-declared themselves
                t_lost = time.monotonic()
                lock["router_losses"] += 1
                LOG.warning("plant: lost the router before step %d; lockstep paused", step)
                while not node.connected() and not stop.is_set():
                    if time.monotonic() - t_lost > opts.router_outage_s:
                        raise TimeoutError(f"router lost for more than {opts.router_outage_s} s")
                    pace.wait(0.05)
                want = {v for v in alive_prev if int(v) not in orphan_step}
                def back(keys: frozenset[str], want: set[str] = want) -> bool:
                    return want <= {k.rsplit("/", 1)[-1] for k in keys}

                agents.wait_until(back, timeout_s=opts.reconnect_wait_s)
                end_m = time.monotonic() + opts.reconnect_wait_s
                for v in sorted(want & agents.alive_ids("agent")):
                    pubs[v].wait_matching(max(0.05, end_m - time.monotonic()))
                gone = time.monotonic() - t_lost
                lock["outage_s"] = round(float(lock["outage_s"]) + gone, 3)
                t_loop0 += gone  # a paced/realtime clock resumes where it stopped
                LOG.warning("plant: router back after %.2f s; resuming at step %d with %d of %d"
                            " agents", gone, step, len(want & agents.alive_ids("agent")),
                            len(want))
            if rate_hz > 0:
                late = t_loop0 + step / rate_hz - time.perf_counter()
                pace.wait(max(0.0, late))
                if realtime and late < -0.5 / rate_hz:
                    lock["overruns"] += 1  # this step starts more than half a period late
            t_step0 = time.perf_counter()
            obs = plant.observe()
            n = obs.ids.size
            vehicle_steps += n
            now_ns = round(obs.t_s * 1e9)
            # orphans: agents whose liveliness token is gone (or that stopped answering)
            alive = agents.alive_ids("agent")
            alive_prev = alive
            for i in obs.ids.tolist():
                if i in orphan_step:
                    continue
                why = None
                if vids[i] not in alive:
                    why = "liveliness"
                elif misses_in_row[i] >= pol.after_misses:
                    why = "missed_deadlines"
                if why is not None:
                    orphan_step[i] = step
                    orphans[vids[i]] = {"orphaned_step": step, "orphaned_t_s": obs.t_s,
                                        "reason": why, "towed_step": None}
                    LOG.warning("plant: vehicle %s orphaned at step %d (%s)", vids[i], step, why)
            barrier = tuple(vids[i] for i in obs.ids.tolist() if i not in orphan_step)
            xy = net.xy(obs.seg, obs.s_m, obs.move) if n else np.zeros((0, 2))
            # 1. states (and goodbyes for vehicles that left in the last step), encoded first
            # and then put back to back, so no agent can answer before every state is out
            outbox: list[tuple[Any, wire.StateMsg]] = []
            for vid in sorted(active_prev - set(obs.ids.tolist())):
                seg_l, s_l, v_l = last_state[vid]
                outbox.append((pubs[vids[vid]], wire.StateMsg(
                    sender_id=opts.plant_id, seq=state_seq, stamp_ns=now_ns,
                    vehicle_id=vids[vid], step=step, t_s=obs.t_s,
                    segment_id=net.segments[seg_l].id, s_m=_clip(s_l, wire.MAX_ABS_S_M),
                    speed_mps=_clip(v_l, wire.MAX_SPEED_MPS, 0.0), accel_mps2=0.0,
                    left_network=True,
                )))
                state_seq += 1
            for row in range(n):
                vid = int(obs.ids[row])
                lead = int(obs.leader[row])
                kw: dict[str, Any] = {}
                if lead >= 0:
                    gap = float(obs.leader_s_m[row] - obs.s_m[row] - veh.length_m)
                    kw = {
                        "leader_id": vids[int(obs.ids[lead])],
                        "leader_gap_m": _clip(gap, wire.MAX_GAP_M, 0.0),
                        "leader_speed_mps": _clip(float(obs.v_mps[lead]), wire.MAX_SPEED_MPS, 0.0),
                        "leader_s_m": _clip(float(obs.leader_s_m[row]), wire.MAX_ABS_S_M),
                        "leader_accel_mps2": _clip(float(obs.a_mps2[lead]),
                                                   wire.MAX_ABS_ACCEL_MPS2),
                        "leader_same_segment": bool(obs.leader_same_segment[row]),
                    }
                first = vid not in seen
                seen.add(vid)
                seg = int(obs.seg[row])
                last_state[vid] = (seg, float(obs.s_m[row]), float(obs.v_mps[row]))
                if vid in orphan_step:
                    continue  # nobody listens; the plant drives it
                outbox.append((pubs[vids[vid]], wire.StateMsg(
                    sender_id=opts.plant_id, seq=state_seq, stamp_ns=now_ns,
                    vehicle_id=vids[vid], step=step, t_s=obs.t_s,
                    segment_id=net.segments[seg].id,
                    s_m=_clip(float(obs.s_m[row]), wire.MAX_ABS_S_M),
                    speed_mps=_clip(float(obs.v_mps[row]), wire.MAX_SPEED_MPS, 0.0),
                    accel_mps2=_clip(float(obs.a_mps2[row]), wire.MAX_ABS_ACCEL_MPS2),
                    entered_network=first, entered_segment=bool(obs.entered[row]) or first,
                    x_m=_clip(float(xy[row, 0]), wire.MAX_ABS_S_M),
                    y_m=_clip(float(xy[row, 1]), wire.MAX_ABS_S_M),
                    active_ids=barrier,
                    **kw,
                )))
                state_seq += 1
            payloads = [(pub, wire.encode(msg)) for pub, msg in outbox]
            for pub, payload in payloads:
                pub.put(payload)
            # 2. commands for this step
            need = {vids[int(i)]: int(i) for i in obs.ids if int(i) not in orphan_step}
            # an agent whose liveliness token is gone cannot answer: do not wait for it
            waitable = {v for v in need if v in alive}
            got: dict[str, wire.CmdMsg] = {}
            t_wait = time.monotonic()
            deadline = t_wait + opts.deadline_s
            if realtime:  # never beyond the start of the next step
                deadline = min(deadline, t_wait + t_loop0 + (step + 1) / rate_hz
                               - time.perf_counter())
            while not waitable.issubset(got) and not stop.is_set():
                left = deadline - time.monotonic()
                if left <= 0:
                    break
                if not cmd_box.wait_for_arrival(left):
                    continue
                for item in cmd_box.drain():
                    msg = cmd_filter.accept(item.key_expr, item.payload, now_ns)
                    if not isinstance(msg, wire.CmdMsg):
                        continue
                    if msg.vehicle_id not in need:
                        lock["foreign_cmds"] += 1
                    elif msg.step != step:
                        lock["late_cmds"] += 1
                    else:
                        got[msg.vehicle_id] = msg
            wait_s_total += time.monotonic() - t_wait
            missing = len(need) - len(got)
            lock["cmds_expected"] += len(need)
            if missing:
                lock["missed_deadlines"] += missing
                lock["steps_with_miss"] += 1
            for v, i in need.items():
                misses_in_row[i] = 0 if v in got else misses_in_row[i] + 1
            for v, msg in got.items():
                last_jerk[need[v]] = msg.jerk_mps3
                paths[msg.tracker.value] += 1
            # the plant's fallback driver for orphans (after holding their last command)
            for row in range(n):
                i = int(obs.ids[row])
                if i in orphan_step and step - orphan_step[i] >= pol.hold_steps:
                    last_jerk[i] = _orphan_jerk(obs, row, net, veh.length_m, headway, dt, pol)
            # coherence over this step's phases (the barrier's), in the plant's order
            for item in phase_box.drain():
                pm = phase_filter.accept(item.key_expr, item.payload, now_ns)
                if isinstance(pm, wire.PhaseMsg):
                    phases[pm.vehicle_id] = pm
            th = [
                phases[v].phase_rad for v in need
                if v in phases and phases[v].step in (None, step)
            ]
            if th:
                coherence[step] = (obs.t_s, order_parameter(np.asarray(th))[0])
            # 3. safety, fuel, advance
            if n:
                sf = step_fuel_and_losses(
                    obs.v_mps, obs.a_mps2, dt, SMALL_HATCHBACK_1L2, SMALL_CAR_1L2_GASOLINE_LINE
                )
                fuel[obs.ids] += sf.fuel_g
                brake[obs.ids] += sf.brake_j
                drag[obs.ids] += sf.drag_j
                roll[obs.ids] += sf.rolling_j
                if rec is not None:
                    rec.add(obs)
            monitor.check(obs)
            queue[step] = (obs.t_s, sum(plant.queue_lengths().values()))
            plant.apply(jerk_mps3=last_jerk[obs.ids] if n else np.zeros(0))
            # tow orphans that stand still
            after = plant.observe()
            for row in range(after.ids.size):
                i = int(after.ids[row])
                if i not in orphan_step:
                    continue
                if after.v_mps[row] > 1e-3:
                    stopped_since.pop(i, None)
                    continue
                since = stopped_since.setdefault(i, plant.t_s)
                if plant.t_s - since >= pol.tow_after_s - 1e-9:
                    plant.remove(i)
                    orphans[vids[i]]["towed_step"] = step + 1
                    LOG.warning("plant: orphaned vehicle %s towed at step %d", vids[i], step + 1)
            active_prev = set(obs.ids.tolist())
            step_wall_ms.append(1000.0 * (time.perf_counter() - t_step0))
            step += 1
        loop_s = time.perf_counter() - t_loop0
        # goodbyes for the vehicles that left in the last step
        obs = plant.observe()
        for vid in sorted(active_prev - set(obs.ids.tolist())):
            seg_l, s_l, v_l = last_state[vid]
            pubs[vids[vid]].publish(wire.StateMsg(
                sender_id=opts.plant_id, seq=state_seq, stamp_ns=round(obs.t_s * 1e9),
                vehicle_id=vids[vid], step=step, t_s=obs.t_s, segment_id=net.segments[seg_l].id,
                s_m=_clip(s_l, wire.MAX_ABS_S_M), speed_mps=_clip(v_l, wire.MAX_SPEED_MPS, 0.0),
                accel_mps2=0.0, left_network=True,
            ))
            state_seq += 1
        cmd_inbox = dict(cmd_box.counts)
    safety = monitor.finish(plant.t_s)
    idle_gps = float(np.asarray(SMALL_CAR_1L2_GASOLINE_LINE.fuel_rate_gps(np.zeros(1)))[0])
    admitted = np.isfinite(plant.t_admit)
    wait = np.where(admitted, plant.t_admit - dem.arrival_s, plant.t_s - dem.arrival_s)
    fuel += idle_gps * np.clip(np.where(dem.arrival_s <= plant.t_s, wait, 0.0), 0.0, None)
    trajectories = rec.arrays(dsg) if rec is not None else {}
    if opts.trajectories is not None and trajectories:
        opts.trajectories.parent.mkdir(parents=True, exist_ok=True)
        np.savez(opts.trajectories, **trajectories)  # type: ignore[arg-type]
    res = RunResult(
        controller="kuramoto-zenoh", scenario=scenario, design=dsg, demand=dem, safety=safety,
        arrival_s=dem.arrival_s, exit_s=plant.t_exit.copy(), admit_s=plant.t_admit.copy(),
        route_length_m=dem.route_length_m, fuel_g=fuel, brake_j=brake, drag_j=drag,
        # NaN rows: steps whose phases trailed their commands (other priority lane);
        # summarize leaves them out
        rolling_j=roll, coherence=coherence[:step],
        queue=queue[:step], path_counts=paths,
        trajectories={}, wall_s=time.perf_counter() - t_wall0, steps=step,
        vehicle_steps=vehicle_steps,
    )
    out = summarize(res)
    sw = np.asarray(step_wall_ms) if step_wall_ms else np.zeros(1)
    out["orphans"] = orphans
    # every 10th step: [t_s, r] over the step's phases (the barrier's)
    out["coherence_over_time"] = [
        [round(float(t), 2), round(float(r), 5)] for t, r in coherence[:step:10]
        if np.isfinite(r)
    ]
    out["lockstep"] = {
        **lock,
        "deadline_s": opts.deadline_s,
        "pace_hz": opts.pace_hz,
        "clock": opts.clock,
        "rate_hz": rate_hz,
        "missed_deadline_fraction": round(
            lock["missed_deadlines"] / lock["cmds_expected"], 6
        ) if lock["cmds_expected"] else 0.0,
        "loop_wall_s": round(loop_s, 3),
        "step_wall_ms_mean": round(1000 * loop_s / max(step, 1), 3),
        "step_wall_ms_p50": round(float(np.percentile(sw, 50)), 3),
        "step_wall_ms_p99": round(float(np.percentile(sw, 99)), 3),
        "cmd_wait_s_total": round(wait_s_total, 3),
        "states_sent": state_seq,
        "cmd_rx": cmd_filter.summary(),
        "cmd_inbox": cmd_inbox,
        "stopped_early": stop.is_set(),
    }
    return out


def _add_arguments(p: argparse.ArgumentParser) -> None:
    add_config_arguments(p, PlantConfig)  # the flags are PlantConfig's fields


def check_rate(cfg: PlantConfig) -> None:
    """Config check: a ``rate_hz`` only with ``clock = realtime``; SettingError."""
    if cfg.rate_hz and cfg.clock != "realtime":
        raise SettingError("rate_hz", f"a rate needs clock 'realtime', not {cfg.clock!r}")


def options(args: argparse.Namespace | None, env: Mapping[str, str]) -> PlantConfig:
    """Resolve the plant's settings (flags > ``KV2X_*`` > file > defaults, see
    :mod:`runtime.process_config`); ConfigError naming a bad one."""
    from runtime.design_check import scenario_loads
    from runtime.session import zenoh_config_loads

    return load_config(
        PlantConfig, cli=args, env=env,
        checks=(zenoh_config_loads, check_rate, scenario_loads),
    )


def _run(args: argparse.Namespace) -> int:
    from runtime.session import warn_if_plaintext

    try:
        cfg = options(args, os.environ)
    except ConfigError as exc:
        print(f"kv2x plant: error: {exc}", file=sys.stderr)
        return 2
    logging.basicConfig(
        level=cfg.log_level, format="%(asctime)s %(name)s %(levelname)s %(message)s"
    )
    warn_if_plaintext("plant", cfg.connect, cfg.zenoh_config)
    try:
        with stop_on_signals() as stop:
            summary = run_plant(cfg, stop)
    except TimeoutError as exc:
        LOG.error("plant: %s", exc)
        return 1
    if cfg.summary is not None:
        write_json_atomic(cfg.summary, summary)
    return 0 if not summary["lockstep"]["stopped_early"] else 1


COMMAND = Subcommand(
    "plant", "Run the grid plant as a Zenoh node.",
    "run the grid plant as a lockstep Zenoh node",
    _add_arguments, _run,
)
build_parser, register, main = COMMAND.build_parser, COMMAND.register, COMMAND.main


if __name__ == "__main__":
    sys.exit(main())
