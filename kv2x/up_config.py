"""``kv2x up``'s settings: one :class:`UpConfig`, its own fields plus the children's.

The children's settings are not declared again: :data:`CHILDREN` names, per child, its config
model (:mod:`agent.runtime.process_config`), the prefix of its flags on ``kv2x up``
(``--latency-ms``
for the agents' and ``--deadline-ms`` for the plant's, ``--spat-rate-hz``,
``--aggregator-deadline-ms``) and the fields ``kv2x up`` wires itself (endpoint, network,
scenario, ids, report paths, identities). :func:`settings_model` derives a model of the other
fields from the child's model (same types, limits, defaults and docstrings), so a field added
to ``AgentConfig`` is at once a flag of ``kv2x up``, a key of :meth:`UpConfig.from_flat`, and
reaches the agents' command lines (:func:`agent.runtime.process_config.config_argv`) and the compose
file (:mod:`kv2x.compose`).
"""

from __future__ import annotations

import argparse
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

from pydantic import (
    BaseModel,
    Field,
    ValidationError,
    ValidationInfo,
    create_model,
    field_validator,
)

from agent.runtime.config_resolve import _from_text
from agent.runtime.process_config import (
    AgentConfig,
    AggregatorConfig,
    ConfigError,
    PlantConfig,
    ProcessConfig,
    SpatConfig,
    _check_id,
    add_config_arguments,
    read_config_file,
)

__all__ = ["CHILDREN", "Child", "UpConfig", "add_up_arguments", "settings_model", "up_config"]


@dataclass(frozen=True)
class Child:
    """How ``kv2x up`` offers one child's settings."""

    model: type[ProcessConfig]
    prefix: str
    """Flag prefix on ``kv2x up`` (``""``: the child's own flag names)."""
    wired: tuple[str, ...]
    """Fields ``kv2x up`` sets itself (not offered as flags)."""


_WIRED = ("connect", "zenoh_config", "network", "scenario", "log_level", "report")
_METHOD = ("controller",)
"""Fields of the agents, the plant and the SPaT broadcaster that ``kv2x up`` sets from its own
one."""
CHILDREN: dict[str, Child] = {
    "agent": Child(AgentConfig, "", (*_WIRED, *_METHOD, "vehicle", "aggregator_id",
                                     "roadside_id")),
    "plant": Child(PlantConfig, "", (*_WIRED, *_METHOD, "vehicles", "summary", "trajectories",
                                     "wait_spat", "agent_requests")),
    "spat": Child(SpatConfig, "spat-", (*_WIRED, *_METHOD, "clock", "plant_id")),
    "aggregator": Child(AggregatorConfig, "aggregator-", _WIRED),
}
"""The children whose settings ``kv2x up`` passes on (the router's are all wired)."""


def settings_model(name: str, child: Child) -> type[BaseModel]:
    """A strict frozen model of ``child``'s fields that ``kv2x up`` does not wire, with the
    child's annotations and field infos (types, limits, defaults, docstrings)."""
    fields: dict[str, Any] = {
        n: (info.annotation, info)
        for n, info in child.model.model_fields.items() if n not in child.wired
    }
    return create_model(
        f"{child.model.__name__.removesuffix('Config')}Settings",
        __config__=child.model.model_config,
        __doc__=f"The settings of {child.model.__name__} that kv2x up passes to its {name}.",
        **fields,
    )


SETTINGS: dict[str, type[BaseModel]] = {k: settings_model(k, c) for k, c in CHILDREN.items()}
AgentSettings = SETTINGS["agent"]
PlantSettings = SETTINGS["plant"]
SpatSettings = SETTINGS["spat"]
AggregatorSettings = SETTINGS["aggregator"]


class UpConfig(BaseModel):
    """``kv2x up``: its own settings and its children's (:data:`CHILDREN`)."""

    model_config = ProcessConfig.model_config

    vehicles: int = Field(12, ge=1, le=5000)
    """Vehicles (the plant's cap on the scenario's demand: its first N arrivals), one agent
    process each (with --agents all at once, at most --max-agents)."""
    agents: Literal["all", "on-admission"] = "all"
    """all: every vehicle's agent is started before the first step and lives until its vehicle
    has left; on-admission: the plant asks for a vehicle's agent a few vehicles ahead of its
    admission (the first 3 of each entry queue) and waits for it before the step that may
    admit it, and the agent stops when its vehicle has left, so only the vehicles on the
    network and near admission have a process (the same run: the lockstep waits for them)."""
    max_agents: int = Field(160, ge=1, le=4096)
    """Agent processes alive at once at most: with --agents all --vehicles must not exceed
    it; with on-admission a request beyond it fails the run (naming it). Checked against the
    host's available memory (about 70 MB per agent) before anything starts."""
    out: Path = Field(Path("kv2x-up"), strict=False)
    """Output directory (summary.json, logs/, agents/, pki/)."""
    port: int | None = Field(None, ge=1, le=65535)
    """Router port (default: a free one); with --routers N the routers listen on PORT ..
    PORT+N-1."""
    timeout_s: float = Field(300.0, gt=0.0, allow_inf_nan=False)
    """Stop every child and fail if the run takes longer [s, wall clock]."""
    secure: bool = False
    """Mutual TLS + the fleet's ACL with a fresh PKI in OUT/pki (default: plain TCP on
    loopback)."""
    routers: int = Field(1, ge=1, le=8)
    """Roadside routers, meshed (each connects to every other one); every client is given every
    router's endpoint, its own router first (agent i: router i mod N), and fails over to the
    next when its router goes. With --secure the routers link with the rsu certificate and
    their ACL lets rsu links forward every key (infrastructure.security.acl.access_control mesh)."""
    spat: bool = True
    """Run the SPaT broadcaster (report in OUT/spat.json and summary.json 'spat')."""
    trajectories: bool = True
    """The plant writes OUT/trajectories.npz."""
    restart_router: bool = True
    """Start a router that exits during the run again on the same endpoint."""
    restart_agents: bool = True
    """Start an agent that exits with an error during the run again (its vehicle rejoins if the
    plant has not towed it yet, see --orphan-tow-after-s)."""
    max_agent_restarts: int = Field(3, ge=0, le=100)
    """Restarts per vehicle at most; an agent that keeps failing leaves its vehicle to the
    plant (orphaned, stopped, towed)."""
    fail_on_agent_exit: bool = False
    """An agent that exits with an error fails the run (exit 1) instead of being restarted."""
    network: str = Field("kv2x", strict=False)
    """Network id of every child."""
    scenario: str = Field("paper", strict=False)
    """'paper' or a scenario file (.toml/.json): every child runs it (the plant capped to
    --vehicles and --drain-s)."""
    demand_seed: int | None = Field(None, ge=0)
    """Demand seed (overrides the scenario's ``demand.seed``, as ``kv2x simulate --seed``):
    ``kv2x up`` writes the seeded scenario to OUT/scenario.json and hands that file to every
    child."""
    controller: Literal["kuramoto", "kuramoto-slots"] = "kuramoto"
    """The method of the plant and every agent: kuramoto, or kuramoto-slots (the half-wave
    clock; the plant node's slot scheduler grants each vehicle its crests, SlotGrantMsg)."""
    agent: AgentSettings = Field(default_factory=AgentSettings)  # type: ignore[valid-type]
    plant: PlantSettings = Field(default_factory=PlantSettings)  # type: ignore[valid-type]
    spat_node: SpatSettings = Field(  # type: ignore[valid-type]
        default_factory=SpatSettings, alias="spat_settings"
    )
    aggregator: AggregatorSettings = Field(  # type: ignore[valid-type]
        default_factory=AggregatorSettings
    )

    @field_validator("network")
    @classmethod
    def _network(cls, v: str) -> str:
        return _check_id(v, "network id")

    @field_validator("routers")
    @classmethod
    def _routers(cls, v: int, info: ValidationInfo) -> int:
        port = info.data.get("port")
        if port is not None and port + v - 1 > 65535:
            raise ValueError(f"{v} routers from --port {port} need ports up to {port + v - 1}"
                             " > 65535")
        return v

    def settings(self, child: str) -> dict[str, Any]:
        """The settings of ``child`` (a key of :data:`CHILDREN`) as field values."""
        part = self.spat_node if child == "spat" else getattr(self, child)
        return dict(part)

    @classmethod
    def from_flat(cls, **values: Any) -> UpConfig:
        """From flat keyword names, the flags' dest names: own fields (``vehicles``, ``out``,
        ...) and the children's with their prefix (``latency_ms`` of the agents,
        ``deadline_ms`` of the plant, ``spat_rate_hz``, ``aggregator_deadline_ms``);
        ValueError naming an unknown one."""
        nested = _nest(values)
        return cls.model_validate(nested)


_OWN = tuple(n for n in UpConfig.model_fields if n not in ("agent", "plant", "spat_node",
                                                            "aggregator"))


def _dest(child: str, name: str) -> str:
    return CHILDREN[child].prefix.replace("-", "_") + name


_FLAT: dict[str, tuple[str, str]] = {}
"""Flat dest name -> (child, field)."""
for _part, _model in SETTINGS.items():
    for _name in _model.model_fields:
        _key = _dest(_part, _name)
        if _key in _FLAT or _key in _OWN:
            raise RuntimeError(f"kv2x up: flag {_key!r} of {_part} is not unique; give the "
                               "child a prefix in CHILDREN")
        _FLAT[_key] = (_part, _name)


def _nest(values: Mapping[str, Any]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for key, value in values.items():
        if key in _OWN:
            out[key] = value
        elif key in _FLAT:
            child, name = _FLAT[key]
            out.setdefault("spat_settings" if child == "spat" else child, {})[name] = value
        else:
            raise ValueError(f"kv2x up has no setting {key!r}")
    return out


def add_up_arguments(p: argparse.ArgumentParser) -> None:
    """The flags of ``kv2x up``: :class:`UpConfig`'s own fields, then each child's settings
    (with its prefix), all generated from the models."""
    own = create_model(  # type: ignore[call-overload]  # the own fields, for their flags
        "UpOwn", __config__=UpConfig.model_config,
        **{n: (UpConfig.model_fields[n].annotation, UpConfig.model_fields[n]) for n in _OWN},
    )
    add_config_arguments(p, own, config_file=False, env_help=False)
    p.add_argument(
        "--config-file", dest="config_file", metavar="FILE",
        help=f"settings file (TOML/JSON, flag names as keys; also {UP_FILE_VAR}); "
        f"precedence: flags > {UP_ENV_PREFIX}<FLAG> variables > file > defaults",
    )
    for name, child in CHILDREN.items():
        group = p.add_argument_group(f"{name} settings ({child.model.__name__})")
        add_config_arguments(group, SETTINGS[name], prefix=child.prefix, config_file=False)


#: ``kv2x up``'s own variables: ``KV2X_UP_<FLAG DEST>`` (e.g. ``KV2X_UP_VEHICLES=8``,
#: ``KV2X_UP_LATENCY_MS=50``); a distinct prefix, since the children's ``KV2X_*`` variables are
#: the processes' own and ``kv2x up`` strips them from its children's environment.
UP_ENV_PREFIX = "KV2X_UP_"
#: The settings file of ``kv2x up`` (TOML or JSON; flat flag-dest keys at the top level or in
#: an ``[up]`` table), also given as ``--config-file``.
UP_FILE_VAR = "KV2X_UP_CONFIG_FILE"


def _up_file_values(path: str) -> dict[str, Any]:
    data = read_config_file(path)
    table = data.get("up", data) if isinstance(data.get("up"), dict) else data
    bad = [k for k in table if k not in _OWN and k not in _FLAT]
    if bad:
        raise ConfigError(bad[0], f"file {path}", f"kv2x up has no setting {bad[0]!r}")
    return dict(table)


def up_config(args: argparse.Namespace, env: Mapping[str, str] | None = None) -> UpConfig:
    """The :class:`UpConfig` of ``kv2x up``: flags > ``KV2X_UP_*`` variables > the settings
    file (``--config-file`` or ``KV2X_UP_CONFIG_FILE``) > defaults, as the children resolve theirs;
    ConfigError naming a bad setting, its source and value."""
    env = env or {}
    given = {k: v for k, v in vars(args).items() if v is not None}
    layered: dict[str, tuple[Any, str]] = {}
    path = given.get("config_file") or env.get(UP_FILE_VAR)
    if path:
        layered.update({k: (v, f"file {path}") for k, v in _up_file_values(path).items()})
    for key in (*_OWN, *_FLAT):
        var = UP_ENV_PREFIX + key.upper()
        if var in env:
            layered[key] = (env[var], f"env {var}={env[var]!r}")
    for key in (*_OWN, *_FLAT):
        if key in given:
            layered[key] = (given[key], f"flag --{key.replace('_', '-')}={given[key]!r}")
    flat: dict[str, Any] = {}
    for key, (value, source) in layered.items():
        model, name = (UpConfig, key) if key in _OWN else (SETTINGS[_FLAT[key][0]], _FLAT[key][1])
        value = tuple(value) if isinstance(value, list) else value
        flat[key] = _from_text(model, name, value, source)
    try:
        return UpConfig.from_flat(**flat)
    except ValidationError as exc:
        err = exc.errors()[0]
        loc = [str(x) for x in err["loc"]]
        part = {"spat_settings": "spat"}.get(loc[0], loc[0])
        key = _dest(part, loc[1]) if part in CHILDREN and len(loc) > 1 else loc[0]
        msg = str(err["msg"]).removeprefix("Value error, ")
        if key not in layered:
            raise ConfigError(key, "default", msg) from None
        raise ConfigError(key, layered[key][1], f"{msg} (got {err['input']!r})") from None
