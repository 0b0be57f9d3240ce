"""The grant gate of kuramoto-slots (agent.safety.wave_slot_gate): a vehicle crosses its stop
line only on a grant it can meet, with room after the box, clear of committed foes; a vehicle
past its stopping point is never held. Hand scenarios on paper-safe's half-wave grid: the
mechanisms of the unsafe events of calibration seed 1000003 with
``WAVE_SLOT_SPEED_HEADROOM = 0`` (docs/results/wave_slots.md, session 12)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from agent.design.network_design import design
from agent.safety.wave_slot_gate import GrantGate, GrantGateParams, travel_time_s
from agent.scenario.model import PRESETS
from simulator_bridge.runs.kuramoto_episode import wave_slot_design

SC = PRESETS["paper-safe"]
DSG = wave_slot_design(SC, design(SC))
NET = DSG.network
V_D = DSG.omega_rad_s * float(DSG.wavelengths_m[0]) / (2 * math.pi)
PERIOD = 2 * math.pi / DSG.omega_rad_s
P = GrantGateParams(length_m=4.0, width_m=1.8, gap_s=0.9, emergency_decel_mps2=6.0,
                    emergency_jerk_mps3=10.0, comfort_decel_mps2=3.0, comfort_jerk_mps3=3.0,
                    hold_margin_m=0.5, headway_m=6.0,
                    reach_accel_mps2=1.0, max_accel_mps2=2.0)
# intersection 7: straight movement 21 (seg 9 -> 10), crossing straight 22 (seg 16 -> 17)
M_A, M_B = NET.movements[21], NET.movements[22]


def _gate_step(gate: GrantGate, t: float, rows: list[tuple], grant: list[float],
               extra: list[int] | None = None) -> np.ndarray:
    """``rows``: (id, seg, move, next_seg, s, v, a, leader row, leader s)."""
    arr = list(zip(*rows, strict=True))
    ids, seg, move, nxt = (np.array(x, dtype=np.int64) for x in arr[:4])
    state = np.column_stack([np.array(x, dtype=float) for x in arr[4:7]])
    leader, lead_s = np.array(arr[7], dtype=np.int64), np.array(arr[8], dtype=float)
    ex = np.zeros(len(rows), dtype=np.int64) if extra is None else np.array(extra)
    return gate.step(t, ids, seg, move, nxt, state, leader, lead_s, np.array(grant), ex,
                     np.full(len(rows), V_D), PERIOD)


def test_geometry_of_the_hand_scenarios() -> None:
    assert (M_A.from_segment, M_A.to_segment, M_A.intersection) == (9, 10, 7)
    assert (M_B.from_segment, M_B.to_segment, M_B.intersection) == (16, 17, 7)
    assert int(NET.segments[9].axis) != int(NET.segments[16].axis)
    assert 0.075 < 0.5 * (PERIOD - 5.8 / V_D - P.gap_s) < 0.08  # the tolerance tau [s]


def test_on_grant_passes_and_off_grant_is_held() -> None:
    gate = GrantGate(NET, P)
    # 30 m before its line at v_d: its crest reaches the line in 30 / v_d s
    on = _gate_step(gate, 0.0, [(1, 9, -1, 10, -30.0, V_D, 0.0, -1, math.inf)], [30.0 / V_D])
    assert not on[0]
    # the same vehicle with its crest 0.3 s earlier (it cannot catch it): held
    late = _gate_step(gate, 0.0, [(1, 9, -1, 10, -30.0, V_D, 0.0, -1, math.inf)],
                      [30.0 / V_D - 0.3])
    assert late[0] and gate.stale.size == 1 and not gate.stale[0]
    # a crawler (vehicle 410 of seed 1000003: 1.15 m/s, 4 m before its line) on its crest now
    crawl = _gate_step(GrantGate(NET, P), 0.0, [(2, 9, -1, 10, -4.0, 1.15, 0.0, -1, math.inf)],
                       [-0.5])
    assert crawl[0]
    # no grant at all: held
    assert _gate_step(GrantGate(NET, P), 0.0, [(3, 9, -1, 10, -30.0, V_D, 0.0, -1, math.inf)],
                      [math.nan])[0]


def test_stale_grant_of_a_held_vehicle_is_flagged() -> None:
    gate = GrantGate(NET, P)
    held = _gate_step(gate, 10.0, [(2, 9, -1, 10, -2.0, 0.0, 0.0, -1, math.inf)], [9.0])
    assert held[0] and gate.stale[0]  # its instant has passed: the caller re-grants it
    # a slow crossing's extra instants let it start from its line
    start = travel_time_s(np.array([5.0 - 0.9 + 2.0]), np.array([0.0]), 1.0, np.array([V_D]))
    t_k = 10.0 + float(start[0]) - (5.0 - 0.9) / V_D
    slow = _gate_step(GrantGate(NET, P), 10.0, [(2, 9, -1, 10, -2.0, 0.0, 0.0, -1, math.inf)],
                      [t_k], extra=[4])
    assert not slow[0]


def test_no_room_after_the_box_is_held() -> None:
    # vehicle 503 of seed 1000003 stopped inside box 7 behind its queue: a leader standing
    # with its stop point (less the 6 m headway) 2 m past the line leaves its rear in the zone
    z_out = 5.0 + 0.9 + 4.0
    rows = [(1, 9, -1, 10, -30.0, V_D, 0.0, 1, 6.0 + 2.0),
            (9, 10, 21, 11, M_A.length_m + 8.0 - 90.0 - M_A.length_m, 0.0, 0.0, -1, math.inf)]
    held = _gate_step(GrantGate(NET, P), 0.0, rows, [30.0 / V_D, math.nan])
    assert held[0]
    rows[0] = (1, 9, -1, 10, -30.0, V_D, 0.0, 1, 6.0 + z_out + 0.1)
    assert not _gate_step(GrantGate(NET, P), 0.0, rows, [30.0 / V_D, math.nan])[0]


def test_a_foe_in_the_zone_holds_a_vehicle_on_its_grant() -> None:
    # the foe (seg 16 -> 17 through box 7) crawls in the conflict zone at 0.5 m/s; the
    # vehicle on seg 9 is on its granted crest: the grant says go, the gate holds it
    foe_s = 5.0 - 90.0 - M_B.length_m  # front at the conflict point, on seg 17's frame
    rows = [(1, 9, -1, 10, -30.0, V_D, 0.0, -1, math.inf),
            (7, 17, 22, 18, foe_s, 0.5, 0.0, -1, math.inf)]
    gate = GrantGate(NET, P)
    held = _gate_step(gate, 0.0, rows, [30.0 / V_D, math.nan])
    assert held[0] and not held[1]
    assert [bool(w[0]) for w in gate.why] == [False, False, True, False]  # a crossing foe
    # the same foe at the design speed leaves the zone in time: no hold
    rows[1] = (7, 17, 22, 18, foe_s, V_D, 0.0, -1, math.inf)
    assert not _gate_step(GrantGate(NET, P), 0.0, rows, [30.0 / V_D, math.nan])[0]


def test_committed_vehicle_is_never_held_and_its_foes_wait() -> None:
    gate = GrantGate(NET, P)
    # 5 m before its line at v_d: it cannot stop (emergency stop ~12 m); off its grant
    rows = [(4, 16, -1, 17, -5.0, V_D, 0.0, -1, math.inf)]
    assert not _gate_step(gate, 0.0, rows, [-1.0])[0]
    assert gate.committed[4] == 16
    # its foe on seg 9, on its own grant 1 s after it: within g of the committed one
    rows2 = [(4, 16, -1, 17, -5.0, V_D, 0.0, -1, math.inf),
             (1, 9, -1, 10, -15.0, V_D, 0.0, -1, math.inf)]
    held = _gate_step(gate, 0.0, rows2, [-1.0, 15.0 / V_D])
    assert not held[0] and held[1]


@pytest.mark.parametrize("v", [0.0, 3.0, 10.0, 14.0])
def test_travel_time_hand_computed(v: float) -> None:
    x, a, cap = 20.0, 1.0, 10.0
    t = float(travel_time_s(np.array([x]), np.array([v]), a, np.array([cap]))[0])
    if v >= cap:
        assert t == pytest.approx(x / v)
    else:
        d_acc = (cap**2 - v**2) / (2 * a)
        expect = ((-v + math.sqrt(v * v + 2 * a * x)) / a if x <= d_acc
                  else (cap - v) / a + (x - d_acc) / cap)
        assert t == pytest.approx(expect)


def test_a_straight_vehicle_waits_for_a_right_turn_merging_into_its_exit() -> None:
    # vehicles 465 and 655 of seed 1000003 (box 3, exit segment 7): 465 turns right from its
    # line (movement 11, seg 13 -> 7) at 1-4 m/s; 655 goes straight (movement 9, seg 6 -> 7)
    # at speed on its grant. Neither is the other's leader before the merge: the gate holds 655
    right, straight = NET.movements[11], NET.movements[9]
    assert (right.from_segment, right.to_segment) == (13, 7) and right.kind.name == "RIGHT"
    assert (straight.from_segment, straight.to_segment) == (6, 7)
    turner_s = 2.0 - 90.0 - right.length_m  # 2 m into its box, in seg 7's frame
    rows = [(655, 6, -1, 7, -30.0, V_D, 0.0, -1, math.inf),
            (465, 7, 11, 8, turner_s, 1.0, 0.0, -1, math.inf)]
    gate = GrantGate(NET, P)
    held = _gate_step(gate, 0.0, rows, [30.0 / V_D, math.nan])
    assert held[0] and not held[1]
    assert [bool(w[0]) for w in gate.why] == [False, False, False, True]  # a merging one
    # once the turner is a headway and a body past the box's exit, the straight one may go
    rows[1] = (465, 7, 11, 8, 4.0 + 6.0 + 0.5 - 90.0, 1.0, 0.0, -1, math.inf)
    assert not _gate_step(GrantGate(NET, P), 0.0, rows, [30.0 / V_D, math.nan])[0]


def test_a_standing_vehicle_after_a_committed_foe_is_judged_at_full_acceleration() -> None:
    # vehicles 491 and 564 of seed 1000003 (box 2): 491 stands 0.5 m before its line on a
    # slow crossing's grant; its foe 564 is committed, 15.5 m before its line at 13.49 m/s,
    # out of the zone 1.88 s later. At half the tracker's acceleration 491 would enter 3.0 s
    # later (PET 1.15 s); at its 2 m/s^2 it enters after 2.15 s: PET 0.27 s < g: held
    rows = [(491, 9, -1, 10, -0.5, 0.0, 0.0, -1, math.inf),
            (564, 16, -1, 17, -15.46, 13.49, 0.0, -1, math.inf)]
    gate = GrantGate(NET, P)
    start = float(travel_time_s(np.array([0.5 + 4.1]), np.array([0.0]), 1.0,
                                np.array([V_D]))[0])
    grant = [start - 4.1 / V_D, -5.0]
    held = _gate_step(gate, 0.0, rows, grant, extra=[4, 0])
    assert gate.committed == {564: 16}
    assert held[0] and not held[1]


def test_exit_room_of_a_slow_leader_is_judged_on_its_emergency_stop() -> None:
    # vehicle 71 of the link-wait cell (box 0) was stopped in its box by a queue's leader
    # braking harder than comfortably. Zone exit 9.9 m past the line, headway 6 m: a leader at
    # 3 m/s stops in 2.875 m comfortably but 1.56 m in an emergency; 13.7 m ahead it leaves
    # room only in the first case: held (a leader under 0.8 v_d is judged on its emergency stop)
    def held(lead_s: float, lead_v: float) -> bool:
        rows = [(1, 9, -1, 10, -30.0, V_D, 0.0, 1, lead_s),
                (9, 10, 21, 11, lead_s - 100.0, lead_v, 0.0, -1, math.inf)]
        return bool(_gate_step(GrantGate(NET, P), 0.0, rows, [30.0 / V_D, math.nan])[0])

    assert held(13.7, 3.0) and not held(14.5, 3.0)
    # a leader at 9 m/s (over 0.8 v_d) is judged on its comfortable stop: 17.9 m, not 9.4 m
    assert not held(0.0, 9.0) and held(-2.5, 9.0)


def test_a_right_turn_needs_room_after_the_whole_box() -> None:
    # vehicle 73 of the link-wait cell turned right into a standing queue and braked at
    # 6 m/s^2 behind it, the vehicles behind it in the box too: a right turn (movement 23,
    # seg 16 -> 10, 7.85 m) needs its leader's stop point, less the 6 m headway, a body
    # length past the box
    turn = NET.movements[23]
    assert (turn.from_segment, turn.to_segment, turn.kind.name) == (16, 10, "RIGHT")

    def held(lead_s: float) -> bool:
        rows = [(1, 16, -1, 10, -30.0, V_D, 0.0, 1, lead_s),
                (9, 10, 21, 11, lead_s - turn.length_m - 90.0, 0.0, 0.0, -1, math.inf)]
        return bool(_gate_step(GrantGate(NET, P), 0.0, rows, [30.0 / V_D, math.nan])[0])

    need = turn.length_m + 4.0 + 6.0
    assert held(need - 0.5) and not held(need + 0.5)


def test_a_fast_leader_before_a_standing_queue_leaves_no_room() -> None:
    # vehicle 65 of the link-wait cell: fast (so judged comfortable: 22.9 m to stop) but 6 m
    # behind a standing vehicle, so it cannot move; its follower must not enter its box
    def held(queue: bool) -> bool:
        rows = [(1, 9, -1, 10, -30.0, V_D, 0.0, 1, 14.0),
                (9, 10, 21, 11, 14.0 - 100.0, V_D, 0.0, 2 if queue else -1, 20.0 - 100.0),
                (8, 10, 21, 11, 20.0 - 100.0, 0.0, 0.0, -1, math.inf)]
        return bool(_gate_step(GrantGate(NET, P), 0.0, rows, [30.0 / V_D, math.nan, math.nan])[0])

    assert held(True) and not held(False)
