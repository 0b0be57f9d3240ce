"""The plant node's settings (:class:`~agent.runtime.process_config.PlantConfig`): their checks,
their resolution, and the parts of the node they configure (the roadside misbehaviour detector,
the vehicles' fallback law)."""

from __future__ import annotations

import argparse
from collections.abc import Mapping

from agent.design.network_design import Design
from agent.runtime.process_config import PlantConfig, SettingError, load_config
from agent.safety.misbehaviour import MisbehaviourParams
from agent.safety.safe_following import SupervisorParams
from agent.safety.supervisor import scenario_supervisor_params
from agent.scenario.model import Scenario, scenario_tracker_params
from simulator_bridge.plant_process.fallback import (
    CommandDropper,
    FallbackLaw,
    FallbackPolicy,
    VehicleFallback,
)

__all__ = ["check_misbehaviour", "check_rate", "misbehaviour_params", "options",
           "vehicle_fallback"]


def misbehaviour_params(opts: PlantConfig, scenario: Scenario) -> MisbehaviourParams:
    """The roadside detector's settings: the plant's fields, the scenario's tracker speed
    bound as the fastest a vehicle can drive."""
    return MisbehaviourParams(
        phase_tolerance_rad=opts.phase_tolerance_rad,
        release_tolerance_rad=opts.release_tolerance_rad,
        rate_tolerance_rad_s=opts.rate_tolerance_rad_s, detect_after_s=opts.detect_after_s,
        clear_after_s=opts.clear_after_s, sensing_noise_m=opts.sensing_noise_m,
        seed=opts.sensing_seed, v_max_mps=scenario_tracker_params(scenario).v_max_mps,
    )


def vehicle_fallback(
    opts: PlantConfig, scenario: Scenario, dsg: Design, vids: list[str]
) -> VehicleFallback:
    """The vehicles' fallback law with the scenario's supervisor limits (its defaults, with
    the scenario's safety distance, if the scenario turns the supervisor off)."""
    params = scenario_supervisor_params(scenario, dsg) or SupervisorParams(
        headway_m=scenario.design.safety_distance_m)
    law = FallbackLaw(dsg.network, params, scenario.sim.dt_s,
                      FallbackPolicy(plan_valid_steps=opts.fallback_plan_steps))
    return VehicleFallback(
        law, vids, CommandDropper(opts.drop_command_share, opts.drop_command_seed))


def check_rate(cfg: PlantConfig) -> None:
    """Config check: a ``rate_hz`` only with ``clock = realtime``; SettingError."""
    if cfg.rate_hz and cfg.clock != "realtime":
        raise SettingError("rate_hz", f"a rate needs clock 'realtime', not {cfg.clock!r}")


def check_misbehaviour(cfg: PlantConfig) -> None:
    """Config check: the release tolerance within the phase tolerance; SettingError."""
    if cfg.release_tolerance_rad > cfg.phase_tolerance_rad:
        raise SettingError("release_tolerance_rad", f"{cfg.release_tolerance_rad} must be at most "
                           f"phase_tolerance_rad={cfg.phase_tolerance_rad}")


def options(args: argparse.Namespace | None, env: Mapping[str, str]) -> PlantConfig:
    """Resolve the plant's settings (flags > ``KV2X_*`` > file > defaults, see
    :mod:`agent.runtime.process_config`); ConfigError naming a bad one."""
    from agent.runtime.design_check import scenario_loads
    from agent.runtime.session import zenoh_config_loads

    return load_config(
        PlantConfig, cli=args, env=env,
        checks=(zenoh_config_loads, check_rate, check_misbehaviour, scenario_loads),
    )
