"""Builders shared by the slot manager tests: the hand geometry of test_wave_slots.py as wire
hops, an agent-side message maker (headers numbered per stream) and a manager factory."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from agent import wire
from infrastructure.slots.manager_core import SlotManagerCore
from infrastructure.slots.wave_slots import WaveSlotScheduler

NET = "net"
MANAGER = "m1"

# Corridor: lane 0 (entry) -> node 0 -> lane 1 -> node 1 -> lane 2 (exit) -> node 2.
# Crossing flow at node 1: lane 3 (entry) -> node 1 -> lane 4 (exit) -> node 3.
# Movements: 0 = node 0 straight, 1 = node 1 horizontal straight, 2 = node 1 vertical.
H_ROUTE = (
    wire.SlotHopWire(node=0, movement=0, lane=0),
    wire.SlotHopWire(node=1, movement=1, lane=1, min_step_slots=10, max_step_slots=20),
    wire.SlotHopWire(node=2, movement=-1, lane=2, min_step_slots=6, max_step_slots=12),
)
V_ROUTE = (
    wire.SlotHopWire(node=1, movement=2, lane=3),
    wire.SlotHopWire(node=3, movement=-1, lane=4, min_step_slots=6, max_step_slots=12),
)
ALL_NODES = (0, 1, 2, 3)


def scheduler(ttl_s: float = 1.0, sep: int = 1) -> WaveSlotScheduler:
    """Conflict 1 <-> 2 at node 1, ``sep`` slots of separation and of headway."""
    return WaveSlotScheduler([(1, 2)], conflict_sep_slots=sep, headway_sep_slots=sep,
                             grant_ttl_s=ttl_s)


def manager(nodes: Sequence[int] = ALL_NODES, *, manager_id: str = MANAGER,
            ttl_s: float = 1.0, sep: int = 1, **kw: Any) -> SlotManagerCore:
    """A manager core on the hand geometry."""
    return SlotManagerCore(manager_id, nodes, scheduler(ttl_s, sep), epoch=7, **kw)


class Agent:
    """One vehicle's side of the protocol: builds its messages with per-stream ``seq``."""

    def __init__(self, vehicle_id: str, epoch: int = 11) -> None:
        self.vehicle_id = vehicle_id
        self.epoch = epoch
        self.seq: dict[tuple[str, str], int] = {}
        self.request_id = 0

    def _header(self, kind: str, manager_id: str) -> dict[str, Any]:
        seq = self.seq.get((kind, manager_id), 0)
        self.seq[(kind, manager_id)] = seq + 1
        return {"sender_id": self.vehicle_id, "epoch": self.epoch, "seq": seq,
                "stamp_ns": 1_000 + seq, "vehicle_id": self.vehicle_id,
                "manager_id": manager_id}

    def request(self, hops: tuple[wire.SlotHopWire, ...], earliest: int, t_s: float = 0.0, *,
                window: int = 30, key: float | None = None, manager_id: str = MANAGER,
                request_id: int | None = None, **kw: Any) -> wire.SlotRequestMsg:
        if request_id is None:
            self.request_id += 1
            request_id = self.request_id
        return wire.SlotRequestMsg(
            **self._header("request", manager_id), request_id=request_id, hops=hops,
            earliest_slot=earliest, latest_slot=earliest + window, t_s=t_s,
            lane_key=t_s if key is None else key, **kw)

    def confirm(self, grant_id: int, t_s: float = 0.0, *,
                manager_id: str = MANAGER) -> wire.SlotConfirmMsg:
        return wire.SlotConfirmMsg(**self._header("confirm", manager_id), grant_id=grant_id,
                                   t_s=t_s)

    def release(self, grant_id: int, t_s: float = 0.0, *,
                manager_id: str = MANAGER) -> wire.SlotReleaseMsg:
        return wire.SlotReleaseMsg(**self._header("release", manager_id), grant_id=grant_id,
                                   t_s=t_s)


def send(core: SlotManagerCore, msg: wire.Message, *, tick: bool = True) -> list[wire.Message]:
    """Encode ``msg`` onto its key and feed the bytes to ``core`` (the receive path), the
    manager clock first advanced to the message's ``t_s`` (unless ``tick`` is false)."""
    now_s = getattr(msg, "t_s", None) if tick else None
    return core.take(wire.key_for(NET, msg), wire.encode(msg), now_s=now_s, stamp_ns=5)


def only(out: list[wire.Message], model: type[Any]) -> Any:
    """The one message of ``out``, checked to be a ``model``."""
    assert len(out) == 1, out
    assert isinstance(out[0], model), out[0]
    return out[0]
