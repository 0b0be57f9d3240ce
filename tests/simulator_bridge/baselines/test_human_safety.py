"""The human drivers keep the safety invariant (issue 21): the causes of the actuated baseline's
headway violations and box conflicts, one test each, and the whole paper-safe run."""

from __future__ import annotations

import math

import numpy as np
import pytest

from agent.design.network import MovementKind
from agent.design.network_design import design
from agent.safety.conflict_zones import merge_progress_m
from agent.scenario.model import PAPER, PAPER_SAFE
from simulator_bridge.baselines.signalised import (
    BOX_STOP_CLEAR_M,
    EMERGENCY_BRAKING_MPS2,
    STOP_MARGIN_M,
    BaselineController,
)
from simulator_bridge.plant.demand import generate_demand
from simulator_bridge.plant.grid import Observation
from simulator_bridge.runs.simulate import baseline_controller, run, summarize

DSG = design(PAPER)
NET = DSG.network
DEM = generate_demand(NET, PAPER.demand)


def _baseline(compiled: bool) -> BaselineController:
    """The paper's baseline drivers, stepped by the compiled kernel or by the numpy reference."""
    base = baseline_controller(PAPER, DSG, DEM)
    base.compiled = compiled
    return base


def _time_in(base: object, seg: int, state: str) -> float:
    down, axis = NET.segments[seg].downstream, int(NET.axis[seg])
    for t in np.arange(0.0, 2 * PAPER.baseline.cycle_s, 0.1):
        if base.light_states(float(t))[0][down, axis] == state:  # type: ignore[attr-defined]
            return float(t)
    raise AssertionError(f"no {state} in two cycles")


def _obs(t_s: float, rows: list[tuple[int, int, float, float]]) -> Observation:
    """Vehicles 0, 1, ... as ``(segment, movement, s_m, v_mps)``, no leaders."""
    n = len(rows)
    seg = np.array([r[0] for r in rows])
    return Observation(
        t_s=t_s, ids=np.arange(n), seg=seg, move=np.array([r[1] for r in rows]),
        s_m=np.array([r[2] for r in rows]), v_mps=np.array([r[3] for r in rows]),
        a_mps2=np.zeros(n), entered=np.zeros(n, bool), leader=np.full(n, -1),
        leader_s_m=np.full(n, np.inf), leader_same_segment=np.zeros(n, bool),
        next_seg=np.array([NET.next_straight[s] for s in seg]),
    )


@pytest.mark.parametrize("compiled", [False, True])
def test_a_driver_within_the_stop_margin_at_amber_goes_on(compiled: bool) -> None:
    # Formerly it stopped wherever it was (here 0.3 m short of the line), nearer the crossing
    # road than a right-turn merge point allows: the merging vehicle came within the headway.
    base = _baseline(compiled)
    seg = int(NET.entries[0])
    t = _time_in(base, seg, "amber")
    acc = float(base.step(_obs(t, [(seg, -1, -0.3, 0.5)]))[0])
    assert acc > 0.0 and not base._latch_stop[0]  # decided: go
    # Further back the same slow driver stops (a comfortable stop short of the margin).
    base2 = _baseline(compiled)
    base2.step(_obs(t, [(seg, -1, -(STOP_MARGIN_M + 3.0), 2.0)]))
    assert base2._latch_stop[0]  # decided: stop


@pytest.mark.parametrize("compiled", [False, True])
def test_a_driver_moving_off_its_line_at_amber_stops_clear_of_the_merge(compiled: bool) -> None:
    # Development seed 11 of `paper` (actuated): a driver moving off its line (0.9 m short, 0.5
    # m/s) met amber, went on (judged for a stop STOP_MARGIN_M short it was "within the
    # margin"), could not clear in the all-red and stopped 0.10 m short of the line, where a
    # right-turner merged 5.93 m ahead of it. Judged for BOX_STOP_CLEAR_M it stops at once:
    # 0.5**2 / (2 * 0.4) = 0.31 m/s^2 is a comfortable stop.
    base = _baseline(compiled)
    seg = int(NET.entries[0])
    t = _time_in(base, seg, "amber")
    s, v, dt = -0.9, 0.5, PAPER.sim.dt_s
    for _ in range(20):
        a = float(base.step(_obs(t, [(seg, -1, s, v)]))[0])
        s, v, t = s + v * dt + 0.5 * a * dt * dt, v + a * dt, t + dt
    assert base._latch_stop[0]  # decided: stop
    # at rest within one step's travel v dt / 2 = 0.025 m of where it met the amber
    assert v == pytest.approx(0.0, abs=1e-9)
    assert -s >= 0.9 - 0.5 * 0.5 * dt - 1e-9 > BOX_STOP_CLEAR_M


@pytest.mark.parametrize("compiled", [False, True])
def test_a_driver_gone_on_amber_does_not_stop_at_the_line_in_the_all_red(compiled: bool) -> None:
    # A driver that went on amber and can no longer rest BOX_STOP_CLEAR_M short of the line
    # (here 0.3 m short at 1.3 m/s) goes on into the all-red instead of stopping a few cm short
    # of it; the crossing flow yields to it in the box.
    base = _baseline(compiled)
    seg = int(NET.entries[0])
    t_amber = _time_in(base, seg, "amber")
    base.step(_obs(t_amber, [(seg, -1, -0.45, 1.3)]))  # within BOX_STOP_CLEAR_M: go
    assert not base._latch_stop[0]
    t = t_amber
    while base.light_states(t)[0][NET.segments[seg].downstream, int(NET.axis[seg])] == "amber":
        t = round(t + PAPER.sim.dt_s, 6)
        base.step(_obs(t, [(seg, -1, -0.45, 1.3)]))  # (held in place: the latch is refreshed)
    acc = float(base.step(_obs(t, [(seg, -1, -0.3, 1.3)]))[0])
    assert acc > 0.0 and not base._latch_stop[0]
    # Where it can still rest BOX_STOP_CLEAR_M short (3 m short at 3 m/s) it stops: Gipps'
    # speed for a stop 2 m ahead is -3.4 * 2/3 + sqrt(3.4**2 * 4/9 + 3.4 * (4 - 2)) = 1.19 m/s.
    base2 = _baseline(compiled)
    base2.step(_obs(t_amber, [(seg, -1, -0.45, 1.3)]))
    t2 = t_amber
    while base2.light_states(t2)[0][NET.segments[seg].downstream, int(NET.axis[seg])] == "amber":
        t2 = round(t2 + PAPER.sim.dt_s, 6)
        base2.step(_obs(t2, [(seg, -1, -0.45, 1.3)]))
    assert float(base2.step(_obs(t2, [(seg, -1, -3.0, 3.0)]))[0]) < -1.0


@pytest.mark.parametrize("compiled", [False, True])
def test_a_driver_yields_to_a_crossing_vehicle_still_in_the_conflict_zone(compiled: bool) -> None:
    # Formerly a green light was enough: a vehicle held in the box by the queue beyond it was
    # driven into by the crossing flow (18 conflicts in paper-safe seed 1, actuated).
    base = _baseline(compiled)
    seg = int(NET.entries[0])
    inter = NET.segments[seg].downstream
    cross = next(
        s.index for s in NET.segments
        if s.downstream == inter and int(NET.axis[s.index]) != int(NET.axis[seg])
    )
    mv = int(NET.move_straight[cross])
    assert NET.movements[mv].kind == MovementKind.STRAIGHT
    into = int(NET.next_straight[cross])
    # Its front at the conflict point: in the zone.
    to_c = NET.movements[mv].to_conflict_m
    s_box = -float(NET.length_m[into]) - float(NET.move_length_m[mv]) + to_c
    t = _time_in(base, seg, "green")
    rows = [(seg, -1, -20.0, 10.0), (into, mv, s_box, 0.0)]
    acc = float(base.step(_obs(t, rows))[0])
    assert acc < -1.0  # it brakes for the line
    # With the crossing vehicle out of the zone it drives on.
    base2 = _baseline(compiled)
    rows2 = [(seg, -1, -20.0, 10.0), (into, mv, -float(NET.length_m[into]) + 5.0, 0.0)]
    assert float(base2.step(_obs(t, rows2))[0]) >= 0.0


def _rest_at_red(compiled: bool, seg: int, s_m: float, v_mps: float) -> float:
    """Distance [m] short of the red line at which a lone driver starting at ``s_m``, ``v_mps``
    comes to rest (the plant's double integrator, 0.1 s steps)."""
    base = _baseline(compiled)
    t, s, v, dt = _time_in(base, seg, "red"), s_m, v_mps, PAPER.sim.dt_s
    for _ in range(300):
        a = float(base.step(_obs(t, [(seg, -1, s, v)]))[0])
        s, v, t = s + v * dt + 0.5 * a * dt * dt, v + a * dt, t + dt
        if v <= 1e-9:
            return -s
    raise AssertionError("the driver did not stop")


@pytest.mark.parametrize("compiled", [False, True])
def test_a_driver_held_at_red_stays_clear_of_a_right_turn_merging_ahead(compiled: bool) -> None:
    # Seed 107 of `paper` (actuated, 8 headway violations over the evaluation seeds): a driver
    # stopped 7 cm short of its red line, and right-turners from the crossing road merged into
    # its exit lane 5.6 m past the line, 5.70-5.99 m ahead of it against the 6 m headway. The
    # red stop aimed at the line; it aims STOP_MARGIN_M short of it now, as the box stop does.
    seg = int(NET.entries[0])
    mv_s = int(NET.move_straight[seg])
    turn = next(m for m in NET.movements if m.kind == MovementKind.RIGHT)
    # Hand: a right turn through the 10 m box is a quarter circle of R = 2 * 7.854 / pi = 5 m;
    # its body of width W = 1.8 m reaches the new lane at alpha = asin(1 - W / R) = 0.6945
    # rad, after R alpha = 3.4725 m of its 7.854 m path; that lane position is
    # 3.4725 - 7.854 + 10 = 5.6185 m past the straight driver's stop line.
    r = 2.0 * turn.length_m / math.pi
    assert r == pytest.approx(5.0)
    merge_m = r * math.asin(1.0 - PAPER.vehicle.width_m / r)
    assert merge_m == pytest.approx(3.4725, abs=1e-4)
    assert merge_progress_m(NET, PAPER.vehicle.width_m)[turn.index] == pytest.approx(merge_m)
    ahead_m = merge_m - turn.length_m + float(NET.move_length_m[mv_s])
    assert ahead_m == pytest.approx(5.6185, abs=1e-4)
    headway = PAPER.design.safety_distance_m
    # A driver must stand at least 6 - 5.6185 = 0.3815 m short of its line.
    # Comfortable stop from 40 m at 10 m/s: at rest within a few cm of STOP_MARGIN_M (it came
    # to rest 0.73 m short aiming at the line).
    d = _rest_at_red(compiled, seg, -40.0, 10.0)
    assert STOP_MARGIN_M - 0.05 <= d <= STOP_MARGIN_M
    # Late stop at 9.5 m/s, 8 m short: an emergency stop ends 8 - 9.5**2 / 12 = 0.479 m short at
    # best (continuous braking); aiming at the line it ended 0.332 m short, 5.95 m behind the
    # merging vehicle; aiming at the margin it ends 0.437 m short, beyond the 0.3815 m needed.
    d = _rest_at_red(compiled, seg, -8.0, 9.5)
    assert d <= 8.0 - 9.5**2 / (2.0 * -EMERGENCY_BRAKING_MPS2) + 1e-9
    assert d + ahead_m >= headway
    assert d == pytest.approx(0.437, abs=0.005)


@pytest.mark.slow
@pytest.mark.parametrize("seed", [1, 2])
def test_actuated_paper_safe_keeps_the_safety_invariant(seed: int) -> None:
    # main 01ffcb3: seed 1 had 3 headway violations, 18 conflicts and a gridlock (220 vehicles
    # never left); seed 2 had 5 headway violations.
    sc = PAPER_SAFE.model_copy(
        update={"demand": PAPER_SAFE.demand.model_copy(update={"seed": seed})}
    )
    d = summarize(run(sc, "actuated", record=False))
    assert (d["collisions"], d["headway_violations"], d["conflicts"]) == (0, 0, 0)
    # No gridlock: (seed 2: one vehicle of 826 is still on its way at the end of the drain)
    finished, total = d["vehicles_finished"], d["vehicles_total"]
    assert isinstance(finished, int) and isinstance(total, int)
    assert finished >= 0.99 * total
