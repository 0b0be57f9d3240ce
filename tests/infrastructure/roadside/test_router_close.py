"""The router's stop: :func:`infrastructure.roadside.router.close_within` bounds zenoh's
session close, so that a router told to stop exits even if the close hangs."""

from __future__ import annotations

import logging
import threading
import time

import pytest

from infrastructure.roadside import router


class _Session:
    """A stand-in session whose close waits for ``release`` (a hung close) or raises."""

    def __init__(self, *, hang: bool = False, fail: bool = False) -> None:
        self.release = threading.Event()
        self.hang, self.fail, self.closed = hang, fail, False

    def close(self) -> None:
        if self.hang:
            self.release.wait(30.0)
        if self.fail:
            raise RuntimeError("close failed")
        self.closed = True


def test_a_prompt_close_returns_true() -> None:
    s = _Session()
    assert router.close_within(s, 5.0) and s.closed


def test_a_hung_close_is_left_behind_after_the_timeout(caplog: pytest.LogCaptureFixture) -> None:
    s = _Session(hang=True)
    t0 = time.monotonic()
    with caplog.at_level(logging.WARNING, logger="kv2x.router"):
        assert not router.close_within(s, 0.2)
    waited = time.monotonic() - t0
    assert 0.2 <= waited < 5.0 and not s.closed
    assert "did not close within 0.2 s" in caplog.text
    s.release.set()  # let the stand-in's thread finish


def test_a_failing_close_is_logged_and_does_not_raise(caplog: pytest.LogCaptureFixture) -> None:
    with caplog.at_level(logging.ERROR, logger="kv2x.router"):
        assert router.close_within(_Session(fail=True), 5.0)
    assert "closing the session failed" in caplog.text
