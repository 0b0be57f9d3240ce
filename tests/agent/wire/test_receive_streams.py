"""Receive filter streams: epochs, the bounded seq window, expiry, per-stream drop counters."""

from __future__ import annotations

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from agent import wire
from agent.wire import ReceiveFilter
from agent.wire.receive import MAX_STREAM_LABELS

NET = "net"
NOW = 1_700_000_000_000_000_000  # ns since epoch
MAX_AGE = 500_000_000  # 0.5 s
WINDOW = 16
KEY = wire.phase_key(NET, "I11", "v1")
STATE_KEY = wire.state_key(NET, "v1")


def phase(seq: int, *, epoch: int = 7, stamp_ns: int = NOW, vid: str = "v1") -> bytes:
    return wire.encode(
        wire.PhaseMsg(
            sender_id=vid, epoch=epoch, seq=seq, stamp_ns=stamp_ns, vehicle_id=vid,
            intersection_id="I11", segment_id="S3", phase_rad=1.0, omega_rad_s=0.5,
            speed_mps=12.0, s_m=-40.0,
        )
    )


def state(seq: int, *, epoch: int = 3, step: int = 0) -> bytes:
    return wire.encode(
        wire.StateMsg(
            sender_id="plant", epoch=epoch, seq=seq, stamp_ns=step * 100_000_000,
            vehicle_id="v1", step=step, t_s=step * 0.1, segment_id="S1", s_m=-50.0,
            speed_mps=10.0, accel_mps2=0.0,
        )
    )


def phase_filter() -> ReceiveFilter:
    return ReceiveFilter(max_age_ns=MAX_AGE, max_skew_ns=10_000_000, seq_window=WINDOW)


def test_far_ahead_is_dropped_counted_and_never_adopted() -> None:
    f = phase_filter()
    for seq in range(5):
        assert f.accept(KEY, phase(seq), NOW) is not None
    assert f.accept(KEY, phase(wire.MAX_INT64), NOW) is None  # the forged message
    assert f.counts["far_ahead"] == 1
    assert f.last_drop is not None and f"limit {WINDOW}" in f.last_drop.detail
    # the genuine stream goes on as if nothing happened
    for seq in range(5, 10):
        assert f.accept(KEY, phase(seq), NOW) is not None
    assert f.counts["accepted"] == 10
    assert f.counts["out_of_order"] == 0
    assert f.stream_drops() == {"phase/v1": {"far_ahead": 1}}


def test_forged_first_message_is_only_provisional() -> None:
    """A forged far-ahead message that reaches a receiver before the genuine stream does is
    accepted (nothing to compare it with) but replaced by the first genuine one."""
    f = phase_filter()
    assert f.accept(KEY, phase(10**12), NOW) is not None
    assert f.accept(KEY, phase(3), NOW) is not None  # re-sync to the genuine stream
    assert f.resyncs == 1
    assert f.accept(KEY, phase(4), NOW) is not None  # confirmed from here on
    assert f.accept(KEY, phase(2), NOW) is None
    assert f.counts["out_of_order"] == 1
    assert f.accept(KEY, phase(10**12 + 1), NOW) is None
    assert f.counts["far_ahead"] == 1 and f.resyncs == 1


def test_window_boundary() -> None:
    f = phase_filter()
    assert f.accept(KEY, phase(0), NOW) is not None
    assert f.accept(KEY, phase(WINDOW + 1), NOW) is None
    assert f.accept(KEY, phase(WINDOW), NOW) is not None  # a run of WINDOW - 1 losses
    assert f.counts["far_ahead"] == 1


def test_new_epoch_is_a_new_stream_and_does_not_capture_the_old() -> None:
    f = phase_filter()
    assert f.accept(KEY, phase(100), NOW) is not None
    # a restarted sender (new epoch) starts again at 0 and is accepted at once ...
    assert f.accept(KEY, phase(0, epoch=8), NOW) is not None
    assert f.accept(KEY, phase(1, epoch=8), NOW) is not None
    # ... while a forged far-ahead message on either epoch is dropped
    assert f.accept(KEY, phase(10**9, epoch=8), NOW) is None
    assert f.accept(KEY, phase(10**9), NOW) is None
    assert f.accept(KEY, phase(101), NOW) is not None
    assert f.counts["far_ahead"] == 2


def test_state_stream_without_stamp_checks_expires_by_receiver_clock() -> None:
    ttl = 1_000_000_000
    f = ReceiveFilter(max_age_ns=None, stream_ttl_ns=ttl, seq_window=WINDOW)
    rx = 5_000  # receiver's monotonic clock, unrelated to the plant's simulation time
    assert f.accept(STATE_KEY, state(0, step=0), rx) is not None
    assert f.accept(STATE_KEY, state(10**12, step=1), rx) is None  # far ahead: dropped
    assert f.accept(STATE_KEY, state(1, step=1), rx + 1) is not None
    # a forged message inside the window is accepted once and holds the stream ...
    assert f.accept(STATE_KEY, state(1 + WINDOW, step=2), rx + 2) is not None
    assert f.accept(STATE_KEY, state(2, step=2), rx + 3) is None
    assert f.counts["out_of_order"] == 1
    # ... for at most the time to live: then the genuine stream re-syncs
    assert f.accept(STATE_KEY, state(3, step=3), rx + 2 + ttl + 1) is not None
    assert f.accept(STATE_KEY, state(4, step=4), rx + 2 + ttl + 2) is not None


def test_stream_drop_labels() -> None:
    f = phase_filter()
    f.accept("kv2x/net/nope/x", phase(0), NOW)
    f.accept(STATE_KEY, b"{", NOW)
    f.accept(KEY, phase(0, vid="v2"), NOW)  # spoofed: key says v1
    assert f.stream_drops() == {
        "unknown": {"unknown_key": 1},
        "state/v1": {"malformed": 1},
        "phase/v1": {"spoofed": 1},
    }
    for i in range(MAX_STREAM_LABELS + 3):
        f.accept(wire.state_key(NET, f"x{i}"), b"{", NOW)
    drops = f.stream_drops()
    assert len(drops) == MAX_STREAM_LABELS + 1
    assert sum(sum(c.values()) for c in drops.values()) == f.total - f.counts["accepted"]
    assert drops["other"] == {"malformed": 6}


def test_bad_limits_refused() -> None:
    with pytest.raises(ValueError, match="seq_window"):
        ReceiveFilter(max_age_ns=MAX_AGE, seq_window=0)
    with pytest.raises(ValueError, match="stream_ttl_ns"):
        ReceiveFilter(max_age_ns=None)


@settings(max_examples=150, deadline=None)
@given(
    gaps=st.lists(st.integers(min_value=1, max_value=WINDOW), min_size=1, max_size=40),
    at=st.integers(min_value=0, max_value=40),
    ahead=st.integers(min_value=WINDOW + 1, max_value=wire.MAX_INT64 // 2),
    epoch=st.sampled_from([7, 8]),
)
def test_one_forged_far_ahead_message_changes_nothing(
    gaps: list[int], at: int, ahead: int, epoch: int
) -> None:
    """Genuine seqs with gaps up to the window (losses), one forged message with a seq far
    ahead of the last genuine one (or before the first: it reaches the receiver first), on the
    genuine epoch or another: the genuine messages accepted are exactly those accepted without
    the forgery."""
    seqs = [sum(gaps[: i + 1]) for i in range(len(gaps))]

    def run(forge: bool) -> list[int]:
        f = phase_filter()
        got = []
        for i, seq in enumerate(seqs):
            if forge and i == at:
                last = seqs[i - 1] if i else 0
                f.accept(KEY, phase(min(last + ahead, wire.MAX_INT64), epoch=epoch), NOW)
            msg = f.accept(KEY, phase(seq), NOW)
            if msg is not None:
                got.append(msg.seq)
        return got

    assert run(forge=True) == run(forge=False) == seqs
