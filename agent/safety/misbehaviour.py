"""Misbehaviour detection (the idea of ETSI TS 103 759 for V2X), pure numpy, batched.

The roadside checks each vehicle's *claimed* phase (its phase beacon) against

1. **position consistency**: the phase its *perceived* position implies through the same phase
   map the vehicles use (eq. grDef inverted, ``theta = phi_p + 2 pi s / lambda_p``,
   :func:`agent.coordination.phase.position_to_phase`), with the roadside's sensing noise (Gaussian
   on the
   perceived position ``s``, seeded). The residual is ``claimed_unwrapped - implied`` when the
   claim carries its unwrapped phase (a frozen phase then drifts away without bound), else the
   wrapped difference ``wrap_pi(claimed - implied)``;
2. **kinematic plausibility**: the claimed phase rate between two consecutive claims,
   ``wrap_pi(theta_k - theta_j) / ((k - j) dt)``, within
   ``[-rate_tolerance, 2 pi v_max / lambda_p + rate_tolerance]`` (this also bounds the jump one
   step allows).

A claim *fails* if either check fails (``|residual| > phase_tolerance_rad``); it is
*consistent* if its rate passes and ``|residual| <= release_tolerance_rad`` (hysteresis: a claim
in between extends a running streak of failing claims but starts none). A vehicle whose claims
fail without a consistent one for ``detect_after_s`` (measured from the first failing claim to
the current one) is *reported*; a reported vehicle whose claims are consistent without a break
for ``clear_after_s`` is *cleared*. Steps without a claim of the vehicle neither extend nor
break a streak.

Tolerances, measured (in-process ``kuramoto`` runs of the 8-vehicle ``paper`` demand of the
development seeds 11-14, ``dt = 0.1 s``, ``lambda = 20 m``): honest claims have tracking
residuals up to 3.3 rad (a vehicle behind or ahead of its phase after a spacing reset or behind
a slow leader), above 2.75 rad for at most 5.1 s in a row, and a streak that starts above
2.75 rad and ends below 2.25 rad lasts at most 7.1 s (6.2 s with the default sensing noise);
honest phase rates span
-21.5 rad/s (spacing resets: one step) to 5.8 rad/s, against ``2 pi v_max / lambda`` = 4.4 rad/s.
Hence the defaults: 2.75 rad to fail, 2.25 rad to release, 10 s to report, a rate tolerance of
1.6 rad/s. Without the hysteresis a ``phase + pi`` liar, whose residual ``pi + e`` carries its own
tracking error ``e``, was reported only 28 s after its first beacon (``kv2x up``, 8 agents).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import StrEnum

import numpy as np
from numpy.typing import ArrayLike, NDArray
from pydantic import BaseModel, ConfigDict, Field, model_validator

from agent.coordination.phase import FloatArray, IntArray, position_to_phase, wrap_pi

__all__ = [
    "MisbehaviourDetector", "MisbehaviourEvent", "MisbehaviourParams", "Reason", "StepCheck",
]

TWO_PI = 2.0 * math.pi


class Reason(StrEnum):
    """Why a claim failed."""

    POSITION = "position"
    """The claimed phase is further than ``phase_tolerance_rad`` from the perceived one."""
    RATE = "rate"
    """The claimed phase moved faster (or further back) than a vehicle can in the time."""


_BITS = {Reason.POSITION: 1, Reason.RATE: 2}


def _reasons(mask: int) -> tuple[Reason, ...]:
    return tuple(r for r, b in _BITS.items() if mask & b)


class MisbehaviourParams(BaseModel):
    """Settings of the misbehaviour detector (see the module docstring for the measured
    defaults)."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    phase_tolerance_rad: float = Field(2.75, gt=0.0, allow_inf_nan=False)
    """A claim with |claimed - implied| phase above this fails [rad]."""
    release_tolerance_rad: float = Field(2.25, gt=0.0, allow_inf_nan=False)
    """A claim within this (and a passing rate) is consistent: it breaks a failing streak and
    counts towards clearing [rad]; at most ``phase_tolerance_rad``."""
    rate_tolerance_rad_s: float = Field(1.6, ge=0.0, allow_inf_nan=False)
    """Slack on the phase-rate band ``[0, 2 pi v_max / lambda]`` [rad/s]."""
    v_max_mps: float = Field(13.89, gt=0.0, allow_inf_nan=False)
    """Fastest speed a vehicle can drive (the tracker's ``v_max_mps``) [m/s]."""
    detect_after_s: float = Field(10.0, ge=0.0, allow_inf_nan=False)
    """Failing claims without a break for this long report the vehicle [s]."""
    clear_after_s: float = Field(4.0, ge=0.0, allow_inf_nan=False)
    """Passing claims without a break for this long clear a reported vehicle [s]."""
    sensing_noise_m: float = Field(0.5, ge=0.0, allow_inf_nan=False)
    """Standard deviation of the roadside's position measurement [m]."""
    seed: int = Field(0, ge=0)
    """Seed of the sensing noise."""

    @model_validator(mode="after")
    def _release_within_tolerance(self) -> MisbehaviourParams:
        lo, hi = self.release_tolerance_rad, self.phase_tolerance_rad
        if lo > hi:  # the hysteresis band would be empty
            raise ValueError(f"release_tolerance_rad={lo} must be at most phase_tolerance_rad={hi}")
        return self


@dataclass(frozen=True)
class MisbehaviourEvent:
    """A vehicle reported (``flagged``) or cleared at ``step``."""

    vehicle: int
    flagged: bool
    step: int
    since_step: int
    """First step of the streak that decided it (failing claims, or passing ones)."""
    reasons: tuple[Reason, ...]
    """The checks that failed during the streak (empty for a clearing)."""


@dataclass(frozen=True)
class StepCheck:
    """The checks of one batch of claims (arrays over the batch)."""

    residual_rad: FloatArray
    """Claimed minus implied phase [rad] (unwrapped where the claim was)."""
    rate_rad_s: FloatArray
    """Claimed phase rate since the vehicle's previous claim [rad/s] (NaN: first claim)."""
    failed: NDArray[np.bool_]
    events: list[MisbehaviourEvent]


class MisbehaviourDetector:
    """Per-vehicle detector state over ``n_vehicles`` vehicle indices (0..n-1)."""

    def __init__(self, n_vehicles: int, params: MisbehaviourParams, dt_s: float) -> None:
        if n_vehicles < 0 or not dt_s > 0.0:
            raise ValueError(f"n_vehicles={n_vehicles} must be >= 0 and dt_s={dt_s} > 0")
        self.params = params
        self.dt_s = float(dt_s)
        self._rng = np.random.default_rng(params.seed)
        n = n_vehicles
        self.last_theta = np.full(n, np.nan)
        self.last_step = np.full(n, -1, dtype=np.int64)
        self.bad_since = np.full(n, -1, dtype=np.int64)
        """First step of the current run of failing claims (-1: the last claim passed)."""
        self.good_since = np.full(n, -1, dtype=np.int64)
        """First step of the current run of passing claims (-1: the last claim failed)."""
        self.bad_bits = np.zeros(n, dtype=np.int64)
        self.flagged = np.zeros(n, dtype=bool)
        self.claims = np.zeros(n, dtype=np.int64)
        self.failures = np.zeros(n, dtype=np.int64)

    def forget(self, vehicle: int) -> None:
        """A vehicle left: its next claim starts afresh (a report stands until cleared)."""
        self.last_theta[vehicle] = np.nan
        self.last_step[vehicle] = -1

    def check(
        self,
        step: int,
        vehicles: ArrayLike,
        claimed_rad: ArrayLike,
        claimed_unwrapped_rad: ArrayLike,
        s_m: ArrayLike,
        offset_rad: ArrayLike,
        wavelength_m: ArrayLike,
    ) -> StepCheck:
        """Check the claims of ``step`` (one per vehicle index in ``vehicles``).

        ``claimed_rad``: the claimed phases, wrapped; ``claimed_unwrapped_rad``: the claimed
        unwrapped phases (NaN where not claimed); ``s_m``: the vehicles' true positions at the
        step (the roadside's sensing noise is added here); ``offset_rad``/``wavelength_m``: the
        offset and wavelength of the segment each vehicle is perceived on."""
        p = self.params
        idx = np.asarray(vehicles, dtype=np.int64)
        th = np.asarray(claimed_rad, dtype=np.float64)
        thu = np.asarray(claimed_unwrapped_rad, dtype=np.float64)
        lam = np.asarray(wavelength_m, dtype=np.float64)
        s = np.asarray(s_m, dtype=np.float64)
        if p.sensing_noise_m > 0.0 and idx.size:
            s = s + self._rng.normal(0.0, p.sensing_noise_m, idx.size)
        implied = position_to_phase(s, offset_rad, lam)
        residual = np.where(np.isnan(thu), wrap_pi(th - implied), thu - implied)
        pos_bad = np.abs(residual) > p.phase_tolerance_rad
        prev = self.last_step[idx]
        gap_s = (step - prev) * self.dt_s
        seen = (prev >= 0) & (prev < step)
        with np.errstate(invalid="ignore", divide="ignore"):
            rate = np.where(seen, wrap_pi(th - self.last_theta[idx]) / np.where(seen, gap_s, 1.0),
                            np.nan)
        top = TWO_PI * p.v_max_mps / lam + p.rate_tolerance_rad_s
        rate_bad = seen & ((rate < -p.rate_tolerance_rad_s) | (rate > top))
        failed = pos_bad | rate_bad
        consistent = ~rate_bad & (np.abs(residual) <= p.release_tolerance_rad)
        # a failing claim, or one short of consistent within a running failing streak
        bad = failed | ((self.bad_since[idx] >= 0) & ~consistent)
        self.last_theta[idx] = th
        self.last_step[idx] = step
        self.claims[idx] += 1
        self.failures[idx] += failed
        bits = np.where(pos_bad, _BITS[Reason.POSITION], 0) | np.where(
            rate_bad, _BITS[Reason.RATE], 0)
        # streaks: a failing claim opens (or extends) the failing run; only a consistent claim
        # ends it, and any other ends the consistent run
        start_bad = bad & (self.bad_since[idx] < 0)
        self.bad_since[idx[start_bad]] = step
        self.bad_bits[idx[start_bad]] = 0
        self.bad_bits[idx[bad]] |= bits[bad]
        self.good_since[idx[~consistent]] = -1
        start_good = consistent & (self.good_since[idx] < 0)
        self.good_since[idx[start_good]] = step
        self.bad_since[idx[~bad]] = -1
        events: list[MisbehaviourEvent] = []
        # half a step of slack: (k - k0) dt is a float multiple of dt
        eps = 0.5 * self.dt_s
        bad_for = np.where(self.bad_since[idx] >= 0, (step - self.bad_since[idx]) * self.dt_s, -1.0)
        good_for = np.where(self.good_since[idx] >= 0, (step - self.good_since[idx]) * self.dt_s,
                            -1.0)
        report = ~self.flagged[idx] & bad & (bad_for >= p.detect_after_s - eps)
        clear = self.flagged[idx] & consistent & (good_for >= p.clear_after_s - eps)
        for j in np.flatnonzero(report).tolist():
            v = int(idx[j])
            self.flagged[v] = True
            events.append(MisbehaviourEvent(v, True, step, int(self.bad_since[v]),
                                            _reasons(int(self.bad_bits[v]))))
        for j in np.flatnonzero(clear).tolist():
            v = int(idx[j])
            self.flagged[v] = False
            events.append(MisbehaviourEvent(v, False, step, int(self.good_since[v]), ()))
        return StepCheck(residual, rate, failed, events)

    def flagged_ids(self) -> IntArray:
        """Indices of the vehicles reported now."""
        return np.flatnonzero(self.flagged).astype(np.int64)
