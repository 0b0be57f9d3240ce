"""Settings of the minimum-jerk arrival tracker (pydantic only, so that a scenario can hold
them without importing the solver)."""

from __future__ import annotations

from typing import Literal

from pydantic import BaseModel, ConfigDict, Field, model_validator

from agent.tracker.param_rules import TrackerDerived, check_tracker_params

__all__ = ["COMFORT_TRACKER_PARAMS", "TrackerParams"]


class TrackerParams(BaseModel, TrackerDerived):
    """Configuration of the minimum-jerk arrival tracker (frozen).

    Defaults and their rationale:

    * ``v_max_mps = 15`` (54 km/h): a 50 km/h urban limit plus tolerance; ``v_min_mps = 0``:
      vehicles never reverse (``ds/dt = v >= 0``).
    * ``a`` in ``[-3, 2]`` m/s^2: comfortable service deceleration (AASHTO's 3.4 m/s^2 comfortable
      deceleration, rounded down) and the acceleration of an ordinary passenger car in town.
    * jerk in ``[-3, 3]`` m/s^3: the classic ride-comfort limit for longitudinal jerk
      (about 0.3 g/s, Hoberock 1977).
    * ``headway_m = 6``: front-to-front minimum distance to the leader, the paper's ``S``, which
      must exceed the occupied part of the wave (vehicle length plus width, about 4.5 + 1.8 m).
    * ``dt_s = 0.1``, ``horizon_s = 5``: control step and QP horizon (50 steps).
    * ``min_time_to_go_s = 0.3``: below it the six-condition boundary value problem is singular
      (coefficients grow like ``T^-3``) and the vehicle is in practice at the stop line; such
      vehicles get the explicit fallback law.
    * margins: the QP and the admissibility check of the analytic plan use bounds tightened by
      these margins so that solver tolerances never reach the true limits.
    * ``relaxed_weight_*``: quadratic penalty on the terminal error when the slot cannot be met.
      They are large against the jerk cost (a few m^2/s^5 over a manoeuvre), so the vehicle comes
      as close to its slot as the hard bounds allow.
    """

    model_config = ConfigDict(frozen=True, extra="forbid", strict=True, allow_inf_nan=False)

    v_min_mps: float = Field(default=0.0, ge=0.0, description="Minimum speed [m/s]")
    v_max_mps: float = Field(default=15.0, gt=0.0, description="Maximum speed [m/s]")
    a_min_mps2: float = Field(default=-3.0, lt=0.0, description="Minimum acceleration [m/s^2]")
    a_max_mps2: float = Field(default=2.0, gt=0.0, description="Maximum acceleration [m/s^2]")
    jerk_min_mps3: float = Field(default=-3.0, lt=0.0, description="Minimum jerk [m/s^3]")
    jerk_max_mps3: float = Field(default=3.0, gt=0.0, description="Maximum jerk [m/s^3]")
    headway_m: float = Field(default=6.0, gt=0.0, description="Front-to-front min distance S [m]")
    dt_s: float = Field(default=0.1, gt=0.0, description="Control step [s]")
    horizon_s: float = Field(default=5.0, gt=0.0, description="QP horizon [s], multiple of dt_s")
    min_time_to_go_s: float = Field(
        default=0.3, gt=0.0, description="Below this time to go [s] the tracker falls back"
    )
    tail_min_s: float = Field(
        default=1.0, gt=0.0, description="Floor of the remaining time after the horizon [s]"
    )
    tail_curvature_step: float = Field(
        default=0.2, ge=0.0, description="Relative grid step of the tail curvature (0 = exact)"
    )
    check_headway_after_arrival: bool = Field(
        default=True,
        description=(
            "Also enforce headway on the cruise part of the horizon after t + T (without it a "
            "vehicle about to cross its stop line plans to cruise at v_d into a stopped queue "
            "on the next segment)"
        ),
    )
    margin_v_mps: float = Field(default=1e-2, ge=0.0, description="Speed bound tightening [m/s]")
    margin_a_mps2: float = Field(default=1e-2, ge=0.0, description="Accel bound tightening [m/s^2]")
    margin_headway_m: float = Field(default=2e-2, ge=0.0, description="Headway tightening [m]")
    relaxed_weight_s: float = Field(default=1e3, gt=0.0, description="Terminal s penalty [1/m^2]")
    relaxed_weight_v: float = Field(default=1e3, gt=0.0, description="Terminal v penalty")
    relaxed_weight_a: float = Field(default=1e2, gt=0.0, description="Terminal a penalty")
    qp_eps_abs: float = Field(default=1e-4, gt=0.0, description="OSQP absolute tolerance")
    qp_eps_rel: float = Field(default=1e-4, gt=0.0, description="OSQP relative tolerance")
    qp_max_iter: int = Field(
        default=500, gt=0, description="OSQP iteration cap when warm-started from the last tick"
    )
    qp_max_iter_cold: int = Field(
        default=4000, gt=0, description="OSQP iteration cap from the analytic warm start"
    )
    qp_max_iter_hard: int = Field(
        default=300,
        gt=0,
        description=(
            "OSQP iteration cap of a hard-terminal attempt that the relaxed problem can replace "
            "(one needing more is, in practice, nearly infeasible; the relaxed solve takes over)"
        ),
    )
    qp_solver: Literal["osqp", "daqp"] = Field(
        default="daqp",
        description=(
            "QP backend: 'osqp' (sparse ADMM, pooled solvers, vectors-only updates) or 'daqp' "
            "(condensed jerk-only problem, dual active set: exact, several times faster)"
        ),
    )
    qp_polish: bool = Field(default=False, description="OSQP solution polishing")
    qp_check_termination: int = Field(
        default=5, gt=0, description="OSQP iterations between termination checks"
    )
    qp_adaptive_rho_interval: int = Field(
        default=25, ge=0, description="OSQP iterations between rho adaptations (0 = auto)"
    )
    qp_rho: float = Field(default=0.1, gt=0.0, description="OSQP initial ADMM step rho")
    fallback_gain_v_per_s: float = Field(
        default=0.5, gt=0.0, description="Fallback speed-tracking gain [1/s]"
    )
    fallback_gain_a_per_s: float = Field(
        default=2.0, gt=0.0, description="Fallback acceleration-tracking gain [1/s]"
    )
    fallback_time_gap_s: float = Field(
        default=1.0, ge=0.0, description="Fallback desired time gap on top of headway [s]"
    )

    @model_validator(mode="before")
    @classmethod
    def _removed_fields(cls, data: object) -> object:
        """A scenario written for the kernel switch gets a message saying it is gone, not
        pydantic's generic extra-field error."""
        if isinstance(data, dict) and "compiled_kernels" in data:
            raise ValueError(
                f"tracker.compiled_kernels = {data['compiled_kernels']!r} is no longer a setting: "
                "the numba kernels run for a fleet and numpy for one vehicle, chosen by batch "
                "size (agent.jit.compiled_for); delete the field"
            )
        return data

    @model_validator(mode="after")
    def _check_ordering(self) -> TrackerParams:
        check_tracker_params(self)
        return self


#: Comfort preset (the defaults).
COMFORT_TRACKER_PARAMS = TrackerParams()
