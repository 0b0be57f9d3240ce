"""Fixed-time two-phase traffic lights for the signal-controlled baseline.

Paper (Section "Fuel Consumption and Delay Time Results"): 60 s cycle, 25 s of green per
flow and 10 s of clearing time, offsets set for a green wave. With two flows the clearing
time is split over the two switches, 5 s each, which we take as 3 s amber + 2 s all-red
(:data:`PAPER_FIXED_TIME_PLAN`; the split is our choice, the paper gives only the total).

Local cycle time ``tc = (t - offset) mod cycle`` in ``[0, cycle)``, rounded to 1 us so that
switching instants are robust to floating-point error. With ``h = cycle / 2``:

====================  ========================  =====================================
approach              green                     amber
====================  ========================  =====================================
0 (horizontal)        ``[0, g)``                ``[g, g + amber)``
1 (vertical)          ``[h, h + g)``            ``[h + g, h + g + amber)``
====================  ========================  =====================================

and red otherwise, so both approaches are red during the all-red ``[g + amber, h)`` and
``[h + g + amber, cycle)``. ``offset_s`` is the absolute time at which approach 0 turns green.
"""

from __future__ import annotations

from enum import IntEnum, StrEnum
from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray
from pydantic import BaseModel, ConfigDict, Field, model_validator

from agent.arrays import FloatArray

StrArray = NDArray[np.str_]


class SignalState(StrEnum):
    """State of one signal head; values are the strings stored in state arrays."""

    GREEN = "green"
    AMBER = "amber"
    RED = "red"


#: Integer codes of the states (what the compiled kernels use): green 0, amber 1, red 2.
STATE_CODES = {SignalState.GREEN.value: 0, SignalState.AMBER.value: 1, SignalState.RED.value: 2}
#: The state string of each code.
STATE_NAMES = np.array(list(STATE_CODES), dtype=np.str_)


def state_codes(states: NDArray[np.str_]) -> NDArray[np.int64]:
    """:data:`STATE_CODES` of an array of state strings (anything not green or amber is red)."""
    return np.where(states == "green", 0, np.where(states == "amber", 1, 2)).astype(np.int64)


class Approach(IntEnum):
    """Which flow of a two-phase intersection a signal head serves."""

    HORIZONTAL = 0  # green first in the cycle
    VERTICAL = 1  # green half a cycle later


class FixedTimePlan(BaseModel):
    """Two-phase fixed-time plan: ``cycle_s = 2 (green_s + amber_s + all_red_s)``."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    cycle_s: float = Field(gt=0.0, description="Cycle length [s].")
    green_s: float = Field(gt=0.0, description="Green time per flow [s].")
    amber_s: float = Field(ge=0.0, description="Amber (yellow) time after each green [s].")
    all_red_s: float = Field(ge=0.0, description="All-red time after each amber [s].")
    offset_s: float = Field(description="Absolute time approach 0 turns green, mod cycle [s].")

    @model_validator(mode="after")
    def _check_cycle(self) -> FixedTimePlan:
        total = 2.0 * (self.green_s + self.amber_s + self.all_red_s)
        if not np.isclose(total, self.cycle_s, rtol=0.0, atol=1e-9):
            raise ValueError(
                f"cycle_s={self.cycle_s} must equal 2*(green_s+amber_s+all_red_s)={total}"
            )
        return self

    @property
    def clearing_s(self) -> float:
        """Total clearing time per cycle (amber + all-red of both switches) [s]."""
        return 2.0 * (self.amber_s + self.all_red_s)

    @property
    def half_cycle_s(self) -> float:
        """Delay of approach 1's green after approach 0's [s]."""
        return 0.5 * self.cycle_s

    def with_offset(self, offset_s: float) -> FixedTimePlan:
        """Return a validated copy with another ``offset_s`` [s]."""
        return FixedTimePlan.model_validate({**self.model_dump(), "offset_s": offset_s})


PAPER_FIXED_TIME_PLAN = FixedTimePlan(
    cycle_s=60.0, green_s=25.0, amber_s=3.0, all_red_s=2.0, offset_s=0.0
)
"""The paper's plan: 60 s cycle, 25 s green per flow, 10 s clearing = 2 x (3 s amber +
2 s all-red); the amber/all-red split is our assumption."""


class SignalTiming(NamedTuple):
    """Signal states and the time left in them, arrays of the broadcast input shape."""

    state: StrArray  # SignalState values ("green" / "amber" / "red")
    remaining_s: FloatArray  # time until the state changes [s], in (0, duration]


_TIME_RESOLUTION_DECIMALS = 6  # signal_state resolves switching instants to 1 us


def _wrap_s(t_s: FloatArray, cycle_s: float) -> FloatArray:
    """``t mod cycle`` in ``[0, cycle)`` (np.mod can return exactly cycle_s)."""
    tc = np.mod(t_s, cycle_s)
    return np.where(tc >= cycle_s, tc - cycle_s, tc)


def _local_time_s(t_s: FloatArray, offset_s: FloatArray, cycle_s: float) -> FloatArray:
    # Rounding to 1 us makes switching instants robust to floating-point error in t and in
    # offsets (t = k * dt, offsets = d / v mod cycle).
    return _wrap_s(np.round(_wrap_s(t_s - offset_s, cycle_s), _TIME_RESOLUTION_DECIMALS), cycle_s)


def signal_state(
    t_s: ArrayLike,
    plan: FixedTimePlan,
    approach: ArrayLike,
    offset_s: ArrayLike | None = None,
) -> SignalTiming:
    """State of the signal heads at time ``t_s`` [s], and time remaining in it [s].

    ``approach``: 0 (horizontal, green first) or 1 (vertical, green after the clearing);
    ``offset_s`` [s]: per-intersection offsets replacing ``plan.offset_s`` (the other timings
    are shared). ``t_s``, ``approach`` and ``offset_s`` broadcast together, e.g. one time
    against arrays of (intersection, approach) pairs. Boundaries belong to the next state
    (at ``tc = green_s`` approach 0 is amber).
    """
    t = np.asarray(t_s, dtype=np.float64)
    app = np.asarray(approach)
    if not np.all((app == 0) | (app == 1)):
        raise ValueError("approach must be 0 (horizontal) or 1 (vertical)")
    off = np.asarray(plan.offset_s if offset_s is None else offset_s, dtype=np.float64)
    # Approach 1 runs approach 0's timeline shifted by half a cycle.
    tc = _local_time_s(t, off + app * plan.half_cycle_s, plan.cycle_s)
    green_end = plan.green_s
    amber_end = plan.green_s + plan.amber_s
    is_green = tc < green_end
    is_amber = ~is_green & (tc < amber_end)
    state = np.where(
        is_green,
        SignalState.GREEN.value,
        np.where(is_amber, SignalState.AMBER.value, SignalState.RED.value),
    ).astype(np.str_)
    remaining = np.where(
        is_green, green_end - tc, np.where(is_amber, amber_end - tc, plan.cycle_s - tc)
    )
    return SignalTiming(state=state, remaining_s=remaining.astype(np.float64))


def green_wave_offsets(
    distances_m: ArrayLike,
    speed_mps: float,
    cycle_s: float,
    reference_offset_s: float = 0.0,
) -> FloatArray:
    """Green-wave offsets [s] in ``[0, cycle_s)`` along one arterial.

    ``distances_m`` [m]: distance of each intersection's stop line from the first one along
    the direction of travel (first = 0); ``speed_mps`` [m/s]: progression speed (the road's
    desired speed). ``offset_k = (reference_offset_s + d_k / v) mod cycle_s``, so a platoon
    released at the start of green at the first intersection and cruising at ``v`` meets the
    start of green at every later one (start-up lost time is neglected).
    """
    if speed_mps <= 0.0:
        raise ValueError("speed_mps must be positive")
    d = np.asarray(distances_m, dtype=np.float64)
    return _wrap_s(reference_offset_s + d / speed_mps, cycle_s)


def grid_green_wave_offsets(
    column_distances_m: ArrayLike,
    row_distances_m: ArrayLike,
    speed_mps: float,
    cycle_s: float,
    reference_offset_s: float = 0.0,
) -> FloatArray:
    """Offsets [s] of a rows x columns grid, green wave along the horizontal arterials.

    ``column_distances_m`` [m]: position of each column along the horizontal direction of
    travel (from the upstream end); ``row_distances_m`` [m]: position of each row along the
    vertical direction of travel. Returns ``offset[i, j] = (ref + (x_j + y_i) / v) mod cycle``.

    Horizontal flows (approach 0) always get the wave: along a row the offsets differ by the
    travel time. Vertical flows get the complementary window (green half a cycle after the
    horizontal one, see :func:`signal_state`); the ``y_i / v`` term makes that window a wave
    too when all vertical roads run the same way (e.g. one-way grid, eastbound + southbound).
    Where the grid has opposing directions (two-way roads, or one-way roads alternating
    direction) both cannot be served: the horizontal arterials keep priority and the caller
    passes ``row_distances_m = 0`` (all rows in phase) or distances measured along the
    dominant vertical direction, accepting that the opposing flows arrive off the wave.
    """
    x = np.asarray(column_distances_m, dtype=np.float64)
    y = np.asarray(row_distances_m, dtype=np.float64)
    return green_wave_offsets(y[:, None] + x[None, :], speed_mps, cycle_s, reference_offset_s)


__all__ = [
    "PAPER_FIXED_TIME_PLAN",
    "STATE_CODES",
    "STATE_NAMES",
    "Approach",
    "FixedTimePlan",
    "SignalState",
    "SignalTiming",
    "green_wave_offsets",
    "grid_green_wave_offsets",
    "signal_state",
    "state_codes",
]
