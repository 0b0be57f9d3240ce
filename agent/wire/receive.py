"""The receive filter: per-stream freshness and ordering on top of :func:`wire.decode`."""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass
from typing import Final

from agent.wire.codec import REGISTRY, Registry, _decode
from agent.wire.errors import DropReason, WireError
from agent.wire.header import Message
from agent.wire.keys import parse_key
from agent.wire.units import MAX_PAYLOAD_BYTES

DEFAULT_SEQ_WINDOW: Final = 256
"""Default :attr:`ReceiveFilter.seq_window`: how far ahead of the last accepted ``seq`` a
message may be (a run of up to 255 lost messages within the stream's time to live)."""

MAX_STREAM_LABELS: Final = 256
"""Most per-stream drop counters kept; drops of further streams count under ``"other"``."""


@dataclass(slots=True)
class _StreamState:
    seq: int
    stamp_ns: int
    rx_ns: int
    """Receiver clock (``now_ns`` of :meth:`ReceiveFilter.accept`) at the last acceptance."""
    confirmed: bool = False
    """A message within the window followed the stream's first one (see :meth:`_accept`)."""


class ReceiveFilter:
    """Decode and screen received payloads; never raises.

    A stream is ``(kind, sender_id, subject, epoch)`` (the subject is the key's vehicle or
    intersection, the epoch the sender's session id). Per stream it drops

    - STALE: ``stamp_ns`` older than ``now_ns - max_age_ns`` or later than ``now_ns +
      max_skew_ns`` (not checked when ``max_age_ns`` is None: sender and receiver clocks
      unrelated, e.g. the plant's simulation time);
    - DUPLICATE / OUT_OF_ORDER: ``seq`` equal to / lower than the last accepted;
    - FAR_AHEAD: ``seq`` more than ``seq_window`` above the last accepted. Such a message is
      counted and never adopted, so one forged message with a huge ``seq`` cannot make the
      genuine stream look out of order.

    The first message of a stream is accepted whatever its ``seq`` (a late joiner, or a
    restarted sender: its new epoch is a new stream), but only provisionally: until a message
    within the window follows it, a message with a lower ``seq`` replaces it (re-sync, counted
    in :attr:`resyncs`), so a forged far-ahead message that beats the genuine stream to a new
    receiver is dropped from the stream by the next genuine one. A stream *expires* when nothing was
    accepted on it for ``stream_ttl_ns`` of receiver time (``now_ns``), or when its last
    accepted message is stale; the next message re-syncs it. So even a forged message within
    the window silences the genuine stream for at most ``stream_ttl_ns``.

    ``counts`` holds one counter per :class:`DropReason` value plus ``"accepted"``; their sum is
    the number of :meth:`accept` calls. :meth:`stream_drops` has the drops per ``kind/subject``
    by reason. Owned by one thread (the control loop); not locked.
    """

    ACCEPTED: Final = "accepted"

    def __init__(
        self,
        *,
        max_age_ns: int | None,
        max_skew_ns: int = 50_000_000,
        max_bytes: int = MAX_PAYLOAD_BYTES,
        registry: Registry = REGISTRY,
        max_streams: int = 100_000,
        seq_window: int = DEFAULT_SEQ_WINDOW,
        stream_ttl_ns: int | None = None,
    ) -> None:
        ttl = max_age_ns if stream_ttl_ns is None else stream_ttl_ns
        if (
            (max_age_ns is not None and max_age_ns <= 0)
            or ttl is None
            or ttl <= 0
            or max_skew_ns < 0
            or max_bytes <= 0
            or max_streams <= 0
            or seq_window <= 0
        ):
            raise ValueError(
                "need max_age_ns > 0 or None, stream_ttl_ns > 0 (required without max_age_ns), "
                f"max_skew_ns >= 0, max_bytes > 0, max_streams > 0, seq_window > 0; got "
                f"{max_age_ns}, {stream_ttl_ns}, {max_skew_ns}, {max_bytes}, {max_streams}, "
                f"{seq_window}"
            )
        self.max_age_ns = max_age_ns
        self.max_skew_ns = max_skew_ns
        self.max_bytes = max_bytes
        self.max_streams = max_streams
        self.seq_window = seq_window
        self.stream_ttl_ns: int = ttl
        self._registry = registry
        self._streams: dict[tuple[str, str, str, int], _StreamState] = {}
        self.counts: Counter[str] = Counter({r.value: 0 for r in DropReason})
        self.counts[self.ACCEPTED] = 0
        self._by_stream: dict[str, Counter[str]] = {}
        self.last_drop: WireError | None = None
        """The last drop, for logs (reason and detail)."""
        self.resyncs = 0
        """Streams whose provisional first message was replaced by a lower ``seq``."""

    @property
    def total(self) -> int:
        """Number of :meth:`accept` calls so far."""
        return sum(self.counts.values())

    def summary(self) -> dict[str, int]:
        """A plain copy of the counters (for a process summary)."""
        return dict(self.counts)

    def stream_drops(self) -> dict[str, dict[str, int]]:
        """Drops by reason per ``kind/subject`` (e.g. ``state/v3``, ``phase/v7``; ``unknown``:
        the key did not parse; ``other``: beyond :data:`MAX_STREAM_LABELS` streams)."""
        return {label: dict(c) for label, c in sorted(self._by_stream.items())}

    def _count(self, key_expr: object, reason: DropReason, detail: str) -> None:
        self.counts[reason.value] += 1
        self.last_drop = WireError(reason, detail)
        label = _label(key_expr)
        if label not in self._by_stream and len(self._by_stream) >= MAX_STREAM_LABELS:
            label = "other"
        self._by_stream.setdefault(label, Counter())[reason.value] += 1

    def accept(self, key_expr: str, payload: bytes, now_ns: int) -> Message | None:
        """The decoded message if it passes every check, else None (and one counter bumped)."""
        try:
            return self._accept(key_expr, payload, now_ns)
        except WireError as exc:
            self._count(key_expr, exc.reason, exc.detail)
        except Exception as exc:  # the receive path must never raise
            self._count(key_expr, DropReason.MALFORMED, f"unexpected {type(exc).__name__}: {exc}")
        return None

    def _accept(self, key_expr: str, payload: bytes, now_ns: int) -> Message | None:
        msg, parsed, binding = _decode(key_expr, payload, self._registry, self.max_bytes)
        if self.max_age_ns is not None:
            age = now_ns - msg.stamp_ns
            if age > self.max_age_ns:
                raise WireError(
                    DropReason.STALE,
                    f"field stamp_ns={msg.stamp_ns} is {age} ns old, limit {self.max_age_ns}",
                )
            if -age > self.max_skew_ns:
                raise WireError(
                    DropReason.STALE,
                    f"field stamp_ns={msg.stamp_ns} is {-age} ns ahead, limit {self.max_skew_ns}",
                )
        subject = parsed.ids[binding.subject] if binding.subject else ""
        # the kind itself (a StrEnum member: equal to, and hashed as, its value)
        stream = (parsed.kind, msg.sender_id, subject, msg.epoch)
        state = self._streams.get(stream)
        if state is not None and self._expired(state, now_ns):
            state = None  # re-sync: nothing accepted for a while
        confirmed = False
        if state is not None and msg.seq < state.seq and not state.confirmed:
            self.resyncs += 1  # the provisional first message was an outlier
        elif state is not None:
            if msg.seq == state.seq:
                raise WireError(DropReason.DUPLICATE, f"field seq={msg.seq} already accepted")
            if msg.seq < state.seq:
                raise WireError(
                    DropReason.OUT_OF_ORDER,
                    f"field seq={msg.seq} below last accepted seq {state.seq}",
                )
            if msg.seq - state.seq > self.seq_window:
                raise WireError(
                    DropReason.FAR_AHEAD,
                    f"field seq={msg.seq} is {msg.seq - state.seq} ahead of last accepted seq "
                    f"{state.seq}, limit {self.seq_window}",
                )
            confirmed = True
        if stream not in self._streams and len(self._streams) >= self.max_streams:
            self.prune(now_ns)
        self._streams[stream] = _StreamState(msg.seq, msg.stamp_ns, now_ns, confirmed)
        self.counts[self.ACCEPTED] += 1
        return msg

    def _expired(self, state: _StreamState, now_ns: int) -> bool:
        if now_ns - state.rx_ns > self.stream_ttl_ns:
            return True
        return self.max_age_ns is not None and now_ns - state.stamp_ns > self.max_age_ns

    def prune(self, now_ns: int) -> int:
        """Forget expired streams; return how many."""
        expired = [k for k, s in self._streams.items() if self._expired(s, now_ns)]
        for k in expired:
            del self._streams[k]
        return len(expired)


def _label(key_expr: object) -> str:
    try:
        parsed = parse_key(key_expr)  # type: ignore[arg-type]
    except WireError:
        return "unknown"
    ids = list(parsed.ids.values())
    subject = parsed.ids.get("vehicle") or parsed.ids.get("intersection") or "/".join(ids)
    return f"{parsed.kind.value}/{subject}" if subject else parsed.kind.value
