"""The offset/wavelength MILP (agent.design.milp) against closed forms, and its refusals."""

from __future__ import annotations

import math

import numpy as np
import pytest

from agent.coordination.phase import TWO_PI, wrap_pi
from agent.design.milp import (
    DesignOptError,
    constraint_residuals,
    optimise_offsets,
    phase_constraints,
    wavelength_band,
)
from agent.design.network import build_grid
from agent.design.network_design import DesignError, design
from agent.scenario.model import PAPER, Scenario, scenario_from_mapping

#: Residual tolerance of an exactly solvable design after polishing [rad].
EXACT_RAD = 1e-9
#: HiGHS feasibility tolerance: an unpolished (minimax) residual is within this of optimal [rad].
MILP_RAD = 1e-6


def scenario(grid: dict[str, object], **design: object) -> Scenario:
    return scenario_from_mapping({"grid": grid, "design": {"optimise": True, **design}})


def paper_band(ratio: float = 0.25) -> object:
    return wavelength_band(
        nominal_m=20.0, omega_rad_s=TWO_PI * 10.0 / 20.0, safety_distance_m=6.0,
        speed_limit_mps=13.89, gap_s=0.4 * (1 - 1e-12), band_ratio=ratio,
    )


def test_paper_preset_design_is_unchanged() -> None:
    dsg = design(PAPER)
    assert dsg.method == "fixed" and dsg.segment_wavelengths_m is None
    horizontal = dsg.network.axis == 0
    assert np.all(dsg.offsets_rad[horizontal] == 0.0)
    assert np.all(dsg.offsets_rad[~horizontal] == math.pi)
    assert dsg.wavelength_m == 20.0 and dsg.speed_mps == 10.0


def test_paper_grid_optimised_gives_the_paper_design() -> None:
    """k = 2 conflicting flows, 100 m between boxes, lambda = 20 m: 0 / pi, one wavelength."""
    opt = design(scenario({}))
    ref = design(PAPER)
    assert opt.method == "milp"
    np.testing.assert_array_equal(opt.wavelengths_m, np.full(24, 20.0))
    assert opt.uniform_wavelength and opt.speed_mps == 10.0
    np.testing.assert_allclose(wrap_pi(opt.offsets_rad - ref.offsets_rad), 0.0, atol=1e-12)
    assert opt.max_servicing_residual_rad <= EXACT_RAD
    assert opt.max_continuity_residual_rad <= EXACT_RAD
    assert opt.capacity_veh_h == ref.capacity_veh_h and opt.safety_gap_s == ref.safety_gap_s


def test_corridor_offsets_closed_form() -> None:
    """One horizontal road through three boxes, 120 m links: each block of 130 m is 6.5 waves,
    so consecutive horizontal offsets differ by 2 pi 130 / 20 = 13 pi = pi (mod 2 pi), and each
    crossing approach sits pi from the horizontal approach (A1C = B3C)."""
    dsg = design(scenario({"rows": 1, "cols": 3, "link_length_m": 120.0}))
    net = dsg.network
    np.testing.assert_array_equal(dsg.wavelengths_m, 20.0)
    phi = {s.id: float(dsg.offsets_rad[s.index]) for s in net.segments}
    want = {"H0-0": 0.0}
    lengths = {"H0-1": 120.0, "H0-2": 120.0, "H0-3": 90.0}
    prev = 0.0
    for k in (1, 2, 3):
        prev += TWO_PI * (lengths[f"H0-{k}"] + 10.0) / 20.0
        want[f"H0-{k}"] = prev
    for c in range(3):
        want[f"V{c}-0"] = want[f"H0-{c}"] - math.pi
        want[f"V{c}-1"] = want[f"V{c}-0"] + TWO_PI * (90.0 + 10.0) / 20.0
    for sid, w in want.items():
        assert abs(float(wrap_pi(phi[sid] - w))) <= 1e-9, sid
    assert abs(float(wrap_pi(phi["H0-1"] - math.pi))) <= 1e-9  # 13 pi


def _irregular_2x2(overrides: dict[str, float]) -> dict[str, object]:
    return {"rows": 2, "cols": 2, "link_length_m": 120.0, "link_length_overrides_m": overrides}


def test_one_long_link_gets_its_own_wavelength_closed_form() -> None:
    """2x2 grid, links 120 m but H0-1 125 m: round the block H0-1 carries 0.25 wave too many.
    Its wavelength enters continuity over L + box = 135 m and servicing over A1C = 5 m: 140 m
    = 7 waves of 20 m, which must become 6.75 (lambda >= 20 m for the gap): lambda = 140/6.75.
    Changing any other segment costs more (L1 of lambda_0 / lambda_p - 1)."""
    dsg = design(scenario(_irregular_2x2({"H0-1": 125.0})))
    lam = dict(zip((s.id for s in dsg.network.segments), dsg.wavelengths_m, strict=True))
    assert lam.pop("H0-1") == pytest.approx(140.0 / 6.75, rel=1e-9)
    assert set(lam.values()) == {20.0}
    assert dsg.max_servicing_residual_rad <= EXACT_RAD
    assert dsg.max_continuity_residual_rad <= EXACT_RAD
    seg = dsg.network.seg_index["H0-1"]
    v = dsg.speeds_mps[seg]
    assert v == pytest.approx(10.0 * (140.0 / 6.75) / 20.0)  # v_p = omega lambda_p / 2 pi
    assert dsg.segment_gaps_s[seg] >= 0.4 and dsg.safety_gap_s == pytest.approx(0.4)


def test_minimax_residual_closed_form_when_wavelengths_are_fixed() -> None:
    """The same block with the band closed (lambda = 20 m everywhere): the cycle of 4 servicing
    and 4 link continuity constraints misses by 0.25 wave = pi/2; spread evenly, the smallest
    worst residual is pi/16, on every constraint of the cycle and none off it."""
    net = build_grid(scenario(_irregular_2x2({"H0-1": 125.0})).grid)
    od = optimise_offsets(net, paper_band(0.0))  # type: ignore[arg-type]
    assert od.worst_residual_rad == pytest.approx(math.pi / 16, abs=MILP_RAD)
    cons = phase_constraints(net)
    on_cycle = [
        c.kind == "servicing" or net.segments[c.seg_b].kind.name == "LINK" for c in cons
    ]
    res = np.abs(od.residuals_rad)
    np.testing.assert_allclose(res[on_cycle], math.pi / 16, atol=MILP_RAD)
    assert np.all(res[~np.array(on_cycle)] <= MILP_RAD)
    np.testing.assert_allclose(
        res, np.abs(constraint_residuals(cons, od.offsets_rad, od.wavelengths_m)), atol=1e-12
    )


def test_infeasible_network_names_the_failing_constraint() -> None:
    with pytest.raises(DesignError) as err:
        design(scenario(_irregular_2x2({"H0-1": 125.0}), wavelength_band_ratio=0.0))
    msg = str(err.value)
    assert "no offsets and wavelengths in [20, 20] m" in msg
    assert "violates 8 constraint(s)" in msg
    assert "worst: " in msg and "residual " in msg and "rad = " in msg
    first = msg.splitlines()[1].split()
    assert first[0] in ("servicing", "continuity") and first[1] in ("I00", "I01", "I10", "I11")
    assert abs(float(first[3])) == pytest.approx(math.pi / 16, abs=MILP_RAD)


def test_fixed_offsets_refusal_points_to_the_optimiser() -> None:
    with pytest.raises(DesignError, match="design.offsets = 'auto' or 'optimise'"):
        design(scenario_from_mapping(
            {"grid": {"link_length_m": 120.0}, "design": {"offsets": "paper"}}))


def test_empty_band_names_the_bound() -> None:
    with pytest.raises(DesignOptError, match=r"gap \(lambda_p/2 - S\)/v_p >= 0.9 s with S = 6 m "):
        wavelength_band(
            nominal_m=20.0, omega_rad_s=math.pi, safety_distance_m=6.0,
            speed_limit_mps=13.89, gap_s=0.9, band_ratio=0.25,
        )
    band = paper_band()
    assert band.min_m == pytest.approx(20.0) and band.max_m == 25.0  # type: ignore[attr-defined]
    tight = wavelength_band(
        nominal_m=20.0, omega_rad_s=math.pi, safety_distance_m=6.0,
        speed_limit_mps=11.0, gap_s=0.4, band_ratio=0.25,
    )
    assert tight.max_m == pytest.approx(22.0) and "speed_limit_mps = 11.0" in tight.max_reason


def test_target_gap_with_optimise_chooses_the_operating_point() -> None:
    """120 m links, G = 1 s, v_d <= 13.89 / 1.3 = 10.685 m/s (30 % headroom): 130/3 m at
    10.685 m/s carries only 3600 x 10.685 / (130/3) = 888 < 1.1 x 930 veh/h; 130/4 = 32.5 m at
    the gap-bound (16.25 - 6)/1 = 10.25 m/s carries 1135 veh/h, with the gap exactly 1 s."""
    dsg = design(scenario({"link_length_m": 120.0}, target_gap_s=1.0))
    assert dsg.wavelength_m == pytest.approx(32.5) and dsg.speed_mps == pytest.approx(10.25)
    assert dsg.safety_gap_s == pytest.approx(1.0)
    assert dsg.max_servicing_residual_rad <= EXACT_RAD
    assert dsg.max_continuity_residual_rad <= EXACT_RAD
