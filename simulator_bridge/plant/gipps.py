"""Gipps (1981) car-following model for the human-driven, signal-controlled baseline.

Reference: P.G. Gipps (1981), "A behavioural car-following model for computer simulation",
Transportation Research Part B 15(2):105-111, doi:10.1016/0191-2615(81)90037-0. The paper's
baseline uses "a modified Gipps model as implemented in Aimsun"; this module implements the
original model (Aimsun's modifications are not public in closed form).

Speed update over one reaction time ``tau`` (Gipps 1981, with ``b_n, b_hat < 0``):

    v_n(t+tau) = min{ v_n + 2.5 a_n tau (1 - v_n/V_n) sqrt(0.025 + v_n/V_n),
                      b_n tau + sqrt( b_n^2 tau^2
                                      - b_n [ 2 (x_{n-1} - s_{n-1} - x_n) - v_n tau
                                              - v_{n-1}^2 / b_hat ] ) }

where ``x`` are front-bumper positions and ``s_{n-1}`` is the leader's effective size
(physical length plus the margin the follower will not intrude into even at rest). Here the
caller passes the bumper-to-bumper gap ``gap_m = x_{n-1} - L_{n-1} - x_n``, so
``x_{n-1} - s_{n-1} - x_n = gap_m - min_gap_m`` (homogeneous fleet: the margin is the
follower's ``min_gap_m``). The model is safe when positions advance with the trapezoidal rule
``x(t+tau) = x(t) + tau (v(t) + v(t+tau)) / 2`` (:func:`advance_position_m`), the update
interval equals ``tau``, and the leader never brakes harder than ``b_hat``.

Everything is vectorised over vehicles: ``v``, ``gap_m`` and ``v_leader`` broadcast together
(shape ``(N,)``). Parameters are scalars shared by the batch, except the desired speed ``V_n``,
which may be given per vehicle (``desired_speed_mps``): a population of drivers at the road's
speed limit times a per-driver factor (:func:`driver_speed_factors`).

Per-driver speed factors: ``V_n = speed_limit * f_n`` with ``f_n ~ N(1, 0.1^2)`` clipped to
``[0.8, 1.2]``. SUMO's default vehicle-type ``speedFactor`` distribution is ``normc(1, 0.1, 0.2,
2)`` (mean 1, deviation 0.1; SUMO docs, "Definition of Vehicles, Vehicle Types, and Routes",
speed distributions); Aimsun draws its "speed acceptance" per driver the same way. The tighter
clip [0.8, 1.2] keeps every driver within 20 % of the limit. The factors are drawn from the
demand seed on their own stream (:data:`SPEED_FACTOR_STREAM`), so arrivals and routes, drawn
from the plain seed, are unchanged.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike
from pydantic import BaseModel, ConfigDict, Field

from agent.arrays import BoolArray, FloatArray
from agent.scenario.model import Scenario


class GippsParams(BaseModel):
    """Driver/vehicle parameters of the Gipps model (signs as in Gipps 1981)."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    max_accel_mps2: float = Field(gt=0.0, description="a_n, maximum desired acceleration.")
    max_braking_mps2: float = Field(
        lt=0.0, description="b_n < 0, most severe braking the driver wishes to undertake."
    )
    leader_braking_estimate_mps2: float = Field(
        lt=0.0, description="b_hat < 0, driver's estimate of the leader's most severe braking."
    )
    desired_speed_mps: float = Field(gt=0.0, description="V_n, desired (free-flow) speed.")
    reaction_time_s: float = Field(
        gt=0.0, description="tau, reaction time = update interval of the model [s]."
    )
    vehicle_length_m: float = Field(gt=0.0, description="Physical vehicle length [m].")
    min_gap_m: float = Field(
        ge=0.0, description="Margin not intruded into at rest [m]; s = length + min gap."
    )
    amber_braking_mps2: float = Field(
        lt=0.0, description="Comfortable deceleration (< 0) for the stop-or-go decision at amber."
    )

    @property
    def effective_size_m(self) -> float:
        """Gipps' effective size ``s = vehicle_length_m + min_gap_m`` [m]."""
        return self.vehicle_length_m + self.min_gap_m

    def with_desired_speed(self, desired_speed_mps: float) -> GippsParams:
        """Return a validated copy with another desired speed ``V_n`` [m/s] (e.g. the road's)."""
        return GippsParams.model_validate(
            {**self.model_dump(), "desired_speed_mps": desired_speed_mps}
        )


GIPPS_1981 = GippsParams(
    max_accel_mps2=1.7,
    max_braking_mps2=-3.4,
    leader_braking_estimate_mps2=-3.2,
    desired_speed_mps=20.0,
    reaction_time_s=2.0 / 3.0,
    vehicle_length_m=4.0,
    min_gap_m=2.5,
    amber_braking_mps2=-3.0,
)
"""Mean driver of Gipps' (1981) own simulation experiments.

Gipps drew a_n ~ N(1.7, 0.3^2) m/s^2, set b_n = -2 a_n, V_n ~ N(20.0, 3.2^2) m/s,
s_{n-1} ~ N(6.5, 0.3^2) m, tau = 2/3 s and b_hat = min(-3.0, (b_n - 3.0) / 2); this preset
takes the means: a_n = 1.7, b_n = -3.4, b_hat = min(-3.0, -3.2) = -3.2, V_n = 20 m/s,
tau = 2/3 s, s = 6.5 m. The split of s into a 4.0 m body (typical B-segment car length) and
a 2.5 m margin is an assumption (only the sum enters car following). For the urban grid use
:meth:`GippsParams.with_desired_speed` with the road's desired speed.

``amber_braking_mps2 = -3.0``: the comfortable deceleration of about 10 ft/s^2 (3.0 m/s^2)
used by the Institute of Transportation Engineers' kinematic formula for the yellow change
interval (e.g. ITE Recommended Practice "Guidelines for Determining Traffic Signal Change
and Clearance Intervals").
"""


#: Standard deviation of the per-driver speed factor (SUMO's default speedDev).
SPEED_FACTOR_SD = 0.1
#: The speed factor is clipped to this range.
SPEED_FACTOR_CLIP = (0.8, 1.2)
#: Spawn key of the speed-factor stream of the demand seed (arrivals/routes use the plain seed).
SPEED_FACTOR_STREAM = 0x5F


def driver_speed_factors(seed: int, n: int) -> FloatArray:
    """Per-driver speed factors ``f_n ~ N(1, 0.1^2)`` clipped to [0.8, 1.2], shape ``(n,)``.

    Drawn from ``SeedSequence(seed, spawn_key=(SPEED_FACTOR_STREAM,))``: the same demand seed
    gives the same factors, independent of the arrival and route draws. Vehicle ``k`` (entry
    order) gets ``f[k]``; the first ``n`` factors do not depend on ``n``.
    """
    if n < 0:
        raise ValueError(f"n must be >= 0, got {n}")
    rng = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(SPEED_FACTOR_STREAM,)))
    lo, hi = SPEED_FACTOR_CLIP
    return np.clip(rng.normal(1.0, SPEED_FACTOR_SD, size=n), lo, hi)


def _as_float(x: ArrayLike) -> FloatArray:
    return np.asarray(x, dtype=np.float64)


def free_flow_speed_mps(
    speed_mps: ArrayLike, params: GippsParams, desired_speed_mps: ArrayLike | None = None
) -> FloatArray:
    """Gipps' free-flow (acceleration) term ``v + 2.5 a tau (1 - v/V) sqrt(0.025 + v/V)``.

    Speeds in [m/s]; negative speeds are treated as 0. Monotone and never exceeding ``V_n``
    for ``2.5 a_n tau < V_n`` (true for any realistic driver). ``desired_speed_mps``: per-vehicle
    ``V_n`` [m/s] (broadcast with ``speed_mps``) instead of ``params.desired_speed_mps``.
    """
    v = np.maximum(_as_float(speed_mps), 0.0)
    v_des = params.desired_speed_mps if desired_speed_mps is None else _as_float(desired_speed_mps)
    ratio = v / v_des
    return v + 2.5 * params.max_accel_mps2 * params.reaction_time_s * (1.0 - ratio) * np.sqrt(
        0.025 + ratio
    )


def safe_speed_mps(
    speed_mps: ArrayLike,
    gap_m: ArrayLike,
    leader_speed_mps: ArrayLike,
    params: GippsParams,
) -> FloatArray:
    """Gipps' safe-braking term [m/s] for a bumper-to-bumper ``gap_m`` [m] to the leader.

    ``+inf`` where there is no leader (``gap_m = +inf``, whatever ``leader_speed_mps``); 0 where
    the radicand is negative or any input is NaN (stop: no safe speed exists).
    """
    v = np.maximum(_as_float(speed_mps), 0.0)
    gap = _as_float(gap_m)
    v_lead = np.maximum(_as_float(leader_speed_mps), 0.0)
    b = params.max_braking_mps2
    b_hat = params.leader_braking_estimate_mps2
    tau = params.reaction_time_s
    no_leader = np.isposinf(gap)
    with np.errstate(invalid="ignore"):
        spacing = np.where(no_leader, 0.0, gap - params.min_gap_m)
        lead = np.where(no_leader, 0.0, v_lead)
        radicand = b * b * tau * tau - b * (2.0 * spacing - v * tau - lead * lead / b_hat)
        ok = radicand >= 0.0  # False for NaN too
        root = np.sqrt(np.where(ok, radicand, 0.0))
    safe = np.where(ok, np.maximum(b * tau + root, 0.0), 0.0)
    return np.where(no_leader, np.inf, safe)


def gipps_speed(
    speed_mps: ArrayLike,
    gap_m: ArrayLike,
    leader_speed_mps: ArrayLike,
    params: GippsParams,
    desired_speed_mps: ArrayLike | None = None,
) -> FloatArray:
    """Speed after one reaction time ``tau`` [m/s]: ``max(0, min(free-flow, safe))``.

    ``speed_mps`` [m/s] own speeds, ``gap_m`` [m] bumper-to-bumper gaps to the leaders
    (``np.inf`` for no leader), ``leader_speed_mps`` [m/s] leader speeds (ignored, may be NaN,
    where there is no leader), ``desired_speed_mps`` [m/s] optional per-vehicle ``V_n``. All
    broadcast together, typically shape ``(N,)``.
    """
    free = free_flow_speed_mps(speed_mps, params, desired_speed_mps)
    safe = safe_speed_mps(speed_mps, gap_m, leader_speed_mps, params)
    return np.maximum(np.minimum(free, safe), 0.0)


def stop_line_speed(
    speed_mps: ArrayLike,
    distance_to_stop_m: ArrayLike,
    params: GippsParams,
    desired_speed_mps: ArrayLike | None = None,
) -> FloatArray:
    """Speed after ``tau`` [m/s] for a driver stopping at a stop line (red, or amber-stop).

    The line is a stationary virtual leader (speed 0) of zero length and the margin
    ``min_gap_m`` is waived, so the front bumper comes to rest at the line
    (``distance_to_stop_m`` [m], front bumper to line, >= 0 before it) instead of
    ``min_gap_m`` short of it. Combine with a real leader by ``np.minimum`` with
    :func:`gipps_speed`; pass ``np.inf`` where the light does not stop the vehicle.
    ``desired_speed_mps``: optional per-vehicle ``V_n`` [m/s].
    """
    gap, lead = stop_line_leader(distance_to_stop_m, params)
    return gipps_speed(speed_mps, gap, lead, params, desired_speed_mps)


def stop_line_leader(
    distance_to_stop_m: ArrayLike, params: GippsParams
) -> tuple[FloatArray, FloatArray]:
    """The stop line as :func:`gipps_speed`'s leader (:func:`stop_line_speed`): the gap [m]
    ``distance + min_gap_m`` (the margin waived) and the speed 0 [m/s], so that one
    :func:`gipps_speed` call can serve drivers and stop lines together, row by row."""
    d = _as_float(distance_to_stop_m)
    return d + params.min_gap_m, np.zeros_like(d)


def advance_position_m(
    position_m: ArrayLike, speed_mps: ArrayLike, next_speed_mps: ArrayLike, dt_s: float
) -> FloatArray:
    """Trapezoidal position update ``x + dt (v + v_next) / 2`` [m], as Gipps' derivation assumes."""
    return _as_float(position_m) + dt_s * 0.5 * (_as_float(speed_mps) + _as_float(next_speed_mps))


def must_stop_for_amber(
    distance_to_stop_m: ArrayLike,
    speed_mps: ArrayLike,
    time_left_s: ArrayLike,
    params: GippsParams,
) -> BoolArray:
    """Stop-or-go decision of a driver facing an amber light, vectorised.

    The driver stops unless it cannot stop comfortably or it can clear in the remaining amber:

    - *can stop comfortably*: the constant deceleration needed to stop at the line,
      ``v^2 / (2 d)``, is at most ``|amber_braking_mps2|``;
    - *can clear*: at its current speed the front bumper reaches the stop line before the
      amber ends, ``d <= v * time_left_s`` (permissive amber rule: entering on amber is legal
      and the all-red interval covers crossing the junction).

    ``must_stop = can_stop_comfortably and not can_clear``. ``distance_to_stop_m`` [m] from
    the front bumper to the line (<= 0: already at/over the line, never stops),
    ``speed_mps`` [m/s], ``time_left_s`` [s] of amber. Evaluate once per vehicle at the
    first step it sees amber and latch the result: re-evaluating while braking can flip a
    slow vehicle near the line to "go".
    """
    d = _as_float(distance_to_stop_m)
    v = np.maximum(_as_float(speed_mps), 0.0)
    t_left = np.maximum(_as_float(time_left_s), 0.0)
    before_line = d > 0.0
    safe_d = np.where(before_line, d, 1.0)
    needed_decel = v * v / (2.0 * safe_d)
    can_stop = before_line & (needed_decel <= -params.amber_braking_mps2)
    can_clear = d <= v * t_left
    result: BoolArray = can_stop & ~can_clear
    return result


__all__ = [
    "GIPPS_1981",
    "SPEED_FACTOR_CLIP",
    "SPEED_FACTOR_SD",
    "SPEED_FACTOR_STREAM",
    "driver_speed_factors",
    "GippsParams",
    "advance_position_m",
    "free_flow_speed_mps",
    "gipps_speed",
    "must_stop_for_amber",
    "safe_speed_mps",
    "stop_line_leader",
    "stop_line_speed",
]


def human_gipps(scenario: Scenario) -> GippsParams:
    """Gipps (1981) mean driver with the scenario's body length."""
    return GIPPS_1981.model_copy(update={"vehicle_length_m": scenario.vehicle.length_m})


def desired_speeds_mps(scenario: Scenario, n: int) -> np.ndarray:
    """``V_n`` [m/s] of the ``n`` demand vehicles: speed limit times the per-driver factor."""
    return scenario.speed_limit_mps * driver_speed_factors(scenario.demand.seed, n)
