"""The checks across fields of every wire message, by example: each rule broken once.

A valid message of each kind, then one change that breaks exactly one rule: the constructor
refuses it with a ``ValueError`` naming the field, and a receiver's decode of the same JSON
drops it as MALFORMED. (The old/new codec comparison, ``test_codec_oracle.py``, runs these rules
on both sides from the same code, so it cannot catch a rule that changed: this file does.)
"""

from __future__ import annotations

import json
import math
from typing import Any

import pytest

from agent import wire
from agent.wire.codec import decode_as

HEAD: dict[str, Any] = {"sender_id": "s", "epoch": 1, "seq": 0, "stamp_ns": 10**18}
VALID: dict[str, dict[str, Any]] = {
    "PhaseMsg": {
        "vehicle_id": "v1", "intersection_id": "I1", "segment_id": "S1", "phase_rad": 1.0,
        "omega_rad_s": 1.0, "speed_mps": 10.0, "s_m": -50.0,
    },
    "StateMsg": {
        "vehicle_id": "v1", "step": 5, "t_s": 0.5, "segment_id": "S1", "s_m": -50.0,
        "speed_mps": 10.0, "accel_mps2": 0.0,
    },
    "AggregateMsg": {
        "intersection_id": "I1", "r": 0.5, "psi_rad": 0.0, "n_vehicles": 2,
        "window_start_ns": 1, "window_end_ns": 2, "sum_cos": 1.0, "sum_sin": 0.0,
    },
    "ProxyMsg": {
        "vehicle_id": "v1", "step": 12, "t_s": 1.2, "segment_id": "S1", "s_m": -20.0,
        "speed_mps": 5.0, "accel_mps2": 0.0, "reason": "liveliness", "orphaned_step": 10,
    },
    "MisbehaviourReport": {
        "vehicle_id": "v1", "flagged": True, "step": 90, "t_s": 9.0, "since_step": 10,
        "reasons": ["position"],
    },
}  # fmt: skip
LEADER = {"leader_id": "v0", "leader_gap_m": 12.0}
#: (message, change from the valid one, a field the refusal names)
BROKEN: list[tuple[str, dict[str, Any], str]] = [
    ("PhaseMsg", {"phase_unwrapped_rad": 2.0}, "phase_unwrapped_rad"),
    ("PhaseMsg", {"x_m": 1.0}, "y_m"),
    ("PhaseMsg", {"y_m": 1.0}, "x_m"),
    ("StateMsg", {"leader_id": "v0"}, "leader_gap_m"),
    ("StateMsg", {"leader_gap_m": 12.0}, "leader_id"),
    ("StateMsg", {"leader_speed_mps": 5.0}, "leader_speed_mps"),
    ("StateMsg", {"leader_s_m": -30.0}, "leader_s_m"),
    ("StateMsg", {"leader_accel_mps2": 0.5}, "leader_accel_mps2"),
    ("StateMsg", {"leader_same_segment": True}, "leader_same_segment"),
    ("StateMsg", {"x_m": 1.0}, "y_m"),
    ("StateMsg", {"leader_id": "v1", "leader_gap_m": 3.0}, "itself"),
    ("StateMsg", {"entered_network": True}, "entered_segment"),
    ("StateMsg", {"from_segment_id": "S1"}, "from_segment_id"),
    ("AggregateMsg", {"window_start_ns": 3}, "window_start_ns"),
    ("AggregateMsg", {"n_vehicles": 0, "sum_cos": 0.0}, "n_vehicles=0"),
    ("AggregateMsg", {"sum_cos": 1.5, "sum_sin": 1.5}, "exceeds n_vehicles"),
    ("ProxyMsg", {"orphaned_step": 13}, "orphaned_step"),
    ("MisbehaviourReport", {"since_step": 91}, "since_step"),
    ("MisbehaviourReport", {"reasons": []}, "flagged"),
    ("MisbehaviourReport", {"flagged": False}, "reasons"),
]


def _doc(name: str, change: dict[str, Any]) -> dict[str, Any]:
    return {"schema_version": wire.SCHEMA_VERSION, **HEAD, **VALID[name], **change}


@pytest.mark.parametrize("name", sorted(VALID))
def test_the_valid_messages_pass(name: str) -> None:
    msg = getattr(wire, name)(**_doc(name, {}))
    assert decode_as(type(msg), wire.encode(msg)) == msg


@pytest.mark.parametrize("change", [LEADER, {**LEADER, "leader_speed_mps": 5.0}])
def test_state_leader_fields_pass_with_a_leader(change: dict[str, Any]) -> None:
    wire.StateMsg(**_doc("StateMsg", change))


def test_aggregate_sum_at_the_bound_passes() -> None:
    half = math.sqrt(2.0)  # |(sqrt 2, sqrt 2)| = 2 = n_vehicles
    wire.AggregateMsg(**_doc("AggregateMsg", {"sum_cos": half, "sum_sin": half}))


@pytest.mark.parametrize(("name", "change", "named"), BROKEN)
def test_each_broken_rule_is_refused(name: str, change: dict[str, Any], named: str) -> None:
    cls = getattr(wire, name)
    doc = _doc(name, change)
    with pytest.raises(ValueError, match=named):
        cls(**doc)
    with pytest.raises(wire.WireError) as caught:
        decode_as(cls, json.dumps(doc).encode())
    assert caught.value.reason is wire.DropReason.MALFORMED
    assert named in caught.value.detail
