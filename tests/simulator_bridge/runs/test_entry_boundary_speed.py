"""The energy-neutral boundary charges each vehicle the kinetic energy it enters the entry link
with: the design speed, or the link's own where that is faster (a ``kuramoto-slots`` clock
faster than the design, ``WAVE_SLOT_SPEED_HEADROOM``, puts its vehicles on the links at its
speed; charged at the design's 10.67 m/s they were credited about 2 g each on paper-safe)."""

from __future__ import annotations

import numpy as np
import pytest

import agent.safety.wave_clock as wave_clock
from agent.design.network_design import design
from agent.scenario.model import PAPER_SAFE
from simulator_bridge.runs.kuramoto_episode import wave_slot_design
from simulator_bridge.runs.simulate import run
from tests.helpers import short_scenario


@pytest.mark.slow
def test_a_link_faster_than_the_design_is_charged_at_its_own_speed(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    sc = short_scenario(PAPER_SAFE)
    v_design = float(design(sc).speed_mps)
    shipped = run(sc, "kuramoto-slots", record=False)
    assert shipped.boundary_entry_speed_mps is not None
    # the shipped clock (10.35 m/s) is slower than the design: the design speed, as before
    assert float(wave_slot_design(sc, design(sc)).speed_mps) < v_design
    np.testing.assert_allclose(shipped.boundary_entry_speed_mps, v_design, rtol=0, atol=0)
    monkeypatch.setattr(wave_clock, "WAVE_SLOT_SPEED_HEADROOM", 0.05)
    v_clock = float(wave_slot_design(sc, design(sc)).speed_mps)
    assert v_clock > v_design + 1.0  # 20 m half waves at about 12.8 m/s
    fast = run(sc, "kuramoto-slots", record=False)
    assert fast.boundary_entry_speed_mps is not None
    np.testing.assert_allclose(fast.boundary_entry_speed_mps, v_clock, rtol=0, atol=1e-12)
    # so a vehicle that leaves at the clock's speed carries no kinetic-energy credit out
    out = fast.outcomes()
    done = fast.counted & np.isfinite(fast.exit_s)
    credit = (out.fuel_g - out.fuel_g_raw)[done]
    assert abs(float(np.mean(credit))) < 0.05
