"""Clean stops (issue 13): SIGTERM of a running ``kv2x up`` (real processes on loopback, port
in 27000-27999) exits within 2 s with 128 + 15, stops every child and writes a summary.json with
``"complete": false`` and what ran."""

from __future__ import annotations

import json
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from agent import wire
from tests.helpers import free_port_in, pid_alive

NET = "kvstop"
STOP_BOUND_S = 2.0
"""SIGTERM to exit of ``kv2x up`` [s] (issue 13)."""




def _wait_listening(port: int, proc: subprocess.Popen[str], timeout_s: float) -> None:
    pause = threading.Event()  # never set: a timed wait between connection probes
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        assert proc.poll() is None, "kv2x up exited before its router listened"
        try:
            with socket.create_connection(("127.0.0.1", port), timeout=0.2):
                return
        except OSError:
            pause.wait(0.05)
    raise AssertionError(f"no router on port {port} within {timeout_s} s")


def _wait_for_step(endpoint: str, vid: str, step: int, timeout_s: float) -> int:
    """The first step >= ``step`` of vehicle ``vid``'s states (the run is really running)."""
    from agent.runtime.zenoh_io import ZenohNode, make_config

    end = time.monotonic() + timeout_s
    with ZenohNode(make_config("client", connect=[endpoint])) as node:
        box = node.inbox(wire.state_key(NET, vid))
        while time.monotonic() < end:
            if not box.wait_for_arrival(max(0.0, end - time.monotonic())):
                continue
            for item in box.drain():
                msg = wire.decode(item.key_expr, item.payload)
                if isinstance(msg, wire.StateMsg) and msg.step >= step:
                    return msg.step
    raise AssertionError(f"no state of vehicle {vid} at step >= {step} within {timeout_s} s")


@pytest.mark.network
def test_sigterm_stops_everything_within_2s_with_partial_summary(tmp_path: Path) -> None:
    port = free_port_in(27000, 27999, start=27311)
    out = tmp_path / "run"
    proc = subprocess.Popen(
        [sys.executable, "-m", "kv2x.cli", "up", "--vehicles", "4", "--out", str(out),
         "--port", str(port), "--network", NET, "--no-trajectories", "--timeout-s", "120"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )
    try:
        _wait_listening(port, proc, 60.0)
        step = _wait_for_step(f"tcp/127.0.0.1:{port}", "0", 20, timeout_s=90.0)
        t0 = time.monotonic()
        proc.send_signal(signal.SIGTERM)
        _, err = proc.communicate(timeout=30)
        elapsed = time.monotonic() - t0
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 128 + signal.SIGTERM, err
    assert elapsed < STOP_BOUND_S, elapsed
    assert "Traceback" not in err
    assert "stopped by SIGTERM" in err.strip().splitlines()[-1]
    s = json.loads((out / "summary.json").read_text())
    assert s["complete"] is False and s["stop_reason"] == "SIGTERM"
    roles = sorted(p["role"] for p in s["processes"])
    assert roles == ["agent"] * 4 + ["plant", "router", "spat"]
    assert all(p["returncode"] is not None for p in s["processes"])
    assert [p["pid"] for p in s["processes"] if pid_alive(p["pid"])] == []
    # what ran: the plant's summary of the steps done (it writes it when stopped)
    assert s["lockstep"]["stopped_early"] is True
    assert s["steps"] >= step, (s["steps"], step)
    assert s["collisions"] == 0 and s["conflicts"] == 0


def test_exit_codes_are_documented_in_the_usage_docs() -> None:
    from kv2x.up_summary import EXIT_CODES

    readme = (Path(__file__).resolve().parents[2] / "docs" / "usage.md").read_text(encoding="utf-8")
    table = readme.split("exit codes.**", 1)[1].split("\n\n", 2)[1]
    documented = {int(row.split("|")[1]) for row in table.splitlines()[2:]}
    assert documented == set(EXIT_CODES)
