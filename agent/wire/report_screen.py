"""Receive side of the misbehaviour family: :class:`ReportScreen`, shared by every process that
leaves reported vehicles out (the agent's mean field, the roadside aggregator's sums).

A report counts only if it passes a :class:`wire.ReceiveFilter` (malformed, replayed,
out-of-order ones are dropped) and its ``sender_id`` is the roadside detector the receiver
trusts; any other sender's report is dropped and counted (under ``--secure`` the router's ACL
already refuses it). Owned by one thread; not locked.
"""

from __future__ import annotations

import logging
from collections.abc import Sequence
from typing import Any

from agent.wire.misbehaviour_msg import MisbehaviourReport
from agent.wire.receive import ReceiveFilter

__all__ = ["REPORT_TTL_NS", "ReportScreen"]

LOG = logging.getLogger("kv2x.wire")

REPORT_TTL_NS = 10_000_000_000
"""A misbehaviour report stream silent this long (receiver's monotonic clock) re-syncs [ns]: the
roadside repeats a standing report every second."""


class ReportScreen:
    """The vehicles the trusted roadside reports now (:attr:`excluded`), from screened reports.

    ``owner`` names the receiver in log lines; ``roadside_id`` is the only sender whose reports
    count.
    """

    def __init__(self, owner: str, roadside_id: str) -> None:
        self.owner = owner
        self.roadside_id = roadside_id
        self.filter = ReceiveFilter(max_age_ns=None, stream_ttl_ns=REPORT_TTL_NS)
        self.excluded: dict[str, int] = {}
        """Vehicles reported now, with the step of the report."""
        self.excluded_ever: dict[str, int] = {}
        """Every vehicle ever excluded, with the receiver's step (``at_step``) when it was."""
        self.accepted = 0
        self.foreign = 0
        """Reports from a sender that is not ``roadside_id``: dropped."""

    def take(self, items: Sequence[tuple[str, bytes]], rx_ns: int, at_step: int) -> None:
        """Screen drained ``(key, payload)`` reports (``rx_ns``: the receiver's monotonic clock;
        ``at_step``: the receiver's current step, for :attr:`excluded_ever`)."""
        for key, payload in items:
            msg = self.filter.accept(key, payload, rx_ns)
            if not isinstance(msg, MisbehaviourReport):
                continue
            if msg.sender_id != self.roadside_id:
                self.foreign += 1
                LOG.warning("%s: misbehaviour report on %s from %r, not the roadside %r: "
                            "dropped", self.owner, msg.vehicle_id, msg.sender_id,
                            self.roadside_id)
                continue
            self.accepted += 1
            vid = msg.vehicle_id
            if msg.flagged and vid not in self.excluded:
                self.excluded[vid] = msg.step
                self.excluded_ever.setdefault(vid, at_step)
                LOG.warning("%s: roadside reports vehicle %s (%s) since step %d: left out",
                            self.owner, vid, ",".join(msg.reasons), msg.step)
            elif not msg.flagged and vid in self.excluded:
                del self.excluded[vid]
                LOG.warning("%s: roadside cleared vehicle %s at step %d", self.owner, vid,
                            msg.step)

    def report(self) -> dict[str, Any]:
        """Counters for a run report."""
        return {
            "excluded": dict(sorted(self.excluded.items())),
            "excluded_ever": dict(sorted(self.excluded_ever.items())),
            "reports_accepted": self.accepted,
            "reports_foreign": self.foreign,
            "report_rx": self.filter.summary(),
        }
