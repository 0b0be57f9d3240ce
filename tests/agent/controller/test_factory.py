"""One factory from scenario to controller (:mod:`agent.controller.factory`): every runner builds
its Kuramoto controller there, and a coupling of 0.0 stays 0.0 (only ``None`` means omega_n)."""

from __future__ import annotations

import ast
import math
from pathlib import Path

import pytest

from agent.controller import factory
from agent.design.network_design import design
from agent.scenario.model import PAPER, scenario_from_mapping

REPO = Path(__file__).resolve().parents[3]


def zero_coupling():  # type: ignore[no-untyped-def]
    return scenario_from_mapping({"design": {"coupling_rad_s": 0.0},
                                  "demand": {"duration_s": 20.0}, "sim": {"drain_s": 5.0}})


def test_a_zero_coupling_stays_zero_on_the_grid_and_on_a_road_network() -> None:
    sc = zero_coupling()
    dsg = design(sc)
    assert dsg.coupling_rad_s == 0.0
    assert factory.grid_coordination(sc, dsg).coupling_rad_s == 0.0
    kur, _ = factory.grid_controller(sc, dsg, "kuramoto")
    assert kur.params.coupling_rad_s == 0.0
    road = factory.road_coordination(sc, wavelength_m=20.0, speed_mps=10.0, omega_rad_s=3.14)
    assert road.coupling_rad_s == 0.0


def test_no_coupling_means_the_natural_frequency() -> None:
    dsg = design(PAPER)
    assert PAPER.design.coupling_rad_s is None
    assert factory.grid_coordination(PAPER, dsg).coupling_rad_s == pytest.approx(
        2 * math.pi * dsg.speed_mps / dsg.wavelength_m)
    road = factory.road_coordination(PAPER, wavelength_m=20.0, speed_mps=10.0, omega_rad_s=3.14)
    assert road.coupling_rad_s == 3.14


def test_the_in_process_run_gets_the_zero_coupling(monkeypatch: pytest.MonkeyPatch) -> None:
    from simulator_bridge.runs import simulate

    seen: list[float] = []
    real = factory.KuramotoController

    def spy(coord, *a, **k):  # type: ignore[no-untyped-def]
        seen.append(coord.coupling_rad_s)
        return real(coord, *a, **k)

    monkeypatch.setattr(factory, "KuramotoController", spy)
    simulate.run(zero_coupling(), "kuramoto", record=False)
    assert seen == [0.0]


def test_only_the_factory_assembles_a_controller() -> None:
    """No runner builds KuramotoController or CoordinationParams itself (where a copy of the
    assembly lost the zero coupling before)."""
    allowed = {REPO / "agent/controller/factory.py", REPO / "agent/controller/kuramoto.py"}
    bad = []
    for top in ("agent", "infrastructure", "simulator_bridge", "kv2x"):
        for path in (REPO / top).rglob("*.py"):
            if path in allowed:
                continue
            for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
                if isinstance(node, ast.Call):
                    f = node.func
                    name = f.id if isinstance(f, ast.Name) else getattr(f, "attr", "")
                    if name in ("KuramotoController", "CoordinationParams"):
                        bad.append(f"{path.relative_to(REPO)}:{node.lineno} {name}(...)")
    assert not bad, "\n".join(bad)


def over_capacity():  # type: ignore[no-untyped-def]
    """1,000 veh/h per entry at paper-safe's gap: over the wave capacity (1,152 veh/h on a
    segment against 1,240 on the busiest)."""
    return scenario_from_mapping({"design": {"target_gap_s": 1.0},
                                  "demand": {"rate_veh_h": 1000, "duration_s": 20.0}})


def test_the_factory_refuses_the_papers_method_over_capacity_for_every_caller() -> None:
    """The refusal sits in the factory (every runner, the onboard agent included, builds its
    grid controller there): ``kuramoto`` over capacity is a DesignError naming why;
    ``kuramoto-slots`` on the same design is built; an unknown method is refused by name."""
    from agent.design.network_design import DesignError

    sc = over_capacity()
    dsg = design(sc)
    assert dsg.over_capacity
    with pytest.raises(DesignError, match="kuramoto is refused over capacity"):
        factory.grid_controller(sc, dsg, "kuramoto")
    with pytest.raises(DesignError, match="kuramoto is refused over capacity"):
        factory.grid_kuramoto(sc, dsg, "kuramoto")
    kur, _ = factory.grid_controller(sc, dsg, "kuramoto-slots")
    assert kur.params.wavelength_m == pytest.approx(dsg.wavelength_m)
    with pytest.raises(ValueError, match="method must be one of"):
        factory.grid_kuramoto(sc, dsg, "magic")
    assert factory.kuramoto_refusal(sc) is not None and factory.kuramoto_refusal(PAPER) is None


def test_the_onboard_agent_refuses_the_papers_method_over_capacity() -> None:
    """``kv2x up``'s agent builds its controller in the factory too, so it refuses alike."""
    from agent.design.network_design import DesignError
    from agent.onboard.control import AgentRun
    from agent.runtime.process_config import AgentConfig

    sc = over_capacity()
    with pytest.raises(DesignError, match="kuramoto is refused over capacity"):
        AgentRun(AgentConfig(vehicle="0", connect=("tcp/127.0.0.1:7447",)), sc)


def test_the_slot_check_of_kuramoto_slots_is_the_schedulers_arrival_budget() -> None:
    """paper-safe's half-wave clock (margin 0.005): crest gap (16.667 - 6) / 10.613 = 1.0051 s,
    so each vehicle of a crossing pair may be 2.5 ms off its instant
    (:func:`~agent.safety.wave_clock.slot_arrival_tolerance_s`). A relaxed plan 0.2 m short of
    its line at its slot (19 ms at v_d; seed 33's entry head was 35 ms late) is a miss under
    that budget, re-granted while it can still stop; under one control step (0.1 s, 1.06 m,
    the tolerance before) it passed. The paper preset keeps its step."""
    import numpy as np

    from agent.controller.kuramoto import slot_off_mask
    from agent.scenario.model import PAPER_SAFE
    from agent.tracker.batch import TrackerPath
    from simulator_bridge.runs.kuramoto_episode import wave_slot_design

    half = wave_slot_design(PAPER_SAFE, design(PAPER_SAFE))
    kur = factory.grid_kuramoto(PAPER_SAFE, half, "kuramoto-slots")
    spare = (half.wavelength_m - 6.0) / half.speed_mps - 1.0
    assert kur.params.slot_tolerance_s == pytest.approx(spare / 2) == pytest.approx(0.0025, 1e-2)
    err = np.array([[-0.2, 0.0, 0.0]])
    path = np.array([int(TrackerPath.RELAXED)])

    def off(tol: float) -> bool:
        return bool(slot_off_mask(np.array([2.0]), path, err, speed_mps=half.speed_mps,
                                  horizon_s=5.0, tolerance_s=tol, tolerance_mps=0.5)[0])

    assert off(kur.params.slot_tolerance_s) and not off(PAPER_SAFE.sim.dt_s)
    paper = factory.grid_kuramoto(PAPER, wave_slot_design(PAPER, design(PAPER)), "kuramoto-slots")
    assert paper.params.slot_tolerance_s == PAPER.sim.dt_s
    assert factory.grid_kuramoto(PAPER_SAFE, design(PAPER_SAFE), "kuramoto").params \
        .slot_tolerance_s == PAPER_SAFE.sim.dt_s
