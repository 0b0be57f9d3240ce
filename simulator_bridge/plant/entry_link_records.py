"""The records of :class:`simulator_bridge.plant.entry_link.EntryLinks`: its report counters
(the summary's ``entry_link`` block), its per-vehicle charges, and the per-step layout of the
link vehicles that its update shares between advance, check and queue count."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import NamedTuple

from agent.arrays import FloatArray, IntArray


@dataclass
class EntryLinkReport:
    """Counters of the link (the summary's ``entry_link`` block)."""

    length_m: float
    collisions: int = 0
    headway_violations: int = 0
    min_front_gap_m: float = math.inf
    queue_max_veh: int = 0  # largest queue of one entry (link + spill-back) [veh]
    spillback_max_veh: int = 0  # largest spill-back point queue of one entry [veh]
    #: Vehicles whose insertion at the link's upstream end waited more than a step (the
    #: last vehicle closer than the insertion clearance: a Poisson arrival close behind the
    #: previous one, or a queue reaching back to the link's start), and the longest wait [s].
    insertion_wait_vehicles: int = 0
    insertion_wait_s_max: float = 0.0
    held_vehicles: int = 0  # vehicles refused at least once at a gated admission point
    link_vehicles_max: int = 0  # most vehicles on one link at once
    queue_reach_max_m: float = 0.0  # furthest upstream a queued vehicle stood [m]
    _coll_pairs: set[tuple[int, int]] = field(default_factory=set)
    _head_pairs: set[tuple[int, int]] = field(default_factory=set)

    def as_dict(self) -> dict[str, object]:
        """JSON-ready counters."""
        gap = None if not math.isfinite(self.min_front_gap_m) else round(self.min_front_gap_m, 4)
        return {
            "length_m": self.length_m,
            "collisions": self.collisions,
            "headway_violations": self.headway_violations,
            "min_front_gap_m": gap,
            "queue_max_veh": self.queue_max_veh,
            "spillback_max_veh": self.spillback_max_veh,
            "insertion_wait_vehicles": self.insertion_wait_vehicles,
            "insertion_wait_s_max": round(self.insertion_wait_s_max, 3),
            "held_vehicles": self.held_vehicles,
            "link_vehicles_max": self.link_vehicles_max,
            "queue_reach_max_m": round(self.queue_reach_max_m, 2),
        }


@dataclass(frozen=True)
class EntryLinkResult:
    """Per-vehicle charges of the link (arrays over the demand's vehicles)."""

    #: Free time outside the measured section [s]: the link distance actually driven at the
    #: entry speed, minus (plus) what the vehicle drove before (after) the admission point at
    #: the delay reference speed; subtract from ``exit - arrival`` for the section's travel time.
    free_s: FloatArray
    #: Link fuel minus the cruise fuel of the same distance at the entry speed [g].
    fuel_excess_g: FloatArray
    brake_j: FloatArray  # braking loss on the link [J]
    spill_wait_s: FloatArray  # time in the spill-back point queue [s] (idle fuel)
    admit_pos_m: FloatArray  # position at admission, link frame (0 = admission point) [m]


class LinkLayout(NamedTuple):
    """Every link vehicle stacked (entries in order, front first) and where each link sits."""

    ids: IntArray
    sizes: list[int]  # vehicles on each entry's link
    ends: IntArray  # one past each link's last row
    heads: IntArray  # rows of the link heads (non-empty links only)
    head_seg: IntArray  # their entry segments


__all__ = ["EntryLinkReport", "EntryLinkResult", "LinkLayout"]
