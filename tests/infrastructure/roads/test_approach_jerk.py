"""The close-up profile of a held vehicle whose wave has passed (yield_rule.approach_jerk,
session 12): towards the speed from which it stops at its obstacle at the comfortable
deceleration, at most v_cross; acceleration in [-decel, a_cross]; jerk limited. Hand-computed."""

from __future__ import annotations

import numpy as np
import pytest

from infrastructure.roads.yield_rule import approach_jerk
from tests.hand_built import yield_params

P = yield_params(gap_s=1.0, a_max_mps2=2.6, length_m=4.0)
DECEL = 3.0


@pytest.mark.parametrize(("v", "a", "free", "jerk"), [
    # from a stand, 24 m free: sqrt(2 * 3 * 24) = 12 > v_cross 10; a_tgt = min(10, 2) = 2;
    # (2 - 0) / 0.1 = 20, limited to 3
    (0.0, 0.0, 24.0, 3.0),
    # 6 m/s with 6 m free: sqrt(36) = 6, already there: a_tgt 0, jerk 0
    (6.0, 0.0, 6.0, 0.0),
    # 5.9 m/s at +0.05 with 6 m free: a_tgt = 6 - 5.9 = 0.1, (0.1 - 0.05) / 0.1 = 0.5
    (5.9, 0.05, 6.0, 0.5),
    # 6 m/s at +1 with 1.5 m free: sqrt(9) = 3, a_tgt = max(3 - 6, -3) = -3; -40 -> -3
    (6.0, 1.0, 1.5, -3.0),
    # standing at its obstacle (or past it: clipped to 0 free): stays, jerk 0
    (0.0, 0.0, 0.0, 0.0),
    (0.0, 0.0, -2.0, 0.0),
    # no obstacle (inf): towards v_cross at a_cross
    (0.0, 1.9, np.inf, 1.0),
])
def test_approach_jerk_by_hand(v: float, a: float, free: float, jerk: float) -> None:
    got = approach_jerk(np.array([v]), np.array([a]), np.array([free]), P, DECEL)
    assert got.tolist() == pytest.approx([jerk], abs=1e-9)
