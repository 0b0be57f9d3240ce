"""The Kuramoto path's checks of a SUMO scenario's network before its design: the speed check
(:func:`simulator_bridge.sumo.scenario_kuramoto.speed_blocker`: the slowest speed limit a
wave of the design values can run on, against the closed form and against the designer's own
refusal, every slow lane counted, not only the first the designer meets) and the lane chains
(:func:`~simulator_bridge.sumo.scenario_kuramoto.lane_chain_blocker`: a route that needs a lane
change on an edge is counted)."""

from __future__ import annotations

import math

import pytest

from agent.design.milp import DesignOptError
from agent.scenario.model import load_scenario, scenario_from_mapping
from infrastructure.roads.design import design_road_graph
from infrastructure.roads.graph import RawEdge, RawLane, RawLink, RawNet, RoadGraph
from kv2x.cli_design_net import net_design_params
from simulator_bridge.sumo.lane_graph import lane_road_graph
from simulator_bridge.sumo.scenario_kuramoto import (
    lane_chain_blocker,
    slowest_wave_mps,
    speed_blocker,
)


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


def test_lane_chain_blocker_counts_routes_needing_a_lane_change() -> None:
    # x (one lane) feeds lane 0 of the two-lane edge a; a's lane 0 leads to b, its lane 1 to c:
    # x a b is a chain of lane connections, x a c needs a lane change on a
    def lane(i: str, x0: float, x1: float, y: float = 0.0) -> RawLane:
        return RawLane(i, abs(x1 - x0), 13.89, ((x0, y), (x1, y)))

    def link(idx: int, f: str, fl: int, t: str, tl: int, d: str) -> RawLink:
        return RawLink("n2" if f == "a" else "n1", idx, f, fl, t, tl, d,
                       (lane(f":{f}{t}_{idx}", 0.0, 5.0),), frozenset(), frozenset())

    edges = (
        RawEdge("x", "n0", "n1", (lane("x_0", 0.0, 200.0),)),
        RawEdge("a", "n1", "n2", (lane("a_0", 200.0, 400.0), lane("a_1", 200.0, 400.0, 3.2))),
        RawEdge("b", "n2", "n3", (lane("b_0", 400.0, 600.0),)),
        RawEdge("c", "n2", "n4", (lane("c_0", 400.0, 400.0, 200.0),)),
    )
    links = (link(0, "x", 0, "a", 0, "s"), link(0, "a", 0, "b", 0, "s"),
             link(1, "a", 1, "c", 0, "l"))
    g = lane_road_graph(RawNet("fork", edges, links))
    assert lane_chain_blocker(g, [("x", "a", "b"), ("a", "c")]) is None
    why = lane_chain_blocker(g, [("x", "a", "b"), ("x", "a", "c"), ("a", "c")])
    assert why is not None
    assert why.startswith("1 of the 3 vehicles' routes have no chain of lane connections")
    assert "e.g. the route x a c" in why
