"""The JSON-ready report of a road-network design (``kv2x design --net --json``)."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from infrastructure.roads.design import RoadDesign
from infrastructure.roads.rows import (
    movement_name,
)


def road_design_report(d: RoadDesign) -> dict[str, object]:
    """JSON-ready report (``kv2x design --net --json``): the keys of ``kv2x design --json``
    plus the rows, the slots per box and the fallbacks."""
    g = d.graph
    segs = _segment_rows(d)
    b = d.band
    max_q = float(np.max(d.demand_veh_h)) if len(d.demand_veh_h) else 0.0
    return {
        "source": g.source,
        "lane_policy": g.lane_policy,
        "intersections": _intersection_rows(d),
        "segments": segs,
        "wavelength_m": d.params.wavelength_m,
        "segment_wavelengths_m": [float(x) for x in d.wavelengths_m],
        "wavelength_band_m": [b.min_m, b.max_m],
        "speed_mps": d.params.speed_mps,
        "omega_rad_s": d.omega_rad_s,
        "max_servicing_residual_rad": d.max_residual_rad("servicing"),
        "max_continuity_residual_rad": d.max_residual_rad("continuity"),
        "max_held_residual_rad": max(
            d.max_residual_rad("servicing", True), d.max_residual_rad("continuity", True)
        ),
        "tolerance_rad": d.params.tolerance_rad,
        # rows the MILP held (to HiGHS' 1e-7) whose polished residual is still above tolerance
        "held_rows_above_tolerance": sum(
            1 for r in d.rows if r.held and abs(r.residual_rad) > d.params.tolerance_rad
        ),
        "capacity_veh_h": d.capacity_veh_h,
        # the least gap of two vehicles served by phase as the safety monitor measures it
        # (conflict zone 2 W + L), at least target_gap_s (its tolerance: design.GAP_TOL_S)
        "safety_gap_s": d.safety_gap_s,
        "target_gap_s": d.params.gap_s,
        "zone_occupancy_m": d.params.zone_occupancy_m,
        "servicing_rows_below_gap": d.rows_below_gap,
        "max_segment_demand_veh_h": max_q,
        "demand_exceeds_capacity": [
            s["id"] for s in segs if float(s["demand_veh_h"]) > d.capacity_veh_h
        ],
        "residuals": _constraint_rows(d),
        "violated_constraints": d.violated_rows,
        "fallback_movements": [f.__dict__ for f in d.fallbacks],
        "links_not_modelled": list(g.links_not_modelled),
        "design_method": "milp",
        "milp_status": d.status,
        "milp_node_limit": d.params.node_limit,
        "milp_time_limit_s": d.params.time_limit_s,
        "milp_time_limit_hit_stages": list(d.time_limited_stages),
    }


def _segment_rows(d: RoadDesign) -> list[dict[str, Any]]:
    """One entry per segment: its lane, limits, offset, wavelength, speed, capacity, gap and
    demand."""
    g = d.graph
    segs = []
    for s, off, lam, v, gap, q in zip(
        g.segments, d.offsets_rad, d.wavelengths_m, d.speeds_mps, d.segment_gaps_s,
        d.demand_veh_h, strict=True,
    ):
        segs.append(
            {
                "id": s.id, "lane": s.lane_id, "kind": s.kind, "length_m": s.length_m,
                "speed_limit_mps": s.speed_limit_mps, "from": s.from_node, "to": s.to_node,
                "offset_rad": float(off), "wavelength_m": float(lam), "speed_mps": float(v),
                "capacity_veh_h": 3600.0 * float(v) / float(lam), "gap_s": float(gap),
                "demand_veh_h": float(q),
            }
        )
    return segs


def _intersection_rows(d: RoadDesign) -> list[dict[str, Any]]:
    """One entry per junction: its approaches, movements, conflict count and slots."""
    g = d.graph
    inters = []
    for j in g.junctions:
        inters.append(
            {
                "id": j,
                "approaches": sorted(
                    {g.segments[m.from_segment].id for m in g.movements if m.junction == j}
                ),
                "movements": [
                    {
                        "from": g.segments[m.from_segment].id, "to": g.segments[m.to_segment].id,
                        "direction": m.direction, "turn_deg": m.turn_deg,
                        "length_m": round(m.length_m, 6), "phased": m.phased,
                        "link_index": m.link_index,
                    }
                    for m in g.movements if m.junction == j
                ],
                "conflicts": sum(1 for c in g.conflicts if c.junction == j),
                "slots": d.slots.get(j),
            }
        )
    return inters


def _constraint_rows(d: RoadDesign) -> list[dict[str, Any]]:
    """One entry per servicing/continuity row: where it is, its slot, separation and
    residual, and whether the MILP held it."""
    g = d.graph
    rows = []
    for r in d.rows:
        row = r.row
        m = g.movements[row.movement]
        rows.append(
            {
                "kind": row.kind, "intersection": row.junction,
                "seg_a": g.segments[row.seg_a].id, "seg_b": g.segments[row.seg_b].id,
                "movement": movement_name(g, m),
                "movement_b": movement_name(g, g.movements[row.movement_b])
                if row.movement_b >= 0 else None,
                "slot_rad": row.slot_rad if row.kind == "servicing" else None,
                "separation_rad": None if math.isnan(r.separation_rad) else r.separation_rad,
                "residual_rad": r.residual_rad, "residual_m": r.residual_m, "held": r.held,
                "gap_s": None if math.isnan(r.gap_s) else r.gap_s, "below_gap": r.below_gap,
            }
        )
    return rows
