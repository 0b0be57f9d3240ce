"""The scenario reaches every process: the plant serves it on the design key, the others
compare its hash with their own scenario's before their first step.

The plant declares a queryable on ``kv2x/<network>/design`` (:func:`serve_design`) answering
with a :class:`wire.DesignMsg`: the scenario's canonical JSON and its sha256
(:func:`agent.scenario.model.scenario_sha256`), the vehicle cap and the drain. An agent, the SPaT
broadcaster and the aggregator fetch it (:func:`fetch_design`, retried until a timeout: the
plant may start after them) and :func:`check_design` raises :class:`DesignMismatch`, a one-line
error, unless the hash equals their own scenario's; the process then exits with status 2
without a step. (A process could also run the fetched scenario itself; ours are started with
the same ``--scenario`` and check it.)
"""

from __future__ import annotations

import threading
import time
from typing import TYPE_CHECKING, Any

from agent import wire
from agent.runtime.settings_errors import SettingError
from agent.scenario.canonical import scenario_json, scenario_sha256

if TYPE_CHECKING:
    from agent.runtime.process_config import ProcessConfig
    from agent.scenario.model import Scenario

__all__ = [
    "DesignMismatch", "check_design", "design_msg", "fetch_design", "scenario_loads",
    "scenario_of", "serve_design",
]


def scenario_of(cfg: ProcessConfig) -> Scenario:
    """The scenario of a process config (``paper`` or a file); SettingError naming
    ``scenario`` if it does not load."""
    from agent.scenario.model import ScenarioError, load_scenario

    try:
        return load_scenario(cfg.scenario)
    except (ScenarioError, OSError) as exc:
        raise SettingError("scenario", str(exc)) from None


def scenario_loads(cfg: ProcessConfig) -> None:
    """Config check (``load_config(..., checks=...)``): the scenario loads."""
    scenario_of(cfg)


class DesignMismatch(RuntimeError):
    """The run's design (the plant's scenario) is not this process's, or none came."""


def design_msg(
    scenario: Scenario, *, vehicles: int, drain_s: float, sender_id: str = "plant",
    stamp_ns: int | None = None, epoch: int | None = None,
) -> wire.DesignMsg:
    """The design message of a plant running ``scenario`` (before its cap and drain)."""
    return wire.DesignMsg(
        sender_id=sender_id, seq=0, epoch=wire.new_epoch() if epoch is None else epoch,
        stamp_ns=time.time_ns() if stamp_ns is None else stamp_ns,
        scenario_sha256=scenario_sha256(scenario), scenario_name=scenario.name,
        scenario_json=scenario_json(scenario), vehicles=vehicles, drain_s=drain_s,
    )


def serve_design(session: Any, network: str, msg: wire.DesignMsg) -> Any:
    """Declare the design queryable on ``session``; returns it (undeclare or close the session
    to withdraw it). The callback replies with the pre-encoded message only."""
    key = wire.design_key(network)
    payload = wire.encode(msg)

    def reply(query: Any) -> None:
        query.reply(key, payload)

    return session.declare_queryable(key, reply, complete=True)


def fetch_design(
    session: Any, network: str, timeout_s: float, stop: threading.Event | None = None
) -> wire.DesignMsg | None:
    """Query the design key until a decodable design arrives or ``timeout_s`` passes (None)."""
    key = wire.design_key(network)
    end = time.monotonic() + timeout_s
    pause = stop if stop is not None else threading.Event()
    while True:
        left = end - time.monotonic()
        if left <= 0 or pause.is_set():
            return None
        for reply in session.get(key, timeout=min(left, 2.0)):
            if reply.ok is None:
                continue
            try:
                msg = wire.decode(str(reply.ok.key_expr), reply.ok.payload.to_bytes(),
                                  max_bytes=wire.MAX_DESIGN_BYTES)
            except wire.WireError:
                continue
            if isinstance(msg, wire.DesignMsg):
                return msg
        pause.wait(min(0.1, max(0.0, end - time.monotonic())))  # no queryable yet: retry


def check_design(
    role: str, own: Scenario, source: str, msg: wire.DesignMsg | None, network: str
) -> None:
    """Raise :class:`DesignMismatch` (one line) unless ``msg`` carries ``own``'s hash."""
    mine = scenario_sha256(own)
    if msg is None:
        raise DesignMismatch(
            f"{role}: no design on {wire.design_key(network)} (is the plant running?); "
            f"refusing to run scenario {source!r} unchecked"
        )
    if msg.scenario_sha256 != mine:
        raise DesignMismatch(
            f"{role}: scenario {source!r} (sha256 {mine[:12]}) is not the plant's "
            f"{msg.scenario_name!r} (sha256 {msg.scenario_sha256[:12]}); start every process"
            " with the same --scenario"
        )
