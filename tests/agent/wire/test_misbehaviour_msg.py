"""The misbehaviour report family: registered at import, bound to its key, strict."""

from __future__ import annotations

import pytest

from agent import wire
from agent.wire import DropReason, WireError

NET = "kvmb"


def _report(**kw: object) -> wire.MisbehaviourReport:
    base: dict[str, object] = dict(sender_id="plant", epoch=3, seq=0, stamp_ns=10, vehicle_id="4",
                                   flagged=True, step=90, t_s=9.0, since_step=10,
                                   reasons=("position",))
    base.update(kw)
    return wire.MisbehaviourReport(**base)  # type: ignore[arg-type]


def test_roundtrip_on_its_key() -> None:
    msg = _report()
    key = wire.key_for(NET, msg)
    assert key == wire.misbehaviour_key(NET, "4") == f"kv2x/{NET}/misbehaviour/4"
    assert wire.decode(key, wire.encode(msg)) == msg
    assert wire.parse_key(key).kind is wire.KeyKind.MISBEHAVIOUR
    assert wire.misbehaviour_subscription(NET) == f"kv2x/{NET}/misbehaviour/*"


def test_vehicle_bound_to_the_key() -> None:
    with pytest.raises(WireError) as exc:
        wire.decode(wire.misbehaviour_key(NET, "5"), wire.encode(_report()))
    assert exc.value.reason is DropReason.SPOOFED


@pytest.mark.parametrize(
    "bad",
    [dict(flagged=True, reasons=()), dict(flagged=False), dict(since_step=91),
     dict(reasons=("speed",)), dict(extra=1)],
)
def test_inconsistent_reports_refused(bad: dict[str, object]) -> None:
    with pytest.raises((ValueError, TypeError)):
        _report(**bad)


def test_string_step_refused_on_decode() -> None:
    payload = wire.encode(_report()).replace(b'"step":90', b'"step":"90"')
    with pytest.raises(WireError) as exc:
        wire.decode(wire.misbehaviour_key(NET, "4"), payload)
    assert exc.value.reason is DropReason.MALFORMED
