"""Vehicles of their own types on the ``--net`` path (issue 23): the safety monitor with each
vehicle's own length and gap, and the yield rule's bound on a vehicle SUMO drives. Hand-built
box, hand-computed gaps and times."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from agent.safety.box_gate import occupancy_interval
from infrastructure.roads.graph import RoadConflict, RoadGraph, RoadMovement, RoadSegment
from infrastructure.roads.yield_rule import (
    Approach,
    Candidate,
    FallbackYield,
    crossing_plan,
)
from simulator_bridge.evaluation.net_safety import NetSafetyMonitor, VehicleGeometry
from simulator_bridge.plant.grid import Observation
from simulator_bridge.sumo.net_kuramoto import latest_accel_mps2
from tests.hand_built import FOLLOW, yield_params

CAR_M, LORRY_M, WIDTH_M, HEADWAY_M = 4.0, 15.0, 1.8, 6.0  # the design: S = 6 m front to front


def _graph(kind: str) -> RoadGraph:
    """Entries e0, e1 (100 m) into one box; movement 0: e0 -> e2, movement 1: e1 -> e2
    (``merging``, both 8 m to the merge point) or e1 -> e3 (``crossing``, 5 m)."""
    segs = tuple(
        RoadSegment(i, f"e{i}", f"e{i}_0", 100.0, 13.89, "entry" if i < 2 else "exit", "a", "b")
        for i in range(4)
    )
    to_b, dist = (2, 8.0) if kind == "merging" else (3, 5.0)
    moves = (
        RoadMovement(0, "J", 0, 0, 2, "s", 0.0, 10.0, True),
        RoadMovement(1, "J", 1, 1, to_b, "r", -90.0, 10.0, False),
    )
    conf = (RoadConflict("J", 0, 1, dist, dist, kind, 1),)
    return RoadGraph("hand", "lanes", segs, moves, conf, ("J",))


def _obs(rows: list[tuple[int, int, int, float, int, float, bool]]) -> Observation:
    """Rows (id, segment, movement, s, leader row, leader_s, leader on the same segment)."""
    n = len(rows)
    col = list(zip(*rows, strict=True))
    nxt = [2 if sg == 1 else -1 for sg in col[1]]
    return Observation(
        t_s=1.0, ids=np.array(col[0]), seg=np.array(col[1]), move=np.array(col[2]),
        s_m=np.array(col[3], dtype=float), v_mps=np.zeros(n), a_mps2=np.zeros(n),
        entered=np.zeros(n, dtype=bool), leader=np.array(col[4]),
        leader_s_m=np.array(col[5], dtype=float), leader_same_segment=np.array(col[6]),
        next_seg=np.array(nxt), leader_merging=np.zeros(n, dtype=bool),
    )


# ids: 0 car (ours), 1 lorry (SUMO's, minGap 0.5 m), 2 car (ours), 3 car (ours), 4 lorry
LENGTH = np.array([CAR_M, LORRY_M, CAR_M, CAR_M, LORRY_M])
SHIFT = np.maximum(LENGTH - CAR_M, 0.0)  # the plant's shift of a long leader: 11 m
GAP = np.array([2.0, 0.5, 2.0, 2.0, 0.5])  # ours: S - L = 2 m; SUMO's lorry: its minGap


def _following_rows() -> list[tuple[int, int, int, float, int, float, bool]]:
    # on e2 (came by movement 0): car 0 front at -50 m; lorry 1 behind it, front at -55.5 m:
    # bumper gap -50 - 4 + 55.5 = 1.5 m (below our 2 m, above the lorry's own 0.5 m);
    # lorry 4 front at -20 m, car 2 behind it at -36.5 m: bumper gap -20 - 15 + 36.5 = 1.5 m
    # (the observation shows the lorry 11 m nearer: -31 m); car 3 waits at e1's stop line
    # (s = -1 m) behind lorry 4 seen on its path: front 80 m into e2 plus the 10 m box ->
    # 90 m in car 3's frame, shifted: 79 m (far, a plain following pair)
    return [
        (0, 2, 0, -50.0, -1, math.inf, False),
        (1, 2, 0, -55.5, 0, -50.0, True),
        (4, 2, 0, -20.0, -1, math.inf, False),
        (2, 2, 0, -36.5, 2, -20.0 - 11.0, True),
        (3, 1, -1, -1.0, 2, 79.0, False),
    ]


def test_monitor_gaps_with_each_vehicles_own_length_and_gap() -> None:
    geo = VehicleGeometry(LENGTH, GAP, SHIFT)
    mon = NetSafetyMonitor(_graph("merging"), CAR_M, WIDTH_M, HEADWAY_M, geometry=geo)
    mon.check(_obs(_following_rows()))
    rep = mon.report
    # only car 2 behind lorry 4 is closer than its own gap (1.5 < 2); the lorry behind car 0
    # keeps more than its own 0.5 m
    assert (rep.collisions, rep.headway_violations) == (0, 1)
    ev = [e for e in rep.events if e["kind"] == "headway"]
    assert ev[0]["vehicles"] == [2, 4] and ev[0]["value"] == 1.5
    # the least bumper gap 1.5 m plus the nominal length: a nominal leader's front gap
    assert rep.min_front_gap_m == 1.5 + CAR_M
    # the scalar design-car check counts the lorry's 1.5 m against our 2 m as well
    old = NetSafetyMonitor(_graph("merging"), CAR_M, WIDTH_M, HEADWAY_M)
    old.check(_obs(_following_rows()))
    assert (old.report.collisions, old.report.headway_violations) == (0, 2)


def test_a_long_leader_merging_ahead_is_on_the_path_only_past_the_merge_point() -> None:
    # lorry 4 came by movement 0 and its front is 1 m into e2 (s = -99 m): 1 + 10 = 11 m past
    # car 3's stop line on car 3's path; its rear 15 m behind, -4 m, is still on movement 0's
    # path before the merge point (8 m into the box). Car 3 waits 1 m before its stop line:
    # its gap is to the merge point, 8 + 1 = 9 m, not -4 + 1 = -3 m (no collision)
    rows = [(4, 2, 0, -99.0, -1, math.inf, False), (3, 1, -1, -1.0, 0, 11.0 - 11.0, False)]
    mon = NetSafetyMonitor(_graph("merging"), CAR_M, WIDTH_M, HEADWAY_M,
                           geometry=VehicleGeometry(LENGTH, GAP, SHIFT))
    mon.check(_obs(rows))
    assert (mon.report.collisions, mon.report.headway_violations) == (0, 0)
    assert mon.report.min_front_gap_m == 9.0 + CAR_M
    # once the lorry's rear is past the merge point the rear counts: front 30 m into e2 ->
    # 40 m in car 3's frame, rear 25 m; car 3 at 23.5 m (in the box's exit lane): 1.5 m
    rows = [(4, 2, 0, -70.0, -1, math.inf, False), (3, 1, -1, 23.5, 0, 40.0 - 11.0, False)]
    mon = NetSafetyMonitor(_graph("merging"), CAR_M, WIDTH_M, HEADWAY_M,
                           geometry=VehicleGeometry(LENGTH, GAP, SHIFT))
    mon.check(_obs(rows))
    assert (mon.report.collisions, mon.report.headway_violations) == (0, 1)
    assert mon.report.events[0]["value"] == 1.5


def test_a_lorry_occupies_a_conflict_zone_for_its_own_length() -> None:
    # crossing at 5 m on both movements, zone 5 +- W = [3.2, 6.8], occupied until the rear
    # passes 6.8: lorry 4's front at 16.8 m into movement 0 (s = -100 - 10 + 16.8 on e2):
    # rear 1.8 m, inside; car 3 of movement 1 at 5 m (in the box into e3)
    rows = [(4, 2, 0, -93.2, -1, math.inf, False), (3, 3, 1, -105.0, -1, math.inf, False)]
    geo = VehicleGeometry(LENGTH, GAP, SHIFT)
    mon = NetSafetyMonitor(_graph("crossing"), CAR_M, WIDTH_M, HEADWAY_M, geometry=geo)
    mon.check(_obs(rows))
    assert mon.report.conflicts == 1
    # a 4 m car at the lorry's place has left the zone (16.8 - 4 > 6.8)
    old = NetSafetyMonitor(_graph("crossing"), CAR_M, WIDTH_M, HEADWAY_M)
    old.check(_obs(rows))
    assert old.report.conflicts == 0


# the yield rule as NetKuramotoControl sets it up: the zone's length is the longest vehicle's
P = yield_params(length_m=LORRY_M, width_m=WIDTH_M, headway_m=HEADWAY_M)
LORRY_DECEL = 4.5  # RiLSA's LKW


def _released(lorry_a_mps2: float, brake: tuple[float, float] = (math.inf, math.inf)) -> bool:
    gate = FallbackYield(_graph("crossing"), {0}, P, follow=FOLLOW)
    own = Candidate(7, 0, -0.5, 0.0, 0.0, math.inf, 0.0)
    lorry = Approach(8, 1, 3.0, 14.0, lorry_a_mps2, False, *brake)
    return 7 in gate.step(0.0, [own], [lorry])


def test_a_sumo_driver_may_brake_so_ours_is_not_released_behind_it() -> None:
    # own car from rest at the stop line (-0.5 m) enters the zone (3.2 m) at a0; the lorry,
    # 14 m/s, 3 m into its box, leaves the zone when its rear passes 5 + 1.8 + 15 = 21.8 m:
    # holding its speed after 18.8 / 14 = 1.34 s; braking at 4.5 m/s^2 (it cannot stop in
    # 14^2 / 9 = 21.8 > 18.8 m) after t with 18.8 = 14 t - 2.25 t^2: 1.96 s
    gate = FallbackYield(_graph("crossing"), {0}, P, follow=FOLLOW)
    z = gate.zones[0][0]
    assert (z.foe_enter_m, z.foe_leave_m) == (5.0 - WIDTH_M, 5.0 + WIDTH_M + LORRY_M)
    plan = crossing_plan(-0.5, 0.0, 0.0, P, gate.clear_m(0))
    a0, _ = occupancy_interval(plan, -0.5, z.enter_m, z.leave_m, P.dt_s)
    t_hold = 18.8 / 14.0
    t_brake = (14.0 - math.sqrt(14.0**2 - 4.0 * 2.25 * 18.8)) / 4.5
    margin = P.gap_s + P.dt_s
    assert t_hold + margin + P.dt_s < a0 < t_brake + margin - P.dt_s
    # the lorry holding its speed (the bound before issue 22's fix) would have let ours go
    # into the gap behind it; SUMO's driver has no jerk limit and its braking is unbounded
    # for the yield rule (it occupies the zone until clear): ours stays, as it does for a
    # lorry braking at its type's decel without a jerk limit (leaving after t_brake)
    assert not _released(0.0)
    assert not _released(0.0, (LORRY_DECEL, 1e9))
    a = latest_accel_mps2(0.0, LORRY_DECEL)
    assert a == -LORRY_DECEL and not _released(a)
    # ours keep their own acceleration; a harder braking SUMO driver keeps its own
    assert latest_accel_mps2(0.3, None) == 0.3
    assert latest_accel_mps2(-6.0, LORRY_DECEL) == -6.0


@pytest.mark.sumo
def test_the_yield_rule_sees_sumos_drivers_braking_at_their_decel(tmp_path: Path) -> None:
    """On SUMO (the T junction of test_sumo_lanes): every approach the yield rule gets of a
    vehicle SUMO drives carries ``-decel`` of its type (SUMO's default type: 4.5 m/s^2),
    ours their own acceleration."""
    from agent.scenario.model import load_scenario
    from simulator_bridge.runs.simulate import SlotTally
    from simulator_bridge.sumo.net_kuramoto import NetKuramotoControl
    from tests.simulator_bridge.sumo.t_junction import t_junction_plant, t_net

    scenario = load_scenario("paper")
    routes = {"ours": ("SC", "CN"), "theirs": ("WC", "CE")}
    with t_junction_plant(t_net(tmp_path), scenario, routes) as (mod, d, plant):
        plant.controlled = np.array([True, False])
        ctl = NetKuramotoControl(d, scenario, plant, SlotTally())
        for _ in range(20):
            obs = plant.observe()
            plant.apply(jerk_mps3=np.zeros(obs.ids.size))
        obs = plant.observe()
        assert sorted(obs.ids.tolist()) == [0, 1]
        decel = float(mod.vehicletype.getDecel("DEFAULT_VEHTYPE"))
        got = ctl._others(obs, np.full(obs.ids.size, math.inf))
    assert decel == 4.5 and plant.decel_mps2.tolist() == [4.5, 4.5]
    a_now = dict(zip(obs.ids.tolist(), obs.a_mps2.tolist(), strict=True))
    theirs = [o for o in got if o.vehicle_id == 1]
    ours = [o for o in got if o.vehicle_id == 0]
    assert theirs and ours
    assert all(o.a_mps2 == min(a_now[1], -decel) for o in theirs)
    assert all(o.a_mps2 == a_now[0] for o in ours)


def _at(t_s: float, rows: list[tuple[int, int, int, float]]) -> Observation:
    """Vehicles (id, segment, movement, s) in the box's exit lanes at ``t_s``, no leaders."""
    n = len(rows)
    col = list(zip(*rows, strict=True)) if rows else [(), (), (), ()]
    return Observation(
        t_s=t_s, ids=np.array(col[0], dtype=np.int64), seg=np.array(col[1], dtype=np.int64),
        move=np.array(col[2], dtype=np.int64), s_m=np.array(col[3], dtype=float),
        v_mps=np.zeros(n), a_mps2=np.zeros(n), entered=np.zeros(n, dtype=bool),
        leader=np.full(n, -1), leader_s_m=np.full(n, math.inf),
        leader_same_segment=np.zeros(n, dtype=bool), next_seg=np.full(n, -1),
        leader_merging=np.zeros(n, dtype=bool),
    )


@pytest.mark.parametrize("kind", ["crossing", "merging"])
def test_the_least_pet_is_reported_per_conflict_kind(kind: str) -> None:
    # car 0 (movement 0) in the conflict zone at 1 s (5 m or 8 m into the box: s = -100 - 10
    # + d on its exit lane), gone at 2 s; car 2 (movement 1) in it at 2.5 s: PET 0.5 s
    g = _graph(kind)
    d = g.conflicts[0].dist_a_m
    out_b = 3 if kind == "crossing" else 2
    mon = NetSafetyMonitor(g, CAR_M, WIDTH_M, HEADWAY_M)
    for obs in (_at(1.0, [(0, 2, 0, -110.0 + d)]), _at(2.0, [(0, 2, 0, -60.0)]),
                _at(2.5, [(2, out_b, 1, -110.0 + d)]), _at(3.5, [(2, out_b, 1, -60.0)])):
        mon.check(obs)
    rep = mon.finish(4.0)
    assert rep.pet_s == [0.5]
    assert rep.pet_s_min_by_kind == {kind: 0.5}
    assert rep.as_dict()["pet_s_min_by_kind"] == {kind: 0.5}


def _pair(follower: tuple[int, int, int, float, int], leader: tuple[int, int, int, float],
          lead_s_m: float, same_segment: bool) -> Observation:
    """A follower (id, segment, movement, s, next segment) and its leader (id, segment,
    movement, s) with the leader's position in the follower's frame as the plant reports it
    (``lead_s_m``, its shift for a long vehicle already taken off)."""
    fid, fseg, fmove, fs, fnext = follower
    lid, lseg, lmove, ls = leader
    return Observation(
        t_s=1.0, ids=np.array([fid, lid]), seg=np.array([fseg, lseg]),
        move=np.array([fmove, lmove]), s_m=np.array([fs, ls]), v_mps=np.zeros(2),
        a_mps2=np.zeros(2), entered=np.zeros(2, dtype=bool), leader=np.array([1, -1]),
        leader_s_m=np.array([lead_s_m, math.inf]),
        leader_same_segment=np.array([same_segment, False]), next_seg=np.array([fnext, -1]),
        leader_merging=np.zeros(2, dtype=bool),
    )


def _gaps(obs: Observation) -> tuple[int, int]:
    mon = NetSafetyMonitor(_graph("merging"), CAR_M, WIDTH_M, HEADWAY_M,
                           geometry=VehicleGeometry(LENGTH, GAP, SHIFT))
    mon.check(obs)
    return mon.report.collisions, mon.report.headway_violations


def test_in_the_box_a_lorry_past_the_merge_point_is_on_the_path_only_from_it() -> None:
    # both in the box (counted on the exit e2: s = -100 - 10 + progress): car 3 stands 3 m into
    # movement 1 (s = -107), lorry 4 of movement 0 has its front 14.5 m in (s = -95.5, reported
    # 11 m nearer: -106.5), 6.5 m past the merge point at 8 m; its rear, 0.5 m in, is still on
    # movement 0's own path. On car 3's path the lorry starts at the merge point: gap 5 m
    assert _gaps(_pair((3, 2, 1, -107.0, -1), (4, 2, 0, -95.5), -106.5, True)) == (0, 0)
    # car 3 past the merge point (10 m in, s = -100) inside the lorry's body (front 20 m in,
    # rear 5 m): a collision, the floor hides none
    assert _gaps(_pair((3, 2, 1, -100.0, -1), (4, 2, 0, -90.0), -101.0, True)) == (1, 1)


def test_a_vehicle_that_must_change_lanes_first_has_no_leader_before_its_stop_line() -> None:
    # lorry 4 (SUMO's) stands 4 m before e0's stop line; its route goes on to e3, to which e0
    # has no lane connection (it must change lanes first, as in RiLSA 1). The plant gives it
    # car 2 on e3 as its leader, 1 m before the lorry's stop line in the lorry's frame; car 2
    # is not on the lorry's path (no pair), also with the lorry standing at its stop line
    assert _gaps(_pair((4, 0, -1, -4.0, 3), (2, 3, 1, -99.0), -1.0, False)) == (0, 0)
    assert _gaps(_pair((4, 0, -1, -0.001, 3), (2, 3, 1, -99.0), -1.0, False)) == (0, 0)
