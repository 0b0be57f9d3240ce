"""The proxy family (issue 13): registered at import, bound to its key, screened like states."""

from __future__ import annotations

import json

import msgspec
import pytest

from agent import wire

NET = "kvtest"


PROXY: dict[str, object] = {
    "sender_id": "plant", "epoch": 7, "seq": 0, "stamp_ns": 1_000, "vehicle_id": "3",
    "step": 12, "t_s": 1.2, "segment_id": "H1_2", "s_m": -14.0, "speed_mps": 9.5,
    "accel_mps2": -1.0, "next_segment_id": "H1_3", "reason": "liveliness", "orphaned_step": 10,
}
"""A valid proxy's fields (tests override some)."""


def _proxy(**kw: object) -> wire.ProxyMsg:
    return wire.ProxyMsg(**{**PROXY, **kw})  # type: ignore[arg-type]


def test_proxy_round_trips_on_its_key_and_is_registered() -> None:
    msg = _proxy()
    key = wire.key_for(NET, msg)
    assert key == wire.proxy_key(NET, "3") == f"kv2x/{NET}/proxy/3"
    assert wire.KeyKind.PROXY in wire.REGISTRY.kinds()
    assert wire.decode(key, wire.encode(msg)) == msg
    assert wire.parse_key(key).ids == {"vehicle": "3"}


def test_proxy_refused_when_inconsistent_or_on_another_vehicles_key() -> None:
    with pytest.raises(ValueError, match="orphaned_step"):
        _proxy(orphaned_step=13)
    with pytest.raises(TypeError, match="phase_rad"):
        _proxy(phase_rad=0.0)  # a proxy carries no phase
    doc = {**msgspec.to_builtins(_proxy()), "phase_rad": 0.0}
    with pytest.raises(wire.WireError, match="phase_rad") as info:
        wire.decode(wire.proxy_key(NET, "3"), json.dumps(doc).encode())
    assert info.value.reason is wire.DropReason.MALFORMED
    with pytest.raises(wire.WireError) as info:
        wire.decode(wire.proxy_key(NET, "4"), wire.encode(_proxy()))
    assert info.value.reason is wire.DropReason.SPOOFED


def test_far_ahead_and_replayed_proxies_are_dropped_not_adopted() -> None:
    flt = wire.ReceiveFilter(max_age_ns=None, stream_ttl_ns=10**9)
    key = wire.proxy_key(NET, "3")
    for seq in (0, 1):
        assert flt.accept(key, wire.encode(_proxy(seq=seq)), 0) is not None
    assert flt.accept(key, wire.encode(_proxy(seq=1)), 0) is None  # replayed
    assert flt.accept(key, wire.encode(_proxy(seq=10**12)), 0) is None  # far ahead
    assert flt.accept(key, wire.encode(_proxy(seq=2)), 0) is not None  # genuine goes on
    assert flt.stream_drops()["proxy/3"] == {"duplicate": 1, "far_ahead": 1}
