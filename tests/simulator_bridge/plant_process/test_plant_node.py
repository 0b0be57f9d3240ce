"""Plant node start-up: ``--wait-spat`` holds the lockstep until a SPaT broadcaster is alive.

A router child on 127.0.0.1 (the ``router`` fixture of tests/conftest.py), a fake agent's
liveliness token from the test session, and the plant as a child process; every child is
stopped in a ``finally``, waits are on process exits and log lines with timeouts.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from agent import wire
from tests.helpers import RouterProc, stop_process

NET = "kvplantspat"
STARTUP_TIMEOUT_S = 2.0
EXIT_TIMEOUT_S = 60.0


@pytest.mark.network
def test_plant_with_wait_spat_times_out_without_a_broadcaster(
    tmp_path: Path, router: RouterProc
) -> None:
    from agent.runtime.process_config import PlantConfig, load_config
    from agent.runtime.zenoh_io import ZenohNode, make_config
    from simulator_bridge.plant_process.node import build_parser

    def resolved(argv: list[str]) -> bool:
        return load_config(PlantConfig, cli=build_parser().parse_args(argv), env={}).wait_spat

    assert resolved(["--connect", "tcp/127.0.0.1:1"]) is False
    assert resolved(["--connect", "tcp/127.0.0.1:1", "--wait-spat"]) is True
    endpoint = router.endpoint
    procs: list[subprocess.Popen[bytes]] = []
    try:
        with ZenohNode(make_config("client", connect=[endpoint])) as node:
            node.token(wire.alive_key(NET, "agent", "0"))  # the one agent the plant waits for
            log = tmp_path / "plant.log"
            with open(log, "wb") as fh:
                plant = subprocess.Popen(
                    [sys.executable, "-m", "simulator_bridge.plant_process.node",
                     "--connect", endpoint, "--network", NET, "--vehicles", "1",
                     "--startup-timeout-s", str(STARTUP_TIMEOUT_S), "--wait-spat"],
                    stdout=fh, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
                )
                procs.append(plant)
                rc = plant.wait(timeout=EXIT_TIMEOUT_S)
        text = log.read_text()
        assert rc == 1, text
        assert f"no SPaT broadcaster alive after {STARTUP_TIMEOUT_S} s" in text
        assert "agents alive" not in text  # it got past the agents and waited for the SPaT
    finally:
        for proc in reversed(procs):
            stop_process(proc)
    assert all(p.poll() is not None for p in procs)
