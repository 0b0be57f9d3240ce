"""Whether the agent listens to its peers' phases (:class:`PhaseListening`): not while the plant
drives its vehicle, apart from the window in which the plant may take it back.

An orphan of the plant (its agent missed too many deadlines,
:class:`simulator_bridge.plant_process.orphans.OrphanPolicy`) is sent its vehicle's state only
on a *probe* (every few steps), outside the barrier list, and its phase comes from the
vehicle's position (:mod:`agent.onboard.plant_driven`): the peers' phases serve it nothing, and
where the system is overloaded receiving and decoding all of them every step is load it cannot
afford. So the agent undeclares its phase subscriptions (the router stops sending them;
:meth:`agent.runtime.zenoh_inbox.PeerPhaseInbox.pause`) once the plant shows it still drives
the vehicle after a probe: the own vehicle's proxy of a later step (published every step while
the vehicle is orphaned, before the step's states).

The plant takes the vehicle back at step ``k + 1`` only when the agent answered the probe ``k``
in time, and the agent then needs every peer's phase of ``k + 1`` for its first barrier step.
So on a probe's state the subscriptions are declared again (:meth:`PhaseListening.on_state`)
before the agent publishes its command: the declaration (zenoh's control priority, ahead of any
data) reaches the router before the command, the plant decides on the rejoin once it has the
command, and the peers publish their phases of ``k + 1`` only after the plant's states of
``k + 1``, so the router has the subscription before the first of them. On an outside step the
agent neither takes the peers' phases nor waits for them (nobody waits for its phase either):
its command is collected, not applied.

A forged own proxy (another sender on the key; the ACL of ``--secure`` refuses it) can at worst
make the agent stop listening early: if the plant takes it back, the state in the barrier
declares the subscriptions again, and its first step back may miss peers' phases (a barrier
miss, counted). No zenoh here: the inbox is any object with ``pause`` and ``resume``.
"""

from __future__ import annotations

import time
from collections.abc import Iterable, Sequence
from typing import Protocol

from agent import wire

__all__ = ["PhaseListening"]


class _Pausable(Protocol):
    paused: bool
    paused_drops: int

    def pause(self) -> None: ...

    def resume(self) -> None: ...


class _Item(Protocol):
    @property
    def key_expr(self) -> str: ...

    @property
    def payload(self) -> bytes: ...


class PhaseListening:
    """Pauses and resumes the phase inbox by the plant's barrier list and the own proxies.

    Per drained batch of the state inbox (which also receives the own vehicle's proxy key):
    :meth:`split` keeps the proxies aside and returns the rest; per step :meth:`on_state`
    first (True: take the peers' phases this step) and :meth:`settle` once the command is out
    (the proxies' verdict); :meth:`settle` also when a batch had no state.
    """

    def __init__(self, vid: str, proxy_key: str, inbox: _Pausable, stream_ttl_ns: int) -> None:
        self.vid = vid
        self.proxy_key = proxy_key
        """The own vehicle's proxy key (``kv2x/<net>/proxy/<vehicle>``)."""
        self.inbox = inbox
        self.probe_step: int | None = None
        """The outside step last answered with the phases subscribed (None: in the barrier,
        or the verdict on it is in)."""
        self.plant_id: str | None = None
        """The sender of the last state (the plant): only its proxies count."""
        self.filter = wire.ReceiveFilter(max_age_ns=None, stream_ttl_ns=stream_ttl_ns)
        self._proxies: list[tuple[str, bytes]] = []
        self.deaf_steps = 0
        """Outside steps answered without taking the peers' phases."""
        self.verdicts = 0
        """Own proxies that paused the phase inbox (the plant still drove the vehicle)."""

    def split(self, items: Iterable[_Item]) -> list[_Item]:
        """The items that are not the own proxies (those are kept for :meth:`settle`)."""
        out = []
        for item in items:
            if item.key_expr == self.proxy_key:
                self._proxies.append((item.key_expr, item.payload))
            else:
                out.append(item)
        return out

    def on_state(self, st: wire.StateMsg) -> bool:
        """Before the step of ``st``: subscribed again (an outside state is a probe: the plant
        may take the vehicle back at the next step; a state in the barrier needs the peers
        now). True when the step takes and waits for the peers' phases (in the barrier, or
        no barrier list)."""
        self.plant_id = st.sender_id
        self.inbox.resume()
        if st.active_ids is None or self.vid in st.active_ids:
            self.probe_step = None
            return True
        self.probe_step = st.step
        self.deaf_steps += 1
        return False

    def settle(self) -> None:
        """Take the own proxies kept by :meth:`split`: one of a step after the probe answered,
        from the plant, shows that the plant still drives the vehicle: pause the phase inbox
        until the next probe."""
        items, self._proxies = self._proxies, []
        if self.probe_step is None or self.inbox.paused:
            return  # no verdict pending: not decoded
        for msg in self._accepted(items):
            if msg.step > self.probe_step and msg.sender_id == self.plant_id:
                self.inbox.pause()
                self.probe_step = None
                self.verdicts += 1
                return

    def _accepted(self, items: Sequence[tuple[str, bytes]]) -> list[wire.ProxyMsg]:
        out, rx_ns = [], time.monotonic_ns()
        for key, payload in items:
            msg = self.filter.accept(key, payload, rx_ns)
            if isinstance(msg, wire.ProxyMsg) and msg.vehicle_id == self.vid:
                out.append(msg)
        return out

    def report(self) -> dict[str, int]:
        """The agent report's ``phase_listening`` block."""
        box = self.inbox
        return {"deaf_steps": self.deaf_steps, "verdicts": self.verdicts,
                "pauses": getattr(box, "pauses", 0), "resumes": getattr(box, "resumes", 0),
                "paused_drops": box.paused_drops}
