"""Signal Phase and Timing (SPaT) derived from the Kuramoto mean phase.

Locked vehicles sit on the beacons ``Psi + 2 pi k`` of the network mean phase ``Psi`` (paper
Sec. II.A), which advances at ``omega_n`` [rad/s]. On approach ``p`` a vehicle is at the stop
line when its phase equals the road offset ``phi_p`` and at the conflict point C when it equals
the *service phase* ``sigma_p = phi_p + 2 pi A_pC / lambda`` (Sec. II.B). A traffic light that
shows this schedule to human drivers is therefore a pure function of ``Psi``: this module turns
``(Psi, r, t_now)`` into per-signal-group states and switch times, and packs them into a message
whose fields follow the SAE J2735 / ETSI TS 103 301 (ISO TS 19091) SPaT structure.

Windowing rule
--------------
All windows are arcs of the mean phase ``Psi``, so a cycle lasts ``T = 2 pi / omega_n`` and the
light at wall time ``t`` shows the state of the arc containing ``Psi(t)``.

* Conflict-point ownership ``O_p``: the arc around ``sigma_p`` bounded by the midpoints to the
  nearest conflicting service phases behind (``2 b_p^-``) and ahead (``2 b_p^+``). With the
  servicing constraint (two crossing approaches ``pi`` apart) every group owns C for a half
  cycle, ``b^- = b^+ = pi/2``. Ownership arcs of conflicting groups never overlap.
* Display ownership ``D_p``: the same construction around the stop-line phases
  ``phi_p = sigma_p - 2 pi A_pC / lambda`` (half-widths ``d_p^-``, ``d_p^+``). Display arcs of
  conflicting groups never overlap, so no two conflicting groups are ever green/amber at the
  same instant, whatever the geometry.
* A vehicle crossing the stop line at speed ``v_d`` while ``Psi = psi`` occupies C for the
  phase interval ``psi + 2 pi A_pC/lambda +- eta`` with ``eta = pi S / lambda`` (half of the
  occupied wave portion ``S``, i.e. ``S / v_d`` seconds centred on the beacon). It clears C
  inside ``O_p`` iff ``psi`` lies in the entry arc ``[phi_p - b^- + eta, phi_p + b^+ - eta]``.
* Green + amber is the intersection of the entry arc and ``D_p``::

      start = phi_p - min(b^- - eta, d^-)        end = phi_p + min(b^+ - eta, d^+)

  amber is its last ``amber_s`` seconds, green the rest (``>= min_green_s``), red/all-red the
  rest of the cycle. Any vehicle entering on green *or amber* at ``v_d`` reaches and clears C
  before the crossing group's ownership begins. For two approaches ``pi`` apart with equal
  ``A_pC`` this gives green + amber = ``g = (lambda/2 - S)/v_d`` (the paper's safety gap),
  centred on the instant the locked vehicles cross the stop line, and an all-red of ``S / v_d``
  at each change-over. Groups without conflicts are permanently green.
* Timing uncertainty: with coherence ``r >= locked_coherence`` (or a phase error bound of 0)
  ``minEndTime = maxEndTime = likelyTime``. Otherwise a phase band ``delta`` (the given bound,
  or ``uncertainty_sigmas * sqrt(-2 ln r)``, the circular standard deviation implied by ``r``;
  capped at ``pi``) widens them to ``likely -+ delta / omega_n`` (``min`` never before now).
  Below ``min_coherence`` :func:`build_spat` returns the flashing-red failsafe instead.

The message model is :mod:`agent.wire.spat_model`, the windows and schedules
:mod:`infrastructure.spat.windows`, the message builder :mod:`infrastructure.spat.build` and the
conflicting-green
check :mod:`infrastructure.spat.check`; this module re-exports their names (``from
infrastructure.spat.signals import X``).
All functions are pure: no I/O, no clock reads, no zenoh.
"""

from __future__ import annotations

from agent.wire.spat_model import (  # noqa: F401
    AMBER,
    DSECOND_MAX,
    FAILSAFE_STATUS,
    FLASHING_RED,
    GREEN,
    MINUTE_OF_YEAR_MAX,
    MSG_COUNT_MAX,
    NORMAL_STATUS,
    PROCEED_STATES,
    RED,
    SPAT_SCHEMA_VERSION,
    STATE_BY_CODE,
    STATE_CODE_AMBER,
    STATE_CODE_GREEN,
    STATE_CODE_RED,
    STATUS_BIT_INDEX,
    TIME_MARK_LEAP_SECOND,
    TIME_MARK_MAX,
    TIME_MARK_UNKNOWN,
    TWO_PI,
    IntersectionReferenceId,
    IntersectionState,
    IntersectionStatusFlag,
    MovementEvent,
    MovementPhaseState,
    MovementState,
    SpatMessage,
    TimeChangeDetails,
    TimeMark,
    dsecond,
    flags_from_bits,
    from_time_mark,
    minute_of_year,
    next_revision,
    status_bits,
    to_time_mark,
)
from infrastructure.spat.build import (  # noqa: F401
    build_spat,
    failsafe_spat,
)
from infrastructure.spat.check import (  # noqa: F401
    ConflictFinding,
    ConflictingGreensError,
    assert_no_conflicting_greens,
    conflicting_green_pairs,
)
from infrastructure.spat.windows import (  # noqa: F401
    GroupWindow,
    IntersectionSignalSpec,
    ScheduledEvent,
    SignalGroupSpec,
    SpatTimingParams,
    derive_windows,
    group_events,
    intersection_schedule,
    phase_uncertainty_rad,
    service_phase_rad,
    state_at,
    state_codes,
    wrap_2pi,
)
