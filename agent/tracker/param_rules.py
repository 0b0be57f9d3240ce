"""The tracker settings' rules across fields and what they derive, without pydantic: shared by
:class:`agent.tracker.params.TrackerParams` (pydantic, what a scenario file is validated with)
and its msgspec twin :class:`agent.scenario.lean.TrackerParams` (what an agent process decodes),
so that a rule is written once."""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

__all__ = ["TrackerDerived", "check_tracker_params"]


class TrackerDerived:
    """What the tracker settings derive from their fields (no fields of its own)."""

    __slots__ = ()
    if TYPE_CHECKING:
        horizon_s: float
        dt_s: float

    @property
    def horizon_steps(self) -> int:
        """Number of control steps ``H`` in the QP horizon."""
        return int(round(self.horizon_s / self.dt_s))


def check_tracker_params(p: object) -> None:
    """The rules across the fields of tracker settings ``p``; ValueError naming the fields, their
    values and the rule."""
    pairs = [
        ("v_min_mps", "v_max_mps"),
        ("a_min_mps2", "a_max_mps2"),
        ("jerk_min_mps3", "jerk_max_mps3"),
    ]
    for lo, hi in pairs:
        if not getattr(p, lo) < getattr(p, hi):
            raise ValueError(f"{lo}={getattr(p, lo)} must be < {hi}={getattr(p, hi)}")
    horizon_s, dt_s = getattr(p, "horizon_s"), getattr(p, "dt_s")  # noqa: B009
    if horizon_s < dt_s:
        raise ValueError(f"horizon_s={horizon_s} must be >= dt_s={dt_s}")
    ratio = horizon_s / dt_s
    if not math.isfinite(ratio):  # a dt_s of 1e-310: round() would raise OverflowError
        raise ValueError(f"horizon_s={horizon_s} / dt_s={dt_s} is not a finite number of steps")
    if abs(ratio - round(ratio)) > 1e-9 * max(1.0, ratio):
        raise ValueError(f"horizon_s={horizon_s} must be an integer multiple of dt_s={dt_s}")
    v_min, v_max = getattr(p, "v_min_mps"), getattr(p, "v_max_mps")  # noqa: B009
    margin_v = getattr(p, "margin_v_mps")  # noqa: B009
    if margin_v * 2 >= v_max - v_min:
        raise ValueError(f"margin_v_mps={margin_v} leaves no admissible speed")
    margin_a = getattr(p, "margin_a_mps2")  # noqa: B009
    if margin_a >= min(-getattr(p, "a_min_mps2"), getattr(p, "a_max_mps2")):  # noqa: B009
        raise ValueError(f"margin_a_mps2={margin_a} leaves no admissible accel")
