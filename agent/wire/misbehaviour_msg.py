"""The misbehaviour family: the roadside's report on one vehicle (:class:`MisbehaviourReport`).

Key ``kv2x/<network>/misbehaviour/<vehicle>`` (:func:`wire.misbehaviour_key`), published by the
roadside detector (:mod:`agent.safety.misbehaviour`, hosted by the plant node) when it reports or
clears a vehicle, and again every second while a vehicle stays reported (for late joiners and
restarted agents). Under ``--secure`` only the plant's identity may put it (the router's ACL,
:mod:`infrastructure.security.acl`); a receiver also drops a report whose ``sender_id`` is not the
roadside's it trusts. Registered in the default registry by :mod:`agent.wire.codec`.
"""

from __future__ import annotations

from typing import Annotated, Literal

import msgspec

from agent.wire.header import MessageHeader
from agent.wire.struct_units import Id, StepIndex, TimeS

__all__ = ["MisbehaviourReport"]

ReasonName = Literal["position", "rate"]


class MisbehaviourReport(MessageHeader, frozen=True, kw_only=True):
    """Roadside verdict on one vehicle's phase claims (roadside -> every agent)."""

    vehicle_id: Id
    flagged: bool
    """True: the vehicle is reported (exclude it from the mean field, plan around its perceived
    state); False: cleared (its claims are consistent again)."""
    step: StepIndex
    """Plant step of the verdict."""
    t_s: TimeS
    """Simulation time of the verdict [s]."""
    since_step: StepIndex
    """First step of the run of failing (flagged) or passing (cleared) claims that decided it."""
    reasons: Annotated[tuple[ReasonName, ...], msgspec.Meta(max_length=2)] = ()
    """Checks that failed during the run (``position``: claimed vs perceived phase; ``rate``:
    phase rate out of the kinematic band); empty for a clearing."""

    def _consistent(self) -> None:
        if self.since_step > self.step:
            raise ValueError(f"since_step={self.since_step} is after step={self.step}")
        if self.flagged != bool(self.reasons):
            raise ValueError(f"flagged={self.flagged} needs reasons, a clearing none "
                             f"(reasons={self.reasons!r})")

