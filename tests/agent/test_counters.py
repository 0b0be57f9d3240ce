"""The one ``as_dict`` of the run counters (:class:`agent.counters.Counters`): every field in
order, counts as they are, sets by their size; and the safety layers' counters keep their keys."""

from __future__ import annotations

from dataclasses import dataclass, field

from agent.counters import Counters
from agent.safety.box_gate import GateReport
from agent.safety.noncooperative import YieldReport


@dataclass
class _Probe(Counters):
    steps: int = 0
    vehicles: set[int] = field(default_factory=set)
    refused: int = 0


def test_counts_as_they_are_and_sets_by_their_size_in_field_order() -> None:
    p = _Probe(steps=7, vehicles={3, 5, 9}, refused=2)
    assert list(p.as_dict().items()) == [("steps", 7), ("vehicles", 3), ("refused", 2)]
    p.vehicles.add(11)
    assert p.as_dict()["vehicles"] == 4


def test_the_summaries_keys_are_unchanged() -> None:
    gate = GateReport(holds=4, held_vehicles={1, 2}, revoked=1)
    assert gate.as_dict() == {"holds": 4, "held_vehicles": 2, "spillback_holds": 0,
                              "interventions": 0, "forced_admissions": 0, "revoked": 1}
    yld = YieldReport(holds=3, yields=1, vehicles={"h0", "h1"})
    assert yld.as_dict() == {"holds": 3, "yields": 1, "too_late": 0, "vehicles": 2}
