"""``kv2x up``: router, SPaT broadcaster, plant node and one agent process per vehicle (and the
roadside wave-slot manager of ``kuramoto-slots``), lockstep, on loopback.

The settings are one :class:`~kv2x.up_config.UpConfig` (``kv2x up --help``): its own fields
and every child's fields that ``kv2x up`` does not wire, derived from the child's config model
(flags under the child's own names, or prefixed ``--spat-`` / ``--aggregator-``). Each child's
command line is generated from its model (:func:`child_configs`, :func:`child_argv`), so a new
field of a process model reaches ``kv2x up`` and the process without code of its own.
``--scenario`` reaches every child; the plant caps it to ``--vehicles`` and ``--drain-s`` and
serves it with its hash, which the others check before their first step.

``--clock realtime`` runs the plant on the wall clock (``kv2x plant --clock realtime``) and
caps the agents' barrier at half the step period and the aggregator's wait at a third of it,
so that a step's commands can make it within the period; misses are counted.

``--controller kuramoto-slots`` runs the plant and every agent on the half-wave clock of
``kv2x simulate --controller kuramoto-slots``: the half-wave slot scheduler runs in the roadside
wave-slot manager (``python -m infrastructure.slots.wave_node``, role ``roadside``, started
before the agents and stopped with the others; its report in ``DIR/wave-slots.json``, merged
into ``summary["slot_reservation"]`` and ``summary["wave_slots"]``), which the plant asks in
lockstep (:mod:`simulator_bridge.plant_process.wave_link`: admissions at its entry gate, a tick
per step) and which sends each vehicle its grants; the agents take their granted crests
(:mod:`agent.onboard.crest_grants`). The manager id is the plant id. With ``--secure`` it runs as
``rsu`` and the fleet's ACL lets each agent put only its own slot requests, the roadside alone
put grants and the plant ask only under its own name (``--plant-id`` must stay ``plant``).

``--topology aggregate`` also starts the roadside aggregator (``python -m
infrastructure.roadside.aggregator``, role ``roadside``) before the agents and stops it with the
others;
its counters go to ``summary["aggregator"]``.

Starts ``python -m infrastructure.roadside.router``, ``python -m infrastructure.spat.node`` (the
SPaT
broadcaster, ``--clock sim``: the lockstep runtime stamps phases with the simulation time; the
plant waits for it (``--wait-spat``) so it hears the phases from step 0; not with
``--no-spat``), one ``python -m agent.onboard.node`` per vehicle and
``python -m simulator_bridge.plant_process.node`` as separate OS processes (``subprocess``, never a
fork
of a process with an open zenoh session), waits for the plant to finish, stops every child
(SIGTERM, then SIGKILL after a timeout; also on Ctrl-C or a failing child) and writes
``DIR/summary.json``: the plant's metrics (as ``simulate.summarize``), ``processes`` (pid,
role, exit code), the per-agent message counters, the missed deadlines and ``spat``: the
broadcaster's report (``DIR/spat.json``; its ``audit`` holds the SPaT messages it published per
intersection, the all-red-flash ones and those with conflicting greens, which must be 0 --
``kv2x up`` exits 1 otherwise). The broadcaster publishes at 10 Hz of *wall* time, so the number
of SPaT messages per simulated second depends on how fast the lockstep runs.

Without ``--secure`` every link is plain TCP on loopback (one WARNING on start says that plain
TCP without mTLS is for development only; the router gets ``--insecure``). The children get
every setting as a flag and no ``KV2X_*`` variable. With
``--secure`` it creates a PKI for the fleet in ``DIR/pki``
(:func:`infrastructure.security.pki.init_pki`,
replacing an earlier one there), starts the router with the generated mutual-TLS + ACL config
listening on ``tls/127.0.0.1:<port>`` and every client with its own identity's config
(``--zenoh-config DIR/pki/<name>.json5``: ``plant``, ``spat``, ``vehicle-<id>``); the summary's
``up.security`` says which.
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import signal
import subprocess  # noqa: F401  (tests replace ``kv2x.up.subprocess.Popen``)
import sys
import threading
import time
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from types import FrameType
from typing import Any

from pydantic import BaseModel

from agent.runtime.process import Subcommand, write_json_atomic
from agent.runtime.process_config import (
    ConfigError,
    SettingError,
)
from agent.scenario.model import ScenarioError
from kv2x.cli_common import out_dir_problem
from kv2x.up_agents import agents_problem, available_memory_mb
from kv2x.up_children import (
    PkiSetupError,
    child_argv,
    child_configs,
    make_pki,
    router_names,
    seeded_scenario_text,
)
from kv2x.up_config import UpConfig, add_up_arguments, up_config
from kv2x.up_processes import (
    ChildProcesses,
    UpError,
    UpInterrupted,
    UpResult,
    child_env,
    free_port,
    stop_children,
)
from kv2x.up_summary import build_summary, spat_problem

__all__ = [
    "DEV_ONLY_NOTICE", "SECURITY_INSECURE", "SECURITY_MTLS_ACL", "UpConfig", "UpError",
    "UpInterrupted", "UpResult", "check_up", "child_argv", "child_configs", "child_env",
    "free_port", "main", "register", "run_up", "spat_problem",
]

LOG = logging.getLogger("kv2x.up")
SECURITY_MTLS_ACL = "mTLS + ACL"
PLANT_IDENTITY = "plant"
"""The plant's identity in the fleet's PKI (:func:`infrastructure.security.fleet.make_fleet`)."""
SECURITY_INSECURE = "insecure (plain TCP)"
DEV_ONLY_NOTICE = "plain TCP without mTLS is for development only"
"""Logged once (WARNING) when ``kv2x up`` starts without ``--secure``."""


class _Signalled(KeyboardInterrupt):
    """SIGINT/SIGTERM while ``kv2x up`` runs (raised once by its handler)."""

    def __init__(self, signum: int) -> None:
        super().__init__(f"signal {signum}")
        self.signum = signum


STOP_GRACE_S = 0.9
"""After a signal, how long the children get to stop and write their reports before SIGKILL
[s] (``kv2x up`` exits within 2 s of SIGTERM/SIGINT)."""


def _signal_name(exc: BaseException) -> str:
    signum = getattr(exc, "signum", signal.SIGINT)
    return signal.Signals(signum).name


def _up_settings(config: UpConfig | int, out_dir: str | Path | None,
                 settings: Mapping[str, Any]) -> UpConfig:
    """``config`` itself, or the :class:`UpConfig` of ``config`` vehicles, ``out_dir`` and the
    flat ``settings``; UpError on bad settings (:func:`method_problem` included)."""
    if isinstance(config, UpConfig):
        if out_dir is not None or settings:
            raise TypeError("run_up(UpConfig) takes no out_dir or settings keywords")
        cfg = config
    else:
        flat = {"vehicles": config, **settings}
        if out_dir is not None:
            flat["out"] = out_dir
        try:
            cfg = UpConfig.from_flat(**flat)
        except ValueError as exc:  # ValidationError included
            raise UpError(f"bad settings: {exc}") from None
    problem = method_problem(cfg) or agents_problem(cfg, available_memory_mb())
    if problem is not None:
        raise UpError(f"bad settings: {problem}")
    return cfg


def _router_endpoints(cfg: UpConfig, host: str) -> tuple[list[str], dict[str, int]]:
    """One endpoint per router (``tls/`` with ``--secure``, else ``tcp/``) on ``--port`` and
    the ports after it, else on free ones; and the port by router name."""
    if cfg.port is None:
        ports = [free_port(host) for _ in range(cfg.routers)]
    else:
        ports = [cfg.port + k for k in range(cfg.routers)]
    endpoints = [f"{'tls' if cfg.secure else 'tcp'}/{host}:{p}" for p in ports]
    return endpoints, dict(zip(router_names(cfg.routers), ports, strict=True))


def _identities(
    cfg: UpConfig, out: Path, endpoints: Sequence[str], security: str
) -> Callable[[str], Path | None]:
    """Each client identity's zenoh config: with ``--secure`` from a new PKI in ``out/pki``
    (UpError if it cannot be made), else none; logs the security of the run."""
    if not cfg.secure:
        LOG.warning("kv2x up: security: %s; router %s: %s (use --secure for mTLS + ACL)",
                    security, endpoints[0], DEV_ONLY_NOTICE)
        return lambda name: None
    pki_dir = (out / "pki").resolve()
    aggregate = cfg.agent.topology == "aggregate"  # type: ignore[attr-defined]
    try:
        conf_of = make_pki(pki_dir, cfg.vehicles, cfg.network, endpoints,
                           rsu_client=aggregate or cfg.controller == "kuramoto-slots")
    except PkiSetupError as exc:
        raise UpError(str(exc)) from exc
    LOG.info("kv2x up: security: %s (PKI in %s, router %s)", security, pki_dir, endpoints[0])
    return conf_of


def _remove_stale_reports(out: Path, routers: Sequence[str]) -> None:
    """Delete an earlier run's reports in ``out`` (never report an earlier run's children)."""
    for stale in (out / "plant.json", out / "spat.json", out / "aggregator.json",
                  out / "wave-slots.json",
                  *(out / f"{name}.json" for name in routers),
                  out / "summary.json", *(out / "agents").glob("*.json")):
        stale.unlink(missing_ok=True)


def merge_wave_slots(summary: dict[str, Any], out: Path) -> None:
    """``kuramoto-slots``: the roadside wave-slot manager's report (``out/wave-slots.json``)
    into the summary: its scheduler's counters as ``slot_reservation`` (the plant's side of
    the link kept under ``slot_reservation.link``), its node's as ``wave_slots``."""
    path = out / "wave-slots.json"
    if not path.exists():
        return
    try:
        rep = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError) as exc:
        LOG.warning("kv2x up: wave-slot manager report %s unreadable: %s", path, exc)
        return
    link = (summary.get("slot_reservation") or {}).get("link")
    summary["slot_reservation"] = {**rep.get("slot_reservation", {}), "link": link}
    summary["wave_slots"] = rep.get("node", {})


def run_up(
    config: UpConfig | int = 12,
    out_dir: str | Path | None = None,
    *,
    python: str = sys.executable,
    on_started: Callable[[str], None] | None = None,
    on_children: Callable[[dict[str, int]], None] | None = None,
    allow_agent_failures: bool = False,
    allow_roadside_failure: bool = False,
    **settings: Any,
) -> UpResult:
    """Run the whole system once; return the merged summary (also in ``out/summary.json``).

    ``config``: the :class:`~kv2x.up_config.UpConfig`, or the number of vehicles with the
    other settings as keywords (``out_dir`` and the flat names of :meth:`UpConfig.from_flat`:
    ``latency_ms``, ``barrier_ms``, ``deadline_ms``, ``agents``, ``scenario``, ...).

    ``on_children(pids by name)`` is called once every process is spawned and
    ``on_started(endpoint)`` after it (tests inject traffic or kill an agent). Raises
    :class:`UpError` if a child fails (an agent only with ``fail_on_agent_exit`` and not
    ``allow_agent_failures``) or the run exceeds ``timeout_s``; every child is stopped in any
    case, and ``summary.json`` is written (``"complete": false`` on a failure). With
    ``restart_agents`` an agent that exits with an error is started again (at most
    ``max_agent_restarts`` times per vehicle; ``summary["up"]["agent_restarts"]``) and its
    vehicle rejoins the lockstep unless the plant towed it meanwhile. With ``restart_router``
    a router that exits during the run is started again on the same endpoint (the clients
    reconnect, the plant pauses the lockstep meanwhile; ``summary["up"]["router_restarts"]``).
    ``allow_roadside_failure``: an aggregator that exits does not fail the run (the aggregate
    agents run open loop without it).
    """
    cfg = _up_settings(config, out_dir, settings)
    out = Path(cfg.out)
    (out / "logs").mkdir(parents=True, exist_ok=True)
    (out / "agents").mkdir(parents=True, exist_ok=True)
    host = "127.0.0.1"
    endpoints, mesh = _router_endpoints(cfg, host)  # mesh: router name -> port
    endpoint = endpoints[0]
    security = SECURITY_MTLS_ACL if cfg.secure else SECURITY_INSECURE
    configs = child_configs(cfg, endpoints, out, _identities(cfg, out, endpoints, security))
    fleet = ChildProcesses(
        cfg, configs, mesh, out, python=python, host=host,
        allow_agent_failures=allow_agent_failures, allow_roadside_failure=allow_roadside_failure,
    )
    t0 = time.perf_counter()
    _remove_stale_reports(out, list(mesh))
    stop_reason: str | None = None
    failure: UpError | None = None
    try:
        plant = fleet.start()
        if on_children is not None:
            on_children(fleet.pids())
        if on_started is not None:
            on_started(endpoint)
        fleet.watch(plant, cfg.timeout_s)
        fleet.wait_agents_leave()
    except KeyboardInterrupt as exc:
        stop_reason = _signal_name(exc)
        LOG.warning("kv2x up: %s: stopping every child", stop_reason)
        failure = UpInterrupted(stop_reason, getattr(exc, "signum", signal.SIGINT))
    except UpError as exc:
        stop_reason = str(exc)
        failure = exc
    finally:
        # after a signal the children get STOP_GRACE_S to write their reports, then SIGKILL
        stop_children(fleet.children, STOP_GRACE_S if stop_reason else 5.0,
                      together=isinstance(failure, UpInterrupted))
    summary = build_summary(
        cfg, out, processes=fleet.processes(), configs=configs, endpoint=endpoint,
        security=security, router_restarts=fleet.router_restarts,
        wall_s=time.perf_counter() - t0, stop_reason=stop_reason,
        agent_restarts={n: k for n, k in fleet.agent_restarts.items() if k},
    )
    merge_wave_slots(summary, out)
    summary["up"]["agent_lifecycle"] = fleet.lifecycle_report()
    write_json_atomic(out / "summary.json", summary)
    result = UpResult(summary, [c.proc.pid for c in fleet.children], out)
    if failure is not None:
        failure.result = result
        raise failure
    return result


def _add_arguments(p: argparse.ArgumentParser) -> None:
    add_up_arguments(p)  # UpConfig's fields and the children's settings


def method_problem(cfg: UpConfig) -> str | None:
    """Why ``cfg``'s ``controller`` cannot run with its other settings (None: it can):
    with ``--secure`` the fleet's ACL (:mod:`infrastructure.security.acl`) lets the plant
    identity ask ``kuramoto-slots``' wave-slot manager only under its own name (``plant``) as
    the plant id, so ``--plant-id`` must be that name; the paper's method (``kuramoto``)
    is refused over capacity (:func:`agent.controller.factory.kuramoto_refusal`: every agent
    would refuse it at start)."""
    if cfg.controller == "kuramoto":
        from agent.controller.factory import kuramoto_refusal
        from agent.scenario.model import load_scenario

        return kuramoto_refusal(load_scenario(cfg.scenario))
    plant_id = cfg.settings("plant")["plant_id"]
    if cfg.controller == "kuramoto-slots" and cfg.secure and plant_id != PLANT_IDENTITY:
        return (f"--controller kuramoto-slots with --secure: the fleet's ACL lets the plant "
                f"ask the wave-slot manager only under its identity's name "
                f"{PLANT_IDENTITY!r} as the plant id, not --plant-id={plant_id!r}")
    return None


def check_up(cfg: UpConfig) -> None:
    """The checks the children make on their settings (scenario, rate, topology), made on
    ``cfg`` before any child starts; ConfigError naming the ``kv2x up`` flag."""
    from agent.onboard.node import check_topology
    from agent.runtime.design_check import scenario_loads
    from simulator_bridge.plant_process.node import check_misbehaviour, check_rate

    out = Path(cfg.out)
    try:
        seeded_scenario_text(cfg)  # validated here, written by the run
    except ScenarioError as exc:
        raise ConfigError("demand_seed", f"flag --demand-seed={cfg.demand_seed!r}",
                          str(exc)) from None
    configs = child_configs(cfg.model_copy(update={"demand_seed": None}), "tcp/127.0.0.1:1",
                            out)
    checks: list[tuple[Callable[[Any], None], BaseModel]] = [
        (scenario_loads, configs["plant"]), (check_rate, configs["plant"]),
        (check_misbehaviour, configs["plant"]),
        (check_topology, configs["agent-0"]),
    ]
    for check, child in checks:
        try:
            check(child)
        except SettingError as exc:
            value = getattr(child, exc.setting, None)
            flag = f"--{exc.setting.replace('_', '-')}"
            raise ConfigError(exc.setting, f"flag {flag}={value!r}", str(exc)) from None
    problem = method_problem(cfg)
    if problem is not None:
        raise ConfigError("controller", f"flag --controller={cfg.controller!r}", problem)
    problem = agents_problem(cfg, available_memory_mb())
    if problem is not None:
        raise ConfigError("max_agents", f"flag --max-agents={cfg.max_agents!r}", problem)
    problem = out_dir_problem(out / "logs")  # writable before anything starts
    if problem is not None:
        raise ConfigError("out", f"flag --out={str(out)!r}", problem)


def _interrupt_once() -> Callable[[int, FrameType | None], None]:
    """A SIGINT/SIGTERM handler raising :class:`_Signalled` at the first signal only (a second
    one must not break the stopping of the children)."""
    seen: list[int] = []

    def handler(signum: int, frame: FrameType | None) -> None:
        if not seen:
            seen.append(signum)
            raise _Signalled(signum)

    return handler


def _outcome(res: UpResult, *, spat: bool) -> int:
    """Print the run's one-line result (and the SPaT audit's); the exit code it calls for."""
    s = res.summary
    print(
        f"kv2x up: {s['vehicles_finished']}/{s['vehicles_total']} vehicles finished, "
        f"collisions {s['collisions']}, conflicts {s['conflicts']}, missed deadlines "
        f"{s['missed_deadlines']}, security {s['up']['security']}, {s['up']['wall_s']} s; "
        f"summary in {res.out_dir}/summary.json"
    )
    if s["collisions"] or s["conflicts"]:
        print(f"kv2x up: safety violation: collisions {s['collisions']}, conflicts "
              f"{s['conflicts']} (limit 0)", file=sys.stderr)
        return 1
    if not spat:
        return 0
    problem = spat_problem(s["spat"])
    if problem is not None:
        print(f"kv2x up: SPaT: {problem}; see {res.out_dir}/logs/spat.log", file=sys.stderr)
        return 1
    audit = s["spat"]["audit"]
    print(
        f"kv2x up: SPaT: {audit['messages']} messages over "
        f"{len(audit['per_intersection'])} intersections ({audit['normal']} normal, "
        f"{audit['all_red_flash']} all-red flash), conflicting greens "
        f"{audit['conflicting_green_messages']}"
    )
    return 0


def _run(args: argparse.Namespace) -> int:
    try:
        cfg = up_config(args, os.environ)
        check_up(cfg)
    except ConfigError as exc:
        print(f"kv2x up: error: {exc}", file=sys.stderr)
        return 2
    if not logging.getLogger().handlers:
        logging.basicConfig(level=logging.INFO, format="%(message)s", stream=sys.stderr)
    LOG.setLevel(logging.INFO)
    previous: dict[int, Any] = {}
    if threading.current_thread() is threading.main_thread():
        # SIGTERM and SIGINT stop the run: run_up stops every child and writes the summary
        handler = _interrupt_once()
        for signum in (signal.SIGINT, signal.SIGTERM):
            previous[signum] = signal.signal(signum, handler)
    try:
        res = run_up(cfg)
    except UpInterrupted as exc:
        print(f"kv2x up: {exc}; children stopped; partial summary in {cfg.out}/summary.json",
              file=sys.stderr)
        return 128 + exc.signum
    except UpError as exc:
        where = f"; partial summary in {cfg.out}/summary.json" if exc.result else ""
        print(f"kv2x up: {exc}{where}", file=sys.stderr)
        return 1
    finally:
        for sig, old in previous.items():
            signal.signal(sig, old)
    return _outcome(res, spat=cfg.spat)


COMMAND = Subcommand(
    "up", "Run router, SPaT broadcaster, plant and agents.",
    "run router, SPaT broadcaster, plant node and one agent process per vehicle",
    _add_arguments, _run,
)
build_parser, register, main = COMMAND.entry_points(__name__)
