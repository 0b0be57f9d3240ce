"""The rows of a road-network design: one continuity row per phased movement, one servicing
(slot) row per conflict pair, the demand per segment, and the stated fallback of every movement
that is not served by phase (:mod:`infrastructure.roads.design` solves the rows)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from agent.coordination.phase import TWO_PI
from agent.design.conflict_slots import pair_gap_s
from infrastructure.roads.graph import RoadConflict, RoadGraph, RoadMovement

#: Not served by phase: yields at its stop line to every conflicting movement
#: (:class:`infrastructure.roads.yield_rule.FallbackYield`; SUMO's own right of way for SUMO's
#: drivers).
FALLBACK_UNPHASED = "yield"


#: Phased movement whose continuity does not hold: re-phased on its exit.
FALLBACK_REPHASE = "rephase"


@dataclass(frozen=True)
class Row:
    """One design constraint: continuity of ``movement`` or the slot of a conflict pair."""

    kind: str  # "continuity" | "servicing"
    junction: str
    seg_a: int
    seg_b: int
    dist_a_m: float  # along seg_a's wavelength (kappa_a)
    dist_b_m: float  # along seg_b's wavelength (kappa_b)
    slot_rad: float  # servicing: the required separation delta; continuity: 0
    movement: int  # continuity: the movement; servicing: movement a
    movement_b: int = -1  # servicing: movement b
    conflict: RoadConflict | None = None


@dataclass(frozen=True)
class RowResult:
    """A row's residual: continuity wrapped to (-pi, pi]; servicing the shortfall of the
    separation below the slot (>= 0). ``held``: the MILP kept it."""

    row: Row
    residual_rad: float
    residual_m: float
    separation_rad: float  # servicing: circular separation in [0, pi]; continuity: nan
    held: bool
    #: servicing: the post-encroachment time of the pair on their slots at the safety
    #: monitor's zone, in continuous time (:func:`row_gaps_s`; the monitor, sampling every
    #: step, may read a step less) [s]; continuity: nan
    gap_s: float = math.nan
    #: servicing: not held because ``gap_s`` is below the design's gap, though the
    #: separation reaches the slot (:func:`infrastructure.roads.design.design_road_graph`)
    below_gap: bool = False


@dataclass(frozen=True)
class Fallback:
    """How a movement that is not served by phase crosses."""

    junction: str
    movement: str  # "from->to"
    direction: str
    fallback: str  # FALLBACK_UNPHASED | FALLBACK_REPHASE
    reason: str


# ---------------------------------------------------------------------------- rows
def _max_clique(nodes: list[int], edges: set[frozenset[int]]) -> int:
    """Size of the largest set of mutually conflicting movements (Bron-Kerbosch)."""
    adj = {v: {u for u in nodes if frozenset((u, v)) in edges} for v in nodes}
    best = 1 if nodes else 0

    def grow(r: int, p: set[int], x: set[int]) -> None:
        nonlocal best
        if not p and not x:
            best = max(best, r)
            return
        for v in list(p):
            grow(r + 1, p & adj[v], x & adj[v])
            p.discard(v)
            x.add(v)

    grow(0, set(nodes), set())
    return best


def design_rows(
    graph: RoadGraph, min_slot_rad: float = 0.0
) -> tuple[list[Row], dict[str, int]]:
    """Continuity of every phased movement and a slot row for every conflicting pair of phased
    movements, each asking for ``max(2 pi / k, min_slot_rad)`` (``k`` per junction: the
    largest mutually conflicting set; ``min_slot_rad``: the separation that keeps the design's
    gap, :func:`gap_separation_rad`); with ``k`` per junction."""
    segs = graph.segments
    rows: list[Row] = []
    for m in graph.movements:
        if m.phased:
            to = segs[m.to_segment]
            rows.append(
                Row("continuity", m.junction, m.from_segment, m.to_segment, 0.0,
                    to.length_m + m.length_m, 0.0, m.index)
            )
    phased_conf = [
        c for c in graph.conflicts
        if graph.movements[c.move_a].phased and graph.movements[c.move_b].phased
    ]
    k_of: dict[str, int] = {}
    for j in graph.junctions:
        cs = [c for c in phased_conf if c.junction == j]
        nodes = sorted({c.move_a for c in cs} | {c.move_b for c in cs})
        k_of[j] = _max_clique(nodes, {frozenset((c.move_a, c.move_b)) for c in cs}) if cs else 0
    for c in phased_conf:
        ma, mb = graph.movements[c.move_a], graph.movements[c.move_b]
        delta = max(TWO_PI / k_of[c.junction], min_slot_rad)
        # psi_b - psi_a = phi_b - phi_a + 2 pi (kappa_b d_b - kappa_a d_a) / lambda_0
        rows.append(
            Row("servicing", c.junction, ma.from_segment, mb.from_segment, -c.dist_a_m,
                c.dist_b_m, delta, ma.index, mb.index, c)
        )
    return rows, k_of


# ---------------------------------------------------------------------------- gaps
def gap_separation_rad(
    omega_rad_s: float, gap_s: float, occupancy_m: float, shortest_wavelength_m: float
) -> float:
    """The service-phase separation [rad] that keeps ``gap_s`` between two crossing
    vehicles on waves no shorter than ``shortest_wavelength_m``: ``omega G + 2 pi (2 h + L) /
    lambda_min`` (a zone occupied over ``occupancy_m = 2 h + L`` of the path takes ``(2 h +
    L) / v_p`` at ``v_p = omega lambda_p / 2 pi``, longest on the shortest wave; at most pi)."""
    return min(math.pi, omega_rad_s * gap_s + TWO_PI * occupancy_m / shortest_wavelength_m)


def row_gaps_s(
    rows: list[Row], phi: np.ndarray, lams: np.ndarray, omega_rad_s: float, entry_m: float,
    exit_m: float,
) -> np.ndarray:
    """Per row the post-encroachment time [s] of two vehicles on their slots
    (:func:`agent.design.conflict_slots.pair_gap_s`: both orders, each approach at its wave
    speed ``omega lambda_p / 2 pi``) at a zone occupied from the front ``entry_m`` before the
    conflict point until it is ``exit_m`` past it (the safety monitor's, :func:`infrastructure.
    roads.yield_rule.zone_extent_m`); nan for continuity rows."""
    out = np.full(len(rows), math.nan)
    for q, r in enumerate(rows):
        if r.kind != "servicing":
            continue
        la, lb = float(lams[r.seg_a]), float(lams[r.seg_b])
        psi_a = float(phi[r.seg_a]) - TWO_PI * r.dist_a_m / la  # dist_a_m = -d_a
        psi_b = float(phi[r.seg_b]) + TWO_PI * r.dist_b_m / lb
        out[q] = pair_gap_s(psi_b - psi_a, omega_rad_s, omega_rad_s * la / TWO_PI,
                            omega_rad_s * lb / TWO_PI, entry_m, exit_m)
    return out


def demote_below_gap(
    held: np.ndarray, residual_rad: np.ndarray, gaps_s: np.ndarray, min_gap_s: float,
    omega_rad_s: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(held, below, residual)``: the held rows whose gap ``gaps_s`` (:func:`row_gaps_s`;
    nan for continuity rows, never below) is under ``min_gap_s`` are ``below`` and no longer
    held, their residual at least the phase they lack, ``omega (min_gap - gap)``."""
    below = held & (np.nan_to_num(gaps_s, nan=math.inf) < min_gap_s)
    short = omega_rad_s * (min_gap_s - np.nan_to_num(gaps_s, nan=min_gap_s))
    return held & ~below, below, np.where(below, np.maximum(residual_rad, short), residual_rad)


# ---------------------------------------------------------------------------- demand
def segment_demand(graph: RoadGraph, rate_veh_h: float, turn_share: float) -> np.ndarray:
    """Expected flow of every segment [veh/h]: ``rate_veh_h`` into every entry; at a box the
    phased movement takes ``1 - turn_share`` and the other movements share the rest (all
    equally when none is phased). Propagated until what still circulates is below 1e-9 of the
    total (networks with cycles), at most 1000 passes."""
    n = len(graph.segments)
    outs: list[list[RoadMovement]] = [[] for _ in range(n)]
    for m in graph.movements:
        outs[m.from_segment].append(m)
    inflow = np.array([rate_veh_h if s.kind == "entry" else 0.0 for s in graph.segments])
    total = np.zeros(n)
    for _ in range(1000):
        total += inflow
        nxt = np.zeros(n)
        for s in np.flatnonzero(inflow):
            ms = outs[s]
            if not ms:
                continue
            ph = [m for m in ms if m.phased]
            rest = [m for m in ms if not m.phased]
            if ph and rest:
                nxt[ph[0].to_segment] += inflow[s] * (1.0 - turn_share)
                for m in rest:
                    nxt[m.to_segment] += inflow[s] * turn_share / len(rest)
            else:
                for m in ms:
                    nxt[m.to_segment] += inflow[s] / len(ms)
        inflow = nxt
        if inflow.sum() <= 1e-9 * max(total.sum(), 1.0):
            break
    return total


def movement_name(graph: RoadGraph, m: RoadMovement) -> str:
    """``from->to`` edge ids."""
    return f"{graph.segments[m.from_segment].id}->{graph.segments[m.to_segment].id}"


def movement_fallbacks(graph: RoadGraph, results: list[RowResult]) -> list[Fallback]:
    out: list[Fallback] = []
    mv = graph.movements
    phased_foes: dict[int, list[str]] = {m.index: [] for m in mv}
    for c in graph.conflicts:
        a, b = mv[c.move_a], mv[c.move_b]
        if a.phased and not b.phased:
            phased_foes[b.index].append(movement_name(graph, a))
        if b.phased and not a.phased:
            phased_foes[a.index].append(movement_name(graph, b))
    for m in mv:
        if m.phased:
            continue
        approach = graph.segments[m.from_segment].id
        foes = sorted(phased_foes[m.index])
        why = (
            "U-turn" if m.direction in ("t", "T") else
            "its exit is served in phase by another movement"
            if any(o.phased and o.to_segment == m.to_segment for o in mv) else
            "its approach continues in phase by another movement"
        )
        out.append(
            Fallback(
                m.junction, movement_name(graph, m), m.direction, FALLBACK_UNPHASED,
                f"no phase ({why}): yields at its stop line on {approach} to every conflicting "
                "movement (infrastructure.roads.yield_rule)"
                + (f" to the phased flows {foes}" if foes else "")
                + "; takes its exit's phase by the spacing reset",
            )
        )
    for r in results:
        if r.held:
            continue
        row = r.row
        if row.kind == "continuity":
            m = mv[row.movement]
            out.append(
                Fallback(
                    m.junction, movement_name(graph, m), m.direction, FALLBACK_REPHASE,
                    f"continuity residual {r.residual_rad:+.6f} rad ({r.residual_m:+.4f} m): "
                    f"re-phased on {graph.segments[m.to_segment].id} by the spacing reset",
                )
            )
        else:
            assert row.conflict is not None
            ya = row.conflict.yielder
            y = mv[ya] if ya >= 0 else mv[row.movement_b]
            other = mv[row.movement] if y.index == row.movement_b else mv[row.movement_b]
            why = (
                f"slot separation {r.separation_rad:.6f} rad >= {row.slot_rad:.6f} rad, but "
                f"its gap {r.gap_s:.3f} s at the monitor's conflict zone is below the "
                f"design's g + dt (shortfall {r.residual_rad:.6f} rad)" if r.below_gap else
                f"slot separation {r.separation_rad:.6f} rad < {row.slot_rad:.6f} rad "
                f"(shortfall {r.residual_m:.4f} m)"
            )
            out.append(
                Fallback(
                    y.junction, movement_name(graph, y), y.direction, FALLBACK_UNPHASED,
                    f"{why} with {movement_name(graph, other)}: "
                    f"yields at its stop line on {graph.segments[y.from_segment].id} to every "
                    "conflicting movement (infrastructure.roads.yield_rule)",
                )
            )
    return out
