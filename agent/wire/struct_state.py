"""The codec's per-thread state: whether this thread is decoding (construction checks off), so
that building a message and decoding one share one flag without importing each other."""

from __future__ import annotations

import threading
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any


class _State(threading.local):
    decoding = False
    """True while this thread decodes (construction checks off)."""
    encoded: tuple[Any, bytes] | None = None
    """The message last constructed on this thread and its encoding (the construction check's
    bytes), which :func:`wire.encode` returns for that message instead of encoding it again."""


STATE = _State()
"""Per-thread codec state; the codec sets ``STATE.decoding`` around a decode."""


def decoding() -> bool:
    """True while this thread decodes."""
    return STATE.decoding


@contextmanager
def decode_mode() -> Iterator[None]:
    """Mark this thread as decoding (construction checks off) for the ``with`` body."""
    before = STATE.decoding
    STATE.decoding = True
    try:
        yield
    finally:
        STATE.decoding = before
