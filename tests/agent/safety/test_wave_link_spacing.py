"""The lane spacing of link waits (agent/safety/wave_link_spacing.py) and the scheduler's use
of it (agent/safety/wave_slot_book.py), against a dense evaluation of the minimum-jerk plans.

Half-wave clock of paper-safe without a speed margin (as tests/agent/safety/
test_wave_slot_book.py): period P = 16.667 / 10.667 = 1.5625 s, every offset 0, so slot k of a
segment crosses its box at instant k; road H0 is segments 0 -> 1 -> 2 -> 3, link 1 is a hop of
100 m (10 m of box and 90 m of link), 6 crests at the design speed."""

from __future__ import annotations

import functools
import random

import numpy as np
import pytest

from agent.design.network_design import Design, design
from agent.safety.wave_clock import half_wave_design
from agent.safety.wave_link_spacing import LinkSpacing, scenario_link_spacing
from agent.safety.wave_slot_reservation import WaveSlotReservation
from agent.scenario.model import PAPER_SAFE

H0 = np.array([0, 1, 2, 3])
H0_MOVES = np.array([-1, 0, 3, 6])
#: the dense oracle's tolerance on the lane's need [m] (the rule samples 17 instants)
NEED_ATOL_M = 0.05


@functools.cache
def _half() -> Design:
    return half_wave_design(design(PAPER_SAFE))


def _spacing() -> LinkSpacing:
    return scenario_link_spacing(PAPER_SAFE, _half())


def _least_margin(sp: LinkSpacing, seg: int, lead: tuple[float, float],
                  follow: tuple[float, float], gap_only: bool = False) -> float:
    """Least gap less the lane's need [m] of two plans, on 20,001 instants (the oracle); with
    ``gap_only`` the least gap itself."""
    p, v, hop = sp.period_s, float(sp.speed_mps[seg]), float(sp.hop_m[seg])

    def plan(t: np.ndarray, e: float, x: float) -> tuple[np.ndarray, np.ndarray]:
        dur = (x - e) * p
        d = v * dur - hop
        tau = np.clip((t - e * p) / dur, 0.0, 1.0)
        return (v * (t - e * p) - d * tau**3 * (10 - 15 * tau + 6 * tau**2),
                v - d * 30 * tau**2 * (1 - tau) ** 2 / dur)

    t = np.linspace(follow[0] * p, lead[1] * p, 20_001)
    p_l, _ = plan(t, *lead)
    p_f, v_f = plan(t, *follow)
    need = 0.0 if gap_only else np.maximum(sp.headway_m, sp.length_m + sp.time_gap_s * v_f)
    return float(np.min(p_l - p_f - need))


def test_scenario_spacing_is_the_lane_rule_on_each_hop() -> None:
    sp = _spacing()
    assert sp.period_s == pytest.approx((100.0 / 6.0) / (32.0 / 3.0))  # 1.5625 s
    assert sp.hop_m[0] == pytest.approx(200.0)  # an entry: no box before it
    assert sp.hop_m[1] == pytest.approx(100.0)  # 90 m of link and the 10 m straight crossing
    assert (sp.length_m, sp.time_gap_s, sp.headway_m) == (4.0, 1.0, 6.0)


@pytest.mark.parametrize(
    ("waits", "want", "least_gap_m"),
    [
        # equal waits one crest apart: the plans are one period apart in time, so the gap is
        # the distance driven in P at the speed between them; least speed v - 1.875 d / T
        (0, True, 16.667),  # at v_d all along: 16.667 m against 4 + 10.667 = 14.667 m
        (1, True, 12.263),  # least speed 7.77 m/s: 12.26 m against 11.83 m
        (2, False, 8.935),  # 5.64 m/s: 8.94 m against 9.68 m
        (3, False, 6.335),  # 3.98 m/s: 6.34 m, a 2.3 m bumper gap (seed 9's link 13)
    ],
)
def test_equal_waits_one_crest_apart(waits: int, want: bool, least_gap_m: float) -> None:
    sp = _spacing()
    lead, follow = (0.0, 6.0 + waits), (1.0, 7.0 + waits)
    assert sp.ok(1, lead, follow) is want
    assert (_least_margin(sp, 1, lead, follow) >= -NEED_ATOL_M) is want
    # the least front-to-front gap of the two plans (the oracle's, as in the table above)
    assert _least_margin(sp, 1, lead, follow, gap_only=True) == pytest.approx(least_gap_m,
                                                                              abs=2e-3)


def test_inputs_are_checked() -> None:
    sp = _spacing()
    with pytest.raises(ValueError, match="leader must enter first"):
        sp.ok(1, (2.0, 9.0), (1.0, 10.0))
    with pytest.raises(ValueError, match="exit must be after its entry"):
        sp.ok(1, (0.0, 0.0), (1.0, 10.0))
    with pytest.raises(ValueError, match="period_s"):
        LinkSpacing(0.0, sp.speed_mps, sp.hop_m, 4.0, 1.0, 6.0)
    with pytest.raises(ValueError, match="hop_m"):
        LinkSpacing(1.0, sp.speed_mps, -sp.hop_m, 4.0, 1.0, 6.0)


def _gate(spacing: LinkSpacing | None, link_waves: int = 3) -> WaveSlotReservation:
    h = _half()
    g = WaveSlotReservation(h.network, h.offsets_rad, h.wavelengths_m, h.omega_rad_s, 0.1,
                            max_defer_waves=5, max_link_waves=link_waves, admit_rule="crest",
                            admit_reach_mps=0.0, link_spacing=spacing)
    g.observe(0.0, 0.0)
    return g


@pytest.mark.parametrize("spacing", [False, True])
def test_a_follower_is_not_granted_the_same_long_wait_one_crest_behind(spacing: bool) -> None:
    """Box 1 busy at 18-20 (id -1): vehicle 0, entering at 12, waits three crests on link 1
    (18 -> 21). Without the rule vehicle 1 is granted 13 -> 22, the same three-crest wait one
    crest behind (the ten vehicles of seed 9's link 13): 6.3 m front to front at 4 m/s. With
    it, entry 13 has no box-1 slot left within three waits that keeps the spacing (22 is
    that wait), so it enters at 14 and waits two crests to 22: it enters two instants behind
    and leaves one behind."""
    sp = _spacing()
    g = _gate(sp if spacing else None)
    for k in (18, 19, 20):
        g._box[(1, k)] = (-1, 0)
    assert g.admit(0, H0, H0_MOVES, 0.0) and g.grants[0] == [(0, 12), (1, 21), (2, 27),
                                                             (3, 33)]
    assert g.admit(1, H0, H0_MOVES, 0.0)
    want = [(0, 14), (1, 22), (2, 28), (3, 34)] if spacing else [(0, 13), (1, 22), (2, 28),
                                                                  (3, 34)]
    assert g.grants[1] == want
    lead, follow = (12.0, 21.0), (float(want[0][1]), 22.0)
    assert (_least_margin(sp, 1, lead, follow) >= -NEED_ATOL_M) is spacing


def test_random_streams_keep_the_spacing_along_every_link() -> None:
    """Random admissions with busy box instants: every two vehicles granted one inner
    segment keep the lane's need along it by the dense oracle."""
    sp = _spacing()
    rng = random.Random(22)
    h = _half()
    routes = [(np.array([0, 1, 2, 3]), np.array([-1, 0, 3, 6]))]
    g = _gate(sp)
    for _ in range(40):
        g._box[(rng.choice([1, 2]), rng.randrange(18, 90))] = (-1, 0)
    vid, n = 0, 0
    while n < 60:  # a head asks at every crest passing the entry start, or skips a few
        t = n * 2.0 * np.pi / h.omega_rad_s
        g.observe(t, h.omega_rad_s * t)
        if g.admit(vid, *routes[0], t):
            vid += 1
        n += rng.randrange(1, 3)
    assert vid >= 10 and g.report()["link_waits"] > 0
    for seg, lane in g._lane.items():
        if not g._inner[seg]:
            continue
        recs = sorted((q, float(g.instant(seg, k))) for (_u, _h), (q, k) in lane.items())
        for i, lead in enumerate(recs):
            for follow in recs[i + 1:]:
                if follow[0] <= lead[1]:
                    assert _least_margin(sp, seg, lead, follow) >= -NEED_ATOL_M, (seg, lead,
                                                                                   follow)


def test_a_regrant_on_the_segment_is_not_held_to_plans_from_its_entry() -> None:
    """Vehicles 0 and 1 as above (12 -> 21 and 14 -> 22 on link 1), both on the link. Vehicle
    0 misses its crest and can reach none before 40: it and vehicle 1 behind it are re-granted
    on link 1. From their entries (12 and 14, past) no plan keeps the spacing once vehicle 0's
    exit is that late (it would have stood still near its entry), so the rule does not apply
    on the segment they are on (it still does on the hops after it)."""
    g = _gate(_spacing())
    for k in (18, 19, 20):
        g._box[(1, k)] = (-1, 0)
    assert g.admit(0, H0, H0_MOVES, 0.0) and g.admit(1, H0, H0_MOVES, 0.0)
    for vid in (0, 1):
        g.enter(vid, 0)
        g.enter(vid, 1)
    assert g.regrant(0, 1, earliest=40) == [0, 1]
    assert g.grants[0][1] == (1, 40) and g.grants[1][1] == (1, 41)
    assert g.moving_segment is None
