"""The plant's roadside misbehaviour monitor (no zenoh). Under ``kuramoto-slots`` a vehicle riding
a crest granted behind its position claims that crest honestly; checked against its grant, it is
not reported, while a claim half a wave off its grant is. Under ``kuramoto`` with entry links a
lagged entry is checked against its entry crest, one hold behind it, or the crests a spacing
reset against the leader it is perceived behind can put it on; a frozen claim and whole waves
more are reported."""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
import pytest

from agent import wire
from agent.coordination.phase import TWO_PI, position_to_phase
from agent.design.network_design import design
from agent.safety.misbehaviour import MisbehaviourParams
from agent.scenario.model import PAPER, PAPER_SAFE
from simulator_bridge.plant_process.roadside_monitor import RoadsideMonitor
from simulator_bridge.runs.kuramoto_episode import wave_slot_design
from tests.hand_built import ObservationStub

DT = 0.1
STEPS = 160
"""16 s: beyond the detector's 10 s of failing claims."""


def _run(expected: bool, lie_rad: float) -> RoadsideMonitor:
    """One vehicle at the design speed on an entry segment of paper-safe's half-wave clock,
    its granted crest one crest behind its position; it claims the granted crest plus
    ``lie_rad``; the monitor knows the grant (``expected``) or not."""
    clock = wave_slot_design(PAPER_SAFE, design(PAPER_SAFE))
    seg = int(clock.network.entries[0])
    off, lam = float(clock.offsets_rad[seg]), float(clock.wavelengths_m[seg])
    v = clock.speed_mps
    s0 = -clock.network.segments[seg].length_m + 1.0
    granted = lambda t: float(position_to_phase(np.array([s0 + v * t]), off, lam)[0]) - TWO_PI  # noqa: E731
    mon = RoadsideMonitor(
        clock, ["0"], MisbehaviourParams(v_max_mps=15.0, sensing_noise_m=0.0), DT, "plant",
        expected_phase=(lambda vid, sg, t: granted(t) if (vid, sg) == (0, seg) else None)
        if expected else None,
    )
    for k in range(STEPS):
        t = k * DT
        obs = ObservationStub(t, np.array([0]), np.array([seg]), np.array([s0 + v * t]))
        mon.perceive(obs, k, set())  # type: ignore[arg-type]
        th = granted(t) + lie_rad
        mon.check([wire.PhaseMsg(
            sender_id="0", epoch=1, seq=k, stamp_ns=round(t * 1e9), vehicle_id="0",
            intersection_id="x", segment_id=clock.network.segments[seg].id,
            phase_rad=th % TWO_PI, omega_rad_s=clock.omega_rad_s, speed_mps=v,
            s_m=s0 + v * t, step=k, phase_unwrapped_rad=th,
        )])
    return mon


def test_a_vehicle_on_its_granted_crest_is_not_reported() -> None:
    assert _run(expected=False, lie_rad=0.0).flagged() == {"0"}  # against its position: a crest off
    mon = _run(expected=True, lie_rad=0.0)
    assert mon.flagged() == set() and mon.report()["claims_failed"] == 0


def test_a_claim_off_its_grant_is_reported() -> None:
    mon = _run(expected=True, lie_rad=math.pi)
    assert mon.flagged() == {"0"}
    assert mon.report()["detected"]["0"][0]["reasons"] == ["position"]


# --- the paper's method on entry links: a lagged entry checked against its entry crest ---------
# The case measured in the in-memory lockstep of ``kv2x up`` (paper, 8 vehicles, demand seed 1,
# vehicle 6 behind vehicle 3 on one entry segment): the leader, admitted 5 pi behind its
# position, claims its crest; the follower's first claim is its position's phase P0 (8.82 rad
# ahead of its leader's claim), its entry lag is 15.108 rad, and its agent's spacing reset
# (eq. resetting, against the leader's phase) runs before the lag is taken off, so its phase
# drops to its leader's less pi less the lag and locks on the crest two waves behind its entry
# crest: an honest claim 2 waves behind, without any hold.
THETA_L0 = -70.618
P0 = THETA_L0 + 8.819
LAG = 15.108
ENTRY_STEPS = 200
"""20 s on the entry segment: beyond the detector's 10 s of failing claims."""


def _entry_run(follower: Callable[[int, float], float], leader_seen: bool = True,
               leader_silent_at: int = -1) -> RoadsideMonitor:
    """Leader ``0`` and follower ``1`` on one entry segment of ``paper``'s design, both
    admitted with a lag at ``t = 0`` (the follower's claims ``follower(k, t)``); the monitor
    perceives the leader ahead of the follower on that segment (``leader_seen``) or not; the
    leader's claim of step ``leader_silent_at`` never comes."""
    dsg = design(PAPER)
    seg = int(dsg.network.entries[0])
    om = dsg.omega_rad_s
    crest0 = {0: THETA_L0, 1: P0 - LAG}
    mon = RoadsideMonitor(
        dsg, ["0", "1"], MisbehaviourParams(sensing_noise_m=0.0), DT, "plant",
        entry_crest=lambda v, sg, t: crest0[v] + om * t if sg == seg else None,
        entry_lag=lambda v, t: LAG if (v, t) == (1, 0.0) else 0.0,
    )
    lead = np.array([-1, 0 if leader_seen else -1])
    for k in range(ENTRY_STEPS):
        t = k * DT
        obs = ObservationStub(t, np.array([0, 1]), np.array([seg, seg]),
                              np.array([-150.0, -156.7]), leader=lead)
        mon.perceive(obs, k, set())  # type: ignore[arg-type]
        claims = []
        for v, th in ((0, THETA_L0 + om * t), (1, follower(k, t))):
            if (v, k) == (0, leader_silent_at):
                continue
            claims.append(wire.PhaseMsg(
                sender_id=str(v), epoch=1, seq=k, stamp_ns=round(t * 1e9), vehicle_id=str(v),
                intersection_id="x", segment_id=dsg.network.segments[seg].id,
                phase_rad=th % TWO_PI, omega_rad_s=om, speed_mps=1.0, s_m=-150.0, step=k,
                phase_unwrapped_rad=th,
            ))
        mon.check(claims)
    return mon


def _reset_follower(k: int, t: float) -> float:
    """The honest follower: its position's phase, then its leader's phase less pi less its lag
    (the reset before the lag), settling (2 s) on the crest 2 waves behind its entry crest."""
    om = math.pi  # paper: 2 pi v_d / lambda = 2 pi 10 / 20
    if k == 0:
        return P0
    reset = THETA_L0 - math.pi - 1e-6 - LAG + om * t
    crest = P0 - LAG - 2 * TWO_PI + om * t
    return crest + (reset - crest) * math.exp(-(t - DT) / 2.0)


def test_a_follower_reset_behind_its_lagged_leader_is_not_reported() -> None:
    assert design(PAPER).omega_rad_s == pytest.approx(math.pi)
    mon = _entry_run(_reset_follower)
    assert mon.flagged() == set()
    # the entry claim (its position, a lag ahead of its crest) and the reset's jump back fail
    assert mon.report()["claims_failed_by_vehicle"] == {"1": 2}
    # the leader's claim of the entry step lost: its claim of the next step, a step back
    assert _entry_run(_reset_follower, leader_silent_at=0).flagged() == set()
    # the allowance comes from the leader it perceived: without it, two waves are too many
    assert _entry_run(_reset_follower, leader_seen=False).flagged() == {"1"}


def test_a_frozen_liar_on_its_entry_segment_is_reported() -> None:
    om = math.pi
    for leader_seen, frozen_at in ((False, P0 - LAG + om * DT), (True, _reset_follower(1, DT))):

        def frozen(k: int, t: float, f: float = frozen_at) -> float:
            return P0 if k == 0 else f

        mon = _entry_run(frozen, leader_seen)
        assert mon.flagged() == {"1"}, leader_seen
        (ep,) = mon.report()["detected"]["1"]
        assert ep["reasons"] == ["position"]
        # it fails once its crest runs (at omega = pi) past the allowed crest furthest back
        # (one hold; behind its leader the reset's two waves and the hold, from 0.6 rad above
        # the reset's crest) by the 2.75 rad tolerance: t = 0.1 + (2 pi + 2.75) / pi = 2.98 s,
        # or 0.1 + (2 pi + 0.61 + 2.75) / pi = 3.17 s; it is reported 10 s later
        assert ep["since_step"] == (32 if leader_seen else 30), ep
        assert ep["detected_step"] - ep["since_step"] == 100


def test_a_claim_whole_waves_behind_without_a_reset_is_reported() -> None:
    om = math.pi

    def behind(waves: int, after_reset: bool) -> Callable[[int, float], float]:
        base = _reset_follower if after_reset else (lambda k, t: P0 - LAG + om * t)
        return lambda k, t: P0 if k == 0 else base(k, t) - waves * TWO_PI

    assert _entry_run(behind(1, False), leader_seen=False).flagged() == set()  # one hold
    assert _entry_run(behind(2, False), leader_seen=False).flagged() == {"1"}
    # behind a leader: the jump back at its entry is a reset, which may put it on the crests
    # down to the one nearest its floor (2 waves) and a hold more, not further
    assert _entry_run(behind(3, False), leader_seen=True).flagged() == set()
    assert _entry_run(behind(4, False), leader_seen=True).flagged() == {"1"}
    assert _entry_run(behind(1, True), leader_seen=True).flagged() == set()
    assert _entry_run(behind(2, True), leader_seen=True).flagged() == {"1"}

    def sliding(k: int, t: float) -> float:
        """On its crest, then sliding back (1.2 rad/s slower: no jump) to 2 waves behind."""
        return P0 if k == 0 else P0 - LAG + om * t - min(1.2 * t, 2 * TWO_PI)

    assert _entry_run(sliding, leader_seen=True).flagged() == {"1"}  # no reset seen
