"""The ``aim`` controller (simulator_bridge/competitors/aim_control.py): its arrival plan, its
rollouts' bounds, and a short simulation on the grid plant with zero safety violations."""

from __future__ import annotations

import numpy as np
import pytest

from agent.design.network_design import design
from agent.scenario.model import PAPER_SAFE, Scenario
from agent.tracker.plan import solve_min_jerk
from simulator_bridge.competitors.aim_control import aim_controller, min_jerk_u0
from simulator_bridge.plant.demand import Demand, generate_demand
from simulator_bridge.runs.simulate import CONTROLLERS, run, summarize


def short_paper_safe(rate_veh_h: float = 250.0) -> Scenario:
    """``paper-safe`` (g = 1 s), 150 s of demand plus 120 s to drain, every vehicle counted."""
    sc = PAPER_SAFE
    return sc.model_copy(update={
        "demand": sc.demand.model_copy(update={"rate_veh_h": rate_veh_h, "duration_s": 150.0}),
        "sim": sc.sim.model_copy(update={"drain_s": 120.0}),
        "metrics": sc.metrics.model_copy(update={"first_vehicle": 1, "last_vehicle": 10_000}),
    })


def test_min_jerk_u0_is_the_trackers_closed_form() -> None:
    rng = np.random.default_rng(3)
    for _ in range(20):
        s, v, a = -rng.uniform(5, 80), rng.uniform(0, 14), rng.uniform(-2, 2)
        t_go, v_f = rng.uniform(1, 10), rng.uniform(1, 14)
        ref = solve_min_jerk(np.array([[s, v, a]]), np.array([t_go]), v_f).jerk_now_mps3[0]
        assert min_jerk_u0(s, v, a, t_go, v_f, 0.0) == pytest.approx(ref, rel=1e-9, abs=1e-9)


def test_rollouts_respect_the_scenario_bounds() -> None:
    sc = short_paper_safe()
    ctrl = aim_controller(sc, design(sc))
    p = ctrl.p
    clear = ctrl.manager.tiles.movements[0].clear_m
    cases = [(-60.0, 13.89, 0.0, None), (-0.5, 0.0, 0.0, None), (-30.0, 6.0, -2.0, None),
             (-50.0, 13.0, 0.0, (6.0, 10.0, 0.0)), (-20.0, 4.0, 0.0, (3.0, 8.0, 1.5))]
    for s, v, a, target in cases:
        out = ctrl.rollout(s, v, a, clear, target)
        assert out is not None, (s, v, a, target)
        js, ss, vs, as_ = out
        assert ss[-1] >= clear
        assert np.all(np.diff(ss) >= -1e-3)  # at rest the front may slip back a hair (plant)
        assert js.min() >= p.jerk_min_mps3 - 1e-9 and js.max() <= p.jerk_max_mps3 + 1e-9
        assert as_.min() >= p.a_min_mps2 - 1e-9 and as_.max() <= p.a_max_mps2 + 1e-9
        assert vs.min() >= 0.0 and vs.max() <= p.v_max_mps + 1e-6


def test_a_rollout_is_the_plants_own_trajectory_from_rest() -> None:
    """Replaying a rollout's jerk on the plant's integrator and stop clamp
    (:func:`agent.tracker.dynamics.triple_integrator_step`; speed below 0 set to 0 and the
    acceleration then to at least 0, as :meth:`GridPlant.apply`) gives the rollout's states to
    the bit. Vehicles at rest asked for a later arrival (the minimum-jerk plan first wants to
    back up: the speed bound holds it at 0 with a negative acceleration, which the plant's
    clamp resets): the old rollout kept the negative acceleration, the vehicle drifted ahead
    of its plan until it was pushed off it past its commit point (paper-safe, dev seed 13),
    i.e. it would enter the box early."""
    from agent.tracker.dynamics import triple_integrator_step

    sc = short_paper_safe()
    ctrl = aim_controller(sc, design(sc))
    clear = ctrl.manager.tiles.movements[0].clear_m
    rng = np.random.default_rng(13)
    clamped = 0
    for _ in range(40):
        s0, a0 = -rng.uniform(0.6, 20.0), -rng.uniform(0.0, 0.05)
        first = ctrl.rollout(s0, 0.0, a0, clear)
        assert first is not None
        k0 = int(np.searchsorted(first[1], 0.0))
        target = (k0 * ctrl.p.dt_s + rng.uniform(0.5, 2.0), float(first[2][k0]),
                  float(first[3][k0]))
        out = ctrl.rollout(s0, 0.0, a0, clear, target)
        if out is None:
            continue
        js, ss, vs, as_ = out
        x = np.array([[s0, 0.0, a0]])
        for k, u in enumerate(js.tolist()):
            x = triple_integrator_step(x, np.array([u]), ctrl.p.dt_s)
            if x[0, 1] < 0.0:
                x[0, 1], x[0, 2] = 0.0, max(x[0, 2], 0.0)
                clamped += 1
            assert (x[0, 0], x[0, 1], x[0, 2]) == (ss[k + 1], vs[k + 1], as_[k + 1]), k
    assert clamped > 0  # the clamp was exercised


def test_aim_is_registered_with_the_other_controllers() -> None:
    from kv2x.cli import build_parser
    from simulator_bridge.evaluation.compare import best_baseline

    assert "aim" in CONTROLLERS
    args = build_parser().parse_args(["simulate", "--controller", "aim"])
    assert args.controller == "aim"
    # aim is compared on its own, never taken as the best (signal) baseline
    runs = {"kuramoto": {"delay_s_per_km_mean": 1.0}, "aim": {"delay_s_per_km_mean": 2.0},
            "baseline": {"delay_s_per_km_mean": 9.0}}
    assert best_baseline(runs) == "baseline"


@pytest.mark.slow
def test_short_aim_run_is_safe_and_near_free_flow() -> None:
    """150 s of 250 veh/h per entry on paper-safe: everyone leaves, no collision, conflict or
    headway violation, every crossing pair at least g apart (interpolated PET), and the
    mean travel time within 20 % of free flow at the speed limit."""
    sc = short_paper_safe()
    res = run(sc, "aim", record=False)
    summ = summarize(res)
    assert summ["vehicles_finished"] == summ["vehicles_total"]
    assert summ["collisions"] == 0
    assert summ["conflicts"] == 0
    assert summ["headway_violations"] == 0
    g = design(sc).safety_gap_s
    pet = summ["pet_s_min"]
    assert isinstance(pet, float) and pet >= g
    free = res.route_length_m / sc.speed_limit_mps
    assert float(np.mean(res.travel_time_s / free)) <= 1.2
    aim = summ["aim"]
    assert isinstance(aim, dict) and aim["granted"] > 0


@pytest.mark.slow
def test_development_seed_that_gridlocked_now_drains_safely() -> None:
    """paper-safe at 750 veh/h per entry, development seed 11: before the entry storage rule
    and the forecast (commit e750923) the internal links of a cycle filled up and locked, 112
    vehicles unfinished; now every vehicle leaves, with no collision, conflict or headway
    violation and every crossing pair at least g apart."""
    sc = PAPER_SAFE.model_copy(update={"demand": PAPER_SAFE.demand.model_copy(update={"seed": 11})})
    summ = summarize(run(sc, "aim", record=False))
    assert summ["vehicles_unfinished"] == 0
    assert summ["collisions"] == 0 and summ["conflicts"] == 0
    assert summ["headway_violations"] == 0
    pet = summ["pet_s_min"]
    assert isinstance(pet, float) and pet >= design(sc).safety_gap_s


def alone(dem: Demand, gap_s: float) -> tuple[Demand, list[tuple[int, ...]]]:
    """One vehicle of each distinct route of ``dem``, ``gap_s`` apart (each drives alone), and
    the routes in that order."""
    keys = [tuple(r) for r in dem.routes.tolist()]
    uniq = sorted(set(keys))
    idx = np.array([keys.index(k) for k in uniq])
    arrival = gap_s * (1.0 + np.arange(idx.size, dtype=np.float64))
    return Demand(arrival, dem.entry[idx], dem.routes[idx],
                  dem.route_moves[idx], dem.route_length_m[idx]), uniq


@pytest.mark.slow
def test_aim_at_250_veh_h_is_within_20_percent_of_free_flow() -> None:
    """Fairness of the competitor (issue 22): at 250 veh/h per entry on paper-safe the mean
    travel time of aim's vehicles is within 20 % of free flow, the travel time of the same
    routes driven alone under aim (each vehicle alone in the network), and every vehicle is
    within 60 %. The delay against the speed limit is near 0 at free flow (a vehicle alone
    accelerates from its entry speed), so the comparison is on travel times."""
    sc = short_paper_safe()
    sc = sc.model_copy(update={"demand": sc.demand.model_copy(update={"entry_link_length_m": 0.0})})
    dem = generate_demand(design(sc).network, sc.demand)
    res = run(sc, "aim", demand=dem, record=False)
    gap_s = 60.0  # longer than a crossing of the grid (about 45 s)
    solo, routes = alone(dem, gap_s)
    sc1 = sc.model_copy(update={
        "demand": sc.demand.model_copy(update={"duration_s": gap_s * (solo.n + 1)})})
    res1 = run(sc1, "aim", demand=solo, record=False)
    assert res1.finished.all() and res.finished.all()
    assert res1.travel_time_s.max() < gap_s - 5.0  # alone indeed: gone before the next one
    free = dict(zip(routes, res1.travel_time_s.tolist(), strict=True))
    keys = [tuple(r) for r in dem.routes.tolist()]
    tt_free = np.array([free[k] for k in keys])
    ratio = res.travel_time_s / tt_free
    assert float(res.travel_time_s.mean() / tt_free.mean()) <= 1.2
    assert float(ratio.max()) <= 1.6
    pet = summarize(res)["pet_s_min"]
    assert isinstance(pet, float) and pet >= design(sc).safety_gap_s
