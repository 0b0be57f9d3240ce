"""The audit of every published SPaT message: decoded again and re-checked for conflicting
greens, counted per intersection (:class:`SpatAudit`, the ``audit`` entry of the report)."""

from __future__ import annotations

import logging
from collections.abc import Sequence
from typing import Any

from agent import wire
from agent.wire.spat_model import FAILSAFE_STATUS, FLASHING_RED
from infrastructure.spat.check import ConflictFinding, conflicting_green_pairs
from infrastructure.spat.windows import IntersectionSignalSpec

LOG = logging.getLogger("kv2x.spat")
SpatWireMsg = wire.SpatWireMsg

class SpatAudit:
    """Checks every SPaT payload the broadcaster publishes, decoded as a receiver would.

    :meth:`record` decodes the published bytes with ``registry`` (``wire.decode``: the key must
    match the message) and counts, per intersection: ``messages``, ``normal``,
    ``all_red_flash`` (failsafe status bits and every signal group's current event
    flashing red) and ``conflicting_green_messages``: messages in which two groups that conflict
    in ``specs`` (the design's conflict relation, :func:`signal_specs`) are announced in a
    proceed state (:data:`~agent.wire.spat_model.PROCEED_STATES`) over a common interval, now
    or
    in a future event (:func:`~infrastructure.spat.check.conflicting_green_pairs`). The
    broadcaster
    refuses such a message before publishing it, so this count must stay 0; the first finding
    is kept for the report. A payload that does not decode is counted in ``undecodable``."""

    def __init__(
        self, specs: Sequence[IntersectionSignalSpec], registry: wire.Registry = wire.REGISTRY
    ) -> None:
        self.specs = tuple(specs)
        self.registry = registry
        self.per_intersection: dict[str, dict[str, int]] = {
            s.intersection_id: dict.fromkeys(
                ("messages", "normal", "all_red_flash", "conflicting_green_messages"), 0
            )
            for s in self.specs
        }
        self.undecodable = 0
        self.first_conflict: str | None = None

    def record(self, key: str, payload: bytes) -> list[ConflictFinding]:
        """Count one published payload; return the conflicts found in it (empty if safe)."""
        try:
            msg = wire.decode(key, payload, registry=self.registry)
        except wire.WireError as exc:
            self.undecodable += 1
            LOG.error("published SPaT on %s does not decode: %s", key, exc)
            return []
        if not isinstance(msg, SpatWireMsg) or msg.intersection_id not in self.per_intersection:
            self.undecodable += 1
            LOG.error("published payload on %s is not the SPaT of a known intersection", key)
            return []
        counts = self.per_intersection[msg.intersection_id]
        counts["messages"] += 1
        found = conflicting_green_pairs(msg.spat, self.specs)
        if found:
            counts["conflicting_green_messages"] += 1
            if self.first_conflict is None:
                f = found[0]
                self.first_conflict = (
                    f"{msg.intersection_id} seq {msg.seq}: groups {f.signal_group_a} "
                    f"({f.state_a}) and {f.signal_group_b} ({f.state_b}) from {f.from_s:+.1f} s "
                    f"to {f.to_s:+.1f} s"
                )
            LOG.error("published SPaT with conflicting greens: %s", found)
        if all(
            ist.status == FAILSAFE_STATUS
            and all(ms.state_time_speed[0].event_state == FLASHING_RED for ms in ist.states)
            for ist in msg.spat.intersections
        ):
            counts["all_red_flash"] += 1
        else:
            counts["normal"] += 1
        return found

    def report(self) -> dict[str, Any]:
        """Totals and per-intersection counts (JSON-ready)."""
        totals = {
            k: sum(c[k] for c in self.per_intersection.values())
            for k in ("messages", "normal", "all_red_flash", "conflicting_green_messages")
        }
        return {
            **totals,
            "undecodable": self.undecodable,
            "first_conflict": self.first_conflict,
            "per_intersection": {k: dict(v) for k, v in self.per_intersection.items()},
        }
