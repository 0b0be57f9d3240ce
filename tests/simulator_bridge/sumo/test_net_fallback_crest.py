"""The crest of a phased vehicle that is late for it (simulator_bridge/sumo/net_fallback_slots.py,
:func:`crest_or_bounds`), by hand, on the junction of tests/infrastructure/roads/
test_fallback_slots.py (fallback A conflicts with phased P: on A at 20 m, zone [18, 26]; on P at
10 m, zone [8, 16]; dt 0.1 s, g 1.0 s, margin 1.1 s, a_max 2 m/s^2, v_max 14 m/s; A crosses from
its stop line at 10 m/s: a launch t0 holds A-P from t0 + 1.8 to t0 + 2.6 s).

P is 30 m before its stop line at 5 m/s, held up behind its leader, while the controller's time
to go (its wave) says it crosses its stop line at 1.0 s: crest window on [8, 16] at 8.5-11.5 m/s
with 0.3 s tolerance [1.0 + 8/11.5 - 0.3, 1.0 + 16/8.5 + 0.3] = [1.40, 3.18] s. At its hardest
acceleration it reaches its stop line no earlier than 3.6 s (30 = 5 t + t^2 gives 3.52 s, on
0.1 s steps 3.6 s) and its zone no earlier than 4.2 s: it is late for its crest. The old rule cut
the crest window at the earliest entry, [4.2, 3.18], a window that ends before it begins: A was
granted the launch 3.0 s ([4.8, 5.6] on A-P, 3.18 + 1.1 <= 4.8) into P's crossing. Now the crest
is dropped for P's bounds, [4.2, inf) (P can still stop before leaving the zone), and A gets
only a launch that leaves A-P 1.1 s before 4.2 s (t0 + 2.6 + 1.1 <= 4.2: t0 <= 0.5).
"""

from __future__ import annotations

import math

import pytest

from infrastructure.roads.fallback_slots import bound_windows, crest_windows
from infrastructure.roads.yield_rule import Approach
from simulator_bridge.sumo.net_fallback_slots import (
    CREST_TOL_S,
    crest_or_bounds,
    earliest_reach_s,
)
from tests.infrastructure.roads.test_fallback_slots import A, P, _book

LATE = Approach(7, P, -30.0, 5.0, 0.0, False, 6.0, 10.0)


def _p_windows(o: Approach, t_cross_s: float) -> list[tuple[int, tuple[int, float, float]]]:
    book = _book()
    zones = book.zones_of(P)
    bounds = bound_windows(zones, o, book.p, 0.0)
    crest = crest_windows(zones, t_cross_s, 8.5, 11.5, CREST_TOL_S)
    return [(P, w) for w in crest_or_bounds(bounds, crest, earliest_reach_s(o, book.p),
                                            t_cross_s)]


def test_a_phased_vehicle_late_for_its_crest_is_taken_by_its_bounds() -> None:
    book = _book()
    assert earliest_reach_s(LATE, book.p) == pytest.approx(3.6)
    (ci, w0, w1), = crest_windows(book.zones_of(P), 1.0, 8.5, 11.5, CREST_TOL_S)
    assert (w0, w1) == (pytest.approx(1.0 + 8 / 11.5 - 0.3), pytest.approx(1.0 + 16 / 8.5 + 0.3))
    foes = _p_windows(LATE, 1.0)
    assert foes == [(P, (ci, pytest.approx(4.2), math.inf))]
    assert book.request(1, A, (0.0, 10.0, 0.0), [1.5, 3.0, 4.5, 6.0], foes) is None
    b = book.request(1, A, (0.0, 10.0, 0.0), [0.0, 1.5, 3.0], foes)
    assert b is not None and b.start_s == 0.0
    # A leaves A-P at 2.6 s, P enters no earlier than 4.2 s
    ap = {c: (t0, t1) for c, t0, t1 in b.windows}[ci]
    assert ap == (pytest.approx(1.8), pytest.approx(2.6))
    assert 4.2 - ap[1] >= 1.1


def test_the_old_cut_crest_window_let_the_grant_through_the_late_vehicle() -> None:
    book = _book()
    bounds = bound_windows(book.zones_of(P), LATE, book.p, 0.0)
    crest = crest_windows(book.zones_of(P), 1.0, 8.5, 11.5, CREST_TOL_S)
    cut = [(P, (ci, max(b0, w0), w1))
           for (ci, b0, _), (_, w0, w1) in zip(bounds, crest, strict=True)]
    assert cut[0][1][1] > cut[0][1][2]  # ends before it begins
    b = book.request(1, A, (0.0, 10.0, 0.0), [1.5, 3.0, 4.5], cut)
    assert b is not None
    ap = {c: (t0, t1) for c, t0, t1 in b.windows}[cut[0][1][0]]
    assert b.start_s == 3.0 and ap[0] == pytest.approx(4.8) and ap[0] < 4.2 + 1.1


def test_a_phased_vehicle_on_its_crest_keeps_the_crest() -> None:
    # 30 m before its stop line at 10 m/s with its crest at 3.0 s: it can reach the stop line
    # by 3.0 + 0.3 s, so the crest stands (entering no earlier than its bound)
    book = _book()
    on = Approach(8, P, -30.0, 10.0, 0.0, False, 6.0, 10.0)
    assert earliest_reach_s(on, book.p) <= 3.0 + CREST_TOL_S
    bounds = bound_windows(book.zones_of(P), on, book.p, 0.0)
    (_, (ci, w0, w1)), = _p_windows(on, 3.0)
    assert w0 == pytest.approx(max(bounds[0][1], 3.0 + 8 / 11.5 - CREST_TOL_S))
    assert w1 == pytest.approx(3.0 + 16 / 8.5 + CREST_TOL_S)
