"""The Kuramoto path's speed check on a SUMO scenario's network
(:func:`simulator_bridge.sumo.scenario_kuramoto.speed_blocker`): the slowest speed limit a
wave of the design values can run on, against the closed form and against the designer's own
refusal, and every slow lane counted (not only the first the designer meets)."""

from __future__ import annotations

import math

import pytest

from agent.design.milp import DesignOptError
from agent.scenario.model import load_scenario, scenario_from_mapping
from infrastructure.roads.design import design_road_graph
from infrastructure.roads.graph import RawEdge, RawLane, RawLink, RawNet, RoadGraph
from kv2x.cli_design_net import net_design_params
from simulator_bridge.sumo.lane_graph import lane_road_graph
from simulator_bridge.sumo.scenario_kuramoto import slowest_wave_mps, speed_blocker


def _chain(speeds: tuple[float, float, float]) -> RoadGraph:
    """Three 200 m one-lane edges a -> b -> c in a line, their lanes at ``speeds``."""
    lanes = [RawLane(f"{e}_0", 200.0, v, ((200.0 * i, 0.0), (200.0 * (i + 1), 0.0)))
             for i, (e, v) in enumerate(zip("abc", speeds, strict=True))]
    edges = tuple(RawEdge(e, f"n{i}", f"n{i + 1}", (lanes[i],)) for i, e in enumerate("abc"))
    links = tuple(
        RawLink(f"n{i + 1}", 0, f, 0, t, 0, "s",
                (RawLane(f":n{i + 1}_0_0", 5.0, 13.89,
                         ((200.0 * (i + 1), 0.0), (200.0 * (i + 1) + 5.0, 0.0))),),
                frozenset(), frozenset())
        for i, (f, t) in enumerate((("a", "b"), ("b", "c"))))
    return lane_road_graph(RawNet("chain", edges, links))


def test_slowest_wave_closed_form() -> None:
    # lambda_min from the gap (lambda/2 - S)/v >= G at omega = 2 pi v_d / lambda_0:
    # lambda_min = S / (1/2 - G v_d / lambda_0); v_min = v_d lambda_min / lambda_0
    for sc in (load_scenario("paper"), scenario_from_mapping({"design": {"target_gap_s": 1.0}})):
        p = net_design_params(sc)
        gap = p.target_gap_s if p.target_gap_s is not None else \
            (p.wavelength_m / 2 - p.safety_distance_m) / p.speed_mps
        lam_min = p.safety_distance_m / (0.5 - gap * p.speed_mps / p.wavelength_m)
        lam_min = max(lam_min, p.wavelength_m * (1 - p.band_ratio))
        assert slowest_wave_mps(p) == pytest.approx(p.speed_mps * lam_min / p.wavelength_m)
    # the paper's values: lambda 20 m, v_d 10 m/s, S 6 m: the gap 0.4 s is the nominal's, so
    # no wave runs slower than the design speed
    assert slowest_wave_mps(net_design_params(load_scenario("paper"))) == pytest.approx(10.0)


def test_speed_blocker_agrees_with_the_designer() -> None:
    p = net_design_params(load_scenario("paper"))
    v_min = slowest_wave_mps(p)
    ok = _chain((13.89, v_min, 13.89))
    assert speed_blocker(ok, v_min, [("a", "b", "c")]) is None
    design_road_graph(ok, p)  # designs
    slow = _chain((8.33, math.nextafter(v_min, 0.0) * (1 - 1e-6), 2.78))
    with pytest.raises(DesignOptError, match="speed limit"):
        design_road_graph(slow, p)
    why = speed_blocker(slow, v_min, [("a", "b", "c"), ("b",), ("c",)])
    assert why is not None
    # every slow lane, by limit: the designer names only the first it meets
    assert why.startswith("3 of 3 car lanes (3 edges; 1 at 2.78 m/s,")
    assert "1 at 8.33 m/s" in why and "e.g. c_0" in why
    assert "3 of the 3 vehicles' routes use one" in why
