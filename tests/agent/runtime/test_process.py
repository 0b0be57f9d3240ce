"""agent.runtime.process: the presence tracker used by the agent and the aggregator."""

from __future__ import annotations

import argparse
import subprocess
import sys
from typing import NoReturn

import pytest

from agent.runtime import process
from tests.helpers import REPO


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


def _command(fast_exit: bool = False) -> process.Subcommand:
    def add_arguments(p: argparse.ArgumentParser) -> None:
        p.add_argument("--code", type=int, default=0)

    return process.Subcommand(
        "demo", "A demo.", "a demo", add_arguments, lambda args: int(args.code),
        fast_exit=fast_exit,
    )


def test_entry_points_of_an_imported_module_are_the_command_s() -> None:
    command = _command()
    build_parser, register, main = command.entry_points("some.module")
    assert build_parser().prog == "kv2x demo"
    assert main(["--code", "3"]) == 3
    parser = argparse.ArgumentParser()
    register(parser.add_subparsers())
    args = parser.parse_args(["demo", "--code", "4"])
    assert args.func(args) == 4


def test_entry_points_under_python_m_run_main_and_exit(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(sys, "argv", ["demo", "--code", "5"])
    with pytest.raises(SystemExit) as info:
        _command().entry_points("__main__")
    assert info.value.code == 5
    ended: list[int] = []

    def fake_exit_now(code: int) -> NoReturn:
        ended.append(code)
        raise SystemExit(-code)

    monkeypatch.setattr(process, "exit_now", fake_exit_now)
    with pytest.raises(SystemExit):
        _command(fast_exit=True).entry_points("__main__")
    assert ended == [5]


@pytest.mark.parametrize(
    ("module", "code"),
    [("infrastructure.security.acl", 2), ("agent.onboard.node", 2), ("kv2x.compose", 0)],
)
def test_python_m_entry_exit_codes(module: str, code: int) -> None:
    argv = ["--check"] if module == "kv2x.compose" else []
    done = subprocess.run(
        [sys.executable, "-m", module, *argv], cwd=REPO, capture_output=True, text=True,
        timeout=120,
    )
    assert done.returncode == code, done.stderr


def test_a_signal_while_the_stop_event_is_locked_still_stops() -> None:
    """SIGTERM handled while the main thread holds the stop event's lock (as it does for a
    moment inside ``stop.wait()``): the handler must not wait for that lock (a direct
    ``stop.set()`` there deadlocks: the process then ignores the signal until SIGKILL). Run in
    a child with a timeout, so that a deadlock fails the test instead of hanging it."""
    script = (
        "import signal\n"
        "from agent.runtime.process import stop_on_signals\n"
        "with stop_on_signals() as stop:\n"
        "    with stop._cond:\n"
        "        signal.raise_signal(signal.SIGTERM)\n"
        "    assert stop.wait(10.0)\n"
        "print('stopped')\n"
    )
    try:
        done = subprocess.run([sys.executable, "-c", script], cwd=REPO, capture_output=True,
                              text=True, timeout=30)
    except subprocess.TimeoutExpired:
        pytest.fail("the signal handler deadlocked on the stop event's lock")
    assert done.returncode == 0 and done.stdout.strip() == "stopped", done.stderr
