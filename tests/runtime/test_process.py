"""runtime.process: the presence tracker used by the agent and the aggregator."""

from __future__ import annotations

import pytest

from runtime import process


def test_absence_counts_only_after_seen_and_while_counting(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    now = [100.0]
    monkeypatch.setattr(process.time, "monotonic", lambda: now[0])
    a = process.Absence(grace_s=3.0)
    assert not a.update(False)  # never seen: absence does not count
    now[0] += 10.0
    assert not a.update(False)
    assert not a.update(True) and a.seen
    assert not a.update(False)  # absence starts at 110
    now[0] += 2.9
    assert not a.update(False)
    now[0] += 0.2
    assert a.update(False)  # 3.1 s absent
    a.restart()
    assert not a.update(False)  # a restarted absence runs again from now
    now[0] += 3.0
    assert not a.update(False, counting=False)  # no link: the absence restarts
    assert not a.update(False)
    now[0] += 3.0
    assert a.update(False)
    assert not a.update(True)  # back: present again
