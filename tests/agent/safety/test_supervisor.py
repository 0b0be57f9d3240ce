"""The safety supervisor against closed forms and worst cases (agent/safety/supervisor.py)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from agent.design.network import MovementKind, build_grid
from agent.safety.box_gate import BoxGate, FleetStep, conflict_zones, occupancy_interval
from agent.safety.safe_following import SupervisorParams, filter_jerk, stop_distance_m
from agent.safety.supervisor import Supervisor
from agent.scenario.specs import GridSpec
from agent.tracker.dynamics import triple_integrator_step

P = SupervisorParams(headway_m=6.0, gap_s=0.3)


def _integrate_stop(v: float, a: float, decel: float, jerk: float, dt: float = 1e-4) -> float:
    """Distance of the jerk-limited stop by fine numerical integration."""
    s = 0.0
    while v > 0.0:
        a = max(a - jerk * dt, -decel)
        s += v * dt + 0.5 * a * dt * dt
        v += a * dt
    return s


@pytest.mark.parametrize(
    ("v", "a"), [(10.0, 0.0), (13.89, 2.0), (3.0, -1.0), (0.5, 0.0), (10.0, -6.0), (0.0, 0.0)]
)
def test_stop_distance_matches_integration(v: float, a: float) -> None:
    d = float(stop_distance_m(np.array([v]), np.array([a]), 6.0, 10.0)[0])
    assert d == pytest.approx(_integrate_stop(v, a, 6.0, 10.0), abs=2e-3)


def test_stop_distance_at_full_braking_is_v2_over_2b() -> None:
    v = np.array([5.0, 10.0, 15.0])
    assert stop_distance_m(v, np.full(3, -6.0), 6.0, 10.0) == pytest.approx(v * v / 12.0)


def test_car_following_rule_survives_a_leader_emergency_stop() -> None:
    """Leader brakes as hard as it can; the follower's tracker keeps asking to accelerate: the
    rule alone keeps at least the headway, and no body overlap ever occurs."""
    dt = 0.1
    lead = np.array([[30.0, 12.0, 0.0]])
    fol = np.array([[0.0, 12.0, 0.0]])
    min_gap = math.inf
    for _ in range(200):
        d_l = stop_distance_m(lead[:, 1], lead[:, 2], P.emergency_decel_mps2,
                              P.emergency_jerk_mps3)
        obstacle = lead[:, 0] + d_l - P.headway_m - P.headway_margin_m
        u, _ = filter_jerk(fol, np.array([3.0]), obstacle, dt, P)
        fol = triple_integrator_step(fol, u, dt)
        fol[:, 1] = np.maximum(fol[:, 1], 0.0)
        u_l = np.array([-P.emergency_jerk_mps3 if lead[0, 2] > -P.emergency_decel_mps2 else 0.0])
        lead = triple_integrator_step(lead, u_l, dt)
        if lead[0, 1] <= 0.0:
            lead[0, 1:] = 0.0
        min_gap = min(min_gap, float(lead[0, 0] - fol[0, 0]))
    assert lead[0, 1] == 0.0 and fol[0, 1] < 0.05
    assert min_gap >= P.headway_m - 1e-6


def test_filter_leaves_a_safe_command_alone() -> None:
    state = np.array([[0.0, 10.0, 0.0]])
    u, changed = filter_jerk(state, np.array([1.0]), np.array([500.0]), 0.1, P)
    assert u[0] == 1.0 and not changed[0]


def test_occupancy_interval_at_constant_speed() -> None:
    dt, v = 0.1, 10.0
    plan = -20.0 + v * dt * np.arange(1, 51)
    t_in, t_out = occupancy_interval(plan, -20.0, 4.1, 9.9, dt)
    assert t_in == pytest.approx(2.41, abs=dt)
    assert t_out == pytest.approx(2.99, abs=dt)
    # Beyond the plan it continues at the plan's last speed.
    t_in2, _ = occupancy_interval(plan, -20.0, 40.0, 45.0, dt)
    assert t_in2 == pytest.approx(6.0, abs=dt)


def test_crossing_zone_is_collision_point_plus_body() -> None:
    net = build_grid(GridSpec())
    zones = conflict_zones(net, 4.0, 1.8, 6.0)
    for mv in net.movements:
        crossing = [z for z in zones[mv.index] if z.crossing]
        if mv.kind == MovementKind.STRAIGHT:
            assert len(crossing) == 1
            assert crossing[0].enter_m == pytest.approx(mv.to_conflict_m - 0.9)
            assert crossing[0].leave_m == pytest.approx(mv.to_conflict_m + 0.9 + 4.0)
        else:
            assert crossing == []
            assert len(zones[mv.index]) == 1  # its merge point only


def _two_crossing(net, t_gap_s: float):  # type: ignore[no-untyped-def]
    """A horizontal and a vertical vehicle approaching box 0, the second ``t_gap_s`` behind."""
    inter = net.intersections[0]
    h, v = inter.approach_h, inter.approach_v
    seg = np.array([h, v])
    nxt = np.array([net.next_straight[h], net.next_straight[v]])
    s0 = np.array([-20.0 + 10.0 * t_gap_s, -20.0])
    state = np.column_stack([s0, np.full(2, 10.0), np.zeros(2)])
    plans = [s0[i] + 10.0 * 0.1 * np.arange(1, 51) for i in range(2)]
    return seg, nxt, state, plans


@pytest.mark.parametrize(("t_gap_s", "held_second"), [(0.0, True), (0.5, True), (1.5, False)])
def test_gate_holds_the_later_of_two_conflicting_vehicles(
    t_gap_s: float, held_second: bool
) -> None:
    net = build_grid(GridSpec())
    gate = BoxGate(net, P, 4.0, 1.8)
    seg, nxt, state, plans = _two_crossing(net, t_gap_s)
    ids = np.array([1, 2])
    out = gate.step(FleetStep(0.0, 0.1, ids, seg, np.full(2, -1), nxt, state, np.full(2, -1),
                              np.full(2, math.inf), plans))
    assert not out.held[0]
    assert bool(out.held[1]) is held_second
    assert 1 in gate.admitted
    assert (2 in gate.admitted) is (not held_second)


def test_held_vehicle_stops_before_its_stop_line() -> None:
    net = build_grid(GridSpec())
    sup = Supervisor(net, P, 4.0, 1.8)
    seg, nxt, state, _plans = _two_crossing(net, 0.0)
    ids = np.array([1, 2])
    stopped_at = None
    for k in range(120):
        plans = [state[i, 0] + state[i, 1] * 0.1 * np.arange(1, 51) for i in range(2)]
        # The first vehicle is parked in the conflict zone: the second may never enter.
        state[0] = (7.0, 0.0, 0.0)
        fleet = FleetStep(k * 0.1, 0.1, ids, seg, np.full(2, -1), nxt, state,
                          np.full(2, -1), np.full(2, math.inf), plans)
        jerk, _held = sup.step(fleet, np.array([0.0, 3.0]))
        state = triple_integrator_step(state, jerk, 0.1)
        state[:, 1] = np.maximum(state[:, 1], 0.0)
        if state[1, 1] == 0.0 and stopped_at is None:
            stopped_at = float(state[1, 0])
    assert stopped_at is not None and stopped_at <= 0.0


def test_params_are_checked() -> None:
    with pytest.raises(ValueError, match="comfort_decel_mps2"):
        SupervisorParams(comfort_decel_mps2=8.0, emergency_decel_mps2=6.0)
    with pytest.raises(ValueError, match="headway_m"):
        SupervisorParams(headway_m=float("nan"))


def test_merge_projection_pairs_the_turn_behind_the_straight_vehicle() -> None:
    """A straight vehicle and a right-turner heading for the same exit: the one behind on the
    exit lane (after projection) follows the other; their own lanes' leaders are untouched."""
    from agent.safety.box_gate import merge_projection

    net = build_grid(GridSpec())
    gate = BoxGate(net, P, 4.0, 1.8)
    rt = next(m for m in net.movements if m.kind == MovementKind.RIGHT)
    st = next(
        m for m in net.movements
        if m.kind == MovementKind.STRAIGHT and m.to_segment == rt.to_segment
    )
    seg = np.array([rt.from_segment, st.from_segment])
    nxt = np.array([rt.to_segment, st.to_segment])
    s = np.array([-12.0, -3.0])  # the straight one is nearer its line
    fol, led, pos = merge_projection(
        net, gate._merge_at, seg, np.full(2, -1), nxt, s, np.full(2, -1), 40.0, 10.0
    )
    assert fol.tolist() == [0] and led.tolist() == [1]
    y_turn = s[0] - gate._merge_at[(2 * rt.intersection + 1, rt.index)]
    y_st = s[1] - gate._merge_at[(2 * st.intersection + 1, st.index)]
    assert pos[0] == pytest.approx(s[0] + (y_st - y_turn))
    # Out of the window: no pair.
    fol2, _l, _p = merge_projection(
        net, gate._merge_at, seg, np.full(2, -1), nxt, np.array([-80.0, -3.0]), np.full(2, -1),
        40.0, 10.0,
    )
    assert fol2.size == 0
