"""The grants a roadside SPaT broadcaster hears on the wire (pure, no zenoh): what
:class:`~infrastructure.spat.grant_build.GrantSpatBroadcaster` needs under ``kv2x up
--controller kuramoto-slots``, where the roadside half-wave slot manager
(``kv2x wave-slots``, :mod:`infrastructure.slots.wave_node`) sends every vehicle its whole
sequence as a :class:`~agent.wire.slot_msgs.SlotGrantMsg` (hops name segments,
``node = lane = segment``; slots are crest counts of the half-wave clock; the manager's
unwrapped mean phase ``clock_psi_rad`` at ``clock_t_s``).

:class:`GrantLedger` keeps each vehicle's newest grant (by ``grant_id``; a re-grant replaces the
sequence), drops it on a :class:`~agent.wire.slot_msgs.SlotRevokeMsg` of that grant, and forgets
a grant whose last box instant lies more than ``keep_s`` in the past (the plant node sends no
message when a vehicle leaves). The clock is the newest one heard, advanced at the half-wave
``omega_h``. The box instant of a slot is the scheduler's rule
(:meth:`~agent.safety.wave_slot_reservation.WaveSlotReservation.instant`):
``round(offset / 2 pi + slot)`` on the half-wave offsets.

What is not here: the Zenoh subscription of ``kv2x/<net>/slot_grant/<plant>/*`` and
``slot_revoke/<plant>/*`` (``kv2x spat --controller kuramoto-slots``,
:mod:`infrastructure.spat.grant_feed`); grants of the roadside slot managers
(:mod:`infrastructure.slots`), whose nodes and slots count differently (a box index, and ``pi``
steps of the full clock).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from agent.coordination.phase import TWO_PI
from agent.design.network import Network
from agent.safety.wave_clock import box_instant
from agent.wire.slot_msgs import SlotGrantMsg, SlotRevokeMsg
from infrastructure.spat.grant_windows import BoxClock
from infrastructure.spat.slot_grants import clocks_at, group_lags, held_from_sequences

__all__ = ["GrantLedger"]


@dataclass(frozen=True)
class _Held:
    grant_id: int
    seq: tuple[tuple[int, int], ...]
    last_box_psi_rad: float  # the unwrapped half-wave phase at its last box instant


class GrantLedger:
    """The newest grant of every vehicle and the newest clock (module docstring)."""

    def __init__(self, network: Network, offsets_rad: np.ndarray, omega_rad_s: float,
                 *, keep_s: float = 60.0) -> None:
        if not (math.isfinite(omega_rad_s) and omega_rad_s > 0):
            raise ValueError(f"omega_rad_s must be finite and > 0, got {omega_rad_s!r}")
        if not keep_s > 0:
            raise ValueError(f"keep_s must be > 0, got {keep_s!r}")
        self.network = network
        self.offsets_rad = np.asarray(offsets_rad, dtype=np.float64)
        self.omega_rad_s = float(omega_rad_s)
        self.keep_s = float(keep_s)
        self._lags = group_lags(network, self.offsets_rad)
        self._grants: dict[str, _Held] = {}
        self._clock: tuple[float, float] | None = None  # (t_s, unwrapped psi)
        self.counts = dict.fromkeys(("grants", "stale", "revoked", "refused", "forgotten"), 0)

    def instant(self, segment: int, slot: int) -> int:
        """The box instant of ``slot`` on ``segment``."""
        return box_instant(float(self.offsets_rad[segment]), slot)

    def take(self, msg: SlotGrantMsg) -> bool:
        """Keep ``msg`` if it is the vehicle's newest grant and names segments of the network
        (a bad one is counted in ``refused``, never raised)."""
        old = self._grants.get(msg.vehicle_id)
        if old is not None and msg.grant_id <= old.grant_id:
            self.counts["stale"] += 1
            return False
        n_seg = len(self.network.segments)
        if any(h.node != h.lane or not 0 <= h.lane < n_seg for h in msg.hops):
            self.counts["refused"] += 1
            return False
        seq = tuple((h.lane, int(k)) for h, k in zip(msg.hops, msg.slots, strict=True))
        boxes = [self.instant(s, k) for s, k in seq if self.network.segments[s].downstream >= 0]
        last = TWO_PI * max(boxes) if boxes else -math.inf
        self._grants[msg.vehicle_id] = _Held(msg.grant_id, seq, last)
        if msg.clock_t_s is not None and msg.clock_psi_rad is not None and (
            self._clock is None or msg.clock_t_s >= self._clock[0]
        ):
            self._clock = (float(msg.clock_t_s), float(msg.clock_psi_rad))
        self.counts["grants"] += 1
        return True

    def revoke(self, msg: SlotRevokeMsg) -> bool:
        """Drop the vehicle's grant if ``msg`` revokes that one."""
        old = self._grants.get(msg.vehicle_id)
        if old is None or old.grant_id != msg.grant_id:
            return False
        del self._grants[msg.vehicle_id]
        self.counts["revoked"] += 1
        return True

    def psi_at(self, t_s: float) -> float | None:
        """The unwrapped half-wave mean phase at ``t_s`` (None before a clock was heard)."""
        if self._clock is None:
            return None
        return self._clock[1] + self.omega_rad_s * (t_s - self._clock[0])

    def held(self, now_s: float) -> dict[str, dict[int, int]]:
        """Per intersection id, instant -> signal group of the grants kept at ``now_s``."""
        psi = self.psi_at(now_s)
        if psi is not None:
            horizon = psi - self.omega_rad_s * self.keep_s
            for vid in [v for v, g in self._grants.items() if g.last_box_psi_rad < horizon]:
                del self._grants[vid]
                self.counts["forgotten"] += 1
        return held_from_sequences(
            self.network, ((v, g.seq) for v, g in self._grants.items()), self.instant
        )

    def clocks(self, now_s: float) -> dict[str, BoxClock]:
        """Per intersection id, the clock at ``now_s`` (empty before one was heard)."""
        return clocks_at(self.psi_at(now_s), now_s, self.omega_rad_s, self._lags)
