"""The reach admission of ``kuramoto-slots`` (agent/safety/entry_reach.py and
``WaveSlotReservation(admit_reach_mps=...)``) against hand-computed profiles and crests.

Half-wave clock of paper-safe without the speed margin (as tests/agent/safety/
test_wave_slot_reservation.py): lambda/2 = 50/3 m at v_d = 32/3 m/s, so a crest period is
P = 1.5625 s and the 200 m entry segment is 12 waves (18.75 s at v_d)."""

from __future__ import annotations

import functools
import math

import numpy as np
import pytest

from agent.coordination.phase import TWO_PI
from agent.design.network_design import Design, design
from agent.safety.entry_reach import reach_time_s
from agent.safety.wave_slot_reservation import WaveSlotReservation
from agent.scenario.model import PAPER_SAFE, scenario_tracker_params
from agent.tracker.batch import BatchTracker
from agent.tracker.dynamics import triple_integrator_step

H0 = np.array([0, 1, 2, 3])
H0_MOVES = np.array([-1, 0, 3, 6])
V_D = 32.0 / 3.0
PERIOD = (50.0 / 3.0) / V_D


@functools.cache
def _half() -> Design:
    from agent.safety.wave_clock import half_wave_design

    return half_wave_design(design(PAPER_SAFE))


def _gate(reach: float | None, lead: int = 0) -> WaveSlotReservation:
    h = _half()
    g = WaveSlotReservation(h.network, h.offsets_rad, h.wavelengths_m, h.omega_rad_s, 0.1,
                            admit_rule="wave", admit_lead=lead, admit_reach_mps=reach)
    g.observe(0.0, 0.0)
    return g


def test_reach_time_trapezoid_and_triangle_closed_form() -> None:
    # 200 m from and back to 10 m/s, cruise 12 m/s at 1 m/s^2: 2 s up (22 m), 2 s down
    # (22 m), 156 m at 12 m/s (13 s): 17 s
    assert reach_time_s(200.0, 10.0, 10.0, 12.0, 1.0) == pytest.approx(17.0, abs=1e-12)
    # 40 m from 10 back to 10 m/s at 1 m/s^2 never reaches 20 m/s: the peak v_p has
    # (v_p^2 - 100)/2 = 20 m each way, v_p = sqrt(140); 2 (v_p - 10) s in all
    assert reach_time_s(40.0, 10.0, 10.0, 20.0, 1.0) == pytest.approx(
        2.0 * (math.sqrt(140.0) - 10.0), abs=1e-12)
    # different end speeds: 0 -> 10 m/s over 100 m at 2 m/s^2, at most 10 m/s: 5 s up over
    # 25 m, 75 m at 10 m/s (7.5 s)
    assert reach_time_s(100.0, 0.0, 10.0, 10.0, 2.0) == pytest.approx(12.5, abs=1e-12)
    # cruising at the end speeds: distance / speed
    assert reach_time_s(200.0, 10.0, 10.0, 10.0, 1.0) == pytest.approx(20.0, abs=1e-12)
    assert reach_time_s(0.0, 5.0, 5.0, 10.0, 1.0) == 0.0


def test_reach_time_names_a_bad_input() -> None:
    with pytest.raises(ValueError, match="accel_mps2"):
        reach_time_s(100.0, 10.0, 10.0, 12.0, 0.0)
    with pytest.raises(ValueError, match="v_from_mps"):
        reach_time_s(100.0, 13.0, 10.0, 12.0, 1.0)
    with pytest.raises(ValueError, match="dist_m"):
        reach_time_s(-1.0, 10.0, 10.0, 12.0, 1.0)
    with pytest.raises(ValueError, match="too short"):
        reach_time_s(10.0, 0.0, 10.0, 12.0, 1.0)  # 0 -> 10 m/s at 1 m/s^2 needs 50 m


def test_reach_rule_offers_the_first_crest_the_head_reaches_driving_faster() -> None:
    """Asked at t = 0.3 P (Psi = 0.6 pi), the head at the entry start at v_d. At a constant
    v_d it meets crest 12 (the one just ahead, the lead rule's) at its stop line only by
    catching up 0.3 of a wave. At up to 40/3 m/s and 1 m/s^2 it needs 8/3 s up and 8/3 s
    down (32 m each) and 136 m at 40/3 m/s (10.2 s): 15.5333 s = 9.9413 P, so it reaches the
    line at Psi/2pi = 0.3 + 9.9413 = 10.2413 crests: crest 11 (at the line at 11 - 0.3 =
    10.7 P after the ask) is the first it reaches, crest 10 (9.7 P) it cannot."""
    t = 0.3 * PERIOD
    t_go = 16.0 / 3.0 + 136.0 / (40.0 / 3.0)
    assert reach_time_s(200.0, V_D, V_D, 40.0 / 3.0, 1.0) == pytest.approx(t_go, abs=1e-12)
    old, new = _gate(0.0), _gate(40.0 / 3.0)
    for g in (old, new):
        g.observe(t, 0.6 * math.pi)
    assert old.wave_slots(H0, H0_MOVES, t)[0] == 12  # the lead rule: the crest at the head
    k, base = new.wave_slots(H0, H0_MOVES, t)
    assert k == 11
    assert base == [(0, 11), (1, 17), (2, 23), (3, 29)]  # the route's hops as before (+6)
    # crest 11 crosses the line after the head can be there, crest 10 before
    at_line = lambda k: t + (TWO_PI * k - 0.6 * math.pi) / new.omega_rad_s  # noqa: E731
    assert at_line(10) < t + t_go <= at_line(11)
    assert new.admit(0, H0, H0_MOVES, t) and new.grants[0][0] == (0, 11)
    # the reach rule at v_d itself is no faster than driving at v_d: crest 13 (behind it)
    slow = _gate(V_D)
    slow.observe(t, 0.6 * math.pi)
    assert slow.wave_slots(H0, H0_MOVES, t)[0] == 13
    with pytest.raises(ValueError, match="admit_reach_mps"):
        _gate(-1.0)


def test_the_tracker_delivers_the_reach_crest_within_its_bounds() -> None:
    """The head granted crest 11 above, driven by the minimum-jerk tracker of paper-safe
    (v_max = the 13.89 m/s limit, |a| <= 2-3 m/s^2, |jerk| <= 3 m/s^3) from the entry start
    at v_d: it keeps within the bounds and crosses its stop line at v_d on its crest (within
    the controller's slot tolerance of 0.1 s, and at the design speed to 0.1 m/s), 1.56 s
    before the crest at its position at the ask, which it would have taken on the old rule."""
    tp = scenario_tracker_params(PAPER_SAFE)
    tracker = BatchTracker(tp)
    dt = tp.dt_s
    t_ask = 0.3 * PERIOD
    t_cross = t_ask + (TWO_PI * 11 - 0.6 * math.pi) / _half().omega_rad_s
    x = np.array([[-200.0, V_D, 0.0]])
    t, v_peak, a_ext, crossed = t_ask, 0.0, 0.0, math.nan
    while t < t_cross + 2.0:
        t_go = t_cross - t
        if t_go > tp.min_time_to_go_s:
            u = tracker.step([0], x, [t_go], V_D).jerk_mps3
        else:
            u = np.zeros(1)
        assert tp.jerk_min_mps3 - 1e-6 <= u[0] <= tp.jerk_max_mps3 + 1e-6
        nxt = triple_integrator_step(x, u, dt)
        if x[0, 0] < 0.0 <= nxt[0, 0] and math.isnan(crossed):
            frac = -x[0, 0] / (nxt[0, 0] - x[0, 0])
            crossed, v_line = t + frac * dt, x[0, 1] + frac * (nxt[0, 1] - x[0, 1])
        x, t = nxt, t + dt
        v_peak, a_ext = max(v_peak, x[0, 1]), max(a_ext, abs(x[0, 2]))
    assert crossed == pytest.approx(t_cross, abs=0.1)
    assert v_line == pytest.approx(V_D, abs=0.1)
    assert v_peak <= tp.v_max_mps + 1e-6 and v_peak > V_D + 1.0  # it drove faster than v_d
    assert a_ext <= max(tp.a_max_mps2, -tp.a_min_mps2) + 1e-6
    assert t_cross == pytest.approx(t_ask + 10.7 * PERIOD)  # crest 12 would be at 11.7 P
