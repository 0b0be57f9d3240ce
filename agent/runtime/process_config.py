"""One frozen config model per process, resolved from flags, ``KV2X_*`` variables and a file.

Precedence, highest first:

1. command-line flags (only the flags given: every generated flag defaults to ``None``),
2. environment variables ``KV2X_<FIELD>`` (e.g. ``KV2X_CONNECT``, ``KV2X_LATENCY_MS``; lists are
   comma-separated, booleans ``1/0``, ``true/false``, ``yes/no``, ``on/off``); the router's are
   ``KV2X_ROUTER_<FIELD>`` (``KV2X_ROUTER_LISTEN``, ``KV2X_ROUTER_INSECURE``): its ``connect``
   and ``zenoh_config`` are not the clients' of the same deployment,
3. a TOML (``.toml``) or JSON5/JSON (``.json5``/``.json``) file given by ``--config-file`` or
   ``KV2X_CONFIG_FILE``: a table named after the process (``[agent]``, ``[plant]``, ``[spat]``,
   ``[router]``) holds its settings; top-level keys are shared by the *client* processes
   (agent, plant, spat: e.g. ``connect``, ``network``), each taking those that are its fields.
   The router reads only its ``[router]`` table (its ``connect`` means other routers). Keys may
   use ``-`` or ``_``. A key (or table) that is no setting of any process is an error,
4. the model's defaults.

Zenoh's own JSON5 config (TLS certificates, authentication, ...) is passed through by path:
``zenoh_config`` (``--zenoh-config``, ``KV2X_ZENOH_CONFIG``; the router's flag is ``--config``).

Any bad value, unknown file key or unreadable file is a :class:`ConfigError` naming the setting
and where it came from; :func:`resolve_or_exit` prints it and exits with status 2. Environment
variables that are not fields of the model are ignored (the processes of one deployment share
an environment). Checks a model cannot make alone (e.g. that the zenoh config file loads) are
passed as ``checks`` and raise :class:`SettingError`, reported the same way.

Only the CLI layer should read ``os.environ`` and argv; it passes them here::

    parser = argparse.ArgumentParser(prog="kv2x agent")
    add_config_arguments(parser, AgentConfig)
    args = parser.parse_args(argv)
    cfg = resolve_or_exit(AgentConfig, args, os.environ, prog=parser.prog)

The models are the flags of ``kv2x agent``, ``kv2x plant``, ``kv2x spat`` and ``kv2x router``
(:func:`add_config_arguments` generates them; :class:`Cli` metadata sets a field's flag names,
metavar and help), their variables and file keys, ``kv2x up``'s children's command lines
(:func:`config_argv`) and the compose file's environments (:func:`config_env`). The models are
strict: a string or a boolean where a number is expected is refused. The resolver is
:mod:`agent.runtime.config_resolve` (why not pydantic-settings: see there); its names are
re-exported here. This module imports pydantic and the standard library only.
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import Annotated, ClassVar, Literal

from pydantic import (
    AfterValidator,
    BaseModel,
    ConfigDict,
    Field,
    ValidationError,
    ValidationInfo,
    field_validator,
)

from agent.runtime.agent_settings import ID_PATTERN, AgentDerived
from agent.runtime.config_resolve import (
    ENV_PREFIX,
    FILE_FIELD,
    PROCESS_MODELS,
    Cli,
    ConfigError,
    SettingError,
    add_config_arguments,
    changed_fields,
    config_argv,
    config_env,
    env_text,
    env_var,
    flag_of,
    load_config,
    prefixed_values,
    read_config_file,
    resolve_or_exit,
)
from agent.runtime.endpoints import validate_endpoint
from agent.runtime.zenoh_runtime import (
    AGENT_BATCH_BYTES,
    AGENT_ZENOH_RUNTIME,
    MAX_BATCH_BYTES,
    MIN_BATCH_BYTES,
    check_zenoh_runtime,
)

__all__ = [
    "DEFAULT_LISTEN", "ENV_PREFIX", "FILE_FIELD", "MODELS", "AgentConfig", "AggregatorConfig",
    "Cli", "ConfigError", "PlantConfig", "ProcessConfig", "RouterConfig", "SettingError",
    "SpatConfig", "ValidationError", "add_config_arguments", "changed_fields", "config_argv",
    "config_env", "env_text", "env_var", "flag_of", "load_config", "prefixed_values",
    "read_config_file", "resolve_or_exit",
]

DEFAULT_LISTEN = "tcp/127.0.0.1:7447"
"""The router's listen endpoint without ``--listen`` and without a zenoh config file."""

LogLevel = Literal["DEBUG", "INFO", "WARNING", "ERROR"]

_STRICT = ConfigDict(
    frozen=True, extra="forbid", use_attribute_docstrings=True, strict=True,
    coerce_numbers_to_str=True,
)
"""Strict models: a string or a boolean where a number is expected is refused (text sources,
flags and variables, are parsed into the field's type first, see
:func:`agent.runtime.config_resolve.load_config`); the text-like fields (ids, paths, endpoint lists)
are ``strict=False`` so that a file may write ``vehicle = 7`` and code may pass a ``str`` for a
``Path``."""

_ID = re.compile(ID_PATTERN)


def _check_endpoints(values: tuple[str, ...]) -> tuple[str, ...]:
    for v in values:
        validate_endpoint(v)  # ValueError naming the endpoint, the protocol or the port
    return values


_ID_LABELS = {
    "network": "network id", "vehicle": "vehicle id", "aggregator_id": "aggregator id",
    "node_id": "id", "roadside_id": "roadside id",
}
"""The id fields of the process configs (those present in each model) and how an error names
them."""


def _check_id(v: str, what: str) -> str:
    if not _ID.match(v):
        raise ValueError(f"{what} {v!r} must match [A-Za-z0-9_.-]{{1,64}}")
    return v


_VehicleId = Annotated[str, AfterValidator(lambda v: _check_id(v, "vehicle id"))]
"""A vehicle id in a list setting (validated wherever the field is reused, e.g. kv2x up)."""

_ZenohConfig = Annotated[
    Path | None,
    Cli(metavar="FILE.json5",
        help="zenoh JSON5 config the session starts from (e.g. <name>.json5 of kv2x pki init:"
        " certificate, key and CA for mutual TLS)"),
]
_Connect = Annotated[
    tuple[str, ...],
    Cli(metavar="ENDPOINT",
        help="router endpoint, e.g. tcp/127.0.0.1:7447 or tls/HOST:7447 (repeatable; replaces"
        " the zenoh config file's endpoints)"),
]


class ProcessConfig(BaseModel):
    """Settings every Zenoh client process (agent, plant, spat) has."""

    model_config = _STRICT
    shares_top_level: ClassVar[bool] = True
    """Takes the config file's top-level keys (client processes)."""

    zenoh_config: _ZenohConfig = Field(None, strict=False)
    """A zenoh JSON5 config (TLS certificates, auth) the session starts from."""
    connect: _Connect = Field((), validate_default=True, strict=False)
    """Router endpoint(s); at least one unless ``zenoh_config`` has its own."""
    network: str = Field("kv2x", strict=False)
    """Network id of the keys (``kv2x/<network>/...``)."""
    log_level: LogLevel = "WARNING"
    scenario: str = Field("paper", strict=False)
    """'paper' or a scenario file (.toml/.json, see agent.scenario.model.load_scenario); every
    process
    of a run must hold the same one (the plant publishes its hash on the design key)."""

    @field_validator("connect")
    @classmethod
    def _endpoints(cls, v: tuple[str, ...], info: ValidationInfo) -> tuple[str, ...]:
        if not v and info.data.get("zenoh_config") is None and "zenoh_config" in info.data:
            raise ValueError(
                "give --connect ENDPOINT (KV2X_CONNECT) or --zenoh-config FILE.json5 "
                "(KV2X_ZENOH_CONFIG) with connect endpoints, or both"
            )
        return _check_endpoints(v)

    @field_validator(*_ID_LABELS, check_fields=False)
    @classmethod
    def _ids(cls, v: str, info: ValidationInfo) -> str:
        return _check_id(v, _ID_LABELS[info.field_name or ""])


class AgentConfig(ProcessConfig, AgentDerived):
    """``kv2x agent``: the one declaration of its settings; the agent process runs on their
    msgspec twin :class:`agent.runtime.agent_settings.AgentSettings` (``lies`` and
    ``barrier_timeout_s`` from :class:`~agent.runtime.agent_settings.AgentDerived`)."""

    vehicle: str = Field(strict=False)
    """Vehicle id (the plant's ids are ``0..N-1``)."""
    latency_ms: float = Field(0.0, ge=0.0, allow_inf_nan=False)
    """Injected receive latency on peer phases [ms]: wall-clock with the barrier on (the
    lockstep waits for it), simulation time with it off (``barrier_ms=0``)."""
    loss: float = Field(0.0, ge=0.0, le=1.0)
    """Injected receive loss probability."""
    seed: int = 0
    """Seed of the injected loss."""
    barrier_ms: float = Field(300.0, ge=0.0, allow_inf_nan=False)
    """Lockstep barrier timeout [ms] (0: no barrier)."""
    topology: str = Field("all", strict=False)
    """Peers of the mean field: all, radius:R, knn:K, corridor or aggregate (the roadside
    aggregator's per-intersection sums, see kv2x aggregate)."""
    aggregator_id: str = Field("rsu", strict=False)
    """--topology aggregate: id of the roadside aggregator (aggregates of others are counted
    as foreign and dropped)."""
    report: Annotated[Path | None, Cli(metavar="FILE.json")] = Field(None, strict=False)
    """Write the message counters here."""
    peer_timeout_s: float = Field(0.35, gt=0.0, allow_inf_nan=False)
    """A peer whose latest phase is older than this plus latency_ms (simulation time) is not
    counted: it left the network or its phases are lost [s]."""
    idle_timeout_s: float = Field(0.25, gt=0.0, allow_inf_nan=False)
    """Wake-up period while no state arrives (to check stop and the plant's presence) [s]."""
    plant_grace_s: float = Field(3.0, ge=0.0, allow_inf_nan=False)
    """The plant's liveliness token must stay away this long (router connected) before the
    agent concludes the run is over [s] (after a router restart it comes back a moment after
    the agent's own reconnection)."""
    aggregator_wait_s: float = Field(30.0, ge=0.0, allow_inf_nan=False)
    """--topology aggregate: wait this long for the aggregator's token before declaring the
    agent's own (so that the aggregator hears step 0) [s]."""
    design_timeout_s: float = Field(10.0, gt=0.0, allow_inf_nan=False)
    """Wait this long for the plant's design (queryable) before the first step [s]."""
    roadside_id: str = Field("plant", strict=False)
    """Sender id of the roadside misbehaviour detector (the plant node): reports from any
    other sender are dropped and counted."""
    controller: Literal["kuramoto", "kuramoto-slots"] = "kuramoto"
    """The method: kuramoto (the paper's Kuramoto lock, with the scenario's protections) or
    kuramoto-slots (the lock on the half-wave clock, every crest a slot granted by the plant's
    half-wave slot scheduler, agent.safety.wave_slot_reservation; as kv2x simulate)."""
    fault: Literal["none", "frozen_phase", "phase_plus_pi"] = "none"
    """TEST/FAULT INJECTION: make this agent lie in its phase beacons (frozen_phase: the phase
    of fault_start_s held, rate 0; phase_plus_pi: its phase shifted by pi); it still drives
    its own vehicle honestly."""
    fault_vehicles: tuple[_VehicleId, ...] = Field((), strict=False)
    """TEST/FAULT INJECTION: only the agents of these vehicles inject the fault (empty: every
    agent given a fault)."""
    fault_start_s: float = Field(0.0, ge=0.0, le=1.0e6, allow_inf_nan=False)
    """TEST/FAULT INJECTION: simulation time the lie starts [s]."""
    zenoh_runtime: Annotated[str, AfterValidator(check_zenoh_runtime),
                             Cli(metavar="RON")] = AGENT_ZENOH_RUNTIME
    """Zenoh's runtime threads in the agent process (zenoh's ZENOH_RUNTIME variable, RON; see
    agent.runtime.zenoh_runtime): by default one worker and one blocking thread for every
    runtime; set before the session opens unless ZENOH_RUNTIME is in the environment already
    (zenoh's own variable wins, also in kv2x up's agents); empty: zenoh's defaults (six
    workers)."""
    zenoh_batch_bytes: int = Field(AGENT_BATCH_BYTES, ge=MIN_BATCH_BYTES, le=MAX_BATCH_BYTES)
    """The agent session's largest batch and its receive buffers [bytes] (zenoh's
    transport/link/tx/batch_size and rx/buffer_size; a link uses the smaller end's batch): a
    received sample holds its batch's whole buffer until the loop copies it out, and an idle
    agent copies them out once per idle_timeout_s, so zenoh's 65535 made every held sample
    cost 64 KB of memory; the agent's messages are under 2 KB (larger ones are fragmented)."""


class PlantConfig(ProcessConfig):
    """``kv2x plant``."""

    controller: Literal["kuramoto", "kuramoto-slots"] = "kuramoto"
    """The method: kuramoto (the paper's Kuramoto lock, with the scenario's protections) or
    kuramoto-slots (the lock on the half-wave clock, every crest a slot granted by the plant's
    half-wave slot scheduler, agent.safety.wave_slot_reservation; as kv2x simulate)."""
    vehicles: int = Field(12, ge=1)
    """Vehicle cap: the first N arrivals of the scenario's seeded demand (ids 0..N-1; the
    demand is generated over a longer horizon if it has fewer); the plant waits for that many
    agents."""
    drain_s: float = Field(200.0, ge=0.0, allow_inf_nan=False)
    """Simulated time after the last arrival before the run stops anyway [s] (replaces the
    scenario's sim.drain_s)."""
    deadline_ms: float = Field(500.0, gt=0.0, allow_inf_nan=False)
    """Lockstep deadline per step [ms]."""
    startup_timeout_s: float = Field(60.0, gt=0.0, allow_inf_nan=False)
    """Wait for the agents at most this long [s]."""
    agent_requests: Annotated[Path | None, Cli(metavar="FILE")] = Field(None, strict=False)
    """Agents on demand (kv2x up --agents on-admission): do not wait for every agent at
    start; append a line ``<vehicle>`` to this file for each vehicle whose agent must be
    started (a few ahead of admission), and before a step wait for the agents of the vehicles
    that step may admit (simulator_bridge.plant_process.agent_lifecycle)."""
    summary: Annotated[Path | None, Cli(metavar="FILE.json")] = Field(None, strict=False)
    """Write the run summary here."""
    trajectories: Annotated[Path | None, Cli(metavar="FILE.npz")] = Field(None, strict=False)
    """Write the per-step vehicle states here."""
    pace_hz: float = Field(0.0, ge=0.0, allow_inf_nan=False)
    """Start steps no faster than this [Hz, wall clock]; 0: pure lockstep."""
    max_steps: int | None = Field(None, ge=1)
    """Stop after this many steps."""
    wait_spat: bool = False
    """Also wait for a SPaT broadcaster (liveliness) before the first step."""
    clock: Literal["lockstep", "realtime"] = "lockstep"
    """lockstep: wait for every live agent's command (up to deadline_ms); realtime: step on the
    wall clock at rate_hz, a command later than the step period is a missed deadline."""
    rate_hz: float = Field(0.0, ge=0.0, le=1000.0, allow_inf_nan=False)
    """clock realtime: steps per second (0: 1/dt, i.e. 10)."""
    plant_id: str = Field("plant", strict=False)
    """Sender / liveliness id of the plant."""
    router_outage_s: float = Field(120.0, gt=0.0, allow_inf_nan=False)
    """Without a router the lockstep pauses before the next step and resumes when the router
    and the agents alive before are back; an outage longer than this ends the run [s]."""
    reconnect_wait_s: float = Field(20.0, gt=0.0, allow_inf_nan=False)
    """After a router outage, wait at most this long for the agents to re-declare their
    tokens and state subscriptions [s]."""
    orphan_tow_after_s: float = Field(1.0, gt=0.0, le=3600.0, allow_inf_nan=False)
    """A vehicle whose agent is gone, stopped by the plant for this long, is towed (removed);
    until then a restarted agent takes it back [s, simulation time]."""
    orphan_driver: Literal["stop", "cruise"] = "stop"
    """What the plant's fallback driver does with a vehicle whose agent is gone: stop (brake
    to a stop before its next stop line, then tow it) or cruise (fault injection: keep its
    speed through every box, a non-cooperating vehicle the others must yield to)."""
    fallback_plan_steps: int = Field(2, ge=0, le=100)
    """A vehicle without a fresh command keeps its agent's last jerk this many steps in a row,
    then brakes towards its next stop line (unless committed to the box); always bounded by
    the supervisor's car-following law (simulator_bridge.plant_process.fallback)."""
    drop_command_share: float = Field(0.0, ge=0.0, le=1.0, allow_inf_nan=False)
    """TEST/FAULT INJECTION: drop this share of the commands that arrived (seeded by
    drop_command_seed), so the vehicles' fallback law drives them; 0: none."""
    drop_command_seed: int = Field(0, ge=0)
    proxies: bool = True
    """Publish a roadside proxy (kv2x/<net>/proxy/<vehicle>) of every vehicle without its
    agent, so that the other agents plan around it as a non-cooperating vehicle."""

    misbehaviour_detection: bool = True
    """Run the roadside misbehaviour detector (agent.safety.misbehaviour): each vehicle's claimed
    phase
    against the phase of its perceived position and the kinematic band; reports on
    misbehaviour/<vehicle>."""
    phase_tolerance_rad: float = Field(2.75, gt=0.0, allow_inf_nan=False)
    """Misbehaviour: a claim further than this from the perceived phase fails [rad]."""
    release_tolerance_rad: float = Field(2.25, gt=0.0, allow_inf_nan=False)
    """Misbehaviour: a claim within this of the perceived phase is consistent (ends a failing
    streak; hysteresis), at most phase_tolerance_rad [rad]."""
    rate_tolerance_rad_s: float = Field(1.6, ge=0.0, le=1000.0, allow_inf_nan=False)
    """Misbehaviour: slack on the claimed phase-rate band [0, 2 pi v_max / lambda] [rad/s]."""
    detect_after_s: float = Field(10.0, ge=0.0, le=3600.0, allow_inf_nan=False)
    """Misbehaviour: claims failing without a consistent one for this long report the
    vehicle [s]."""
    clear_after_s: float = Field(4.0, ge=0.0, le=3600.0, allow_inf_nan=False)
    """Misbehaviour: consistent claims for this long clear a reported vehicle [s]."""
    sensing_noise_m: float = Field(0.5, ge=0.0, le=100.0, allow_inf_nan=False)
    """Misbehaviour: standard deviation of the roadside's perceived position [m]."""
    sensing_seed: int = Field(0, ge=0)
    """Misbehaviour: seed of the sensing noise."""

    @property
    def deadline_s(self) -> float:
        """``deadline_ms`` in seconds."""
        return self.deadline_ms / 1000.0


class SpatConfig(ProcessConfig):
    """``kv2x spat``."""

    log_level: LogLevel = "INFO"
    rate_hz: float = Field(10.0, gt=0.0, le=1000.0)
    """SPaT rate per intersection [Hz]."""
    feed_timeout_ms: float = Field(500.0, gt=0.0, allow_inf_nan=False)
    """Failsafe when no valid phase arrived for this long [ms]."""
    max_skew_ms: float = Field(50.0, ge=0.0, allow_inf_nan=False)
    """Accept phases stamped up to this far in the future [ms]."""
    clock: Literal["wall", "sim"] = "wall"
    """wall: Unix-epoch stamps; sim: stamps are simulation time (kv2x up)."""
    node_id: Annotated[str, Cli(flags=("--id", "--node-id"))] = Field("spat", strict=False)
    """Sender / liveliness id."""
    amber_s: float | None = None
    """Amber duration [s] (default: SpatNodeConfig's)."""
    min_coherence: float | None = None
    """r below which the failsafe is broadcast (default: SpatNodeConfig's)."""
    report: Annotated[Path | None, Cli(metavar="FILE.json")] = Field(None, strict=False)
    """Write the counters here on exit."""
    design_timeout_s: float = Field(10.0, gt=0.0, allow_inf_nan=False)
    """Wait this long for the plant's design (queryable) once the run's phases arrive [s]."""
    etsi: bool = True
    """Also publish each SPaT as an ETSI SPATEM and every intersection's MAPEM (UPER) on
    kv2x/<net>/etsi/... (needs the etsi extra, pycrate; without it: JSON only, logged)."""
    controller: Literal["kuramoto", "kuramoto-slots"] = "kuramoto"
    """The run's method: kuramoto (lights from the vehicles' mean phase) or kuramoto-slots
    (lights from the plant's half-wave slot grants, kv2x/<net>/slot_grant/<plant_id>/*; needs
    clock sim, the grants' times being simulation time)."""
    plant_id: str = Field("plant", strict=False)
    """kuramoto-slots: the manager id (and sender) of the grants the lights follow."""

    @field_validator("controller")
    @classmethod
    def _slots_on_sim_clock(cls, v: str, info: ValidationInfo) -> str:
        if v == "kuramoto-slots" and info.data.get("clock", "sim") != "sim":
            raise ValueError(
                f"controller 'kuramoto-slots' needs clock 'sim' (the grants' clock_t_s is "
                f"simulation time), got clock {info.data['clock']!r}"
            )
        return v

    @field_validator("plant_id")
    @classmethod
    def _plant_id(cls, v: str) -> str:
        return _check_id(v, "plant id")


class AggregatorConfig(ProcessConfig):
    """``kv2x aggregate`` (the roadside aggregator; file table ``[aggregator]``)."""

    node_id: Annotated[str, Cli(flags=("--id", "--node-id"))] = Field("rsu", strict=False)
    """Aggregator id: the sender of the aggregates."""
    deadline_ms: float = Field(200.0, gt=0.0, le=60_000.0, allow_inf_nan=False)
    """Wait per step for the active vehicles' phases [ms]; keep it below the agents'
    barrier_ms."""
    report: Annotated[Path | None, Cli(metavar="FILE.json")] = Field(None, strict=False)
    """Write the counters here."""
    idle_timeout_s: float = Field(0.25, gt=0.0, allow_inf_nan=False)
    """Wake-up period while nothing arrives (to check stop and the plant's presence) [s]."""
    plant_grace_s: float = Field(3.0, ge=0.0, allow_inf_nan=False)
    """The plant's token must stay away this long while the router is connected before the
    aggregator exits [s]."""
    design_timeout_s: float = Field(10.0, gt=0.0, allow_inf_nan=False)
    """Wait this long for the plant's design (queryable) before the first step [s]."""
    roadside_id: str = Field("plant", strict=False)
    """Sender id of the roadside misbehaviour detector (the plant node): a vehicle it reports
    is left out of the sums; reports from any other sender are dropped and counted."""

    @property
    def deadline_s(self) -> float:
        """``deadline_ms`` in seconds."""
        return self.deadline_ms / 1000.0


class RouterConfig(BaseModel):
    """``kv2x router``."""

    model_config = _STRICT
    shares_top_level: ClassVar[bool] = False
    env_prefix: ClassVar[str] = "KV2X_ROUTER_"
    """``KV2X_ROUTER_LISTEN``, ``KV2X_ROUTER_INSECURE``, ...: not the clients' variables."""

    zenoh_config: Annotated[
        Path | None,
        Cli(flags=("--config", "--zenoh-config"), metavar="FILE.json5",
            help="zenoh router config (e.g. router.json5 of kv2x pki init: mTLS + ACL); the"
            " other settings override it"),
    ] = Field(None, strict=False)
    listen: Annotated[tuple[str, ...], Cli(metavar="ENDPOINT")] = Field(
        (), validate_default=True, strict=False
    )
    """Endpoint(s) to listen on (default tcp/127.0.0.1:7447, or the zenoh config's)."""
    connect: Annotated[tuple[str, ...], Cli(metavar="ENDPOINT")] = Field((), strict=False)
    """Other router(s) to connect to."""
    multicast_scouting: bool = False
    """Multicast scouting (off by default)."""
    insecure: bool = False
    """Allow plain TCP and/or no access control (logged as a warning); without it the router
    refuses to start unless its config has mutual TLS (or user/password auth) and an ACL."""
    log_level: LogLevel = "INFO"
    log_acl_denials: bool = True
    """With an access control: read zenoh's access-control trace (RUST_LOG, default
    error,zenoh::net::routing::interceptor::access_control=trace) and log every denied
    message at WARNING with identity, action and key (the first 10 per identity, action and
    key, then every 100th with its count); counts in the report."""
    report: Annotated[Path | None, Cli(metavar="FILE.json")] = Field(None, strict=False)
    """Write the ACL denial counts here on exit."""

    @field_validator("listen")
    @classmethod
    def _listen(cls, v: tuple[str, ...], info: ValidationInfo) -> tuple[str, ...]:
        if not v and "zenoh_config" in info.data and info.data["zenoh_config"] is None:
            v = (DEFAULT_LISTEN,)  # without --listen, a zenoh config keeps its own endpoints
        return _check_endpoints(v)

    @field_validator("connect")
    @classmethod
    def _connect(cls, v: tuple[str, ...]) -> tuple[str, ...]:
        return _check_endpoints(v)


MODELS: dict[str, type[BaseModel]] = {
    "agent": AgentConfig,
    "plant": PlantConfig,
    "spat": SpatConfig,
    "aggregator": AggregatorConfig,
    "router": RouterConfig,
}
PROCESS_MODELS.update(MODELS)
"""The process models by file section (= command) name."""
