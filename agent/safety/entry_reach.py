"""How early a vehicle can reach its first stop line (pure): the first crest the scheduler of
``--controller kuramoto-slots`` offers the head of an entry (issue 22's entry delay).

On the half-wave clock the crests move at the design speed ``v_d``, and the head of an entry
link is handed over at the crests' speed. Offered the crest at (or just ahead of) its position,
it drives its whole entry segment at ``v_d``: on paper-safe 200 m at 10.35 m/s instead of the
13.89 m/s limit, 5.2-5.6 s of the mean entry delay on the calibration seeds
(``bench/decompose_wave_slots.py``, docs/results/wave_slots.md). Offered instead the first crest
it can reach driving faster (:func:`reach_time_s`: speeding up to a cruise speed at a
comfortable acceleration, braking back to ``v_d`` by its stop line at the same rate), the
vehicle's tracker catches that crest on the segment and crosses on it at ``v_d``: the crossing
itself, and so the gap ``g`` to every conflicting crest, is that of any other crest.
"""

from __future__ import annotations

import math


def reach_time_s(
    dist_m: float, v_from_mps: float, v_to_mps: float, v_cruise_mps: float, accel_mps2: float
) -> float:
    """Least time [s] to drive ``dist_m`` starting at ``v_from_mps`` and ending at
    ``v_to_mps``, at most ``v_cruise_mps``, speeding up and braking at ``accel_mps2``: a
    trapezoid (up, cruise, down), or a triangle peaking below ``v_cruise_mps`` when the
    distance is short. Both end speeds must lie in ``[0, v_cruise_mps]`` and the distance must
    allow the change from one to the other at ``accel_mps2``.

    Example: 200 m from 10 m/s back to 10 m/s at 12 m/s, 1 m/s^2: 2 s up and 2 s down over 22 m
    each, 156 m of cruise in 13 s, so 17 s (20 s at a constant 10 m/s)."""
    d, v0, v1, vc, a = (float(x) for x in (dist_m, v_from_mps, v_to_mps, v_cruise_mps,
                                           accel_mps2))
    if not (a > 0.0 and math.isfinite(a)):
        raise ValueError(f"accel_mps2 must be > 0, got {accel_mps2!r}")
    if not (vc > 0.0 and math.isfinite(vc)):
        raise ValueError(f"v_cruise_mps must be > 0, got {v_cruise_mps!r}")
    for name, v in (("v_from_mps", v0), ("v_to_mps", v1)):
        if not 0.0 <= v <= vc:
            raise ValueError(f"{name} must be in [0, v_cruise_mps = {vc}], got {v!r}")
    if not (d >= 0.0 and math.isfinite(d)):
        raise ValueError(f"dist_m must be >= 0, got {dist_m!r}")
    if abs(v1 * v1 - v0 * v0) > 2.0 * a * d + 1e-9:
        raise ValueError(
            f"dist_m = {d} is too short to go from {v0} to {v1} m/s at {a} m/s^2 "
            f"(needs {abs(v1 * v1 - v0 * v0) / (2.0 * a):.3f} m)")
    if d == 0.0:
        return 0.0
    # the peak of the triangle: up from v0 and down to v1 over d exactly
    v_peak = min(vc, math.sqrt(max(a * d + 0.5 * (v0 * v0 + v1 * v1), 0.0)))
    d_up = (v_peak * v_peak - v0 * v0) / (2.0 * a)
    d_down = (v_peak * v_peak - v1 * v1) / (2.0 * a)
    cruise = max(d - d_up - d_down, 0.0)
    return (v_peak - v0) / a + (v_peak - v1) / a + cruise / v_peak


__all__ = ["reach_time_s"]
