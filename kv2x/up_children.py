"""The children of ``kv2x up``: each child's config model built from the
:class:`~kv2x.up_config.UpConfig` plus what ``kv2x up`` wires (:func:`child_configs`), and its
command line generated from that model (:func:`child_argv`). ``kv2x compose`` builds its
services from the same models."""

from __future__ import annotations

import json
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from pydantic import BaseModel

from agent.runtime.process_config import (
    AgentConfig,
    AggregatorConfig,
    PlantConfig,
    ProcessConfig,
    RouterConfig,
    SpatConfig,
    config_argv,
)
from infrastructure.slots.wave_config import WaveSlotsConfig
from kv2x.up_config import UpConfig

__all__ = [
    "AGENT_REQUESTS", "ROLE", "PkiSetupError", "agent_argv", "child_argv", "child_configs",
    "make_pki", "preferred", "router_names",
]


AGENT_REQUESTS = "agent-requests.txt"
"""``--agents on-admission``: the file in ``--out`` where the plant asks for agents, one vehicle
id a line (:mod:`simulator_bridge.plant_process.agent_lifecycle`)."""


class PkiSetupError(RuntimeError):
    """The fleet's PKI for ``kv2x up --secure`` could not be made."""


def router_names(n: int) -> list[str]:
    """The child names of ``n`` meshed routers: ``router`` alone, else ``router-a``, ``router-b``,
    ..."""
    return ["router"] if n == 1 else [f"router-{chr(ord('a') + k)}" for k in range(n)]


def preferred(endpoints: Sequence[str], k: int) -> tuple[str, ...]:
    """The router endpoints in the order client ``k`` tries them: its own router (``k`` mod
    the number of routers: the roadside unit nearest to it) first, the others as fail-over in
    mesh order. zenoh's client session connects to the first endpoint that answers and, when
    that router goes, to the next one."""
    j = k % len(endpoints)
    return (*endpoints[j:], *endpoints[:j])


def child_configs(
    cfg: UpConfig, endpoint: str | Sequence[str], out: Path,
    identity: Callable[[str], Path | None] = lambda name: None,
) -> dict[str, ProcessConfig | RouterConfig]:
    """The config model of every child of a run, by child name (the routers (:func:`router_names`),
    ``spat``, ``aggregator``, ``wave-slots``, ``agent-<i>``, ``plant``, in start order): the
    child's settings of ``cfg`` plus what ``kv2x up`` wires (endpoints, network, scenario, ids,
    report paths, ``identity(name)``: the zenoh config of a client identity with ``--secure``).

    ``endpoint``: the router endpoint, or one per router of a mesh (``--routers N``): router
    ``k`` listens on the ``k``-th and connects to every other one; each client gets every
    endpoint, its preferred router first (:func:`preferred`: agent ``i`` router ``i`` mod N, the
    plant and the wave-slot manager router 0, the SPaT broadcaster router 1, the aggregator
    router 2).

    ``--clock realtime`` caps the agents' barrier at half the step period and the
    aggregator's wait at a third of it."""
    agent = cfg.settings("agent")
    aggregator = cfg.settings("aggregator")
    plant = cfg.settings("plant")
    if plant["clock"] == "realtime":
        period_ms = 1000.0 / (plant["rate_hz"] or 10.0)
        agent["barrier_ms"] = min(agent["barrier_ms"], 0.5 * period_ms)
        aggregator["deadline_ms"] = min(aggregator["deadline_ms"], period_ms / 3.0)
    endpoints = (endpoint,) if isinstance(endpoint, str) else tuple(endpoint)
    if not endpoints:
        raise ValueError("child_configs: no router endpoint")

    scenario = seeded_scenario(cfg, out)

    def common(k: int) -> dict[str, Any]:
        return {
            "connect": preferred(endpoints, k), "network": cfg.network, "scenario": scenario,
        }

    method = {"controller": cfg.controller}

    out_cfgs: dict[str, ProcessConfig | RouterConfig] = {
        name: RouterConfig.model_validate({
            "listen": (ep,), "connect": tuple(e for e in endpoints if e != ep),
            "zenoh_config": identity(name), "insecure": identity(name) is None,
            "log_level": "WARNING", "report": out / f"{name}.json",
        })
        for name, ep in zip(router_names(len(endpoints)), endpoints, strict=True)
    }
    if cfg.spat:
        out_cfgs["spat"] = SpatConfig.model_validate({
            **cfg.settings("spat"), **common(1), **method, "clock": "sim",
            "plant_id": plant["plant_id"], "report": out / "spat.json",
            "zenoh_config": identity("spat"),
        })
    if agent["topology"] == "aggregate":  # the aggregator runs as the roadside unit (rsu)
        out_cfgs["aggregator"] = AggregatorConfig.model_validate({
            **aggregator, **common(2), "report": out / "aggregator.json",
            "roadside_id": plant["plant_id"], "zenoh_config": identity("rsu"),
        })
    # on the plant's router: an agent's request, sent before its command, then reaches the
    # manager before the plant's tick of that step on every mesh (one link from the agent's
    # router to the plant's, FIFO per priority)
    wave = wave_slots_config(cfg, common(0), out, identity("rsu"), plant["plant_id"],
                             plant["startup_timeout_s"])
    if wave is not None:
        out_cfgs["wave-slots"] = wave
    for i in range(cfg.vehicles):
        out_cfgs[f"agent-{i}"] = AgentConfig.model_validate({
            **agent, **common(i), **method, "seed": agent["seed"] + i, "vehicle": str(i),
            "aggregator_id": aggregator["node_id"], "roadside_id": plant["plant_id"],
            "report": out / "agents" / f"{i}.json",
            "zenoh_config": identity(f"vehicle-{i}"),
        })
    out_cfgs["plant"] = PlantConfig.model_validate({
        **plant, **common(0), **method, "vehicles": cfg.vehicles,
        "summary": out / "plant.json",
        "trajectories": out / "trajectories.npz" if cfg.trajectories else None,
        "wait_spat": cfg.spat, "zenoh_config": identity("plant"),
        "agent_requests": out / AGENT_REQUESTS if cfg.agents == "on-admission" else None,
    })
    return out_cfgs


def wave_slots_config(
    cfg: UpConfig, common: dict[str, Any], out: Path, identity: Path | None, plant_id: str,
    startup_timeout_s: float,
) -> WaveSlotsConfig | None:
    """``kuramoto-slots``: the roadside wave-slot manager (role ``roadside``, identity ``rsu``
    with ``--secure``), the half-wave slot scheduler for the whole grid, answering the plant
    ``plant_id`` under that id as the manager id (the agents' ``roadside_id``), waiting for the
    plant's design as long as the plant waits for its peers; None for another controller."""
    if cfg.controller != "kuramoto-slots":
        return None
    return WaveSlotsConfig.model_validate({
        **common, "node_id": plant_id, "plant_id": plant_id, "vehicles": cfg.vehicles,
        "log_level": "WARNING", "report": out / "wave-slots.json", "zenoh_config": identity,
        "startup_timeout_s": startup_timeout_s,
    })


_MODULE = {
    RouterConfig: "infrastructure.roadside.router",
    SpatConfig: "infrastructure.spat.node",
    AggregatorConfig: "infrastructure.roadside.aggregator",
    AgentConfig: "agent.onboard.node",
    PlantConfig: "simulator_bridge.plant_process.node",
    WaveSlotsConfig: "infrastructure.slots.wave_node",
}
"""The module (``python -m``) of each child's config model."""
ROLE = {RouterConfig: "router", SpatConfig: "spat", AggregatorConfig: "roadside",
         AgentConfig: "agent", PlantConfig: "plant", WaveSlotsConfig: "roadside"}


def child_argv(cfg: BaseModel) -> list[str]:
    """``-m <module> <args>`` of a child: its module and its model's command line
    (:func:`agent.runtime.process_config.config_argv`); an agent instead gets its settings and
    scenario resolved, as one payload (:func:`agent_argv`)."""
    if isinstance(cfg, AgentConfig):
        return agent_argv(cfg)
    return [_MODULE[type(cfg)], *config_argv(cfg)]


def agent_argv(cfg: AgentConfig) -> list[str]:
    """``-m agent.onboard.resolved PAYLOAD`` of an agent: its validated settings and its
    scenario (loaded and validated here, by the pydantic models) as the JSON payload of
    :func:`agent.onboard.resolved.encode_payload`, which the agent process decodes strictly
    without pydantic."""
    from agent.onboard.resolved import encode_payload
    from agent.runtime.design_check import scenario_of
    from agent.scenario.model import scenario_json

    payload = encode_payload(cfg.model_dump(mode="json"), scenario_json(scenario_of(cfg)))
    return ["agent.onboard.resolved", payload]


def make_pki(
    pki_dir: Path, n_vehicles: int, network: str, endpoints: Sequence[str],
    rsu_client: bool = False,
) -> Callable[[str], Path]:
    """A fresh PKI for the fleet in ``pki_dir``: one config per router (mTLS + ACL, listening on
    its endpoint of ``endpoints``, connecting to the others: :func:`router_names`) and one
    client config per identity; returns the config path of a router name or identity."""
    from infrastructure.security.acl import client_config, dump_json5, router_config
    from infrastructure.security.pki import PkiError, init_pki

    try:
        fleet = init_pki(pki_dir, n_vehicles, network=network, force=True, zenoh_configs=False)
        for name, ep in zip(router_names(len(endpoints)), endpoints, strict=True):
            others = [e for e in endpoints if e != ep]
            (pki_dir / f"{name}.json5").write_text(
                dump_json5(router_config(fleet, pki_dir, listen=[ep], connect=others),
                           f"kv2x up --secure: {name} (mTLS + ACL), loopback"),
                encoding="utf-8",
            )
        for ident in fleet.identities:
            if ident.name == "rsu" and not rsu_client:
                continue
            (pki_dir / f"{ident.name}.json5").write_text(
                dump_json5(client_config(fleet, ident.name, pki_dir, connect=list(endpoints)),
                           f"kv2x up --secure: {ident.name} (mTLS)"),
                encoding="utf-8",
            )
    except (PkiError, OSError, ValueError) as exc:
        raise PkiSetupError(f"cannot create the PKI in {pki_dir}: {exc}") from exc
    return lambda name: pki_dir / f"{name}.json5"


def seeded_scenario_text(cfg: UpConfig) -> str | None:
    """``cfg.scenario`` with ``demand.seed = cfg.demand_seed`` as canonical JSON (None without
    ``--demand-seed``), validated again, so a seed the scenario refuses is a ScenarioError
    naming it."""
    if cfg.demand_seed is None:
        return None
    from agent.scenario.model import load_scenario, scenario_from_mapping, scenario_json

    data = json.loads(scenario_json(load_scenario(cfg.scenario)))
    data["demand"]["seed"] = cfg.demand_seed
    seeded = scenario_from_mapping(data, f"{cfg.scenario} with --demand-seed "
                                   f"{cfg.demand_seed}")
    return scenario_json(seeded) + "\n"


def seeded_scenario(cfg: UpConfig, out: Path) -> str:
    """The scenario every child runs: ``cfg.scenario`` itself, or with ``--demand-seed`` the
    same scenario with ``demand.seed = cfg.demand_seed`` (:func:`seeded_scenario_text`),
    written to ``out/scenario.json``."""
    text = seeded_scenario_text(cfg)
    if text is None:
        return cfg.scenario
    out.mkdir(parents=True, exist_ok=True)
    path = out / "scenario.json"
    path.write_text(text, encoding="utf-8")
    return str(path)
