"""Issue 13, misbehaviour detection over real processes (``kv2x up``, 8 agents, lockstep):
one authenticated vehicle lies in its phase beacons (``AgentConfig.fault``); the roadside
detector in the plant node reports it, every agent excludes it, and the fleet stays safe.
A report forged by another sender is dropped and counted by every agent."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import pytest

from agent import wire
from tests.helpers import free_port_in, pid_alive, point_queue_scenario

N_AGENTS = 8
LIAR = "2"
RUN_TIMEOUT_S = 300.0

pytestmark = [pytest.mark.network, pytest.mark.slow]


def _entry_step(rep: dict[str, Any]) -> int:
    """First step of a vehicle (its agent answers every step from its entry to its exit)."""
    return int(rep["last_step"]) - int(rep["steps"]) + 1


def _check_safe_and_complete(s: dict[str, Any]) -> None:
    assert s["complete"] is True
    assert s["collisions"] == 0 and s["conflicts"] == 0
    assert s["vehicles_finished"] == N_AGENTS
    for vid, rep in s["agents"].items():
        assert rep["exit_reason"] == "left_network" and rep["step_errors"] == 0, vid


@pytest.mark.parametrize("topology", ["all", "aggregate"])
def test_frozen_phase_liar_reported_and_excluded_by_every_agent(
    tmp_path: Path, topology: str
) -> None:
    """A frozen phase drifts from the perceived one at omega = 2 pi v / lambda: it fails the
    2.75 rad tolerance about 0.9 s after its first beacon, and is reported detect_after_s
    (10 s) after that. With the roadside aggregator, the aggregator leaves it out of its
    sums too."""
    from kv2x.up import run_up

    res = run_up(
        N_AGENTS, tmp_path / "run", network="kvliar", timeout_s=RUN_TIMEOUT_S,
        trajectories=False, port=free_port_in(27000, 27999, start=27611),
        fault="frozen_phase", fault_vehicles=(LIAR,), topology=topology,
        scenario=point_queue_scenario(tmp_path),  # checked against its position from entry
    )
    s = res.summary
    _check_safe_and_complete(s)
    mb = s["misbehaviour"]
    assert list(mb["detected"]) == [LIAR]
    (episode,) = mb["detected"][LIAR]
    entry = _entry_step(s["agents"][LIAR])
    dt = 0.1
    assert 0 < episode["since_step"] - entry <= 2.0 / dt
    assert episode["detected_step"] - episode["since_step"] == round(10.0 / dt)
    assert episode["reasons"] == ["position"]
    for vid, rep in s["agents"].items():
        m = rep["misbehaviour"]
        assert m["fault"] == ("frozen_phase" if vid == LIAR else "none")
        assert list(m["excluded_ever"]) == [LIAR], vid
        assert m["reports_foreign"] == 0
        # nobody used the liar's phase after it was reported
        last = rep["peer_last_step"].get(LIAR, -1)
        assert vid == LIAR or last <= episode["detected_step"] + 1, (vid, last)
    if topology == "aggregate":
        agg = s["aggregator"]["misbehaviour"]
        assert list(agg["excluded_ever"]) == [LIAR] and agg["reports_foreign"] == 0
        assert s["aggregator"]["phases_excluded"] > 0
    assert [p for p in res.pids if pid_alive(p)] == []


def _forge_report(net: str, endpoint: str, sent: dict[str, Any]) -> None:
    """From a session of its own (plain TCP), put one flagged report on vehicle 3 that claims
    to come from vehicle 5, once the plant's state of step 30 is out."""
    from agent.runtime.zenoh_io import ZenohNode, make_config

    with ZenohNode(make_config("client", connect=[endpoint])) as node:
        states = node.inbox(wire.state_key(net, "0"))
        seen = -1
        while seen < 30:
            assert states.wait_for_arrival(60.0), "no state of vehicle 0"
            for item in states.drain():
                msg = wire.decode(item.key_expr, item.payload)
                if isinstance(msg, wire.StateMsg):
                    seen = max(seen, msg.step)
        pub = node.publisher(wire.misbehaviour_key(net, "3"))
        assert pub.wait_matching(10.0)
        pub.publish(wire.MisbehaviourReport(
            sender_id="vehicle-5", epoch=wire.new_epoch(), seq=0, stamp_ns=0, vehicle_id="3",
            flagged=True, step=seen, t_s=seen * 0.1, since_step=0, reasons=("position",),
        ))
        sent["step"] = seen


def test_honest_run_flags_nobody_and_a_foreign_report_is_dropped(tmp_path: Path) -> None:
    from kv2x.up import run_up

    net, sent = "kvhonest", {}
    res = run_up(
        N_AGENTS, tmp_path / "run", network=net, timeout_s=RUN_TIMEOUT_S, trajectories=False,
        port=free_port_in(27000, 27999, start=27631),
        on_started=lambda ep: _forge_report(net, ep, sent),
    )
    s = res.summary
    _check_safe_and_complete(s)
    assert s["misbehaviour"]["detected"] == {} and s["misbehaviour"]["reports_sent"] == 0
    assert s["misbehaviour"]["claims_checked"] > 0
    assert math.isclose(s["coherence_mean_after_transient"], 1.0, abs_tol=0.05)
    assert "step" in sent
    alive_then = [v for v, rep in s["agents"].items() if rep["last_step"] > sent["step"] + 5]
    assert alive_then
    for vid, rep in s["agents"].items():
        m = rep["misbehaviour"]
        assert m["excluded_ever"] == {}, vid
        assert m["reports_accepted"] == 0
        if vid in alive_then:
            assert m["reports_foreign"] == 1, vid
    assert [p for p in res.pids if pid_alive(p)] == []
