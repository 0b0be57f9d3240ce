"""The agent's zenoh runtime threads (``agent.runtime.zenoh_runtime``): the value checked as
zenoh would parse it, put into the environment unless the user set ``ZENOH_RUNTIME``, and (in a
fresh process) taking effect in the installed zenoh: only ``app`` threads, where zenoh's
defaults start ``rx``, ``tx`` and ``net`` threads too."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest

from agent.runtime.agent_settings import SettingsError, agent_settings
from agent.runtime.process_config import AgentConfig
from agent.runtime.zenoh_runtime import (
    AGENT_ZENOH_RUNTIME,
    ZENOH_RUNTIME_ENV,
    check_zenoh_runtime,
    use_zenoh_runtime,
)
from tests.helpers import free_port

GOOD = [
    AGENT_ZENOH_RUNTIME,
    "",
    "()",
    "(rx: (worker_threads: 1))",
    "(rx: (handover: app), acc: (handover: app), app: (worker_threads: 2), "
    "tx: (max_blocking_threads: 1))",  # the example of zenoh-runtime's documentation
    " ( net : ( worker_threads : 3 , ) , ) ",
]

BAD = [
    ("rx: (worker_threads: 1)", "RON tuple"),
    ("(io: (worker_threads: 1))", "'io' must be one of"),
    ("(rx: (worker_threads: 0))", "rx.worker_threads='0' must be an integer in [1, 1024]"),
    ("(rx: (worker_threads: 2000))", "in [1, 1024]"),
    ("(rx: (worker_threads: -1))", "cannot parse"),
    ("(rx: (threads: 1))", "rx.threads is not a parameter"),
    ("(rx: (handover: io))", "rx.handover='io' must be one of"),
    ("(rx: (handover: app), app: (handover: net))", "hands over itself"),
    ("(rx: (worker_threads: 1), rx: (worker_threads: 2))", "each at most once"),
    ("(rx: (worker_threads: 1, worker_threads: 2))", "given twice"),
    ("(rx: worker_threads)", "cannot parse"),
]


@pytest.mark.parametrize("text", GOOD)
def test_values_zenoh_parses_are_accepted(text: str) -> None:
    assert check_zenoh_runtime(text) == text


@pytest.mark.parametrize(("text", "message"), BAD)
def test_values_zenoh_would_panic_on_are_refused_by_name(text: str, message: str) -> None:
    with pytest.raises(ValueError) as err:
        check_zenoh_runtime(text)
    assert message in str(err.value) and repr(text) in str(err.value)


def test_the_setting_is_checked_by_both_settings_models() -> None:
    bad = "(rx: (worker_threads: 0))"
    with pytest.raises(ValueError, match="worker_threads"):
        AgentConfig(vehicle="1", connect=("tcp/127.0.0.1:7447",), zenoh_runtime=bad)
    doc = AgentConfig(vehicle="1", connect=("tcp/127.0.0.1:7447",)).model_dump(mode="json")
    assert doc["zenoh_runtime"] == AGENT_ZENOH_RUNTIME
    with pytest.raises(SettingsError, match="zenoh_runtime.*worker_threads"):
        agent_settings({**doc, "zenoh_runtime": bad})


def test_the_users_own_variable_wins_and_empty_keeps_zenohs_defaults() -> None:
    env: dict[str, str] = {}
    assert use_zenoh_runtime(AGENT_ZENOH_RUNTIME, env) == AGENT_ZENOH_RUNTIME
    assert env == {ZENOH_RUNTIME_ENV: AGENT_ZENOH_RUNTIME}
    own = {ZENOH_RUNTIME_ENV: "(rx: (worker_threads: 3))"}
    assert use_zenoh_runtime(AGENT_ZENOH_RUNTIME, own) == "(rx: (worker_threads: 3))"
    assert own == {ZENOH_RUNTIME_ENV: "(rx: (worker_threads: 3))"}
    empty: dict[str, str] = {}
    assert use_zenoh_runtime("", empty) is None and empty == {}
    with pytest.raises(ValueError, match="each at most once"):
        use_zenoh_runtime("(rx: (), rx: ())", {})


_THREADS = """
import json, os, sys
from agent.runtime.zenoh_runtime import use_zenoh_runtime
use_zenoh_runtime(sys.argv[1], os.environ)
import zenoh
from agent.runtime.zenoh_config import make_config
port = sys.argv[2]
router = zenoh.open(make_config("router", listen=[f"tcp/127.0.0.1:{port}"]))
client = zenoh.open(make_config("client", connect=[f"tcp/127.0.0.1:{port}"]))
import threading
got = threading.Event()
sub = client.declare_subscriber("t/**", lambda s: got.set())
pub = router.declare_publisher("t/x")
# the link's receiving task (its rx thread) runs once samples flow: put until one arrived
for _ in range(400):
    pub.put(b"x")
    if got.wait(0.05):
        break
else:
    sys.exit("no sample reached the client in 20 s")
for _ in range(50):
    pub.put(b"x")
names = set()
for tid in os.listdir("/proc/self/task"):
    with open(f"/proc/self/task/{tid}/comm") as f:
        names.add(f.read().strip().rstrip("0123456789").rstrip("-"))
print(json.dumps(sorted(names)))
client.close()
router.close()
os._exit(0)
"""


def _thread_names(value: str, port: int) -> set[str]:
    env = {k: v for k, v in os.environ.items() if k != ZENOH_RUNTIME_ENV}
    out = subprocess.run([sys.executable, "-c", _THREADS, value, str(port)], check=True,
                         capture_output=True, text=True, timeout=60, env=env)
    return set(json.loads(out.stdout.strip().splitlines()[-1]))


@pytest.mark.network
def test_the_agents_value_leaves_zenoh_one_runtime(port: int) -> None:
    """In a process with a router and a client session (every runtime in use): zenoh's
    defaults start rx, tx and net threads; the agent's value only app's."""
    default = _thread_names("", port)
    assert {"rx", "tx", "net", "app"} <= default
    lean = _thread_names(AGENT_ZENOH_RUNTIME, free_port())
    assert "app" in lean and not lean & {"rx", "tx", "net", "acc"}


@pytest.mark.parametrize("own_process", [False, True])
def test_only_the_agents_own_process_takes_the_value(
    own_process: bool, monkeypatch: pytest.MonkeyPatch
) -> None:
    """``run_agent`` called in-process (a test, a tool) leaves ``os.environ`` alone, so that
    the children its caller starts later do not inherit the agents' lean value (a router given
    it stalls); the agent's entry points (``own_process=True``) set it before the session."""
    import threading

    import agent.runtime.zenoh_io as zio
    from agent.onboard.node import run_agent

    class Stop(Exception):
        pass

    def no_session(*args: object, **kwargs: object) -> None:
        raise Stop

    # set, then deleted: the undo removes whatever the run puts there (a bare delenv of an
    # absent variable records nothing, and the value would leak into this worker's children)
    monkeypatch.setenv(ZENOH_RUNTIME_ENV, "()")
    monkeypatch.delenv(ZENOH_RUNTIME_ENV)
    monkeypatch.setattr(zio, "ZenohNode", no_session)
    cfg = AgentConfig(vehicle="1", connect=("tcp/127.0.0.1:7447",))
    with pytest.raises(Stop):
        run_agent(cfg, threading.Event(), own_process=own_process)
    assert os.environ.get(ZENOH_RUNTIME_ENV) == (AGENT_ZENOH_RUNTIME if own_process else None)
