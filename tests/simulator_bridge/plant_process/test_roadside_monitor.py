"""The plant's roadside misbehaviour monitor under ``kuramoto-slots``: a vehicle riding a crest
granted behind its position claims that crest honestly; checked against its grant, it is not
reported, while a claim half a wave off its grant is (no zenoh)."""

from __future__ import annotations

import math

import numpy as np

from agent import wire
from agent.coordination.phase import TWO_PI, position_to_phase
from agent.design.network_design import design
from agent.safety.misbehaviour import MisbehaviourParams
from agent.scenario.model import PAPER_SAFE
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
