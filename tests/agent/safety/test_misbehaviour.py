"""The misbehaviour detector (agent/safety/misbehaviour.py) against closed-form detection times."""

from __future__ import annotations

import math

import numpy as np
import pytest
from pydantic import ValidationError

from agent.coordination.phase import position_to_phase, wrap_2pi
from agent.safety.misbehaviour import MisbehaviourDetector, MisbehaviourParams, Reason

DT = 0.1
LAM = 20.0
OFF = 0.7
V = 8.0
OMEGA = 2 * math.pi * V / LAM


def _run(det: MisbehaviourDetector, n_steps: int, lie: str, k0: int, s0: float = -150.0):
    """One vehicle at constant speed V; it lies from step k0 on. Returns the events."""
    events = []
    frozen = None
    for k in range(n_steps):
        s = s0 + V * k * DT
        th = float(position_to_phase(s, OFF, LAM))
        if k >= k0 and lie == "frozen":
            frozen = th if frozen is None else frozen
            th = frozen
        elif k >= k0 and lie == "pi":
            th += math.pi
        out = det.check(k, [0], [float(wrap_2pi(th))], [th], [s], [OFF], [LAM])
        events += out.events
    return events


def test_frozen_phase_detected_after_the_closed_form_time() -> None:
    """Frozen from step k0: |residual| = omega (k - k0) dt exceeds tol from
    k1 = k0 + floor(tol / (omega dt)) + 1 on, and the vehicle is reported detect_after_s later."""
    p = MisbehaviourParams(sensing_noise_m=0.0, detect_after_s=3.0, phase_tolerance_rad=2.0,
                           release_tolerance_rad=1.5)
    k0 = 20
    ev = _run(MisbehaviourDetector(1, p, DT), 200, "frozen", k0)
    k1 = k0 + math.floor(p.phase_tolerance_rad / (OMEGA * DT)) + 1
    assert [(e.flagged, e.step, e.since_step) for e in ev] == [(True, k1 + 30, k1)]
    assert ev[0].reasons == (Reason.POSITION,)


def test_phase_plus_pi_detected_after_detect_after_s() -> None:
    """theta + pi: |residual| = pi > tol from the first lying claim; reported detect_after_s
    after it, never cleared while it lies."""
    p = MisbehaviourParams(sensing_noise_m=0.0, detect_after_s=2.5)
    ev = _run(MisbehaviourDetector(1, p, DT), 300, "pi", 40)
    assert [(e.flagged, e.step, e.since_step) for e in ev] == [(True, 65, 40)]


def test_wrapped_only_claims_use_the_wrapped_residual() -> None:
    """Without an unwrapped phase the residual is wrap_pi(claimed - implied): theta + pi is
    still caught."""
    p = MisbehaviourParams(sensing_noise_m=0.0, detect_after_s=1.0)
    det = MisbehaviourDetector(1, p, DT)
    steps = []
    for k in range(30):
        s = -100.0 + V * k * DT
        th = float(position_to_phase(s, OFF, LAM)) + math.pi
        out = det.check(k, [0], [float(wrap_2pi(th))], [math.nan], [s], [OFF], [LAM])
        assert abs(abs(out.residual_rad[0]) - math.pi) < 1e-9
        steps += [e.step for e in out.events]
    assert steps == [10]


def test_liar_cleared_after_clear_after_s_of_consistent_claims() -> None:
    p = MisbehaviourParams(sensing_noise_m=0.0, detect_after_s=1.0, clear_after_s=2.0)
    det = MisbehaviourDetector(1, p, DT)
    ev = []
    for k in range(80):
        s = -100.0 + V * k * DT
        th = float(position_to_phase(s, OFF, LAM)) + (math.pi if k < 30 else 0.0)
        ev += det.check(k, [0], [float(wrap_2pi(th))], [th], [s], [OFF], [LAM]).events
    # lying k = 0..29 (reported at 10); honest from 30 (a jump of -pi: rate fails at 30), so
    # the passing run starts at 31 and clears at 31 + 20
    assert [(e.flagged, e.step) for e in ev] == [(True, 10), (False, 51)]
    assert ev[1].since_step == 31


def test_implausible_rate_alone_reports() -> None:
    """Claims on the perceived position but jumping ahead: each step's rate is above
    2 pi v_max / lambda + tol, so the rate check reports the vehicle."""
    p = MisbehaviourParams(sensing_noise_m=0.0, detect_after_s=1.0, phase_tolerance_rad=3.0,
                           release_tolerance_rad=0.1)
    det = MisbehaviourDetector(1, p, DT)
    ev = []
    for k in range(40):
        s = -100.0 + V * k * DT
        th = float(position_to_phase(s, OFF, LAM)) + (2.9 if k % 2 else 0.0)
        ev += det.check(k, [0], [float(wrap_2pi(th))], [th], [s], [OFF], [LAM]).events
    # a passing claim never breaks the streak: every claim from 1 on has a rate out of band
    # (+29 rad/s up, -29 rad/s down)
    assert [(e.step, e.reasons) for e in ev] == [(11, (Reason.RATE,))]


def test_honest_vehicles_with_noise_at_the_tolerance_never_flagged() -> None:
    """Sensing noise with 3 sigma (in phase) at the tolerance: single claims fail now and then,
    a streak of detect_after_s never comes over 20 000 steps of 16 vehicles (batched)."""
    tol = 2.75
    sigma_m = tol / 3 * LAM / (2 * math.pi)
    p = MisbehaviourParams(sensing_noise_m=sigma_m, seed=11)
    n = 16
    det = MisbehaviourDetector(n, p, DT)
    ids = np.arange(n)
    s0 = np.linspace(-180.0, -40.0, n)
    failed = 0
    for k in range(20_000):
        s = -200.0 + np.mod(s0 + V * k * DT + 200.0, 200.0)
        th = position_to_phase(s, OFF, LAM)
        out = det.check(k, ids, wrap_2pi(th), th, s, np.full(n, OFF), np.full(n, LAM))
        assert out.events == []
        failed += int(out.failed.sum())
    assert failed > 100  # the noise does reach the tolerance
    assert not det.flagged.any()


def test_hysteresis_a_claim_between_release_and_tolerance_extends_only() -> None:
    """Residuals (rad) against tol 2.0 / release 1.0, 1 s to report: a marginal claim (1.5)
    extends a failing streak but starts none; a consistent one (0.5) breaks it."""
    p = MisbehaviourParams(sensing_noise_m=0.0, detect_after_s=1.0, phase_tolerance_rad=2.0,
                           release_tolerance_rad=1.0, rate_tolerance_rad_s=1000.0)
    det = MisbehaviourDetector(1, p, DT)
    seq = [1.5] * 20 + [2.5] + [1.5] * 8 + [0.5] + [2.5] + [1.5] * 10
    flagged_at = []
    for k, r in enumerate(seq):
        s = -100.0 + V * k * DT
        th = float(position_to_phase(s, OFF, LAM)) + r
        flagged_at += [e.step for e in det.check(k, [0], [float(wrap_2pi(th))], [th], [s],
                                                  [OFF], [LAM]).events]
    # 0..19 marginal: no streak; 20..28 a streak of 0.8 s broken at 29; 30 opens one, 40 reports
    assert flagged_at == [40]


def test_params_are_strict() -> None:
    with pytest.raises(ValidationError, match="release_tolerance_rad"):
        MisbehaviourParams(release_tolerance_rad=3.0)
    with pytest.raises(ValidationError):
        MisbehaviourParams(detect_after_s=-1.0)
    with pytest.raises(ValidationError):
        MisbehaviourParams(tolerance=1.0)  # type: ignore[call-arg]


def test_plant_settings_default_to_the_detector_defaults() -> None:
    """The plant's flags (agent.runtime.process_config, pydantic only) carry the same defaults."""
    from agent.runtime.process_config import PlantConfig

    fields = PlantConfig.model_fields
    d = MisbehaviourParams()
    for name in ("phase_tolerance_rad", "release_tolerance_rad", "rate_tolerance_rad_s",
                 "detect_after_s",
                 "clear_after_s", "sensing_noise_m"):
        assert fields[name].default == getattr(d, name), name
    assert fields["sensing_seed"].default == d.seed
