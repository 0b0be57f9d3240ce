"""Mixed traffic in SUMO: Kuramoto agents among human drivers under SPaT-driven lights.

Needs Eclipse SUMO (``eclipse-sumo``, ``libsumo``); fails, not skips, without it.
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

import numpy as np
import pytest

from agent.design.network_design import design
from agent.scenario.model import load_scenario
from kv2x import cli_sumo
from simulator_bridge.sumo.lights import SUMO_PROCEED
from simulator_bridge.sumo.mixed import pacemaker_mean_field
from simulator_bridge.sumo.mixed_config import (
    MIXED_SCENARIO_FILE,
    choose_agents,
    parse_penetrations,
)

pytestmark = pytest.mark.sumo

#: Times [s] of the SPaT schedule (exact up to float rounding of arcs).
TIME_ATOL_S = 1e-6
PENETRATIONS = ("0", "0.5", "1")
SUMMARY_KEYS = {
    "fuel_g_mean",
    "delay_s_per_km_mean",
    "travel_time_s_mean",
    "collisions",
    "monitor_collisions",
    "conflicts",
    "headway_violations",
    "vehicles_counted",
    "sumo_fuel_g_mean",
    "teleports",
    "agents",
    "humans",
    "agent_human_conflicts",
    "conflicts_by_class",
    "sumo_collisions_by_class",
    "lights",
    "penetration",
}
CLASS_KEYS = {"vehicles_counted", "delay_s_per_km_mean", "fuel_g_mean", "sumo_fuel_g_mean"}


def test_mixed_scenario_design_is_valid_and_usable_by_humans() -> None:
    sc = load_scenario(str(MIXED_SCENARIO_FILE))
    dsg = design(sc)  # raises DesignError if a constraint or the capacity fails
    assert dsg.wavelength_m == 100.0
    assert dsg.capacity_veh_h == pytest.approx(3600 * 10 / 100)
    assert dsg.max_segment_demand_veh_h < dsg.capacity_veh_h
    # Green + amber (lambda/2 - S) / v_d = 4.4 s of a 10 s cycle.
    assert dsg.safety_gap_s == pytest.approx(4.4, abs=TIME_ATOL_S)
    assert 2 * math.pi / dsg.omega_rad_s == pytest.approx(10.0, abs=TIME_ATOL_S)


def test_agent_draw_is_seeded_nested_and_near_share() -> None:
    n = 4000
    prev = np.zeros(n, dtype=bool)
    for p in (0.0, 0.25, 0.5, 0.75, 1.0):
        a = choose_agents(n, p, seed=7)
        assert np.array_equal(a, choose_agents(n, p, seed=7))
        assert np.all(a[prev])  # agents of a lower share stay agents
        assert a.mean() == pytest.approx(p, abs=0.03)
        prev = a
    assert not choose_agents(n, 0.0, 7).any() and choose_agents(n, 1.0, 7).all()


def test_pacemaker_mean_field() -> None:
    # No agent: the pacemaker's phase (wrapped to (-pi, pi]).
    r, psi = pacemaker_mean_field(np.zeros(0), 7.0, 10.0)
    assert r == pytest.approx(1.0) and psi == pytest.approx(7.0 - 2 * math.pi)
    r, psi = pacemaker_mean_field(np.zeros(0), 1.0, 0.0)
    assert r == 0.0 and psi == pytest.approx(1.0)
    # Agents locked on the pacemaker: r = 1, Psi unchanged.
    r, psi = pacemaker_mean_field(np.full(5, 1.0 + 2 * math.pi), 1.0, 3.0)
    assert r == pytest.approx(1.0) and psi == pytest.approx(1.0)
    # Agents only (W = 0): the agents' order parameter.
    r, psi = pacemaker_mean_field(np.array([0.0, math.pi / 2]), 3.0, 0.0)
    assert r == pytest.approx(math.sqrt(0.5)) and psi == pytest.approx(math.pi / 4)
    with pytest.raises(ValueError):
        parse_penetrations("0,1.5")


def test_short_penetration_sweep_is_safe(tmp_path: Path) -> None:
    parser = argparse.ArgumentParser(prog="kv2x")
    sub = parser.add_subparsers(dest="command", required=True)
    cli_sumo.register(sub)
    out = tmp_path / "mixed"
    # The shipped scenario with 70 s of demand and a shorter drain (keeps the test short).
    text = MIXED_SCENARIO_FILE.read_text()
    assert "duration_s = 300.0" in text and "drain_s = 240.0" in text
    short = tmp_path / "mixed_short.toml"
    short.write_text(
        text.replace("duration_s = 300.0", "duration_s = 70.0").replace(
            "drain_s = 240.0", "drain_s = 110.0"
        )
    )
    argv = ["sumo", "run", "--controller", "mixed", "--penetration", ",".join(PENETRATIONS)]
    args = parser.parse_args([*argv, "--scenario", str(short), "--out", str(out)])
    assert args.func(args) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["scenario"]["design"]["wavelength_m"] == 100.0
    assert summary["scenario"]["demand"]["duration_s"] == 70.0
    assert (out / "penetration.png").stat().st_size > 1000
    runs = summary["runs"]
    assert set(runs) == {f"mixed_{p}" for p in PENETRATIONS}
    for key, s in runs.items():
        assert SUMMARY_KEYS <= set(s), key
        assert CLASS_KEYS <= set(s["agents"]) and CLASS_KEYS <= set(s["humans"])
        assert s["collisions"] == 0, (key, s["sumo_collision_events"])
        assert s["teleports"] == 0, key
        assert s["monitor_collisions"] == 0, key
        assert s["agent_human_conflicts"] == 0, (key, s["first_events"])
        assert s["counted_unfinished"] == 0, key
        assert s["vehicles_finished"] == s["vehicles_total"], key
        assert s["vehicles_counted"] >= 10, key
        assert s["lights"]["conflicting_states_set"] == 0, key
        assert s["lights"]["readback_mismatches"] == 0, key
        assert s["lights"]["green_s"] + s["lights"]["amber_s"] == pytest.approx(4.4, abs=1e-3)
        assert s["delay_s_per_km_mean"] is not None and s["delay_s_per_km_mean"] > 0
    assert runs["mixed_0"]["agents"]["vehicles_counted"] == 0
    assert runs["mixed_1"]["humans"]["vehicles_counted"] == 0
    half = runs["mixed_0.5"]
    assert half["agents"]["vehicles_counted"] > 0 and half["humans"]["vehicles_counted"] > 0
    assert half["agent_steps_behind_human"] > 0  # humans do appear as the agents' leaders
    # Every state set in SUMO: never a proceed letter on both approaches of one junction; both
    # approaches do get green over the run.
    for p in PENETRATIONS:
        log = json.loads((out / f"lights_mixed_{p}.json").read_text())
        axes = log["link_axes"]
        greens: dict[str, set[int]] = {tls: set() for tls in axes}
        assert log["changes"]
        for _t, tls, state in log["changes"]:
            assert len(state) == len(axes[tls])
            proceed = {a for a, c in zip(axes[tls], state, strict=True) if c in SUMO_PROCEED}
            assert len(proceed) <= 1, (p, tls, state)
            greens[tls] |= {a for a, c in zip(axes[tls], state, strict=True) if c == "G"}
        assert all(g == {0, 1} for g in greens.values()), p
