"""Post-encroachment time from hand-made occupancy intervals."""

from __future__ import annotations

import math

import pytest

from simulator_bridge.evaluation.safety import SafetyReport, post_encroachment_times


def test_pet_of_two_intervals() -> None:
    # horizontal vehicle occupies the conflict zone 1.0-1.6 s, vertical one 2.0-2.5 s.
    assert post_encroachment_times([(0, 0, 1.0, 1.6), (0, 1, 2.0, 2.5)]) == pytest.approx([0.4])


def test_pet_order_independent_and_negative_on_overlap() -> None:
    assert post_encroachment_times([(0, 1, 2.0, 2.5), (0, 0, 1.0, 1.6)]) == pytest.approx([0.4])
    assert post_encroachment_times([(0, 0, 1.0, 2.2), (0, 1, 2.0, 2.5)]) == pytest.approx([-0.2])


def test_no_pet_for_same_axis_or_other_intersection() -> None:
    assert post_encroachment_times([(0, 0, 1.0, 1.6), (0, 0, 2.0, 2.5)]) == []
    assert post_encroachment_times([(0, 0, 1.0, 1.6), (1, 1, 2.0, 2.5)]) == []


def test_pet_against_latest_crossing_exit() -> None:
    ivs = [(0, 0, 0.0, 0.5), (0, 0, 1.0, 1.5), (0, 1, 2.0, 2.6), (0, 0, 3.0, 3.5)]
    assert post_encroachment_times(ivs) == pytest.approx([0.5, 0.4])


def test_report_quantiles() -> None:
    rep = SafetyReport(pet_s=[float(x) for x in range(1, 101)])
    d = rep.as_dict()
    assert d["pet_s_min"] == 1.0
    assert d["pet_s_p01"] == pytest.approx(1.99)
    assert d["pet_pairs"] == 100
    assert SafetyReport().as_dict()["pet_s_min"] is None
    assert math.isinf(SafetyReport().min_conflict_gap_s)
