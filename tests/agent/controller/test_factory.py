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
    kur, _ = factory.grid_controller(sc, dsg)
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
