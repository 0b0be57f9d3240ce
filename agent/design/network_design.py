"""Network design: offsets, constraint residuals, capacity and safety gap.

Implements paper Section II.B (eqs. servicing and continuity) and Section III (max flow
``q = 3600 v_d / lambda`` and safety gap ``g = (lambda/2 - S) / v_d``). The servicing and
continuity constraints are linear relations between segment offsets modulo ``2 pi``; they form a
graph whose nodes are segments. :func:`design_offsets` assigns offsets along a spanning tree of
that graph (anchored at the scenario's horizontal offset) unless the scenario fixes them, then
:func:`check_constraints` evaluates every constraint, tree or not, and reports the residuals in
rad and in m. A design with any residual above tolerance is refused with :class:`DesignError`,
which names the intersection / segments of the worst violation.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from agent.coordination.phase import (
    TWO_PI,
    wrap_2pi,
    wrap_pi,
)
from agent.design.constraints import Constraint, constraints
from agent.design.milp import (
    DesignOptError,
    OffsetDesign,
    Residual,
    WavelengthBand,
    milp_residuals,
    optimise_offsets,
    tree_offsets,
    unphased_movements,
    wavelength_band,
)
from agent.design.network import Axis, MovementKind, Network, build_grid
from agent.design.operating_point import (
    OperatingPoint,
    OperatingPointError,
    candidate_wavelengths,
    choose_operating_point,
)

if TYPE_CHECKING:
    from agent.scenario.model import Scenario
    from agent.scenario.specs import DesignSpec


class DesignError(ValueError):
    """The network design violates a constraint; the message says where and by how much."""


@dataclass(frozen=True)
class Design:
    """A validated network design."""

    network: Network
    offsets_rad: np.ndarray  # per segment, wrapped to [0, 2 pi)
    wavelength_m: float
    speed_mps: float
    omega_rad_s: float
    residuals: list[Residual]
    capacity_veh_h: float
    safety_gap_s: float
    max_segment_demand_veh_h: float
    coupling_rad_s: float  # resolved K (omega_n when the scenario leaves it null)
    reset_epsilon_rad: float
    target_gap_s: float | None = None  # G when lambda and v_d were chosen for it
    #: Per-segment wavelengths lambda_p [m] (the MILP design); None = wavelength_m everywhere.
    segment_wavelengths_m: np.ndarray | None = None
    #: "fixed" (the scenario's per-axis offsets), "tree" (spanning tree), "milp" (design_opt)
    method: str = "fixed"
    band: WavelengthBand | None = None  # admissible wavelengths of the MILP
    safety_distance_m: float = 0.0  # S [m], for the per-segment gaps
    segment_demand_veh_h: np.ndarray | None = None  # expected flow of every segment [veh/h]

    @property
    def over_capacity(self) -> bool:
        """The busiest segment expects more than ``capacity_veh_h`` (one vehicle per wave): the
        design runs, and the entry admission holds the excess back (entry queue, counted)."""
        return self.max_segment_demand_veh_h > self.capacity_veh_h + 1e-9

    @property
    def over_capacity_note(self) -> str | None:
        """Why the design is over capacity (None: it is not), for reports and warnings."""
        if not self.over_capacity:
            return None
        worst = self.network.segments[int(np.argmax(self.segment_demand_veh_h))].id \
            if self.segment_demand_veh_h is not None else "?"
        return (f"demand exceeds capacity: segment {worst} expects "
                f"{self.max_segment_demand_veh_h:.0f} veh/h but the capacity q = 3600 v_d / "
                f"lambda = {self.capacity_veh_h:.0f} veh/h; the entry admission holds the "
                "excess back (entry queue)")

    @property
    def wavelengths_m(self) -> np.ndarray:
        """Wavelength of every segment [m]."""
        if self.segment_wavelengths_m is None:
            return np.full(len(self.network.segments), self.wavelength_m)
        return self.segment_wavelengths_m

    @property
    def uniform_wavelength(self) -> bool:
        """Every segment has the nominal wavelength ``wavelength_m``."""
        return self.segment_wavelengths_m is None or bool(
            np.all(self.segment_wavelengths_m == self.wavelength_m)
        )

    @property
    def speeds_mps(self) -> np.ndarray:
        """Desired speed of every segment ``v_p = omega_n lambda_p / 2 pi`` [m/s]."""
        if self.uniform_wavelength:
            return np.full(len(self.network.segments), self.speed_mps)
        return self.omega_rad_s * self.wavelengths_m / TWO_PI

    @property
    def segment_gaps_s(self) -> np.ndarray:
        """Safety gap of every segment ``(lambda_p/2 - S)/v_p`` [s]."""
        return (self.wavelengths_m / 2.0 - self.safety_distance_m) / self.speeds_mps

    @property
    def max_servicing_residual_rad(self) -> float:
        """Largest |residual| of the servicing constraints [rad]."""
        vals = [abs(r.residual_rad) for r in self.residuals if r.kind == "servicing"]
        return max(vals, default=0.0)

    @property
    def max_continuity_residual_rad(self) -> float:
        """Largest |residual| of the continuity constraints [rad]."""
        vals = [abs(r.residual_rad) for r in self.residuals if r.kind == "continuity"]
        return max(vals, default=0.0)

    def service_phase_rad(self, segment: int) -> float:
        """Mean-phase value (wrapped) at which vehicles of an approach pass the collision point."""
        net = self.network
        inter = net.intersections[net.segments[segment].downstream]
        lam = float(self.wavelengths_m[segment])
        return float((self.offsets_rad[segment] + TWO_PI * (inter.box_m / 2.0) / lam) % TWO_PI)


def residuals(
    net: Network, cons: list[Constraint], offsets_rad: np.ndarray, wavelength_m: float
) -> list[Residual]:
    """Residual (wrapped to (-pi, pi]) of every constraint, in rad and in m."""
    out = []
    for c in cons:
        res = float(wrap_pi(offsets_rad[c.seg_b] - offsets_rad[c.seg_a] - c.value_rad))
        out.append(Residual.of(net, c, res, wavelength_m))
    return out


def solve_offsets(net: Network, cons: list[Constraint], anchor_rad: float) -> np.ndarray:
    """Offsets satisfying the constraints along a BFS spanning tree from segment 0."""
    return tree_offsets(
        len(net.segments), [(c.seg_a, c.seg_b, c.value_rad) for c in cons], anchor_rad
    )


def max_segment_demand(net: Network, rate_veh_h: float, right_share: float) -> np.ndarray:
    """Expected flow [veh/h] on every segment when each entry gets ``rate_veh_h`` and vehicles
    turn right with probability ``right_share`` wherever a right turn exists."""
    n = len(net.segments)
    flow = np.zeros(n)
    for e in net.entries:
        flow[e] += rate_veh_h
    # Propagate in topological order: segments feed only downstream ones; iterate to a fixpoint
    # (the grid of one-way roads is acyclic in its segment graph for these layouts; cap the
    # iterations at the segment count to stay safe on cyclic layouts).
    inflow = flow.copy()
    total = np.zeros(n)
    for _ in range(n + 1):
        total += inflow
        nxt = np.zeros(n)
        for s in range(n):
            if inflow[s] == 0.0:
                continue
            st, rt = net.next_straight[s], net.next_right[s]
            if rt >= 0:
                nxt[rt] += inflow[s] * right_share
                if st >= 0:
                    nxt[st] += inflow[s] * (1.0 - right_share)
            elif st >= 0:
                nxt[st] += inflow[s]
        inflow = nxt
        if not inflow.any():
            break
    return total


def _offsets(net: Network, d: DesignSpec, lam: float) -> tuple[np.ndarray, list[Residual]]:
    """The scenario's offsets (fixed per axis, or solved on a spanning tree) and residuals."""
    cons = constraints(net, lam)
    if d.horizontal_offset_rad is not None and d.vertical_offset_rad is not None:
        offsets = np.where(
            net.axis == int(Axis.HORIZONTAL), d.horizontal_offset_rad, d.vertical_offset_rad
        ).astype(np.float64)
        offsets = wrap_2pi(offsets)
    else:
        anchor = d.horizontal_offset_rad if d.horizontal_offset_rad is not None else 0.0
        offsets = solve_offsets(net, cons, anchor)
    return offsets, residuals(net, cons, offsets, lam)


def mapping_origin_spacing_m(net: Network) -> float:
    """Distance between consecutive mapping origins along a road (segment + box) [m]: every
    admissible wavelength divides it (continuity with whole waves per segment)."""
    for m in net.movements:
        if m.kind == MovementKind.STRAIGHT:
            return float(net.segments[m.to_segment].length_m + m.length_m)
    return float(max(s.length_m for s in net.segments))


def operating_point(scenario: Scenario, net: Network | None = None) -> OperatingPoint:
    """Choose ``lambda`` and ``v_d`` for ``scenario.design.target_gap_s`` (Section III search
    over the wavelengths ``spacing/n`` that satisfy servicing and continuity)."""
    d = scenario.design
    if d.target_gap_s is None:
        raise DesignError("design.target_gap_s is null: the scenario fixes lambda and v_d")
    net = net if net is not None else build_grid(scenario.grid)
    seg_flow = max_segment_demand(net, scenario.demand.rate_veh_h, scenario.demand.right_turn_share)
    lams = candidate_wavelengths(
        mapping_origin_spacing_m(net), 2.0 * d.safety_distance_m, 1000.0
    )

    def admissible(lam: float, may_optimise: bool) -> bool:
        if may_optimise:
            assert d.target_gap_s is not None
            v = min(scenario.speed_limit_mps, (lam / 2.0 - d.safety_distance_m) / d.target_gap_s)
            if v <= 0.0:
                return False
            cons = constraints(net, lam)  # one wavelength on a spanning tree: no MILP needed
            tree = residuals(net, cons, solve_offsets(net, cons, 0.0), lam)
            if all(abs(r.residual_rad) <= d.tolerance_rad for r in tree):
                return True
            try:
                od = _milp(net, scenario, lam, v)[0]
            except DesignOptError:
                return False
            return od.worst_residual_rad <= d.tolerance_rad
        _, res = _offsets(net, d, lam)
        return all(abs(r.residual_rad) <= d.tolerance_rad for r in res)

    gap_s = d.target_gap_s

    def choose(may_optimise: bool) -> OperatingPoint:
        return choose_operating_point(
            lams,
            safety_distance_m=d.safety_distance_m,
            speed_limit_mps=scenario.speed_limit_mps,
            target_gap_s=gap_s,
            demand_veh_h=float(seg_flow.max()),
            capacity_margin=d.capacity_margin,
            speed_headroom_ratio=d.speed_headroom_ratio,
            admissible=lambda lam: admissible(lam, may_optimise),
        )

    try:
        if d.offsets == "auto":  # the paper's offsets where some wavelength admits them
            try:
                paper = choose(False)
            except OperatingPointError:
                return choose(True)
            if not paper.over_capacity:
                return paper
            try:  # the paper's offsets are over capacity: the MILP's only if it is not
                milp = choose(True)
            except OperatingPointError:
                return paper
            return paper if milp.over_capacity else milp
        return choose(d.offsets != "paper")
    except OperatingPointError as err:
        raise DesignError(f"design.target_gap_s = {d.target_gap_s}: {err}") from None


def design(scenario: Scenario) -> Design:
    """Build, design and validate the scenario's network; raise :class:`DesignError` if unsafe.

    With ``design.target_gap_s`` set, ``lambda`` and ``v_d`` come from :func:`operating_point`
    instead of ``design.wavelength_m`` / ``design.speed_mps``.
    """
    d = scenario.design
    net = build_grid(scenario.grid)
    lam, v = _wavelength_and_speed(scenario, net)
    offsets, res, lams, band, method = _designed_offsets(net, scenario, lam, v)
    occupied = scenario.vehicle.length_m + scenario.vehicle.width_m
    if d.safety_distance_m < occupied:
        raise DesignError(
            f"design.safety_distance_m = {d.safety_distance_m} m must be >= vehicle length + width "
            f"= {occupied} m (the occupied portion of the wave, paper Section III)"
        )
    capacity = 3600.0 * v / lam
    gap = _safety_gap_s(d, lam, v, lams)
    seg_flow = max_segment_demand(net, scenario.demand.rate_veh_h, scenario.demand.right_turn_share)
    max_flow = float(seg_flow.max())
    return Design(
        network=net,
        offsets_rad=offsets,
        wavelength_m=lam,
        speed_mps=v,
        omega_rad_s=TWO_PI * v / lam,
        residuals=res,
        capacity_veh_h=capacity,
        safety_gap_s=gap,
        max_segment_demand_veh_h=max_flow,
        coupling_rad_s=TWO_PI * v / lam if d.coupling_rad_s is None else d.coupling_rad_s,
        reset_epsilon_rad=d.reset_epsilon_rad,
        target_gap_s=d.target_gap_s,
        segment_wavelengths_m=lams,
        method=method,
        band=band,
        safety_distance_m=d.safety_distance_m,
        segment_demand_veh_h=seg_flow,
    )


def _wavelength_and_speed(scenario: Scenario, net: Network) -> tuple[float, float]:
    """The nominal ``lambda`` [m] and ``v_d`` [m/s]: the scenario's, or the operating point's
    for ``design.target_gap_s``; DesignError if ``v_d`` exceeds the speed limit."""
    d = scenario.design
    lam, v = d.wavelength_m, d.speed_mps
    if d.target_gap_s is not None:
        op = operating_point(scenario, net)
        lam, v = op.wavelength_m, op.speed_mps
    if v > scenario.speed_limit_mps + 1e-9:
        raise DesignError(
            f"design speed v_d = {v} m/s must be <= speed_limit_mps = {scenario.speed_limit_mps}"
        )
    return lam, v


def _designed_offsets(
    net: Network, scenario: Scenario, lam: float, v: float
) -> tuple[np.ndarray, list[Residual], np.ndarray | None, WavelengthBand | None, str]:
    """The offsets as ``design.offsets`` asks (the paper's, or the MILP's where ``auto`` finds
    the paper's failing), with their residuals, the per-segment wavelengths (None: ``lam``
    everywhere), the MILP's band and the method; DesignError on a residual over tolerance."""
    d = scenario.design
    lams: np.ndarray | None = None
    band: WavelengthBand | None = None
    method = "fixed" if d.horizontal_offset_rad is not None and d.vertical_offset_rad is not None \
        else "tree"
    optimised = d.offsets == "optimise"
    if not optimised:
        offsets, res = _offsets(net, d, lam)
        bad = [r for r in res if abs(r.residual_rad) > d.tolerance_rad]
        if bad and d.offsets == "paper":
            raise DesignError(_violation_message(bad, d.tolerance_rad, band, False))
        optimised = bool(bad)  # auto: the paper's offsets fail, so the MILP designs
    if optimised:
        try:
            od, band = _milp(net, scenario, lam, v)
        except DesignOptError as err:
            raise DesignError(f"design.offsets = {d.offsets!r}: {err}") from None
        offsets, lams, method = od.offsets_rad, od.wavelengths_m, "milp"
        res = milp_residuals(net, od)
        bad = [r for r in res if abs(r.residual_rad) > d.tolerance_rad]
        if bad:
            raise DesignError(_violation_message(bad, d.tolerance_rad, band, True))
    return offsets, res, lams, band, method


def _safety_gap_s(d: DesignSpec, lam: float, v: float, lams: np.ndarray | None) -> float:
    """The safety gap ``(lambda/2 - S)/v_d`` [s], the smallest segment's with per-segment
    wavelengths; DesignError unless it is positive."""
    gap = (lam / 2.0 - d.safety_distance_m) / v
    if lams is not None:  # v_p = omega lambda_p / 2 pi: the smallest segment gap counts
        gap = min(gap, float(np.min((lams / 2.0 - d.safety_distance_m) * lam / (v * lams))))
    if gap <= 0.0:
        raise DesignError(
            f"safety gap g = (lambda/2 - S)/v_d = ({lam}/2 - {d.safety_distance_m})/{v} "
            f"= {gap:.3f} s "
            "must be > 0: raise design.wavelength_m or lower design.safety_distance_m"
        )
    return gap


def _milp(
    net: Network, scenario: Scenario, lam: float, v: float
) -> tuple[OffsetDesign, WavelengthBand]:
    """The MILP design around the nominal ``lam``, ``v`` (band from Section III)."""
    d = scenario.design
    omega = TWO_PI * v / lam
    gap = d.target_gap_s if d.target_gap_s is not None else (lam / 2.0 - d.safety_distance_m) / v
    band = wavelength_band(
        nominal_m=lam,
        omega_rad_s=omega,
        safety_distance_m=d.safety_distance_m,
        speed_limit_mps=scenario.speed_limit_mps,
        gap_s=gap * (1.0 - 1e-12),
        band_ratio=d.wavelength_band_ratio,
    )
    anchor = d.horizontal_offset_rad if d.horizontal_offset_rad is not None else 0.0
    return optimise_offsets(net, band, anchor_rad=anchor), band


def _violation_message(
    bad: list[Residual], tol: float, band: WavelengthBand | None, optimised: bool
) -> str:
    worst = max(bad, key=lambda r: abs(r.residual_rad))
    how = (
        f"no offsets and wavelengths in [{band.min_m:.6g}, {band.max_m:.6g}] m "
        f"(lower bound: {band.min_reason}; upper: {band.max_reason}) satisfy every constraint; "
        "the design with the smallest worst residual still "
        if optimised and band is not None
        else "network design "
    )
    lines = [
        f"{how}violates {len(bad)} constraint(s) (tolerance {tol:g} rad); "
        f"worst: {worst.kind} at {worst.intersection} between segments {worst.seg_a} and "
        f"{worst.seg_b}: residual {worst.residual_rad:+.6f} rad = {worst.residual_m:+.4f} m",
    ]
    for r in sorted(bad, key=lambda r: -abs(r.residual_rad))[:20]:
        lines.append(
            f"  {r.kind} {r.intersection} {r.seg_a}->{r.seg_b}: "
            f"{r.residual_rad:+.6f} rad ({r.residual_m:+.4f} m)"
        )
    if not optimised:
        lines.append(
            "  (design.offsets = 'auto' or 'optimise' chooses offsets and per-segment "
            "wavelengths by optimisation)"
        )
    return "\n".join(lines)


def design_report(dsg: Design) -> dict[str, object]:
    """JSON-ready report of a design (used by ``kv2x design --json``)."""
    net = dsg.network
    desc = net.describe()
    segs = desc["segments"]
    assert isinstance(segs, list)
    demand = (
        dsg.segment_demand_veh_h
        if dsg.segment_demand_veh_h is not None
        else np.full(len(segs), np.nan)
    )
    per_seg = zip(
        segs, dsg.offsets_rad, dsg.wavelengths_m, dsg.speeds_mps, dsg.segment_gaps_s, demand,
        strict=True,
    )
    for seg, off, lam, v, gap, q in per_seg:
        seg["offset_rad"] = float(off)
        seg["wavelength_m"] = float(lam)
        seg["speed_mps"] = float(v)
        seg["capacity_veh_h"] = 3600.0 * float(v) / float(lam)
        seg["gap_s"] = float(gap)
        seg["demand_veh_h"] = float(q)
    band = dsg.band
    return {
        "intersections": desc["intersections"],
        "segments": segs,
        "wavelength_m": dsg.wavelength_m,
        "speed_mps": dsg.speed_mps,
        "omega_rad_s": dsg.omega_rad_s,
        "coupling_rad_s": dsg.coupling_rad_s,
        "max_servicing_residual_rad": dsg.max_servicing_residual_rad,
        "max_continuity_residual_rad": dsg.max_continuity_residual_rad,
        "capacity_veh_h": dsg.capacity_veh_h,
        "safety_gap_s": dsg.safety_gap_s,
        "target_gap_s": dsg.target_gap_s,
        "max_segment_demand_veh_h": dsg.max_segment_demand_veh_h,
        "over_capacity": dsg.over_capacity,
        "residuals": [r.__dict__ for r in dsg.residuals],
        "movements_without_phase_constraint": unphased_movements(net),
        "design_method": dsg.method,
        "segment_wavelengths_m": [float(x) for x in dsg.wavelengths_m],
        "wavelength_band_m": None if band is None else [band.min_m, band.max_m],
    }
