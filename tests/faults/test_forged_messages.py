"""Forged, replayed, far-ahead, oversized and malformed messages on every key family a client
can publish to in plain-TCP mode (issue 13), while ``kv2x up`` runs (real processes on
127.0.0.1, ports in 27000-27999). Each run must stay collision- and conflict-free, complete, and
count every injected message per stream and cause; no genuine stream may be captured.

Families and their receivers: ``state/<v>`` (the vehicle's agent), ``phase/<I>/<v>`` (every
agent, the plant), ``cmd/<v>`` (the plant), ``proxy/<v>`` (every agent), ``aggregate/<I>``
(the agents of ``--topology aggregate``). ``spat/<I>`` and ``design`` have no subscriber inside
``kv2x up`` (the SPaT feed is for road users; the design is a queryable): messages put there
must change nothing.
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

import msgspec
import pytest

from agent import wire
from tests.helpers import free_port_in, pid_alive

NET = "kvforge"
N_AGENTS = 12
RUN_TIMEOUT_S = 120.0
FAR = 10**12
"""Added to a genuine message's seq: far beyond the receive window."""
OVERSIZED = b" " * (wire.MAX_PAYLOAD_BYTES + 1)
REPLAY = ("duplicate", "out_of_order", "stale")
"""The causes a replayed genuine message is dropped for (which one depends on its age)."""

pytestmark = [pytest.mark.network, pytest.mark.slow]


def _wait_all_alive(node: Any, n_agents: int, roadside: bool = False) -> bool:
    presence = node.presence(wire.alive_subscription(NET))
    return bool(presence.wait_until(
        lambda keys: sum("/alive/agent/" in k for k in keys) >= n_agents
        and any("/alive/plant/" in k for k in keys)
        and (not roadside or any("/alive/rsu/" in k for k in keys)),
        timeout_s=60.0,
    ))


SETTLED_SAMPLES = 20
"""Genuine samples heard on a key before one is forged: the receivers' stream is then
established, past the first steps (design check, slow starts under load), where a lockstep
pause longer than the stream TTL (1 s) would let it expire and the forgery re-sync it instead
of being dropped as far ahead."""


def _genuine(node: Any, key: str) -> Any:
    """A genuine sample heard on ``key`` (a pattern), after :data:`SETTLED_SAMPLES` of them."""
    box = node.inbox(key, keep_all=True)
    deadline = time.monotonic() + 60.0
    heard = 0
    while time.monotonic() < deadline:
        if box.wait_for_arrival(1.0):
            items = box.drain()
            heard += len(items)
            if items and heard >= SETTLED_SAMPLES:
                return items[-1]
    raise AssertionError(f"no {SETTLED_SAMPLES} genuine messages on {key} ({heard} heard)")


def _publisher(node: Any, key: str) -> Any:
    """A forger's publisher on ``key``: BLOCK (a loaded router or sender must not drop a
    forgery: the test counts every one) on the REAL_TIME lane of the plant's states, so that
    a forgery the router forwarded reaches each receiver before the states that follow it."""
    import zenoh

    return node.publisher(key, congestion_control=zenoh.CongestionControl.BLOCK,
                          priority=zenoh.Priority.REAL_TIME)


def _replay_far_oversize(node: Any, item: Any) -> wire.Message:
    """Publish, on the genuine sample's key: a copy at seq + FAR (genuine epoch), the genuine
    payload again (a replay) and an oversized payload. Returns the genuine message."""
    msg = wire.decode(item.key_expr, item.payload)
    pub = _publisher(node, item.key_expr)
    assert pub.wait_matching(10.0)
    pub.publish(msgspec.structs.replace(msg, seq=msg.seq + FAR))
    pub.put(bytes(item.payload))
    pub.put(OVERSIZED)
    return msg


class _Witness:
    """A second session that sees what the router forwarded: the last forgery, and the
    plant's states (one session, so one FIFO lane for both)."""

    def __init__(self, endpoint: str) -> None:
        from agent.runtime.zenoh_io import ZenohNode, make_config

        self.node = ZenohNode(make_config("client", connect=[endpoint]))
        self.states = self.node.inbox(f"kv2x/{NET}/state/*", keep_all=True)
        self.proxies = self.node.inbox(wire.proxy_key(NET, "4"), keep_all=True)
        self.last_step = -1

    def _take_states(self) -> None:
        for item in self.states.drain():
            try:
                msg = wire.decode(item.key_expr, item.payload)
            except wire.WireError:
                continue
            if isinstance(msg, wire.StateMsg):
                self.last_step = max(self.last_step, msg.step)

    def wait_proxy(self, payload: bytes, timeout_s: float) -> bool:
        """Until the router forwarded ``payload`` on ``proxy/4`` (so every forgery before it
        is queued to every receiver); states taken on the way."""
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:
            if not self.proxies.wait_for_arrival(max(0.0, end - time.monotonic())):
                break
            if any(i.payload == payload for i in self.proxies.drain()):
                self._take_states()
                return True
        return False

    def wait_steps_after(self, steps: int, timeout_s: float) -> bool:
        """Until a state of step >= (last step seen) + ``steps``: the plant published a step
        whose commands came from agents that took the earlier forgeries first."""
        want = self.last_step + steps
        end = time.monotonic() + timeout_s
        while self.last_step < want and time.monotonic() < end:
            self.states.wait_for_arrival(max(0.0, end - time.monotonic()))
            self._take_states()
        return self.last_step >= want

    def close(self) -> None:
        self.node.close()


def _replayed(drops: dict[str, int]) -> int:
    return sum(drops.get(c, 0) for c in REPLAY)


def test_forged_replayed_far_ahead_oversized_on_every_family(tmp_path: Path) -> None:
    from agent.runtime.zenoh_io import ZenohNode, make_config
    from kv2x.up import run_up

    injected: dict[str, Any] = {}

    def inject(endpoint: str) -> None:
        # Runs in the test process while the system starts: wait until every agent and the
        # plant are alive (their subscriptions are declared before their tokens), then publish.
        witness = _Witness(endpoint)
        with ZenohNode(make_config("client", connect=[endpoint])) as node:
            injected["ready"] = _wait_all_alive(node, N_AGENTS)
            malformed = _publisher(node, wire.phase_key(NET, "I99", "intruder"))
            spoofed = _publisher(node, wire.phase_key(NET, "I99", "3"))
            bad_cmd = _publisher(node, wire.cmd_key(NET, "intruder"))
            for pub in (malformed, spoofed, bad_cmd):
                assert pub.wait_matching(10.0)
            malformed.put(b'{"schema_version": 1, "sender_id": ')
            spoofed.publish(wire.PhaseMsg(
                sender_id="3", epoch=1, seq=0, stamp_ns=0, vehicle_id="4", intersection_id="I99",
                segment_id="S", phase_rad=0.0, omega_rad_s=0.0, speed_mps=0.0, s_m=0.0,
            ))
            bad_cmd.put(b"not json at all")
            # state of vehicle 3, phase of vehicle 5, command of vehicle 2: far ahead with the
            # genuine epoch, replayed, oversized
            st = _replay_far_oversize(node, _genuine(node, wire.state_key(NET, "3")))
            assert isinstance(st, wire.StateMsg)
            injected["state_step"] = st.step
            ph = _replay_far_oversize(node, _genuine(node, f"kv2x/{NET}/phase/*/5"))
            assert isinstance(ph, wire.PhaseMsg) and ph.step is not None
            injected["phase_step"] = ph.step
            _replay_far_oversize(node, _genuine(node, wire.cmd_key(NET, "2")))
            # a proxy forged as the plant's (its sender id, a new epoch) for vehicle 4, which
            # has its agent: it must not take 4 out of anyone's mean field
            forged = wire.ProxyMsg(
                sender_id="plant", epoch=wire.new_epoch(), seq=0, stamp_ns=st.stamp_ns,
                vehicle_id="4", step=st.step, t_s=st.t_s, segment_id=st.segment_id,
                s_m=st.s_m, speed_mps=st.speed_mps, accel_mps2=0.0,
                next_segment_id=st.next_segment_id, reason=wire.ProxyReason.LIVELINESS,
                orphaned_step=st.step,
            )
            proxy = _publisher(node, wire.proxy_key(NET, "4"))
            assert proxy.wait_matching(10.0)
            proxy.publish(forged)
            proxy.put(wire.encode(forged))  # replayed
            proxy.publish(msgspec.structs.replace(forged, seq=FAR))
            proxy.put(OVERSIZED)
            proxy.put(b"{not a proxy")
            # no receiver inside kv2x up: must change nothing
            _publisher(node, wire.spat_key(NET, "I11")).put(OVERSIZED)
            _publisher(node, wire.spat_key(NET, "I11")).put(b"{not spat")
            _publisher(node, wire.design_key(NET)).put(b"{not a design")
            # The receivers count a forgery only once their loop has taken it (the flake:
            # agents that stopped before taking the oversized proxy counted none). Wait for
            # the router to have forwarded the last forgery (every earlier one of this session
            # is then queued to its receivers), then for three more plant steps: step p + 1
            # (p: the last state the witness had when the forgery passed, at least the plant's
            # latest then) reaches every agent after the forgeries on the same lane, and the
            # plant publishes step p + 2 with the commands of p + 1 (or at their deadline),
            # which the agents send after taking their proxies, states and phases of p + 1;
            # one step more for a deadline.
            injected["forwarded"] = witness.wait_proxy(b"{not a proxy", 30.0)
            injected["settled"] = witness.wait_steps_after(3, 60.0)
            witness.close()
            injected["done"] = True

    res = run_up(
        N_AGENTS, tmp_path / "run", network=NET, timeout_s=RUN_TIMEOUT_S, on_started=inject,
        port=free_port_in(27000, 27999, start=27511), trajectories=False,
    )
    s = res.summary
    assert injected.get("ready") is True and injected.get("done") is True
    assert injected.get("forwarded") is True and injected.get("settled") is True, injected
    assert (tmp_path / "run" / "summary.json").is_file() and s["complete"] is True
    assert s["collisions"] == 0 and s["conflicts"] == 0
    assert s["vehicles_total"] == N_AGENTS
    assert s["vehicles_finished"] == N_AGENTS
    assert s["up"]["agent_reports"] == N_AGENTS
    roles = sorted(p["role"] for p in s["processes"])
    assert roles == ["agent"] * N_AGENTS + ["plant", "router", "spat"]
    assert all(p["returncode"] == 0 for p in s["processes"] if p["role"] != "router")
    for vid, rep in s["agents"].items():
        assert rep["exit_reason"] == "left_network", vid
        assert rep["step_errors"] == 0, vid
        assert rep["phase_rx"]["malformed"] >= 1, vid
        assert rep["phase_rx"]["spoofed"] >= 1, vid
        assert rep["phase_rx"]["accepted"] > 0, vid
        # the forged proxy never made anyone plan around vehicle 4
        assert rep["proxy"]["vehicle_steps"] == 0 and rep["proxy"]["vehicles"] == [], vid
        # no genuine stream was captured: nothing dropped out of order but the replays
        for fam, streams in rep["rx_drops_by_stream"].items():
            for label, drops in streams.items():
                if label not in ("phase/5", "state/3", "proxy/4"):
                    assert drops.get("out_of_order", 0) == 0, (vid, fam, label, drops)
    drops = s["rx_drops_by_stream"]  # every process's drops, per stream and cause
    # state: far ahead, replayed and oversized, each dropped once, never adopted
    rep3 = s["agents"]["3"]
    d3 = drops["agent-3"]["state"]["state/3"]
    assert d3.get("far_ahead") == 1 and d3.get("oversized") == 1 and _replayed(d3) == 1, (
        d3, rep3["state_rx"])
    assert rep3["step_errors"] == 0 and rep3["steps"] > 0
    # phase: every peer of vehicle 5 dropped the forgeries; 5's stream went on
    p5 = [rep["rx_drops_by_stream"]["phase"].get("phase/5", {})
          for vid, rep in s["agents"].items() if vid != "5"]
    assert sum(d.get("far_ahead", 0) for d in p5) >= 1
    assert sum(d.get("oversized", 0) for d in p5) >= 1
    assert sum(_replayed(d) for d in p5) >= 1
    assert max(rep["peer_last_step"].get("5", -1) for vid, rep in s["agents"].items()
               if vid != "5") > injected["phase_step"]
    # cmd: the plant dropped each once and took every genuine command
    c2 = drops["plant"]["cmd"]["cmd/2"]
    assert c2["far_ahead"] == 1 and c2["oversized"] == 1 and _replayed(c2) == 1, c2
    assert drops["plant"]["cmd"]["cmd/intruder"] == {"malformed": 1}
    assert s["lockstep"]["cmd_rx"]["accepted"] >= s["vehicle_steps"] - s["missed_deadlines"]
    # proxy: the forged one was screened out (replay, far ahead, oversized, malformed dropped;
    # the first one ignored: vehicle 4 is in the plant's barrier list, or not of the step)
    px = [rep["rx_drops_by_stream"]["proxy"].get("proxy/4", {}) for rep in s["agents"].values()]
    assert sum(d.get("duplicate", 0) for d in px) >= 1
    assert sum(d.get("far_ahead", 0) for d in px) >= 1
    assert sum(d.get("oversized", 0) for d in px) >= 1
    assert sum(d.get("malformed", 0) for d in px) >= 1
    assert s["proxy"]["published"] == 0 and s["proxy"]["agents"]["vehicle_steps"] == 0
    assert s["proxy"]["agents"]["ignored"] >= 1
    survivors = [pid for pid in res.pids if pid_alive(pid)]
    assert survivors == []
