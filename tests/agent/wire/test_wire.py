"""Pure tests of the wire protocol: keys, models, decode reasons, receive filter, latency."""

from __future__ import annotations

import json
import math
import textwrap
from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from agent import wire
from agent.wire import (
    AggregateMsg,
    CmdMsg,
    DropReason,
    PhaseMsg,
    ReceiveFilter,
    StateMsg,
    TrackerPath,
    WireError,
)
from tests.helpers import assert_python_ok

NET = "net"
NOW = 1_700_000_000_000_000_000  # ns since epoch
MAX_AGE = 500_000_000  # 0.5 s
PHASE_ATOL = 1e-9  # rad

# ------------------------------------------------------------------------------------------
# Builders
# ------------------------------------------------------------------------------------------


def phase_msg(**kw: object) -> PhaseMsg:
    base: dict[str, object] = dict(
        sender_id="v1", epoch=1, seq=0, stamp_ns=NOW, vehicle_id="v1", intersection_id="I11",
        segment_id="S3", phase_rad=1.0, omega_rad_s=0.5, speed_mps=12.0, s_m=-40.0,
    )
    base.update(kw)
    return PhaseMsg(**base)  # type: ignore[arg-type]


def phase_payload(**kw: object) -> bytes:
    return wire.encode(phase_msg(**kw))


def raw_phase(**kw: object) -> bytes:
    """A phase payload edited as JSON (bypasses model validation)."""
    doc = json.loads(phase_payload())
    doc.update(kw)
    return json.dumps(doc).encode()


PHASE_KEY = wire.phase_key(NET, "I11", "v1")


# ------------------------------------------------------------------------------------------
# Keys
# ------------------------------------------------------------------------------------------


def test_key_builders() -> None:
    assert wire.phase_key(NET, "I11", "v1") == "kv2x/net/phase/I11/v1"
    assert wire.state_key(NET, "v1") == "kv2x/net/state/v1"
    assert wire.cmd_key(NET, "v1") == "kv2x/net/cmd/v1"
    assert wire.spat_key(NET, "I11") == "kv2x/net/spat/I11"
    assert wire.aggregate_key(NET, "I11") == "kv2x/net/aggregate/I11"
    assert wire.design_key(NET) == "kv2x/net/design"
    assert wire.alive_key(NET, "agent", "v1") == "kv2x/net/alive/agent/v1"
    assert wire.phase_subscription(NET) == "kv2x/net/phase/**"
    assert wire.phase_subscription(NET, "I11") == "kv2x/net/phase/I11/*"
    assert wire.alive_subscription(NET, "agent") == "kv2x/net/alive/agent/*"
    assert wire.alive_subscription(NET) == "kv2x/net/alive/**"


@pytest.mark.parametrize("bad", ["", "a/b", "a*", "$x", "a#", "q?", "a b", "x" * 65])
def test_invalid_ids_rejected_with_clear_error(bad: str) -> None:
    with pytest.raises(wire.InvalidIdError, match="vehicle id"):
        wire.phase_key(NET, "I1", bad)


def test_id_length_limit_named() -> None:
    with pytest.raises(wire.InvalidIdError, match="limit 64"):
        wire.state_key(NET, "x" * 65)
    assert wire.state_key(NET, "x" * 64).endswith("x" * 64)


def test_parse_key_roundtrip() -> None:
    parsed = wire.parse_key("kv2x/net/phase/I11/v1")
    assert parsed.network == "net"
    assert parsed.kind is wire.KeyKind.PHASE
    assert parsed.ids == {"intersection": "I11", "vehicle": "v1"}
    assert wire.parse_key(wire.design_key(NET)).ids == {}


def test_parse_key_remembers_good_keys_only_and_stays_bounded() -> None:
    from agent.wire import keys

    first = wire.parse_key("kv2x/net/phase/I11/v9")
    assert wire.parse_key("kv2x/net/phase/I11/v9") is first  # parsed once
    with pytest.raises(TypeError):
        first.ids["vehicle"] = "v1"  # type: ignore[index]  # shared: read-only
    for _ in range(2):  # a bad key is refused every time, never remembered
        with pytest.raises(wire.WireError):
            wire.parse_key("kv2x/net/phase/I 1/v1")
    assert "kv2x/net/phase/I 1/v1" not in keys._PARSED
    for i in range(keys._PARSED_MAX + 10):
        wire.parse_key(f"kv2x/net/state/v{i}")
    assert len(keys._PARSED) <= keys._PARSED_MAX
    assert wire.parse_key("kv2x/net/state/v3").ids == {"vehicle": "v3"}


@pytest.mark.parametrize(
    "key",
    [
        "other/net/phase/I1/v1",
        "kv2x/net/bogus/x",
        "kv2x/net/phase/v1",
        "kv2x/net/phase/I1/v1/extra",
        "kv2x/net/state/*",
        "kv2x",
        "",
    ],
)
def test_unknown_keys(key: str) -> None:
    with pytest.raises(WireError) as info:
        wire.decode(key, phase_payload())
    assert info.value.reason is DropReason.UNKNOWN_KEY


def test_key_for_builtin_messages() -> None:
    assert wire.key_for(NET, phase_msg()) == PHASE_KEY


# ------------------------------------------------------------------------------------------
# Models
# ------------------------------------------------------------------------------------------


def test_models_are_frozen_and_forbid_extra() -> None:
    msg = phase_msg()
    with pytest.raises(AttributeError):
        msg.seq = 3  # type: ignore[misc]
    with pytest.raises(TypeError, match="colour"):
        phase_msg(colour="red")


@pytest.mark.parametrize(
    ("field", "value", "reason", "text"),
    [
        ("speed_mps", -1.0, DropReason.OUT_OF_RANGE, "greater than or equal to 0"),
        ("phase_rad", float("nan"), DropReason.OUT_OF_RANGE, "finite"),
        ("phase_rad", 2e6, DropReason.OUT_OF_RANGE, "less than or equal to 1000000"),
        ("seq", "1", DropReason.MALFORMED, "Expected `int`, got `str`"),
        ("vehicle_id", "a/b", DropReason.MALFORMED, "forbidden character"),
        ("plan_s_m", (0.0,) * 201, DropReason.OUT_OF_RANGE, "at most 200"),
    ],
)
def test_construction_checks_what_decode_checks(
    field: str, value: object, reason: DropReason, text: str
) -> None:
    """A sender cannot build a message its receivers would drop: the same reason, naming the
    field, the value and the limit."""
    with pytest.raises(wire.InvalidMessageError) as info:
        phase_msg(**{field: value})
    assert isinstance(info.value, ValueError)
    assert info.value.reason is reason
    assert f"field {field}=" in info.value.detail and text in info.value.detail


def test_construction_adopts_canonical_values() -> None:
    msg = phase_msg(speed_mps=np.float32(12.5), seq=np.int64(3), plan_s_m=[1.0, 2])
    assert type(msg.speed_mps) is float and msg.speed_mps == 12.5
    assert type(msg.seq) is int and msg.seq == 3
    assert msg.plan_s_m == (1.0, 2.0)
    cmd = CmdMsg(sender_id="v1", epoch=1, seq=0, stamp_ns=NOW, vehicle_id="v1", step=0,
                 jerk_mps3=0.0, tracker="qp")  # type: ignore[arg-type]
    assert cmd.tracker is TrackerPath.QP


def test_phase_is_wrapped_on_construction() -> None:
    assert phase_msg(phase_rad=-0.5).phase_rad == pytest.approx(2 * math.pi - 0.5)
    assert phase_msg(phase_rad=7.0).phase_rad == pytest.approx(7.0 - 2 * math.pi)
    assert phase_msg(phase_rad=-1e-20).phase_rad == 0.0


def test_unwrapped_phase_must_match_wrapped() -> None:
    ok = phase_msg(phase_rad=1.0, phase_unwrapped_rad=1.0 - 4 * math.pi)
    assert ok.phase_unwrapped_rad == pytest.approx(1.0 - 4 * math.pi)
    with pytest.raises(ValueError, match="phase_unwrapped_rad"):
        phase_msg(phase_rad=1.0, phase_unwrapped_rad=2.0)


def test_state_leader_consistency() -> None:
    base = dict(
        sender_id="plant", epoch=1, seq=0, stamp_ns=NOW, vehicle_id="v1", step=3, t_s=0.3,
        segment_id="S1", s_m=-100.0, speed_mps=10.0, accel_mps2=0.0,
    )  # fmt: skip
    StateMsg(**base, leader_id="v0", leader_gap_m=12.0)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="leader_gap_m"):
        StateMsg(**base, leader_id="v0")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="itself"):
        StateMsg(**base, leader_id="v1", leader_gap_m=3.0)  # type: ignore[arg-type]


def test_aggregate_window_and_empty() -> None:
    base = dict(sender_id="rsu", epoch=1, seq=0, stamp_ns=NOW, intersection_id="I1", psi_rad=0.0)
    AggregateMsg(**base, r=0.0, n_vehicles=0, window_start_ns=1, window_end_ns=2)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="window_start_ns"):
        AggregateMsg(**base, r=0.5, n_vehicles=2, window_start_ns=3, window_end_ns=2)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="n_vehicles=0"):
        AggregateMsg(**base, r=0.5, n_vehicles=0, window_start_ns=1, window_end_ns=2)  # type: ignore[arg-type]


def test_encode_is_compact_json() -> None:
    data = phase_payload()
    assert b" " not in data
    assert json.loads(data)["schema_version"] == wire.SCHEMA_VERSION
    assert len(data) < 400


# ------------------------------------------------------------------------------------------
# Decode reasons
# ------------------------------------------------------------------------------------------


def reason_of(key: str, payload: bytes, **kw: object) -> WireError:
    with pytest.raises(WireError) as info:
        wire.decode(key, payload, **kw)  # type: ignore[arg-type]
    return info.value


def test_decode_ok() -> None:
    msg = phase_msg()
    assert wire.decode(PHASE_KEY, wire.encode(msg)) == msg


@pytest.mark.parametrize("payload", [b"", b"not json", b"\xff\xfe", b"[]", b"{}", b"null"])
def test_malformed(payload: bytes) -> None:
    assert reason_of(PHASE_KEY, payload).reason is DropReason.MALFORMED


def test_malformed_types_and_extra_fields() -> None:
    assert reason_of(PHASE_KEY, raw_phase(seq="1")).reason is DropReason.MALFORMED
    assert reason_of(PHASE_KEY, raw_phase(speed_mps=True)).reason is DropReason.MALFORMED
    err = reason_of(PHASE_KEY, raw_phase(colour="red"))
    assert err.reason is DropReason.MALFORMED
    assert "colour" in err.detail


def test_oversized_checked_before_parsing() -> None:
    err = reason_of(PHASE_KEY, b"{" * 5000)
    assert err.reason is DropReason.OVERSIZED
    assert "5000" in err.detail and str(wire.MAX_PAYLOAD_BYTES) in err.detail
    assert reason_of(PHASE_KEY, phase_payload(), max_bytes=10).reason is DropReason.OVERSIZED


def test_unknown_version() -> None:
    err = reason_of(PHASE_KEY, raw_phase(schema_version=9, future_field=1))
    assert err.reason is DropReason.UNKNOWN_VERSION
    assert "schema_version=9" in err.detail


@pytest.mark.parametrize(
    ("field", "value", "limit"),
    [
        ("speed_mps", -1.0, "greater than or equal to 0"),
        ("speed_mps", 1000.0, "less than or equal to 100"),
        ("phase_rad", float("nan"), "finite"),
        ("phase_rad", float("inf"), "finite"),
        ("omega_rad_s", 1e9, "less than or equal to 100"),
        ("seq", -1, "greater than or equal to 0"),
        ("s_m", -1e7, "greater than or equal to"),
    ],
)
def test_out_of_range_names_field_value_limit(field: str, value: float, limit: str) -> None:
    payload = raw_phase(**{field: value})  # json.dumps writes NaN/Infinity tokens
    err = reason_of(PHASE_KEY, payload)
    assert err.reason is DropReason.OUT_OF_RANGE
    assert f"field {field}=" in err.detail
    assert limit in err.detail


def test_spoofed_sender_and_ids() -> None:
    err = reason_of(wire.phase_key(NET, "I11", "v2"), phase_payload())
    assert err.reason is DropReason.SPOOFED
    assert "vehicle_id='v1'" in err.detail
    err = reason_of(PHASE_KEY, phase_payload(sender_id="evil"))
    assert err.reason is DropReason.SPOOFED
    assert "sender_id='evil'" in err.detail
    err = reason_of(wire.phase_key(NET, "I12", "v1"), phase_payload())
    assert err.reason is DropReason.SPOOFED
    assert "intersection_id" in err.detail


def test_state_sender_is_free_but_vehicle_bound() -> None:
    msg = StateMsg(
        sender_id="plant0", epoch=1, seq=0, stamp_ns=NOW, vehicle_id="v1", step=0, t_s=0.0,
        segment_id="S1", s_m=-50.0, speed_mps=10.0, accel_mps2=0.0,
    )  # fmt: skip
    assert wire.decode(wire.state_key(NET, "v1"), wire.encode(msg)) == msg
    assert reason_of(wire.state_key(NET, "v2"), wire.encode(msg)).reason is DropReason.SPOOFED


def test_spat_and_design_registered_at_import() -> None:
    """A process that imports only ``wire`` (not the broadcaster) decodes SPaT."""
    code = textwrap.dedent(
        """
        import sys
        from agent import wire
        from agent.design.network_design import design
        from agent.scenario.model import PAPER
        from infrastructure.spat.build import failsafe_spat
        from infrastructure.spat.plan import signal_specs
        spec = signal_specs(design(PAPER))[0]
        msg = wire.SpatWireMsg(sender_id='spat0', epoch=1, seq=0, stamp_ns=1, failsafe=True,
            intersection_id=spec.intersection_id, coherence_r=0.0, mean_phase_rad=0.0,
            n_phases=0, spat=failsafe_spat([spec], 1.0, 0))
        key = wire.spat_key('net', spec.intersection_id)
        assert wire.decode(key, wire.encode(msg)) == msg
        assert wire.key_for('net', msg) == key
        broadcaster = ('infrastructure.spat.node', 'infrastructure.spat.broadcast')
        assert not any(m.startswith(broadcaster) for m in sys.modules), 'imported'
        """
    )
    assert_python_ok(code)
    assert reason_of(wire.spat_key(NET, "I1"), b"{}").reason is DropReason.MALFORMED
    assert reason_of(wire.design_key(NET), b"{}").reason is DropReason.MALFORMED
    assert reason_of(wire.alive_key(NET, "agent", "v1"), b"").reason is DropReason.UNKNOWN_KEY


def test_register_custom_model_in_own_registry() -> None:
    class SpatMsg(wire.MessageHeader):
        intersection_id: str
        state: str

    reg = wire.Registry()
    reg.register(
        "spat", SpatMsg, fields={"intersection": "intersection_id"}, subject="intersection"
    )
    msg = SpatMsg(sender_id="spat0", epoch=1, seq=0, stamp_ns=NOW, intersection_id="I1", state="ns")
    key = wire.spat_key(NET, "I1")
    assert wire.decode(key, wire.encode(msg), registry=reg) == msg
    with pytest.raises(WireError):
        wire.decode(wire.spat_key(NET, "I2"), wire.encode(msg), registry=reg)
    with pytest.raises(ValueError, match="already bound"):
        reg.register("spat", PhaseMsg)
    with pytest.raises(ValueError, match="no chunk"):
        reg.register("design", SpatMsg, fields={"vehicle": "intersection_id"})
    with pytest.raises(ValueError, match="no field"):
        wire.Registry().register("spat", SpatMsg, fields={"intersection": "nope"})


# ------------------------------------------------------------------------------------------
# Receive filter
# ------------------------------------------------------------------------------------------


def make_filter() -> ReceiveFilter:
    return ReceiveFilter(max_age_ns=MAX_AGE, max_skew_ns=10_000_000)


def test_filter_accepts_and_counts() -> None:
    f = make_filter()
    assert f.accept(PHASE_KEY, phase_payload(seq=0), NOW) == phase_msg(seq=0)
    assert f.accept(PHASE_KEY, phase_payload(seq=1), NOW) is not None
    assert f.counts["accepted"] == 2
    assert f.total == 2


def test_filter_duplicate_out_of_order_stale() -> None:
    f = make_filter()
    assert f.accept(PHASE_KEY, phase_payload(seq=4), NOW) is not None
    assert f.accept(PHASE_KEY, phase_payload(seq=5), NOW) is not None
    assert f.accept(PHASE_KEY, phase_payload(seq=5), NOW) is None
    assert f.counts["duplicate"] == 1
    assert f.accept(PHASE_KEY, phase_payload(seq=4), NOW) is None
    assert f.counts["out_of_order"] == 1
    assert f.accept(PHASE_KEY, phase_payload(seq=6, stamp_ns=NOW - MAX_AGE - 1), NOW) is None
    assert f.accept(PHASE_KEY, phase_payload(seq=7, stamp_ns=NOW + 10_000_001), NOW) is None
    assert f.counts["stale"] == 2
    assert f.last_drop is not None and "ahead" in f.last_drop.detail
    assert f.accept(PHASE_KEY, phase_payload(seq=8, stamp_ns=NOW - MAX_AGE), NOW) is not None


def test_filter_streams_are_per_sender_and_follow_intersection_changes() -> None:
    f = make_filter()
    assert f.accept(PHASE_KEY, phase_payload(seq=3), NOW) is not None
    other = wire.phase_key(NET, "I11", "v2")
    assert f.accept(other, phase_payload(seq=0, sender_id="v2", vehicle_id="v2"), NOW)
    next_int = wire.phase_key(NET, "I12", "v1")
    # the vehicle moved on: same stream, replay of seq 3 under the new key is a duplicate
    assert f.accept(next_int, phase_payload(seq=3, intersection_id="I12"), NOW) is None
    assert f.counts["duplicate"] == 1
    assert f.accept(next_int, phase_payload(seq=4, intersection_id="I12"), NOW) is not None


def test_filter_restarted_sender_accepted_after_expiry() -> None:
    f = make_filter()
    assert f.accept(PHASE_KEY, phase_payload(seq=100), NOW) is not None
    later = NOW + MAX_AGE + 1
    assert f.accept(PHASE_KEY, phase_payload(seq=0, stamp_ns=later), later) is not None
    # replay of the old epoch is stale
    assert f.accept(PHASE_KEY, phase_payload(seq=101), later) is None
    assert f.counts["stale"] == 1
    assert f.prune(later + 2 * MAX_AGE) == 1


def test_filter_counts_decode_reasons() -> None:
    f = make_filter()
    f.accept(PHASE_KEY, b"garbage", NOW)
    f.accept(PHASE_KEY, b"x" * 10_000, NOW)
    f.accept("kv2x/net/nope/x", phase_payload(), NOW)
    f.accept(PHASE_KEY, phase_payload(sender_id="evil"), NOW)
    f.accept(PHASE_KEY, raw_phase(schema_version=9), NOW)
    f.accept(PHASE_KEY, raw_phase(speed_mps=-3), NOW)
    assert f.summary() == {
        "accepted": 0,
        "malformed": 1,
        "oversized": 1,
        "unknown_key": 1,
        "spoofed": 1,
        "unknown_version": 1,
        "out_of_range": 1,
        "stale": 0,
        "duplicate": 0,
        "out_of_order": 0,
        "far_ahead": 0,
    }


def test_filter_never_raises_on_wrong_types() -> None:
    f = make_filter()
    assert f.accept(None, b"{}", NOW) is None  # type: ignore[arg-type]
    assert f.accept(PHASE_KEY, None, NOW) is None  # type: ignore[arg-type]
    assert f.total == 2


# ------------------------------------------------------------------------------------------
# Latency compensation
# ------------------------------------------------------------------------------------------


def test_advance_phase() -> None:
    got = wire.advance_phase(6.2, NOW, NOW + 100_000_000, 2.0, MAX_AGE)
    assert got == pytest.approx((6.2 + 0.2) - 2 * math.pi, abs=PHASE_ATOL)
    assert wire.advance_phase(1.0, NOW, NOW + MAX_AGE + 1, 2.0, MAX_AGE) is None
    assert wire.advance_phase(1.0, NOW + 1000, NOW, 2.0, MAX_AGE, max_skew_ns=0) is None
    assert wire.advance_phase(1.0, NOW + 1000, NOW, 2.0, MAX_AGE) == 1.0  # skew: not moved back
    assert wire.advance_phase(float("nan"), NOW, NOW, 2.0, MAX_AGE) is None


def test_advance_phases_matches_scalar() -> None:
    phases = np.array([0.1, 6.2, 3.0, 1.0])
    stamps = np.array([NOW - 10**8, NOW - 2 * 10**8, NOW - MAX_AGE - 1, NOW], dtype=np.int64)
    out, valid = wire.advance_phases(phases, stamps, NOW, 1.5, MAX_AGE)
    assert valid.tolist() == [True, True, False, True]
    for i in range(4):
        scalar = wire.advance_phase(float(phases[i]), int(stamps[i]), NOW, 1.5, MAX_AGE)
        if scalar is None:
            assert math.isnan(out[i])
        else:
            assert out[i] == pytest.approx(scalar, abs=PHASE_ATOL)


# ------------------------------------------------------------------------------------------
# Properties
# ------------------------------------------------------------------------------------------

ids = st.text(
    alphabet=st.characters(codec="ascii", categories=("L", "N"), include_characters="-_.:"),
    min_size=1,
    max_size=wire.MAX_ID_LEN,
)
finite = st.floats(allow_nan=False, allow_infinity=False)
stamps = st.integers(min_value=0, max_value=2**63 - 1)
seqs = st.integers(min_value=0, max_value=2**63 - 1)


@st.composite
def phase_msgs(draw: st.DrawFn) -> PhaseMsg:
    vid = draw(ids)
    phase = draw(st.floats(-1e6, 1e6, allow_nan=False))
    unwrapped = draw(st.one_of(st.none(), st.just(phase)))
    return PhaseMsg(
        sender_id=vid, epoch=1,
        seq=draw(seqs),
        stamp_ns=draw(stamps),
        vehicle_id=vid,
        intersection_id=draw(ids),
        segment_id=draw(ids),
        phase_rad=phase,
        phase_unwrapped_rad=unwrapped,
        omega_rad_s=draw(st.floats(-100, 100)),
        speed_mps=draw(st.floats(0, 100)),
        s_m=draw(st.floats(-1e5, 1e5)),
    )


@st.composite
def state_msgs(draw: st.DrawFn) -> StateMsg:
    vid = draw(ids)
    leader = draw(st.one_of(st.none(), ids.filter(lambda x: x != vid)))
    entered_net = draw(st.booleans())
    return StateMsg(
        sender_id=draw(ids), epoch=1,
        seq=draw(seqs),
        stamp_ns=draw(stamps),
        vehicle_id=vid,
        step=draw(st.integers(0, 2**63 - 1)),
        t_s=draw(st.floats(0, 1e9)),
        segment_id=draw(ids),
        s_m=draw(st.floats(-1e5, 1e5)),
        speed_mps=draw(st.floats(0, 100)),
        accel_mps2=draw(st.floats(-30, 30)),
        leader_id=leader,
        leader_gap_m=None if leader is None else draw(st.floats(0, 1e5)),
        leader_speed_mps=None if leader is None else draw(st.floats(0, 100)),
        entered_network=entered_net,
        entered_segment=entered_net or draw(st.booleans()),
        left_network=draw(st.booleans()),
    )


@st.composite
def cmd_msgs(draw: st.DrawFn) -> CmdMsg:
    vid = draw(ids)
    return CmdMsg(
        sender_id=vid, epoch=1,
        seq=draw(seqs),
        stamp_ns=draw(stamps),
        vehicle_id=vid,
        step=draw(st.integers(0, 2**63 - 1)),
        jerk_mps3=draw(st.floats(-100, 100)),
        tracker=draw(st.sampled_from(TrackerPath)),
    )


@st.composite
def aggregate_msgs(draw: st.DrawFn) -> AggregateMsg:
    n = draw(st.integers(0, 1000))
    start = draw(stamps)
    return AggregateMsg(
        sender_id=draw(ids), epoch=1,
        seq=draw(seqs),
        stamp_ns=draw(stamps),
        intersection_id=draw(ids),
        r=0.0 if n == 0 else draw(st.floats(0, 1)),
        psi_rad=draw(st.floats(-1e6, 1e6)),
        n_vehicles=n,
        window_start_ns=start,
        window_end_ns=draw(st.integers(start, 2**63 - 1)),
    )


any_msg = st.one_of(phase_msgs(), state_msgs(), cmd_msgs(), aggregate_msgs())


@given(any_msg)
def test_roundtrip_every_model(msg: wire.Message) -> None:
    key = wire.key_for(NET, msg)
    data = wire.encode(msg)
    assert len(data) <= wire.MAX_PAYLOAD_BYTES
    assert wire.decode(key, data) == msg


@given(finite)
def test_wrap_range(x: float) -> None:
    w = wire.wrap_phase(x)
    assert 0.0 <= w < 2 * math.pi
    if abs(x) < 1e6:
        assert math.isclose(math.cos(w), math.cos(x), abs_tol=1e-6)
        assert math.isclose(math.sin(w), math.sin(x), abs_tol=1e-6)


@given(st.floats(-1e6, 1e6), stamps, st.integers(0, MAX_AGE), st.floats(-100, 100))
def test_advance_phase_range(phase: float, stamp: int, age: int, omega: float) -> None:
    got = wire.advance_phase(phase, stamp, stamp + age, omega, MAX_AGE)
    assert got is not None and 0.0 <= got < 2 * math.pi


keys = st.one_of(
    st.just(PHASE_KEY),
    st.just(wire.state_key(NET, "v1")),
    st.just(wire.cmd_key(NET, "v1")),
    st.just(wire.aggregate_key(NET, "I11")),
    st.text(max_size=40),
)
json_values = st.recursive(
    st.none() | st.booleans() | st.floats() | st.integers() | st.text(max_size=10),
    lambda children: (
        st.lists(children, max_size=4) | st.dictionaries(st.text(max_size=8), children, max_size=4)
    ),
    max_leaves=12,
)


def mutated_phase(doc: dict[str, Any]) -> bytes:
    base = json.loads(phase_payload())
    base.update(doc)
    return json.dumps(base).encode()


payloads = st.one_of(
    st.binary(max_size=300),
    st.binary(min_size=4090, max_size=4200),
    json_values.map(lambda v: json.dumps(v).encode()),
    st.dictionaries(
        st.sampled_from(sorted(PhaseMsg.__struct_fields__) + ["junk"]), json_values, max_size=3
    ).map(mutated_phase),
    phase_msgs().map(wire.encode),
)


@settings(max_examples=300)
@given(st.lists(st.tuples(keys, payloads, st.integers(-(2**70), 2**70)), max_size=12))
def test_accept_never_raises_and_counters_add_up(
    batch: list[tuple[str, bytes, int]],
) -> None:
    f = make_filter()
    accepted = 0
    for key, payload, now in batch:
        out = f.accept(key, payload, now)
        accepted += out is not None
        if out is not None:
            assert isinstance(out, wire.Message)
    assert f.total == len(batch)
    assert f.counts["accepted"] == accepted
    assert set(f.counts) == {r.value for r in DropReason} | {"accepted"}


@given(st.lists(st.tuples(st.integers(0, 20), st.integers(-MAX_AGE, MAX_AGE)), max_size=30))
def test_accepted_seqs_increase_after_the_first(events: list[tuple[int, int]]) -> None:
    f = make_filter()
    accepted: list[int] = []
    for seq, offset in events:
        msg = f.accept(PHASE_KEY, phase_payload(seq=seq, stamp_ns=NOW + offset), NOW)
        if msg is not None:
            accepted.append(msg.seq)
    # increasing, except that a stream's provisional first message (or the one that replaced
    # it) gives way to a lower seq (ReceiveFilter: a forged first message cannot hold a stream)
    for i in range(1, len(accepted)):
        assert accepted[i] != accepted[i - 1]
        if accepted[i] < accepted[i - 1]:
            assert i == 1 or accepted[i - 1] < accepted[i - 2], accepted
