"""Entry metering: admit a vehicle into the coordinated network only into a wave (pure numpy).

Without it the bundled plant admits arrivals as soon as the entry road has room, and the spacing
reset then gives a burst of arrivals waves far behind their physical positions: the vehicles
crawl in a platoon on the entry road, and those at its head reach the first stop line slowly and
off their slot (a crossing conflict or a merge collision waiting to happen). With the meter a
vehicle enters only when a wave crest passes the entry point, at the design speed, so it starts
in its slot; arrivals beyond one per wave wait outside the network, where the plant counts their
wait in the travel time (delay) and their idle fuel, like a ramp meter's queue.

A vehicle at position ``s`` of segment ``p`` is on a crest when its phase
``phi_p + 2 pi s / lambda_p`` equals the mean phase ``Psi`` modulo ``2 pi``. ``Psi`` turns at the
natural frequency ``omega_n`` (identical oscillators), so between two controller steps it is
predicted as ``Psi(t0) + omega_n (t - t0)``.

Measured (``supervisor.entry_metering = true``, ``kv2x simulate --seeds 5``, seeds 1-5): on
``paper-safe`` the entry roads no longer carry crawling platoons, but the network still congests
at the merges of right turns into occupied waves: collisions 0/2/1/1/3, conflicts 2/13/6/1/29
per seed (without the meter 0/0/0/0/3 and 2/8/5/9/12); on ``paper`` no change in safety (0/0/0,
minimum conflict gap 0.18 s on average either way) and delay 32.2 s/km instead of 29.8. It is
therefore off by default, and applied only in-process (the plant node of ``kv2x up`` admits on
arrival, as without it).
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from agent.coordination.phase import position_to_phase, wrap_pi


class EntryMeter:
    """Crest check at the entry points of one design.

    ``offsets_rad`` and ``wavelengths_m`` are per segment; ``dt_s`` is the plant's step, so a
    crest is taken when it passes the entry within the half step either side of now (one
    admission per wave and entry).
    """

    def __init__(
        self,
        offsets_rad: NDArray[np.float64],
        wavelengths_m: NDArray[np.float64],
        entry_position_m: dict[int, float],
        omega_rad_s: float,
        dt_s: float,
    ) -> None:
        if not (math.isfinite(omega_rad_s) and omega_rad_s > 0):
            raise ValueError(f"omega_rad_s must be finite and > 0, got {omega_rad_s!r}")
        if not (math.isfinite(dt_s) and dt_s > 0):
            raise ValueError(f"dt_s must be finite and > 0, got {dt_s!r}")
        if omega_rad_s * dt_s >= math.pi:
            raise ValueError(
                f"omega_rad_s * dt_s = {omega_rad_s * dt_s:.3f} rad must be < pi "
                "(the meter would see a crest every step)"
            )
        self.omega_rad_s = omega_rad_s
        self.dt_s = dt_s
        self._crest_phase = {
            int(seg): float(position_to_phase(s, offsets_rad[seg], wavelengths_m[seg]))
            for seg, s in entry_position_m.items()
        }
        self._psi: float | None = None
        self._t_psi = 0.0
        #: Entry-steps at which a waiting vehicle was refused (no crest passing).
        self.closed_entry_steps = 0

    def observe(self, t_s: float, psi_rad: float) -> None:
        """The mean phase the controller used at time ``t_s`` (ignored if not finite)."""
        if math.isfinite(psi_rad):
            self._psi = float(psi_rad)
            self._t_psi = float(t_s)

    def open(self, entry_seg: int, t_s: float) -> bool:
        """Whether a vehicle may enter ``entry_seg`` at ``t_s``: a crest passes its entry point
        within half a step of now (always, before the controller has seen any vehicle)."""
        if self._psi is None:
            return True
        psi = self._psi + self.omega_rad_s * (t_s - self._t_psi)
        x = float(wrap_pi(psi - self._crest_phase[int(entry_seg)]))
        half = 0.5 * self.omega_rad_s * self.dt_s
        ok = -half <= x < half
        if not ok:
            self.closed_entry_steps += 1
        return ok


def entry_meter(
    offsets_rad: NDArray[np.float64],
    wavelengths_m: NDArray[np.float64],
    segment_length_m: NDArray[np.float64],
    entries: list[int],
    omega_rad_s: float,
    dt_s: float,
) -> EntryMeter:
    """The meter of a network whose entry segments ``entries`` start at ``-length`` (the
    bundled plant's frame: 0 at the stop line)."""
    start = {int(e): -float(segment_length_m[e]) for e in entries}
    return EntryMeter(offsets_rad, wavelengths_m, start, omega_rad_s, dt_s)


__all__ = ["EntryMeter", "entry_meter"]
