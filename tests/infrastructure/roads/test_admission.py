"""The entry admission of a general road network (infrastructure/roads/admission.py): tokens
at the design's capacity, room on the segments of the route, arrival order per entry."""

from __future__ import annotations

import pytest

from infrastructure.roads.admission import AdmissionParams, EntryAdmission

# three segments: 0 the entry, 1 and 2 its route; 100 m, 10 m/s, lambda 20 m, headway 10 m
LEN, V, LAM, HW = [100.0] * 3, [10.0] * 3, [20.0] * 3, 10.0


def _adm(**kw: float) -> EntryAdmission:
    return EntryAdmission(LEN, V, LAM, HW, AdmissionParams(**kw))  # type: ignore[arg-type]


def test_room_is_the_share_of_standing_storage() -> None:
    # 0.5 * 100 m / 10 m = 5 vehicles; the token rate 0.9 * 10 / 20 = 0.45 veh/s
    a = _adm()
    assert a.room.tolist() == [5.0] * 3
    assert a.rate_veh_s.tolist() == pytest.approx([0.45] * 3)


def test_a_vehicle_waits_while_a_segment_of_its_route_is_full() -> None:
    a = _adm(burst=10.0)
    occ = [0, 5, 0]  # segment 1 holds its 5
    assert a.step(0.0, occ, [(7, 0, (1, 2))]) == set()
    assert 7 not in a.admitted and a.report.refused_room == 1
    # one left segment 1: admitted, after 2 s at the hold
    assert a.step(2.0, [0, 4, 0], [(7, 0, (1, 2))]) == {7}
    assert a.report.wait_s[7] == 2.0
    # vehicle 7 now counts towards 1 and 2 until it reaches them: 4 + 1 = 5 on segment 1
    assert a.step(2.1, [0, 4, 0], [(8, 0, (1,))]) == set()
    a.reached(7, 1)  # 7 on segment 1 (counted by the occupancy now): still 5
    assert a.step(2.2, [0, 5, 0], [(8, 0, (1,))]) == set()
    a.reached(7, 2)
    assert a.step(2.3, [0, 4, 1], [(8, 0, (1,))]) == {8}


def test_tokens_meter_the_flow_at_the_design_capacity() -> None:
    a = _adm(burst=1.0)
    assert a.step(0.0, [0, 0, 0], [(1, 0, (1,))]) == {1}
    # no token left on segment 1: a vehicle of another entry waits ~1 / 0.45 = 2.2 s
    assert a.step(1.0, [0, 0, 0], [(2, 9, (1,))]) == set()
    assert a.report.refused_flow == 1
    assert a.step(2.0, [0, 0, 0], [(2, 9, (1,))]) == set()
    assert a.step(2.3, [0, 0, 0], [(2, 9, (1,))]) == {2}


def test_the_ones_behind_a_refused_vehicle_on_its_entry_wait_others_may_go() -> None:
    a = _adm(burst=10.0)
    got = a.step(0.0, [0, 5, 0], [(1, 0, (1,)), (2, 0, (2,)), (3, 9, (2,))])
    assert got == {3}  # 2 is behind 1 on entry 0; 3 comes from entry 9
    # 1 still waits for room on segment 1, and so does 2 behind it
    assert a.step(0.1, [0, 5, 0], [(1, 0, (1,)), (2, 0, (2,))]) == set()
    assert a.report.refused_room == 2


@pytest.mark.parametrize("kw", [{"utilisation": 0.0}, {"burst": 0.5}, {"fill_share": -1.0},
                                {"lookahead": 0}, {"utilisation": float("nan")}])
def test_bad_limits_are_refused_by_name(kw: dict[str, float]) -> None:
    with pytest.raises(ValueError, match=next(iter(kw))):
        AdmissionParams(**kw)  # type: ignore[arg-type]


def test_a_standing_vehicle_counts_only_on_the_segment_it_stands_on() -> None:
    # room 5 per segment (as above); vehicle 7 admitted on the route 0, 1, 2
    a = _adm(burst=10.0)
    assert a.step(0.0, [0, 0, 0], [(7, 0, (0, 1, 2))]) == {7}
    a.reached(7, 0)  # on 0, moving: it still counts towards 1 and 2 (lookahead 2)
    # 4 on segment 2, plus 7 on its way there: 5, full
    assert a.step(1.0, [1, 4, 4], [(8, 9, (2,))]) == set()
    assert a.report.refused_room == 1
    a.reached(7, 0, standing=True)  # 7 stands on 0 (a queue there): counted on 0 only
    assert a.step(2.0, [1, 4, 4], [(8, 9, (2,))]) == {8}  # 4 on segment 2 < 5
    assert a.step(2.1, [1, 4, 4], [(9, 9, (1,))]) == {9}  # 4 on segment 1 (8 is bound for 2)
    a.reached(7, 0)  # 7 moves again: towards 1 and 2 again, 4 + 7 + 9 = 6 on segment 1
    assert a.step(2.2, [1, 4, 4], [(10, 9, (1,))]) == set()
    assert a.report.refused_room == 2
    a.reached(7, 0, standing=True)
    a.forget(7)  # left the network: neither standing nor counted; 4 + 9 = 5 still full
    assert a.step(2.3, [1, 4, 4], [(10, 9, (1,))]) == set()
    a.reached(9, 1)  # 9 on segment 1 now, counted by the occupancy: 5 there, still full
    assert a.step(2.4, [1, 5, 4], [(10, 9, (1,))]) == set()
    assert a.step(2.5, [1, 4, 4], [(10, 9, (1,))]) == {10}  # one left segment 1
