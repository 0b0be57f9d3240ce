"""Zenoh session configs: :func:`make_config` (mode, endpoints, scouting, lease, reconnection).
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from typing import Final, Literal

import zenoh

from agent.runtime.endpoints import validate_endpoint
from agent.runtime.zenoh_runtime import MAX_BATCH_BYTES, MIN_BATCH_BYTES

__all__ = ["Mode", "RECONNECT_RETRY", "make_config"]


Mode = Literal["peer", "client", "router"]
_MODES: frozenset[str] = frozenset({"peer", "client", "router"})

RECONNECT_RETRY: Final = {
    "period_init_ms": 250, "period_max_ms": 1000, "period_increase_factor": 2,
}
"""``connect/retry`` of client sessions (unless their config file sets one)."""


def make_config(
    mode: Mode,
    connect: Sequence[str] = (),
    listen: Sequence[str] = (),
    *,
    multicast_scouting: bool = False,
    gossip: bool = False,
    lease_ms: int | None = None,
    base: zenoh.Config | None = None,
    batch_bytes: int | None = None,
) -> zenoh.Config:
    """A zenoh config built with ``insert_json5`` (start from ``base`` if given, e.g. a file).

    Scouting (multicast and gossip) is off unless asked for, so tests stay on loopback and
    sessions meet only through explicit ``connect``/``listen`` endpoints. ``lease_ms`` sets
    ``transport/link/tx/lease`` (how fast a silent peer, and its liveliness tokens, expire).
    ``batch_bytes`` sets the largest batch the session sends and takes
    (``transport/link/tx/batch_size``, the smaller of the two ends' is used on a link) and its
    receive buffers (``transport/link/rx/buffer_size``): a received sample's payload is a slice
    of its batch's buffer, so every sample not yet copied out holds a whole buffer (zenoh's
    default 65535 bytes).
    """
    if mode not in _MODES:
        raise ValueError(f"mode {mode!r} is not one of {sorted(_MODES)}")
    for endpoint in (*connect, *listen):
        validate_endpoint(endpoint)
    if lease_ms is not None and lease_ms <= 0:
        raise ValueError(f"lease_ms={lease_ms} must be > 0")
    if batch_bytes is not None and not MIN_BATCH_BYTES <= batch_bytes <= MAX_BATCH_BYTES:
        raise ValueError(f"batch_bytes={batch_bytes} must be in [{MIN_BATCH_BYTES}, "
                         f"{MAX_BATCH_BYTES}]")
    conf = base if base is not None else zenoh.Config()
    conf.insert_json5("mode", json.dumps(mode))
    if connect or base is None:
        conf.insert_json5("connect/endpoints", json.dumps(list(connect)))
    if listen or base is None:
        conf.insert_json5("listen/endpoints", json.dumps(list(listen)))
    conf.insert_json5("scouting/multicast/enabled", json.dumps(bool(multicast_scouting)))
    conf.insert_json5("scouting/gossip/enabled", json.dumps(bool(gossip)))
    if lease_ms is not None:
        conf.insert_json5("transport/link/tx/lease", json.dumps(int(lease_ms)))
    if batch_bytes is not None:
        conf.insert_json5("transport/link/tx/batch_size", json.dumps(int(batch_bytes)))
        conf.insert_json5("transport/link/rx/buffer_size", json.dumps(int(batch_bytes)))
    if mode == "client" and json.loads(conf.get_json("connect/retry")) is None:
        # a lost router is retried every 0.25 s, backing off to 1 s (zenoh's default backs off
        # to 4 s): a restarted roadside router is found again within about a second
        conf.insert_json5("connect/retry", json.dumps(RECONNECT_RETRY))
    return conf
