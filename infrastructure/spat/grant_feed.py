"""The grant side of ``kv2x spat --controller kuramoto-slots`` (pure, no zenoh).

Under ``kv2x up --controller kuramoto-slots`` the roadside half-wave slot manager
(``kv2x wave-slots``, :mod:`infrastructure.slots.wave_node`) sends every vehicle its grant on
``kv2x/<net>/slot_grant/<plant>/<vehicle>`` (a :class:`~agent.wire.slot_msgs.SlotGrantMsg`;
a :class:`~agent.wire.slot_msgs.SlotRevokeMsg` on ``slot_revoke/<plant>/<vehicle>`` drops one).
:class:`GrantFeed` screens those payloads with a :class:`wire.ReceiveFilter` (malformed,
spoofed, duplicated, out-of-order ones counted and dropped, never raised), keeps the newest
grant of every vehicle in a :class:`~infrastructure.spat.grant_ledger.GrantLedger` (an older
``grant_id`` is counted ``stale`` and dropped; a grant of another manager is counted
``other_manager``) and builds each tick's SPaT of every intersection with a
:class:`~infrastructure.spat.grant_build.GrantSpatBroadcaster` (green only around the box
instants granted to a movement; each message checked for conflicting greens, the failsafe
instead of one that fails).

Clock: the grants' ``clock_t_s`` is the plant's simulation time, so the feed runs on the
broadcaster's ``sim`` clock (:class:`~infrastructure.spat.broadcast.FeedClock`: the newest
stamp of a phase or a grant, read as seconds after the Unix epoch), which
:class:`~agent.runtime.process_config.SpatConfig` requires with this controller. The flashing-red
failsafe is shown before any grant carried a clock, while the phase feed is silent (the
caller's ``feed_ok``), and for a tick whose held instants are inconsistent (one box instant
held by two vehicles: counted ``held_errors``; e.g. two re-grants taken in between).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from agent import wire
from agent.design.network_design import Design
from agent.safety.wave_clock import slot_clock
from agent.scenario.model import Scenario
from agent.wire.slot_msgs import SlotGrantMsg, SlotRevokeMsg
from infrastructure.spat.grant_build import GrantSpatBroadcaster
from infrastructure.spat.grant_ledger import GrantLedger
from infrastructure.spat.plan import SpatNodeConfig
from infrastructure.spat.slot_grants import grant_timing
from infrastructure.spat.windows import IntersectionSignalSpec

__all__ = ["GRANT_SEQ_WINDOW", "GrantFeed", "grant_subscriptions"]

GRANT_SEQ_WINDOW = 2**31
"""The grants' ``seq`` is the plant's counter over every vehicle, so one vehicle's stream has
gaps as large as the grants sent to the others in between; only a repeated or lower ``seq`` is
dropped (the ledger's ``grant_id`` order decides which grant is newest)."""


def grant_subscriptions(network: str, plant_id: str) -> tuple[str, str]:
    """``kv2x/<net>/slot_grant/<plant>/*`` and ``kv2x/<net>/slot_revoke/<plant>/*``."""
    sub = wire.slot_manager_subscription
    return (sub(network, wire.KeyKind.SLOT_GRANT, plant_id),
            sub(network, wire.KeyKind.SLOT_REVOKE, plant_id))


class GrantFeed:
    """Screened grants in, grant-derived SPaT out (module docstring)."""

    def __init__(
        self,
        scenario: Scenario,
        dsg: Design,
        specs: Sequence[IntersectionSignalSpec],
        node_cfg: SpatNodeConfig,
        *,
        network: str,
        plant_id: str = "plant",
        sender_id: str = "spat",
    ) -> None:
        half = slot_clock(scenario, dsg)
        self.plant_id = wire.validate_id(plant_id, "plant id")
        self.ledger = GrantLedger(half.network, half.offsets_rad, half.omega_rad_s)
        self.broadcaster = GrantSpatBroadcaster(
            specs, grant_timing(half, scenario, node_cfg), network=network, sender_id=sender_id
        )
        self.filter = wire.ReceiveFilter(
            max_age_ns=None, stream_ttl_ns=10**18, seq_window=GRANT_SEQ_WINDOW
        )
        self.counts: dict[str, int] = dict.fromkeys(
            ("other_manager", "held_errors", "feed_failsafe_ticks"), 0
        )
        self.first_held_error: str | None = None

    def take(self, items: Sequence[tuple[str, bytes]], now_ns: int) -> int:
        """Screen drained grant / revoke payloads into the ledger; the number taken."""
        taken = 0
        for key, payload in items:
            msg = self.filter.accept(key, payload, now_ns)
            if not isinstance(msg, (SlotGrantMsg, SlotRevokeMsg)):
                continue  # dropped and counted by the filter (or another kind: not ours)
            if msg.manager_id != self.plant_id:
                self.counts["other_manager"] += 1
                continue
            if isinstance(msg, SlotGrantMsg):
                taken += self.ledger.take(msg)
            else:
                taken += self.ledger.revoke(msg)
        return taken

    @staticmethod
    def grant_stamps(items: Sequence[tuple[str, bytes]]) -> list[int]:
        """The stamps of the decodable grants among ``items`` (for the sim clock)."""
        out = []
        for key, payload in items:
            try:
                msg = wire.decode(key, payload)
            except wire.WireError:
                continue  # the receive filter counts it
            if isinstance(msg, SlotGrantMsg):
                out.append(msg.stamp_ns)
        return out

    def tick(self, now_s: float, *, feed_ok: bool, coherence_r: float = 1.0
             ) -> list[wire.SpatWireMsg]:
        """Every intersection's checked message at ``now_s`` (simulation seconds)."""
        held: dict[str, dict[int, int]] = {}
        clocks: dict[str, Any] = {}
        try:
            held = self.ledger.held(now_s)
            clocks = self.ledger.clocks(now_s)
        except ValueError as exc:  # one instant held twice: the failsafe for this tick
            self.counts["held_errors"] += 1
            if self.first_held_error is None:
                self.first_held_error = f"at {now_s:.2f} s: {exc}"
            held, clocks = {}, {}
        if not feed_ok:
            self.counts["feed_failsafe_ticks"] += 1
            clocks = {}
        return self.broadcaster.tick(now_s, held, clocks, coherence_r=coherence_r)

    def report(self) -> dict[str, Any]:
        """The grant feed's counters (JSON-ready)."""
        return {
            "rx": self.filter.summary(),
            "ledger": dict(self.ledger.counts),
            **self.counts,
            "first_held_error": self.first_held_error,
            "broadcaster": self.broadcaster.report(),
        }
