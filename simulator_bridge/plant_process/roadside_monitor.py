"""The roadside misbehaviour monitor of the plant node (:class:`RoadsideMonitor`); no zenoh.

The plant node hosts the detector (:mod:`agent.safety.misbehaviour`) because it is the roadside's
perception: its observation of every vehicle is the state it sends on ``state/<vehicle>``
(position, segment), it already receives every phase beacon (``phase/**``), and in lockstep
it knows which step each claim belongs to. Per plant step it records what it perceived;
every phase beacon it accepts is checked against the perception of the beacon's step (a beacon
that trails its command by a step is checked in the next one). A verdict becomes a
:class:`wire.MisbehaviourReport` (on a report or a clearing, and every ``repeat_steps`` while a
vehicle stays reported, so a restarted agent learns it).

``kuramoto-slots``: a vehicle rides the crest the scheduler granted it, which may lie whole
crests behind its position while its tracker falls back onto it (a later entry crest, a
re-grant), so its honest claim is the granted crest's phase ``Psi(t) - 2 pi k``, not its
position's. The plant learns that phase from the slot manager's acks (``expected_phase``): a vehicle
holding a grant on the segment it is perceived on is checked against it (its perceived
position moved by the distance between its position's phase and the granted crest's), one
without a grant there against its position.

Entry links (:mod:`simulator_bridge.plant.entry_link`): a vehicle admitted slower than the
crests rides the crest its catch-up distance behind it (its agent sets its phase back by the
lag its first state carries, ``StateMsg.entry_phase_lag_rad``), so on its entry segment its
honest claim is that crest's phase, ``theta(t_0) - lag + omega_n (t - t_0)``, not its
position's (:class:`EntryLags`, the ``entry_crest`` of the monitor), or whole waves behind it,
as many as the monitor has seen reasons for (:class:`EntryWaves`; a claim is checked against
the allowed crest nearest it):

- one: the slot check and the supervisor move a vehicle they hold (queued behind its leader
  on the entry road) one wave back, together once per segment
  (:meth:`agent.controller.kuramoto.KuramotoController.defer`);
- more after a spacing reset (eq. resetting) the monitor sees: the claim jumps back by more
  than half a wave from one step to the next while the vehicle was perceived behind a leader on
  its segment whose claim the monitor holds. The reset sets the phase to at most
  ``Psi_j - pi - eps`` with ``Psi_j`` within pi of the leader's phase ``theta_j``, and on the
  entry step the agent takes its lag off after the reset (as the in-process controller does),
  so the claim can drop no lower than ``theta_j - 2 pi - eps - lag``; the crests down to the
  one nearest that floor (and one hold more) become allowed. Measured: ``paper``, 8 vehicles,
  demand seed 1, vehicle 6 behind vehicle 3 (lag 5 pi) locks two waves behind its entry crest
  without a hold; the former "its crest or one behind" reported it.

So a frozen claim (its crest runs away at omega_n) and a claim whole waves further back than
a hold and a reset against its perceived leader allow are reported; the allowance never grows
without a perceived leader, and only up to what that leader's own claim allows.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from agent import wire
from agent.coordination.phase import TWO_PI, position_to_phase
from agent.design.network_design import Design
from agent.safety.misbehaviour import MisbehaviourDetector, MisbehaviourEvent, MisbehaviourParams
from simulator_bridge.plant.grid import Observation

__all__ = ["EntryLags", "EntryWaves", "RoadsideMonitor"]

HISTORY_STEPS = 4
"""Steps of perception kept for late beacons."""
RESIDUAL_BIN_RAD = 0.05
RESIDUAL_BINS = 128
"""Histogram of |residual| per vehicle (0 .. 6.4 rad; the last bin takes the rest)."""


class EntryLags:
    """The entry phase lags the plant hands out (``take``: popped from the entry links'
    ``take_phase_lag`` at a vehicle's first state) and the phase each lag gives an honest
    vehicle on its entry segment (``expected_phase``, module docstring); ``dsg``: the design
    the controllers run on."""

    def __init__(self, take_phase_lag: Callable[[int], float], dsg: Design) -> None:
        self._take = take_phase_lag
        self.dsg = dsg
        self._crest: dict[int, tuple[int, float, float]] = {}
        """Vehicle -> (entry segment, its crest's phase at t0, t0 [s])."""
        self._lag: dict[int, tuple[float, float]] = {}
        """Vehicle -> (t0 [s], its lag [rad])."""

    def take(self, vid: int, seg: int, s_m: float, t_s: float) -> float:
        """The lag [rad] of ``vid``, first seen on ``seg`` at ``s_m`` [m] at ``t_s`` [s] (0:
        none); its crest is remembered."""
        lag = self._take(vid)
        if lag:
            off, lam = self.dsg.offsets_rad[seg], self.dsg.wavelengths_m[seg]
            theta = float(position_to_phase(np.array([s_m]), off, lam)[0])
            self._crest[int(vid)] = (int(seg), theta - lag, float(t_s))
            self._lag[int(vid)] = (float(t_s), float(lag))
        return lag

    def lag_at(self, vid: int, t_s: float) -> float:
        """The lag [rad] its agent takes off after its step at ``t_s`` [s]: its lag at its
        first sight, else 0."""
        held = self._lag.get(int(vid))
        return held[1] if held is not None and held[0] == t_s else 0.0

    def expected_phase(self, vid: int, segment: int, t_s: float) -> float | None:
        """The crest's phase of a lagged vehicle on its entry segment (the monitor also allows
        whole waves behind it, :class:`EntryWaves`; None elsewhere, or without a lag: the check
        uses its position)."""
        held = self._crest.get(int(vid))
        if held is None:
            return None
        if held[0] != segment:
            del self._crest[int(vid)]  # a new segment: its phase follows its position again
            return None
        return held[1] + self.dsg.omega_rad_s * (t_s - held[2])


class EntryWaves:
    """How many whole waves behind its entry crest a lagged vehicle's claim may be (module
    docstring): one (a hold) until the monitor sees a spacing reset against a leader."""

    HOLDS = 1
    """Holds per segment (slot check and supervisor together)."""

    def __init__(self, eps_rad: float) -> None:
        self.eps_rad = eps_rad
        """The reset's margin epsilon [rad] (the design's)."""
        self._waves: dict[int, int] = {}

    def allowed(self, vid: int) -> int:
        """Whole waves ``vid`` may claim behind its entry crest."""
        return self._waves.get(int(vid), self.HOLDS)

    def forget(self, vid: int) -> None:
        """Off its entry segment (or gone): the next entry starts at one hold."""
        self._waves.pop(int(vid), None)

    def observe(self, vid: int, crest: float, claim: float, prev: float, lead_prev: float,
                lag_prev: float, step_rad: float) -> None:
        """The claim ``claim`` of ``vid`` at a step, its entry crest ``crest`` then, its claim
        ``prev`` of the step before, its perceived leader's claim ``lead_prev`` then, the lag it
        took off after that step ``lag_prev`` and ``step_rad`` = omega_n dt [rad]: a jump back
        (beyond the lag) by more than half a wave is a spacing reset, which may put it as low as
        ``lead_prev - 2 pi - eps - lag_prev`` (+ ``step_rad``), so every crest down to the one
        nearest that floor becomes allowed (and one hold more)."""
        if not claim < prev - lag_prev + step_rad - 0.5 * TWO_PI:
            return
        floor = lead_prev - TWO_PI - self.eps_rad - lag_prev + step_rad
        waves = int(np.floor((crest - floor + 0.5 * TWO_PI) / TWO_PI))
        if waves + self.HOLDS > self.allowed(vid):
            self._waves[int(vid)] = waves + self.HOLDS


class RoadsideMonitor:
    """Claims in, reports out, for the vehicles ``vids`` (index = plant vehicle id)."""

    def __init__(
        self, dsg: Design, vids: list[str], params: MisbehaviourParams, dt_s: float,
        sender_id: str, repeat_steps: int = 10,
        expected_phase: Callable[[int, int, float], float | None] | None = None,
        entry_crest: Callable[[int, int, float], float | None] | None = None,
        entry_lag: Callable[[int, float], float] | None = None,
    ) -> None:
        self.dsg = dsg
        self.entry_crest = entry_crest
        """``(vehicle, segment, t_s)`` -> the phase of the crest its entry lag gave it (or
        whole waves behind, :attr:`waves`; None: none; the paper's method on entry links,
        module docstring)."""
        self.entry_lag = entry_lag
        """``(vehicle, t_s)`` -> the lag its agent took off after its step at ``t_s``
        (:meth:`EntryLags.lag_at`; None: none)."""
        self.waves = EntryWaves(dsg.reset_epsilon_rad)
        """Whole waves a lagged entry may claim behind its entry crest."""
        self.expected_phase = expected_phase
        """``(vehicle, segment, t_s)`` -> the unwrapped phase its grant gives it there (None:
        no grant; ``kuramoto-slots``, module docstring)."""
        self.vids = vids
        self.index = {v: i for i, v in enumerate(vids)}
        self.params = params
        self.dt_s = dt_s
        self.detector = MisbehaviourDetector(len(vids), params, dt_s)
        self.sender_id = sender_id
        self.repeat_steps = repeat_steps
        self.epoch = wire.new_epoch()
        self._seq: dict[str, int] = {}
        self._perceived: dict[int, tuple[dict[int, int], np.ndarray, np.ndarray, float]] = {}
        self._leader: dict[int, np.ndarray] = {}
        """Step -> per row the vehicle perceived ahead on its segment (-1: none)."""
        self._claimed: dict[int, dict[int, float]] = {}
        """Step -> vehicle -> its claim (unwrapped where it was)."""
        self._last: dict[int, MisbehaviourEvent] = {}
        self.episodes: dict[str, list[dict[str, Any]]] = {}
        """Per vehicle: every report (detected and, once cleared, cleared step and time)."""
        self._hist = np.zeros((len(vids), RESIDUAL_BINS), dtype=np.int64)
        self.reports_sent = 0
        self.unchecked = 0
        """Accepted beacons whose step's perception was no longer (or not) held."""

    def perceive(self, obs: Observation, step: int, gone: set[int]) -> None:
        """Record the step's perception (vehicle -> row, segment, position); vehicles that
        left start afresh."""
        rows = {int(v): j for j, v in enumerate(obs.ids.tolist())}
        self._perceived[step] = (rows, obs.seg.copy(), obs.s_m.copy(), float(obs.t_s))
        lead = np.asarray(obs.leader, dtype=np.int64)
        ahead = (lead >= 0) & np.asarray(obs.leader_same_segment, dtype=bool)
        self._leader[step] = np.where(ahead, obs.ids[np.maximum(lead, 0)], -1)
        for old in [k for k in self._perceived if k <= step - HISTORY_STEPS]:
            del self._perceived[old]
            self._leader.pop(old, None)
            self._claimed.pop(old, None)
        for v in gone:
            self.detector.forget(v)
            self.waves.forget(v)

    def check(self, claims: list[wire.PhaseMsg]) -> list[wire.MisbehaviourReport]:
        """Check the claims (lockstep beacons); the reports to publish."""
        by_step: dict[int, dict[int, wire.PhaseMsg]] = {}
        for pm in claims:
            v = self.index.get(pm.vehicle_id)
            if pm.step is None or v is None:
                continue
            by_step.setdefault(pm.step, {})[v] = pm  # one claim per vehicle and step
        out: list[wire.MisbehaviourReport] = []
        for step in sorted(by_step):
            held = self._perceived.get(step)
            if held is None:
                self.unchecked += len(by_step[step])
                continue
            rows, seg_of, s_of, t_s = held
            vs = [v for v in by_step[step] if v in rows]
            self.unchecked += len(by_step[step]) - len(vs)
            if not vs:
                continue
            r = np.asarray([rows[v] for v in vs], dtype=np.int64)
            seg = seg_of[r]
            msgs = [by_step[step][v] for v in vs]
            self._claimed.setdefault(step, {}).update(
                (v, m.phase_rad if m.phase_unwrapped_rad is None else m.phase_unwrapped_rad)
                for v, m in zip(vs, msgs, strict=True))
            off, lam = self.dsg.offsets_rad[seg], self.dsg.wavelengths_m[seg]
            res = self.detector.check(
                step, vs, [m.phase_rad for m in msgs],
                [np.nan if m.phase_unwrapped_rad is None else m.phase_unwrapped_rad
                 for m in msgs],
                self._reference_s(step, vs, seg, s_of[r], off, lam, t_s), off, lam,
            )
            b = np.minimum((np.abs(res.residual_rad) / RESIDUAL_BIN_RAD).astype(np.int64),
                           RESIDUAL_BINS - 1)
            np.add.at(self._hist, (np.asarray(vs, dtype=np.int64), b), 1)
            for ev in res.events:
                out.append(self._report(ev, t_s))
                self._record(ev, t_s)
        return out

    def _reference_s(
        self, step: int, vs: list[int], seg: np.ndarray, s_m: np.ndarray, off: np.ndarray,
        lam: np.ndarray, t_s: float,
    ) -> np.ndarray:
        """The positions the claims of ``step`` by ``vs`` are checked against: the perceived
        ones, each moved onto the vehicle's granted crest where :attr:`expected_phase` gives one,
        or onto the allowed entry crest nearest its claim where :attr:`entry_crest` gives one
        (module docstring)."""
        if self.expected_phase is None and self.entry_crest is None:
            return s_m
        out = np.array(s_m, dtype=np.float64)
        implied = position_to_phase(out, off, lam)
        claimed = self._claimed[step]
        for j, v in enumerate(vs):
            want = None if self.expected_phase is None else self.expected_phase(
                v, int(seg[j]), t_s)
            if want is None and self.entry_crest is not None:
                crest = self.entry_crest(v, int(seg[j]), t_s)
                if crest is None:
                    self.waves.forget(v)
                else:
                    want = self._entry_reference(step, v, crest, claimed[v])
            if want is not None:
                out[j] += (want - float(implied[j])) * float(lam[j]) / TWO_PI
        return out

    def _entry_reference(self, step: int, v: int, crest: float, claim: float) -> float:
        """The allowed crest (``crest`` or whole waves behind, :class:`EntryWaves`) nearest
        the claim ``claim`` of lagged entry ``v`` at ``step``, after a reset the step shows."""
        prev, lead = self._claimed.get(step - 1, {}), self._leader.get(step - 1)
        seen = self._perceived.get(step - 1)
        step_rad = self.dsg.omega_rad_s * self.dt_s
        if seen is not None and lead is not None and v in prev and v in seen[0]:
            ahead = int(lead[seen[0][v]])
            # the leader's claim of that step (or, had it not come, of this one a step back)
            theta_j = prev.get(ahead)
            if theta_j is None and ahead in self._claimed[step]:
                theta_j = self._claimed[step][ahead] - step_rad
            if theta_j is not None:
                lag = 0.0 if self.entry_lag is None else self.entry_lag(v, seen[3])
                self.waves.observe(v, crest, claim, prev[v], theta_j, lag, step_rad)
        back = round((crest - claim) / TWO_PI)
        return crest - TWO_PI * min(max(back, 0), self.waves.allowed(v))

    def flagged(self) -> set[str]:
        """The vehicles reported now."""
        return {self.vids[i] for i in self.detector.flagged_ids().tolist()}

    def repeats(self, step: int, t_s: float) -> list[wire.MisbehaviourReport]:
        """The standing reports again, every ``repeat_steps``."""
        if step % self.repeat_steps:
            return []
        return [self._report(ev, t_s) for ev in self._last.values() if ev.flagged]

    def _record(self, ev: MisbehaviourEvent, t_s: float) -> None:
        vid = self.vids[ev.vehicle]
        self._last[ev.vehicle] = ev
        eps = self.episodes.setdefault(vid, [])
        if ev.flagged:
            eps.append({"detected_step": ev.step, "detected_t_s": round(t_s, 3),
                        "since_step": ev.since_step, "reasons": [r.value for r in ev.reasons],
                        "cleared_step": None, "cleared_t_s": None})
        elif eps:
            eps[-1].update(cleared_step=ev.step, cleared_t_s=round(t_s, 3))

    def _report(self, ev: MisbehaviourEvent, t_s: float) -> wire.MisbehaviourReport:
        vid = self.vids[ev.vehicle]
        seq = self._seq.get(vid, 0)
        self._seq[vid] = seq + 1
        self.reports_sent += 1
        return wire.MisbehaviourReport(
            sender_id=self.sender_id, epoch=self.epoch, seq=seq, stamp_ns=round(t_s * 1e9),
            vehicle_id=vid, flagged=ev.flagged, step=ev.step, t_s=t_s,
            since_step=ev.since_step, reasons=tuple(r.value for r in ev.reasons),
        )

    def _quantile(self, i: int, q: float) -> float:
        """Upper edge of the histogram bin holding the ``q`` quantile of vehicle ``i`` [rad]."""
        c = np.cumsum(self._hist[i])
        return round(float(np.searchsorted(c, q * c[-1]) + 1) * RESIDUAL_BIN_RAD, 3)

    def report(self) -> dict[str, Any]:
        """The ``misbehaviour`` block of the summary."""
        det = self.detector
        return {
            "detected": self.episodes,
            "flagged_at_end": [self.vids[i] for i in det.flagged_ids().tolist()],
            "reports_sent": self.reports_sent,
            "claims_checked": int(det.claims.sum()),
            "claims_failed": int(det.failures.sum()),
            "claims_failed_by_vehicle": {
                self.vids[i]: int(n) for i, n in enumerate(det.failures.tolist()) if n
            },
            "claims_unchecked": self.unchecked,
            "residual_abs_rad_p50_p90": {
                self.vids[i]: [self._quantile(i, 0.5), self._quantile(i, 0.9)]
                for i in range(len(self.vids)) if self._hist[i].sum()
            },
            "params": self.params.model_dump(),
        }
