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
metavar and help). This module imports pydantic and the standard library only.
"""

from __future__ import annotations

import argparse
import functools
import json
import re
import sys
import tomllib
import types
import typing
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Any, ClassVar, Literal, TypeVar

from pydantic import (
    BaseModel,
    ConfigDict,
    Field,
    Strict,
    TypeAdapter,
    ValidationError,
    ValidationInfo,
    field_validator,
)

__all__ = [
    "DEFAULT_LISTEN",
    "ENV_PREFIX",
    "MODELS",
    "AgentConfig",
    "AggregatorConfig",
    "Cli",
    "ConfigError",
    "PlantConfig",
    "ProcessConfig",
    "RouterConfig",
    "SettingError",
    "SpatConfig",
    "add_config_arguments",
    "changed_fields",
    "config_argv",
    "config_env",
    "env_text",
    "env_var",
    "flag_of",
    "load_config",
    "prefixed_values",
    "read_config_file",
    "resolve_or_exit",
]

ENV_PREFIX = "KV2X_"
FILE_FIELD = "config_file"
"""The flag/variable naming the config file (``--config-file``, ``KV2X_CONFIG_FILE``)."""
DEFAULT_LISTEN = "tcp/127.0.0.1:7447"
"""The router's listen endpoint without ``--listen`` and without a zenoh config file."""

LogLevel = Literal["DEBUG", "INFO", "WARNING", "ERROR"]

_STRICT = ConfigDict(
    frozen=True, extra="forbid", use_attribute_docstrings=True, strict=True,
    coerce_numbers_to_str=True,
)
"""Strict models: a string or a boolean where a number is expected is refused (text sources,
flags and variables, are parsed into the field's type first, see :func:`_from_text`); the
text-like fields (ids, paths, endpoint lists) are ``strict=False`` so that a file may write
``vehicle = 7`` and code may pass a ``str`` for a ``Path``."""

_ENDPOINT = re.compile(r"^[a-z0-9-]+/[^?#\s]+:[0-9]{1,5}([?#].*)?$")
_ID = re.compile(r"^[A-Za-z0-9_.-]{1,64}$")


@dataclass(frozen=True)
class Cli:
    """How a field appears on the command line (``Annotated`` metadata of a model field).

    ``flags``: its flag names, the first one used in messages (default ``--<field-name>``);
    ``metavar`` and ``help`` as in argparse (help defaults to the field's docstring).
    """

    flags: tuple[str, ...] = ()
    metavar: str | None = None
    help: str | None = None


class ConfigError(ValueError):
    """A setting is invalid; ``setting`` names it, ``source`` says where its value came from."""

    def __init__(self, setting: str, source: str, message: str) -> None:
        self.setting = setting
        self.source = source
        super().__init__(f"setting {setting!r} ({source}): {message}")


class SettingError(ValueError):
    """Raised by a ``checks`` callable of :func:`load_config`: ``setting`` is invalid."""

    def __init__(self, setting: str, message: str) -> None:
        self.setting = setting
        super().__init__(message)


def _check_endpoints(values: tuple[str, ...]) -> tuple[str, ...]:
    for v in values:
        if not _ENDPOINT.match(v) or not 0 <= int(v.rsplit(":", 1)[1].split("?")[0]) <= 65535:
            raise ValueError(f"endpoint {v!r} is not <protocol>/<host>:<port> (port <= 65535)")
    return values


def _check_id(v: str, what: str) -> str:
    if not _ID.match(v):
        raise ValueError(f"{what} {v!r} must match [A-Za-z0-9_.-]{{1,64}}")
    return v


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
    """'paper' or a scenario file (.toml/.json, see core.scenario.load_scenario); every process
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

    @field_validator("network")
    @classmethod
    def _network(cls, v: str) -> str:
        return _check_id(v, "network id")


class AgentConfig(ProcessConfig):
    """``kv2x agent``."""

    vehicle: str = Field(strict=False)
    """Vehicle id (the plant's ids are ``0..N-1``)."""
    latency_ms: float = Field(0.0, ge=0.0, allow_inf_nan=False)
    """Injected receive latency on peer phases [ms]."""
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

    @property
    def barrier_timeout_s(self) -> float:
        """``barrier_ms`` in seconds (0: no barrier)."""
        return self.barrier_ms / 1000.0

    @field_validator("vehicle")
    @classmethod
    def _vehicle(cls, v: str) -> str:
        return _check_id(v, "vehicle id")

    @field_validator("aggregator_id")
    @classmethod
    def _aggregator_id(cls, v: str) -> str:
        return _check_id(v, "aggregator id")


class PlantConfig(ProcessConfig):
    """``kv2x plant``."""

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

    @field_validator("node_id")
    @classmethod
    def _node_id(cls, v: str) -> str:
        return _check_id(v, "id")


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

    @property
    def deadline_s(self) -> float:
        """``deadline_ms`` in seconds."""
        return self.deadline_ms / 1000.0

    @field_validator("node_id")
    @classmethod
    def _node_id(cls, v: str) -> str:
        return _check_id(v, "id")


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
"""The process models by file section (= command) name."""


M = TypeVar("M", bound=BaseModel)


# --------------------------------------------------------------------------------------------
# Sources
# --------------------------------------------------------------------------------------------


def _strip_json5(text: str) -> str:
    """JSON5 subset to JSON: drop ``//`` and ``/* */`` comments and trailing commas (strings
    must be double-quoted, keys quoted)."""
    out: list[str] = []
    i, n = 0, len(text)
    while i < n:
        c = text[i]
        if c == '"':
            j = i + 1
            while j < n and text[j] != '"':
                j += 2 if text[j] == "\\" else 1
            out.append(text[i : j + 1])
            i = j + 1
        elif text.startswith("//", i):
            while i < n and text[i] != "\n":
                i += 1
        elif text.startswith("/*", i):
            end = text.find("*/", i + 2)
            i = n if end < 0 else end + 2
        else:
            out.append(c)
            i += 1
    return re.sub(r",(\s*[}\]])", r"\1", "".join(out))


def read_config_file(path: str | Path) -> dict[str, Any]:
    """Read a TOML or JSON5/JSON file into a dict; :class:`ConfigError` if unreadable."""
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
        if p.suffix == ".toml":
            data: Any = tomllib.loads(text)
        elif p.suffix in (".json5", ".json"):
            data = json.loads(_strip_json5(text))
        else:
            raise ConfigError(FILE_FIELD, f"file {p}", "suffix must be .toml, .json5 or .json")
    except ConfigError:
        raise
    except (OSError, ValueError) as exc:
        raise ConfigError(FILE_FIELD, f"file {p}", str(exc)) from exc
    if not isinstance(data, dict):
        raise ConfigError(FILE_FIELD, f"file {p}", "top level must be a table/object")
    return data


def _is_sequence_field(annotation: Any) -> bool:
    origin = typing.get_origin(annotation)
    if origin in (typing.Union, types.UnionType):
        return any(_is_sequence_field(a) for a in typing.get_args(annotation) if a is not None)
    return origin in (tuple, list)


def _is_bool_field(annotation: Any) -> bool:
    return annotation is bool


def _env_value(model: type[BaseModel], name: str, raw: str) -> Any:
    ann = model.model_fields[name].annotation
    if _is_sequence_field(ann):
        return tuple(x.strip() for x in raw.split(",") if x.strip())
    if _is_bool_field(ann):
        low = raw.strip().lower()
        if low in ("1", "true", "yes", "on"):
            return True
        if low in ("0", "false", "no", "off", ""):
            return False
        raise ConfigError(name, f"env {env_var(model, name)}={raw!r}", "not a boolean")
    return raw


@functools.cache
def _text_adapter(annotation: Any) -> TypeAdapter[Any]:
    return TypeAdapter(annotation)


def _from_text(model: type[BaseModel], name: str, raw: Any, source: str) -> Any:
    """A flag's or variable's text parsed into the field's type (text has no types: ``"5"``
    for a number is how a number is written there); the strict model then validates it.
    Text-like fields (``strict=False``) and values that are no text pass unchanged."""
    info = model.model_fields[name]
    lax = any(isinstance(m, Strict) and not m.strict for m in info.metadata)
    if lax or not isinstance(raw, str):
        return raw
    try:
        return _text_adapter(info.annotation).validate_python(raw)
    except ValidationError as exc:
        msg = str(exc.errors()[0]["msg"]).removeprefix("Value error, ")
        raise ConfigError(name, source, f"{msg} (got {raw!r})") from None


def _cli_values(cli: Mapping[str, Any] | argparse.Namespace | None) -> dict[str, Any]:
    if cli is None:
        return {}
    items = vars(cli) if isinstance(cli, argparse.Namespace) else dict(cli)
    return {k: v for k, v in items.items() if v is not None}


def _cli_meta(model: type[BaseModel], name: str) -> Cli:
    for meta in model.model_fields[name].metadata:
        if isinstance(meta, Cli):
            return meta
    return Cli()


def env_var(model: type[BaseModel], name: str) -> str:
    """The environment variable of field ``name`` of ``model``: ``KV2X_<FIELD>``, for the
    router ``KV2X_ROUTER_<FIELD>`` (its ``connect``, ``zenoh_config`` mean other things than
    the clients' of the same deployment)."""
    prefix: str = getattr(model, "env_prefix", ENV_PREFIX)
    return f"{prefix}{name.upper()}"


def flag_of(model: type[BaseModel], name: str) -> str:
    """The (first) command-line flag of field ``name`` of ``model``."""
    flags = _cli_meta(model, name).flags
    return flags[0] if flags else f"--{name.replace('_', '-')}"


def _file_values(
    model: type[BaseModel], data: Mapping[str, Any], file: str | Path, section: str
) -> dict[str, Any]:
    """The settings of ``model`` in a config file (see the module docstring)."""
    known = {n for m in MODELS.values() for n in m.model_fields}
    shared = {
        n for m in MODELS.values() if getattr(m, "shares_top_level", True)
        for n in m.model_fields
    }
    fields = model.model_fields
    values: dict[str, Any] = {}
    for key, value in data.items():
        name = key.replace("-", "_")
        if isinstance(value, dict):
            if name not in MODELS and name != section:
                raise ConfigError(name, f"file {file}", f"unknown table; known: {sorted(MODELS)}")
            continue
        if name not in shared:
            what = "router-only setting, put it in [router]" if name in known else "unknown"
            raise ConfigError(name, f"file {file}", f"{what} setting at the top level")
        if name in fields and getattr(model, "shares_top_level", True):
            values[name] = value
    table = data.get(section)
    if isinstance(table, dict):
        for key, value in table.items():
            name = key.replace("-", "_")
            if name not in fields:
                raise ConfigError(name, f"file {file} [{section}]",
                                  f"unknown setting for {section}")
            values[name] = value
    return values


def load_config(
    model: type[M],
    *,
    cli: Mapping[str, Any] | argparse.Namespace | None = None,
    env: Mapping[str, str] | None = None,
    file: str | Path | None = None,
    section: str | None = None,
    checks: Sequence[Callable[[M], object]] = (),
) -> M:
    """Resolve ``model`` from the sources (see the module docstring for the precedence).

    ``cli`` holds the flag values (``None`` = not given; keys outside the model are ignored, so
    an ``argparse.Namespace`` with ``func`` or ``command`` can be passed as is). ``file``
    defaults to ``cli["config_file"]``, then ``env["KV2X_CONFIG_FILE"]``. ``section`` is the
    file table of this process (default: the model name without ``Config``, lower case).
    ``checks`` run on the validated model; a :class:`SettingError` they raise becomes a
    :class:`ConfigError` naming the source of that setting.
    """
    fields = model.model_fields
    env = env or {}
    flags = _cli_values(cli)
    if file is None:
        file = flags.get(FILE_FIELD) or env.get(f"{ENV_PREFIX}{FILE_FIELD.upper()}") or None
    section = section or model.__name__.removesuffix("Config").lower()

    values: dict[str, Any] = {}
    sources: dict[str, str] = {}
    if file is not None:
        for name, value in _file_values(model, read_config_file(file), file, section).items():
            values[name] = value
            sources[name] = f"file {file}"
    for name in fields:
        var = env_var(model, name)
        if var in env:
            sources[name] = f"env {var}={env[var]!r}"
            values[name] = _from_text(model, name, _env_value(model, name, env[var]),
                                      sources[name])
    for name, value in flags.items():
        if name in fields:
            sources[name] = f"flag {flag_of(model, name)}={value!r}"
            value = tuple(value) if isinstance(value, list) else value
            values[name] = _from_text(model, name, value, sources[name])
    try:
        cfg = model.model_validate(values)
    except ValidationError as exc:
        err = exc.errors()[0]
        name = str(err["loc"][0]) if err["loc"] else "?"
        source = sources.get(name, "missing" if err["type"] == "missing" else "default")
        msg = str(err["msg"]).removeprefix("Value error, ")
        if err["type"] != "missing" and name in sources:
            msg += f" (got {err['input']!r})"
        raise ConfigError(name, source, msg) from None
    for check in checks:
        try:
            check(cfg)
        except SettingError as exc:
            raise ConfigError(exc.setting, sources.get(exc.setting, "default"), str(exc)) from None
    return cfg


def resolve_or_exit(
    model: type[M],
    cli: Mapping[str, Any] | argparse.Namespace | None,
    env: Mapping[str, str] | None,
    *,
    prog: str,
    file: str | Path | None = None,
    checks: Sequence[Callable[[M], object]] = (),
) -> M:
    """:func:`load_config`, or print ``<prog>: error: ...`` and exit with status 2."""
    try:
        return load_config(model, cli=cli, env=env, file=file, checks=checks)
    except ConfigError as exc:
        print(f"{prog}: error: {exc}", file=sys.stderr)
        raise SystemExit(2) from None


def add_config_arguments(
    parser: argparse.ArgumentParser | argparse._ArgumentGroup,
    model: type[BaseModel],
    *,
    prefix: str = "",
    exclude: Sequence[str] = (),
    config_file: bool = True,
    env_help: bool = True,
) -> None:
    """Add one flag per field of ``model`` (``--latency-ms`` for ``latency_ms``, or the field's
    :class:`Cli` flags), all defaulting to ``None`` so that unset flags do not hide variables
    and file values; plus ``--config-file`` (unless ``config_file`` is false). Sequence fields
    are repeatable flags; booleans ``--x/--no-x``. Help: the field's docstring, its variable
    and default.

    ``prefix`` (e.g. ``"spat-"``) is put before every flag name (``--spat-rate-hz``) and its
    ``_`` form before every dest (``spat_rate_hz``): how ``kv2x up`` offers its children's
    settings (:func:`prefixed_values` reads them back); ``exclude``: fields left out;
    ``env_help``: name the field's variable in the help (not for prefixed flags).
    """
    if config_file:
        parser.add_argument(
            f"--{FILE_FIELD.replace('_', '-')}",
            dest=FILE_FIELD,
            default=None,
            metavar="FILE",
            help=f"TOML or JSON5 settings (or {ENV_PREFIX}{FILE_FIELD.upper()}); flags and "
            f"{ENV_PREFIX}* variables override it",
        )
    dest_prefix = prefix.replace("-", "_")
    for name, info in model.model_fields.items():
        if name in exclude:
            continue
        meta = _cli_meta(model, name)
        flags = meta.flags or (f"--{name.replace('_', '-')}",)
        if prefix:
            flags = tuple(f"--{prefix}{f.removeprefix('--')}" for f in flags)
        default = "required" if info.is_required() else f"default {info.default!r}"
        about = meta.help or " ".join((info.description or "").split())
        where = f"or {env_var(model, name)}; " if env_help and not prefix else ""
        helptext = f"{about} ({where}{default})".lstrip()
        ann = info.annotation
        kw: dict[str, Any] = {"dest": dest_prefix + name, "default": None, "help": helptext}
        if _is_sequence_field(ann):
            parser.add_argument(*flags, action="append", metavar=meta.metavar, **kw)
        elif _is_bool_field(ann):
            parser.add_argument(*flags, action=argparse.BooleanOptionalAction, **kw)
        else:
            choices = typing.get_args(ann) if typing.get_origin(ann) is Literal else None
            parser.add_argument(*flags, metavar=meta.metavar, choices=choices, **kw)


def prefixed_values(
    args: argparse.Namespace | Mapping[str, Any], model: type[BaseModel], prefix: str
) -> dict[str, Any]:
    """The flags of ``model`` added with ``prefix`` (:func:`add_config_arguments`) that were
    given, by field name (text parsed as :func:`load_config` parses flags)."""
    items = vars(args) if isinstance(args, argparse.Namespace) else dict(args)
    dest_prefix = prefix.replace("-", "_")
    out: dict[str, Any] = {}
    for name in model.model_fields:
        value = items.get(dest_prefix + name)
        if value is not None:
            value = tuple(value) if isinstance(value, list) else value
            source = f"flag --{prefix}{flag_of(model, name).removeprefix('--')}={value!r}"
            out[name] = _from_text(model, name, value, source)
    return out


def _text_of(value: Any) -> str:
    return str(value)  # floats: the shortest repr that reads back exactly


def changed_fields(cfg: BaseModel, exclude: Sequence[str] = ()) -> dict[str, Any]:
    """The fields of ``cfg`` whose value is not the model's default (required ones always)."""
    out = {}
    for name, info in type(cfg).model_fields.items():
        if name in exclude:
            continue
        value = getattr(cfg, name)
        if info.is_required() or value != info.get_default(call_default_factory=True):
            out[name] = value
    return out


def config_argv(cfg: BaseModel, exclude: Sequence[str] = ()) -> list[str]:
    """The command line that makes the process resolve ``cfg`` (with no ``KV2X_*`` variable
    and no config file): one flag per field that differs from its default, as generated by
    :func:`add_config_arguments` (repeated for sequences, ``--x``/``--no-x`` for booleans).
    A field set to None over a non-None default has no flag: ValueError."""
    model = type(cfg)
    argv: list[str] = []
    for name, value in changed_fields(cfg, exclude).items():
        flag = flag_of(model, name)
        if value is None:
            raise ValueError(f"{model.__name__}.{name}=None has no flag (default is not None)")
        if isinstance(value, bool):
            argv.append(flag if value else f"--no-{flag.removeprefix('--')}")
        elif isinstance(value, tuple):
            for item in value:
                argv += [flag, _text_of(item)]
        else:
            argv += [flag, _text_of(value)]
    return argv


def config_env(cfg: BaseModel, exclude: Sequence[str] = ()) -> dict[str, str]:
    """The ``KV2X_*`` variables that make the process resolve ``cfg`` (no flags, no file):
    one per field that differs from its default (sequences comma-separated, booleans
    ``true``/``false``)."""
    model = type(cfg)
    env: dict[str, str] = {}
    for name, value in changed_fields(cfg, exclude).items():
        if value is None:
            raise ValueError(f"{model.__name__}.{name}=None has no variable (default is not None)")
        env[env_var(model, name)] = env_text(value)
    return env


def env_text(value: Any) -> str:
    """How a setting's value is written in its ``KV2X_*`` variable."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, tuple):
        return ",".join(_text_of(v) for v in value)
    return _text_of(value)
