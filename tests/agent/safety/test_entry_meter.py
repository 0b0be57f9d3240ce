"""agent.safety.entry_meter: a vehicle enters only while a wave crest passes its entry point."""

from __future__ import annotations

import math

import numpy as np
import pytest

from agent.safety.entry_meter import EntryMeter, entry_meter

LAM = 20.0
V_D = 10.0
OMEGA = 2 * math.pi * V_D / LAM  # pi rad/s: one crest every 2 s
DT = 0.1


def meter(offset: float = 0.0, start: float = -200.0) -> EntryMeter:
    return EntryMeter(np.array([offset]), np.array([LAM]), {0: start}, OMEGA, DT)


def test_open_before_any_mean_phase() -> None:
    m = meter()
    assert m.open(0, 0.0) and m.open(0, 0.37)
    assert m.closed_entry_steps == 0


def test_exactly_one_open_step_per_wave_period_at_the_crest() -> None:
    # phi = 0, s = -200 m = -10 lambda: the entry point is on a crest when Psi = 0 mod 2 pi.
    m = meter()
    m.observe(0.0, 0.0)
    steps = np.arange(0, 100) * DT  # 10 s = 5 periods of 2 s
    opened = [t for t in steps if m.open(0, float(t))]
    np.testing.assert_allclose(opened, [0.0, 2.0, 4.0, 6.0, 8.0], atol=1e-9)
    assert m.closed_entry_steps == 95


def test_the_crest_follows_the_offset_and_the_entry_position() -> None:
    # offset pi/2 and an entry 5 m (a quarter wave) further back cancel: crest at Psi = 0 again
    m = meter(offset=math.pi / 2, start=-205.0)
    m.observe(0.0, 0.0)
    assert m.open(0, 0.0)
    # offset pi/2 alone: the crest phase is pi/2, Psi reaches it a quarter period (0.5 s) later
    m2 = meter(offset=math.pi / 2)
    m2.observe(0.0, 0.0)
    assert not m2.open(0, 0.0) and m2.open(0, 0.5)


def test_prediction_uses_the_latest_observed_phase() -> None:
    m = meter()
    m.observe(0.0, 0.0)
    m.observe(1.0, 0.0)  # the clock was re-set (Psi does not turn at exactly omega): follow it
    assert m.open(0, 1.0) and not m.open(0, 2.0) and m.open(0, 3.0)
    m.observe(3.0, float("nan"))  # ignored
    assert m.open(0, 5.0)


def test_network_entries_start_at_minus_their_length() -> None:
    m = entry_meter(np.zeros(3), np.full(3, LAM), np.array([200.0, 90.0, 205.0]), [0, 2],
                    OMEGA, DT)
    m.observe(0.0, 0.0)
    assert m.open(0, 0.0)
    assert not m.open(2, 0.0) and m.open(2, 1.5)  # 5 m further back: 3/4 period later


@pytest.mark.parametrize(("omega", "dt", "field"), [
    (0.0, DT, "omega_rad_s"), (OMEGA, -1.0, "dt_s"), (OMEGA, 1.0, "omega_rad_s \\* dt_s"),
])
def test_bad_settings_name_the_field(omega: float, dt: float, field: str) -> None:
    with pytest.raises(ValueError, match=field):
        EntryMeter(np.zeros(1), np.full(1, LAM), {0: -200.0}, omega, dt)
