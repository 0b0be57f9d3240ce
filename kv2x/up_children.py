"""The children of ``kv2x up``: each child's config model built from the
:class:`~kv2x.up_config.UpConfig` plus what ``kv2x up`` wires (:func:`child_configs`), and its
command line generated from that model (:func:`child_argv`). ``kv2x compose`` builds its
services from the same models."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

from pydantic import BaseModel

from kv2x.up_config import UpConfig
from runtime.process_config import (
    AgentConfig,
    AggregatorConfig,
    PlantConfig,
    ProcessConfig,
    RouterConfig,
    SpatConfig,
    config_argv,
)

__all__ = ["ROLE", "PkiSetupError", "child_argv", "child_configs", "make_pki"]


class PkiSetupError(RuntimeError):
    """The fleet's PKI for ``kv2x up --secure`` could not be made."""


def child_configs(
    cfg: UpConfig, endpoint: str, out: Path,
    identity: Callable[[str], Path | None] = lambda name: None,
) -> dict[str, ProcessConfig | RouterConfig]:
    """The config model of every child of a run, by child name (``router``, ``spat``,
    ``aggregator``, ``agent-<i>``, ``plant``, in start order): the child's settings of
    ``cfg`` plus what ``kv2x up`` wires (endpoint, network, scenario, ids, report paths,
    ``identity(name)``: the zenoh config of a client identity with ``--secure``).

    ``--clock realtime`` caps the agents' barrier at half the step period and the
    aggregator's wait at a third of it."""
    agent = cfg.settings("agent")
    aggregator = cfg.settings("aggregator")
    plant = cfg.settings("plant")
    if plant["clock"] == "realtime":
        period_ms = 1000.0 / (plant["rate_hz"] or 10.0)
        agent["barrier_ms"] = min(agent["barrier_ms"], 0.5 * period_ms)
        aggregator["deadline_ms"] = min(aggregator["deadline_ms"], period_ms / 3.0)
    common: dict[str, Any] = {
        "connect": (endpoint,), "network": cfg.network, "scenario": cfg.scenario,
    }
    router_conf = identity("router")
    out_cfgs: dict[str, ProcessConfig | RouterConfig] = {
        "router": RouterConfig.model_validate({
            "listen": (endpoint,), "zenoh_config": router_conf,
            "insecure": router_conf is None, "log_level": "WARNING",
            "report": out / "router.json",
        }),
    }
    if cfg.spat:
        out_cfgs["spat"] = SpatConfig.model_validate({
            **cfg.settings("spat"), **common, "clock": "sim", "report": out / "spat.json",
            "zenoh_config": identity("spat"),
        })
    if agent["topology"] == "aggregate":  # the aggregator runs as the roadside unit (rsu)
        out_cfgs["aggregator"] = AggregatorConfig.model_validate({
            **aggregator, **common, "report": out / "aggregator.json",
            "zenoh_config": identity("rsu"),
        })
    for i in range(cfg.vehicles):
        out_cfgs[f"agent-{i}"] = AgentConfig.model_validate({
            **agent, **common, "seed": agent["seed"] + i, "vehicle": str(i),
            "aggregator_id": aggregator["node_id"], "roadside_id": plant["plant_id"],
            "report": out / "agents" / f"{i}.json",
            "zenoh_config": identity(f"vehicle-{i}"),
        })
    out_cfgs["plant"] = PlantConfig.model_validate({
        **plant, **common, "vehicles": cfg.vehicles, "summary": out / "plant.json",
        "trajectories": out / "trajectories.npz" if cfg.trajectories else None,
        "wait_spat": cfg.spat, "zenoh_config": identity("plant"),
    })
    return out_cfgs


_MODULE = {
    RouterConfig: "infrastructure.router",
    SpatConfig: "infrastructure.spat_node",
    AggregatorConfig: "infrastructure.aggregator",
    AgentConfig: "agent.node",
    PlantConfig: "simulator_bridge.plant_node",
}
"""The module (``python -m``) of each child's config model."""
ROLE = {RouterConfig: "router", SpatConfig: "spat", AggregatorConfig: "roadside",
         AgentConfig: "agent", PlantConfig: "plant"}


def child_argv(cfg: BaseModel) -> list[str]:
    """``-m <module> <flags>`` of a child: its module and its model's command line
    (:func:`runtime.process_config.config_argv`)."""
    return [_MODULE[type(cfg)], *config_argv(cfg)]


def make_pki(
    pki_dir: Path, n_vehicles: int, network: str, endpoint: str, rsu_client: bool = False
) -> tuple[Path, Callable[[str], Path]]:
    """A fresh PKI for the fleet in ``pki_dir``: the router's config (mTLS + ACL, listening on
    ``endpoint`` only) and the path of each identity's client config (connecting to it)."""
    from infrastructure.acl import client_config, dump_json5, router_config
    from infrastructure.pki import PkiError, init_pki

    try:
        fleet = init_pki(pki_dir, n_vehicles, network=network, force=True, zenoh_configs=False)
        router = pki_dir / "router.json5"
        router.write_text(
            dump_json5(router_config(fleet, pki_dir, listen=[endpoint]),
                       "kv2x up --secure: router (mTLS + ACL), loopback"),
            encoding="utf-8",
        )
        for ident in fleet.identities:
            if ident.name == "rsu" and not rsu_client:
                continue
            (pki_dir / f"{ident.name}.json5").write_text(
                dump_json5(client_config(fleet, ident.name, pki_dir, connect=[endpoint]),
                           f"kv2x up --secure: {ident.name} (mTLS)"),
                encoding="utf-8",
            )
    except (PkiError, OSError, ValueError) as exc:
        raise PkiSetupError(f"cannot create the PKI in {pki_dir}: {exc}") from exc
    return router, lambda name: pki_dir / f"{name}.json5"
