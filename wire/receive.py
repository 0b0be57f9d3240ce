"""The receive filter: per-stream freshness and ordering on top of :func:`wire.decode`."""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass
from typing import Final

from wire.codec import REGISTRY, Registry, _decode
from wire.errors import DropReason, WireError
from wire.header import Message
from wire.units import MAX_PAYLOAD_BYTES


@dataclass(slots=True)
class _StreamState:
    seq: int
    stamp_ns: int


class ReceiveFilter:
    """Decode and screen received payloads; never raises.

    Per stream ``(kind, sender_id, subject)`` it drops STALE (``stamp_ns`` older than
    ``now_ns - max_age_ns`` or later than ``now_ns + max_skew_ns``), DUPLICATE (``seq`` equal
    to the last accepted) and OUT_OF_ORDER (``seq`` lower than the last accepted). A stream whose
    last accepted message is itself stale is forgotten, so a restarted sender (seq back to 0) is
    accepted again, while replays of its old messages are STALE.

    ``counts`` holds one counter per :class:`DropReason` value plus ``"accepted"``; their sum is
    the number of :meth:`accept` calls. Owned by one thread (the control loop); not locked.
    """

    ACCEPTED: Final = "accepted"

    def __init__(
        self,
        *,
        max_age_ns: int,
        max_skew_ns: int = 50_000_000,
        max_bytes: int = MAX_PAYLOAD_BYTES,
        registry: Registry = REGISTRY,
        max_streams: int = 100_000,
    ) -> None:
        if max_age_ns <= 0 or max_skew_ns < 0 or max_bytes <= 0 or max_streams <= 0:
            raise ValueError(
                f"need max_age_ns > 0, max_skew_ns >= 0, max_bytes > 0, max_streams > 0; got "
                f"{max_age_ns}, {max_skew_ns}, {max_bytes}, {max_streams}"
            )
        self.max_age_ns = max_age_ns
        self.max_skew_ns = max_skew_ns
        self.max_bytes = max_bytes
        self.max_streams = max_streams
        self._registry = registry
        self._streams: dict[tuple[str, str, str], _StreamState] = {}
        self.counts: Counter[str] = Counter({r.value: 0 for r in DropReason})
        self.counts[self.ACCEPTED] = 0
        self.last_drop: WireError | None = None
        """The last drop, for logs (reason and detail)."""

    @property
    def total(self) -> int:
        """Number of :meth:`accept` calls so far."""
        return sum(self.counts.values())

    def summary(self) -> dict[str, int]:
        """A plain copy of the counters (for a process summary)."""
        return dict(self.counts)

    def _drop(self, reason: DropReason, detail: str) -> None:
        self.counts[reason.value] += 1
        self.last_drop = WireError(reason, detail)

    def accept(self, key_expr: str, payload: bytes, now_ns: int) -> Message | None:
        """The decoded message if it passes every check, else None (and one counter bumped)."""
        try:
            return self._accept(key_expr, payload, now_ns)
        except WireError as exc:
            self.counts[exc.reason.value] += 1
            self.last_drop = exc
        except Exception as exc:  # the receive path must never raise
            self._drop(DropReason.MALFORMED, f"unexpected {type(exc).__name__}: {exc}")
        return None

    def _accept(self, key_expr: str, payload: bytes, now_ns: int) -> Message | None:
        msg, parsed, binding = _decode(key_expr, payload, self._registry, self.max_bytes)
        age = now_ns - msg.stamp_ns
        if age > self.max_age_ns:
            self._drop(
                DropReason.STALE,
                f"field stamp_ns={msg.stamp_ns} is {age} ns old, limit {self.max_age_ns}",
            )
            return None
        if -age > self.max_skew_ns:
            self._drop(
                DropReason.STALE,
                f"field stamp_ns={msg.stamp_ns} is {-age} ns ahead, limit {self.max_skew_ns}",
            )
            return None
        subject = parsed.ids[binding.subject] if binding.subject else ""
        stream = (parsed.kind.value, msg.sender_id, subject)
        state = self._streams.get(stream)
        if state is not None and now_ns - state.stamp_ns > self.max_age_ns:
            state = None  # expired: sender may have restarted; older messages are stale anyway
        if state is not None:
            if msg.seq == state.seq:
                self._drop(DropReason.DUPLICATE, f"field seq={msg.seq} already accepted")
                return None
            if msg.seq < state.seq:
                self._drop(
                    DropReason.OUT_OF_ORDER,
                    f"field seq={msg.seq} below last accepted seq {state.seq}",
                )
                return None
        if state is None and len(self._streams) >= self.max_streams:
            self.prune(now_ns)
        self._streams[stream] = _StreamState(msg.seq, msg.stamp_ns)
        self.counts[self.ACCEPTED] += 1
        return msg

    def prune(self, now_ns: int) -> int:
        """Forget streams whose last accepted message is stale; return how many."""
        expired = [k for k, s in self._streams.items() if now_ns - s.stamp_ns > self.max_age_ns]
        for k in expired:
            del self._streams[k]
        return len(expired)
