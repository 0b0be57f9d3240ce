"""The AIM drivers' forecast and the rules built on it (simulator_bridge/competitors/aim_predict.py,
aim_control.py): a leader stopping for a queue just past the box refuses the request that a
constant-speed forecast granted; a granted vehicle whose leader then stops cancels at its
re-check, stops at its line and is granted again when the exit is free; the entry rule that
keeps the links' last places for the vehicles inside (gridlock avoidance), hand-computed."""

from __future__ import annotations

import numpy as np
import pytest

from agent.design.network_design import design
from agent.safety.safe_following import stop_distance_m
from agent.scenario.model import PAPER_SAFE
from simulator_bridge.competitors.aim_control import AimController, aim_controller
from simulator_bridge.competitors.aim_predict import Forecast
from simulator_bridge.plant.protocol import Observation

# The paper-safe grid: entry segment 0 (200 m, east) -> box 0 (10 m) -> link 1 (90 m) -> box 1.
ENTRY, LINK = 0, 1
S_HW = 6.0 + 0.3  # the design's safety distance S and the drivers' headway margin [m]
STOP_ATOL_M = 0.02  # the plant's stop clamp: the step that stops a vehicle may end 1-2 cm off [m]


@pytest.fixture
def ctrl() -> AimController:
    return aim_controller(PAPER_SAFE, design(PAPER_SAFE))


def obs_of(rows: list[dict[str, float]], t_s: float = 0.0) -> Observation:
    """An observation of vehicles ``rows`` (id, seg, s, v, a, next, leader id or -1)."""
    net = design(PAPER_SAFE).network
    n = len(rows)
    seg = np.array([int(r["seg"]) for r in rows], dtype=np.int64)
    s = np.array([r["s"] for r in rows])
    row_of = {int(r["id"]): j for j, r in enumerate(rows)}
    leader = np.array([row_of.get(int(r["leader"]), -1) for r in rows], dtype=np.int64)
    lead_s = np.full(n, np.inf)
    same = np.zeros(n, dtype=bool)
    for j, lr in enumerate(leader.tolist()):
        if lr < 0:
            continue
        same[j] = seg[lr] == seg[j]
        # a leader on the next segment: past this segment's box (10 m) and its own length
        lead_s[j] = s[lr] if same[j] else s[lr] + 10.0 + float(net.length_m[seg[lr]])
    move = np.array([0 if sg == LINK else -1 for sg in seg.tolist()], dtype=np.int64)
    return Observation(
        t_s=t_s, ids=np.array([int(r["id"]) for r in rows], dtype=np.int64), seg=seg, move=move,
        s_m=s, v_mps=np.array([r["v"] for r in rows]), a_mps2=np.array([r["a"] for r in rows]),
        entered=np.zeros(n, dtype=bool), leader=leader, leader_s_m=lead_s,
        leader_same_segment=same, next_seg=np.array([int(r["next"]) for r in rows]),
    )


def queue_rows(tail_s_m: float) -> list[dict[str, float]]:
    """A queue stopped on the link from its stop line (front at -0.5 m, the hold margin) back
    to ``tail_s_m``, one ``S + margin`` = 6.3 m apart (ids 100, 101, ...; the tail last)."""
    n = round((-0.5 - tail_s_m) / S_HW) + 1
    return [{"id": 100 + i, "seg": LINK, "s": -0.5 - S_HW * i, "v": 0.0, "a": 0.0, "next": 2,
             "leader": 99 + i if i else -1} for i in range(n)]


def queue_scene(tail_s_m: float | None, a_s_m: float = -25.0) -> Observation:
    """A (id 1) 25 m before box 0 at 10 m/s; its leader B (id 0) 10 m past the box at 10 m/s
    without a reservation of box 1; a queue stopped on the link back to ``tail_s_m``."""
    queue = [] if tail_s_m is None else queue_rows(tail_s_m)
    rows = [
        {"id": 0, "seg": LINK, "s": -80.0, "v": 10.0, "a": 0.0, "next": 2,
         "leader": queue[-1]["id"] if queue else -1},
        {"id": 1, "seg": ENTRY, "s": a_s_m, "v": 10.0, "a": 0.0, "next": 1, "leader": 0},
    ]
    return obs_of(rows + queue)


def forecast(ctrl: AimController, obs: Observation, step: int = 0) -> Forecast:
    return Forecast(ctrl.net, ctrl.p, obs, step, ctrl.plans, ctrl.committed, ctrl._exit)


def test_leader_stopping_for_a_queue_past_the_box_refuses_the_request(
    ctrl: AimController,
) -> None:
    """A queue from the next line back to -57.2 m on the 90 m link (tail 32.8 m past the box
    exit): B's stop point is the tail's less the headway, -57.2 - 6.3 = -63.5, i.e.
    100 - 63.5 = 36.5 m past A's stop line. A's earliest passage reaches cruise speed; where it
    clears the box (about 15.5 m) its emergency stop distance is near 18 m, so
    s + D > 30.2 = 36.5 - 6.3: refused (no passage may end in a stop it cannot make behind
    B); a later one may pass. A constant-speed forecast of B (10 m/s on) accepted the earliest
    plan. With the tail at -25.7 m the earliest passage is granted."""
    obs = queue_scene(-0.5 - 9 * S_HW)
    fc = forecast(ctrl, obs)
    (s_b, v_b, _a_b), off = fc.motion(0, 300)
    assert off == 0.0
    x_hard = -0.5 - 10 * S_HW
    assert fc.lead_stop[0] == pytest.approx(x_hard)
    # stopped at its stop point, not rolling back (both to the plant's stop clamp)
    assert v_b[-1] == 0.0 and s_b[-1] <= x_hard + STOP_ATOL_M
    assert np.all(np.diff(s_b) >= -STOP_ATOL_M)
    move = int(ctrl.net.move_straight[ENTRY])
    clear = ctrl.manager.tiles.movements[move].clear_m
    out = ctrl.rollout(-25.0, 10.0, 0.0, clear)
    assert out is not None
    _js, s_a, v_a, a_a = out
    assert not fc.leader_ok(1, (s_a, v_a, a_a))
    # what A may be granted instead arrives at least one back-off later (B stopped by then)
    late = ctrl._plan(fc, 1, ENTRY, move)
    k_line = int(np.searchsorted(s_a, 0.0))
    assert late is None or int(np.searchsorted(late.s, 0.0)) >= k_line + 5
    # the constant-speed forecast that let reserved vehicles brake through the box
    t = 0.1 * np.arange(s_a.size)
    s_b_const = 20.0 + 10.0 * t
    assert np.all(fc._invariant_ok((s_a, v_a, a_a), (s_b_const, np.full_like(t, 10.0),
                                                     np.zeros_like(t))))
    # the same scene with the tail 64 m past the box: A passes (the check can pass)
    fc_far = forecast(ctrl, queue_scene(-0.5 - 4 * S_HW))
    assert fc_far.leader_ok(1, (s_a, v_a, a_a))
    assert ctrl._plan(fc_far, 1, ENTRY, move) is not None


def test_a_granted_vehicle_whose_leader_stops_cancels_stops_and_asks_again(
    ctrl: AimController,
) -> None:
    """A is granted with B cruising on the link (no queue); then B is stopped 7.6 m past the
    box at the tail of a queue: A could stop no further than 17.6 - 6.3 = 11.3 m past its line,
    inside the 10 m box plus its 4 m body. At its next re-check A (still able to stop) gives the
    reservation back, brakes for its line, and once the link is clear it asks again and is
    granted."""
    ctrl.control(queue_scene(None, a_s_m=-45.0), 0)
    assert ctrl.manager.holds(1, 0)
    pl = ctrl.plans[1]
    assert pl.k_commit >= 5  # 45 m before the line at 10 m/s: comfortably stoppable for a while
    k = 5  # the first re-check after the grant
    # B stopped 7.6 m past the box at the tail of a queue back from the next line
    queue = queue_rows(-0.5 - 12 * S_HW)
    stopped_b = {"id": 0, "seg": LINK, "s": -0.5 - 13 * S_HW, "v": 0.0, "a": 0.0, "next": 2,
                 "leader": queue[-1]["id"]}
    a_on_plan = {"id": 1, "seg": ENTRY, "s": float(pl.s[k]), "v": float(pl.v[k]),
                 "a": float(pl.a[k]), "next": 1, "leader": 0}
    for step in range(1, k):  # on its plan, between re-checks: kept
        row = {**a_on_plan, "s": float(pl.s[step]), "v": float(pl.v[step]),
               "a": float(pl.a[step])}
        ctrl.control(obs_of([stopped_b, row, *queue], t_s=0.1 * step), step)
        assert ctrl.manager.holds(1, 0)
    cmd = ctrl.control(obs_of([stopped_b, a_on_plan, *queue], t_s=0.1 * k), k)
    assert not ctrl.manager.holds(1, 0) and 1 not in ctrl.plans
    assert ctrl.counters["rechecks_cancelled"] == 1
    # from here A drives the law of a vehicle without a reservation: it stops at its line
    fc = forecast(ctrl, obs_of([stopped_b, a_on_plan, *queue], t_s=0.1 * k), k)
    (s_a, v_a, _), _ = fc.motion(1, 300)
    assert v_a[-1] == 0.0 and s_a[-1] <= -ctrl.p.hold_margin_m + STOP_ATOL_M
    assert cmd.jerk_mps3 is not None and np.isfinite(cmd.jerk_mps3).all()
    # later: A stopped at its line, B gone; after the back-off it asks again and is granted
    granted = ctrl.manager.report.granted
    a_stopped = {"id": 1, "seg": ENTRY, "s": -0.5, "v": 0.0, "a": 0.0, "next": 1, "leader": -1}
    for vid in [0] + [int(r["id"]) for r in queue]:
        ctrl.forget(vid)
    ctrl.control(obs_of([a_stopped], t_s=0.1 * k + ctrl.p.retry_s), k + 5)
    assert ctrl.manager.holds(1, 0) and ctrl.manager.report.granted == granted + 1


def test_entry_vehicles_leave_the_last_place_of_a_link_free(ctrl: AimController) -> None:
    """Storage of the 90 m link: a vehicle may ask if 90 - (on + 1 + spare) * (S + hold
    margin) >= D_c(v_cruise), D_c(13.89 m/s) = 13.89 - 0.5 + 12.39^2 / 6 = 38.975 m (comfort
    3 m/s^2 and 3 m/s^3: 1 s of jerk, then constant braking), S + hold = 6.5 m. With 6
    vehicles on the link: from a link (spare 0) 90 - 7 * 6.5 = 44.5 >= 38.975, it may ask;
    from an entry (spare 1) 90 - 8 * 6.5 = 38 < 38.975, not; with 5 on the link it may (44.5)."""
    d_c = float(stop_distance_m(np.array([13.89]), np.array([0.0]), 3.0, 3.0)[0])
    assert d_c == pytest.approx(13.89 - 0.5 + 12.39**2 / 6.0)
    assert ctrl.p.cruise_speed_mps == 13.89
    assert ctrl._queue_stop_m == pytest.approx(d_c)
    net = ctrl.net
    into_link = int(net.move_straight[ENTRY])  # entry 0 -> link 1
    link_on = int(net.move_straight[LINK])  # link 1 -> link 2
    to = net.movements[link_on].to_segment

    def with_on(seg: int, n_on: int) -> Observation:
        rows = [{"id": 10 + i, "seg": seg, "s": -0.5 - 6.5 * i, "v": 0.0, "a": 0.0,
                 "next": seg + 1, "leader": -1} for i in range(n_on)]
        return obs_of(rows)

    ctrl._seg_of = {}
    assert ctrl._room_downstream(with_on(to, 6), LINK, link_on)
    assert not ctrl._room_downstream(with_on(LINK, 6), ENTRY, into_link)
    assert ctrl._room_downstream(with_on(LINK, 5), ENTRY, into_link)


def test_a_plan_accepted_behind_a_discharging_leader_is_never_cut_by_the_supervisor(
    ctrl: AimController,
) -> None:
    """A queue discharging: the leader L starts from its hold point (-0.5 m, at rest) on the
    law to cruise speed, its follower F from rest ``gap`` behind on the same law (the same
    profile, shifted). The forecast accepts F's plan only if the supervisor
    (:meth:`agent.safety.supervisor.Supervisor.step`, the plant's car-following rule) leaves
    F's jerk unchanged at every step while L drives its plan: the supervisor compares F's
    next state with L's state now, and a check at equal times (the old rule) accepted gaps
    just over S + 0.3 m at which the supervisor braked F after its commit point (paper, dev
    seed 17: F crossed late, PET 0.46 s against >= 0.6 s reserved). A wide gap is accepted."""
    from agent.safety.supervisor import FleetStep

    p = ctrl.p
    clear = ctrl.manager.tiles.movements[0].clear_m
    lead = ctrl.rollout(-0.5, 0.0, 0.0, clear)
    assert lead is not None
    js_l, s_l, v_l, a_l = lead
    accepted = []
    for gap in np.arange(S_HW, S_HW + 3.0, 0.1):
        s_f = s_l - gap  # the same law from rest: the same profile, shifted
        fc = forecast(ctrl, obs_of([
            {"id": 0, "seg": ENTRY, "s": -0.5, "v": 0.0, "a": 0.0, "next": 1, "leader": -1},
            {"id": 1, "seg": ENTRY, "s": -0.5 - gap, "v": 0.0, "a": 0.0, "next": 1,
             "leader": 0}]))
        ok = bool(np.all(fc._invariant_ok((s_f, v_l, a_l), (s_l, v_l, a_l))))
        if not ok:
            continue
        accepted.append(gap)
        for k in range(js_l.size):
            state = np.array([[s_l[k], v_l[k], a_l[k]], [s_f[k], v_l[k], a_l[k]]])
            fleet = FleetStep(0.1 * k, p.dt_s, np.array([0, 1]), np.array([ENTRY, ENTRY]),
                              np.array([-1, -1]), np.array([1, 1]), state, np.array([-1, 0]),
                              np.array([np.inf, s_l[k]]), [])
            jerk = np.array([js_l[k], js_l[k]])
            out, _held = ctrl.sup.step(fleet, jerk)
            assert out[1] == pytest.approx(jerk[1], abs=1e-9), (gap, k)
    assert accepted and accepted[0] < S_HW + 2.0  # the rule is not a blanket refusal


def test_a_vehicle_pushed_off_its_plan_too_late_to_stop_amends_and_revokes(
    ctrl: AimController,
) -> None:
    """H (id 1) is granted 3 m before box 0 at 10 m/s (its tiles until 1.8 s), V (id 2, the
    crossing entry 12) 45 m before it at 10 m/s, after H (tiles from 3.4 s, 1.6 s later, more
    than g + 2 buffers). Next step H is seen 0.3 m before its line at 2 m/s, far off its plan
    and past the point where it can stop: it keeps its reservation, which now covers its
    forecast passage (a slow crossing, its tiles until 3.6 s); V's reservation then
    conflicts and V, which can still stop, loses it: no plan, no reservation, held at its
    line, asking again after the back-off."""
    vert = 12
    h = {"id": 1, "seg": ENTRY, "s": -3.0, "v": 10.0, "a": 0.0, "next": 1, "leader": -1}
    v = {"id": 2, "seg": vert, "s": -45.0, "v": 10.0, "a": 0.0, "next": 13, "leader": -1}
    ctrl.control(obs_of([h, v]), 0)
    assert ctrl.manager.holds(1, 0) and ctrl.manager.holds(2, 0)
    pl_v = ctrl.plans[2]
    h1 = {**h, "s": -0.3, "v": 2.0}
    v1 = {**v, "s": float(pl_v.s[1]), "v": float(pl_v.v[1]), "a": float(pl_v.a[1])}
    ctrl.control(obs_of([h1, v1], t_s=0.1), 1)
    assert ctrl.counters["deviations_kept"] == 1 and 1 in ctrl.kept
    assert ctrl.manager.holds(1, 0) and ctrl.manager.report.amended == 1
    assert ctrl.counters["revoked"] == 1 and ctrl.counters["revoke_failed"] == 0
    assert not ctrl.manager.holds(2, 0) and 2 not in ctrl.plans
    assert ctrl.next_request_s[2] == pytest.approx(0.1 + ctrl.p.retry_s)
    (s_v, v_v, _), _ = forecast(ctrl, obs_of([h1, v1], t_s=0.1), 1).motion(1, 300)
    assert v_v[-1] == 0.0 and s_v[-1] <= -ctrl.p.hold_margin_m + STOP_ATOL_M  # V stops
    # H's body leaves the box: it stops amending
    clear = ctrl.manager.tiles.movements[0].clear_m
    h2 = {**h, "seg": 1, "s": clear - 10.0 - 90.0 + 0.5, "v": 10.0, "next": 2}
    ctrl.control(obs_of([h2], t_s=0.2), 2)
    assert 1 not in ctrl.kept
