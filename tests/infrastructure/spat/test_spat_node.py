"""SPaT broadcaster: specs from the design, the broadcaster state without zenoh, and the
``kv2x spat`` process over Zenoh on loopback (``network`` marker).

Network tests start a router and the broadcaster as child processes (ports picked by binding
port 0, multicast scouting off), drive it with fake vehicles publishing locked phases from the
test session, and stop every child in a ``finally``. Waits are on events/conditions with
timeouts, never fixed sleeps.
"""

from __future__ import annotations

import contextlib
import json
import math
import signal
import subprocess
import threading
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import msgspec
import numpy as np
import pytest

from agent import wire
from agent.design.network_design import design
from agent.scenario.model import PAPER
from agent.wire.spat_model import (
    FAILSAFE_STATUS,
    FLASHING_RED,
    GREEN,
    NORMAL_STATUS,
    STATE_CODE_RED,
    IntersectionReferenceId,
    IntersectionState,
    MovementEvent,
    MovementState,
    SpatMessage,
)
from infrastructure.spat import broadcast as spat_broadcast
from infrastructure.spat import node as sn
from infrastructure.spat import plan as sp
from infrastructure.spat.build import build_spat
from infrastructure.spat.check import conflicting_green_pairs
from infrastructure.spat.windows import derive_windows, state_codes
from tests.helpers import (
    TIMEOUT_S,
    LineWatcher,
    RouterProc,
    client_nodes,
    spawn_module,
    stop_process,
)

NET = "spatnet"
RATE_HZ = 10.0
FEED_TIMEOUT_MS = 300.0
N_FAKE = 4
FAKE_RATE_HZ = 20.0
LOSS_BOUND_S = 1.5
"""Failsafe must arrive within this time after the last phase (timeout + 2 periods + margin)."""
NOW_NS = 1_700_000_000 * 10**9
SPAT_REGISTRY = wire.Registry(
    {k: b for k in wire.REGISTRY.kinds() if (b := wire.REGISTRY.get(k)) is not None}
)
"""The default bindings plus SPaT; the default registry is left alone in this process
(tests/agent/test_wire.py checks that ``spat`` is unregistered there)."""
sn.register_wire_model(SPAT_REGISTRY)


def _dsg_specs_timing() -> tuple[Any, Any, Any]:
    dsg = design(PAPER)
    specs = sp.signal_specs(dsg)
    return dsg, specs, sp.timing_params(dsg, PAPER, sp.SpatNodeConfig())


# --------------------------------------------------------------------------------------------
# Pure
# --------------------------------------------------------------------------------------------


def test_specs_from_paper_design_conflict_and_windows_never_overlap() -> None:
    dsg, specs, timing = _dsg_specs_timing()
    net = dsg.network
    assert [s.intersection_id for s in specs] == [i.id for i in net.intersections]
    psi = np.linspace(0.0, 4.0 * math.pi, 20_001)
    for spec, inter in zip(specs, net.intersections, strict=True):
        h, v = spec.group(sp.GROUP_H), spec.group(sp.GROUP_V)
        assert h.conflicting_groups == (sp.GROUP_V,) and v.conflicting_groups == (sp.GROUP_H,)
        assert h.approach == net.segments[inter.approach_h].id
        assert v.approach == net.segments[inter.approach_v].id
        assert h.service_phase_rad == pytest.approx(dsg.service_phase_rad(inter.approach_h))
        assert h.stop_line_to_conflict_m == pytest.approx(inter.box_m / 2.0)
        windows = {w.signal_group_id: w for w in derive_windows(spec, timing)}
        wh, wv = windows[sp.GROUP_H], windows[sp.GROUP_V]
        assert not (wh.always_green or wv.always_green)
        both = (state_codes(wh, psi) < STATE_CODE_RED) & (state_codes(wv, psi) < STATE_CODE_RED)
        assert not both.any()
        # each group shows green + amber for g = (lambda/2 - S)/v_d per cycle (paper Sec. III)
        assert (wh.green_rad + wh.amber_rad) / timing.omega_rad_s == pytest.approx(dsg.safety_gap_s)
        for p in np.linspace(0.0, 2.0 * math.pi, 37):
            msg = build_spat([spec], timing, float(p), 1.0, NOW_NS * 1e-9, 0)
            assert conflicting_green_pairs(msg, [spec], conservative=True) == []


def _phase(vid: str, seq: int, stamp_ns: int, phase_rad: float, **kw: Any) -> wire.PhaseMsg:
    fields: dict[str, Any] = dict(
        sender_id=vid, epoch=1,
        seq=seq,
        stamp_ns=stamp_ns,
        vehicle_id=vid,
        intersection_id="I00",
        segment_id="H0-0",
        phase_rad=phase_rad,
        omega_rad_s=math.pi,
        speed_mps=10.0,
        s_m=-50.0,
    )
    fields.update(kw)
    return wire.PhaseMsg(**fields)


def _items(msgs: list[wire.PhaseMsg]) -> list[tuple[str, bytes]]:
    return [(wire.key_for(NET, m), wire.encode(m)) for m in msgs]


def test_broadcaster_locked_loss_recovery_and_latency_compensation() -> None:
    _, specs, timing = _dsg_specs_timing()
    bc = sn.SpatBroadcaster(specs, timing, feed_timeout_ns=300_000_000)
    out = bc.tick(NOW_NS)
    assert all(m.failsafe and m.spat.intersections[0].status == FAILSAFE_STATUS for m in out)
    # four vehicles locked on Psi = 1 rad at NOW (one stamped 100 ms earlier, at 1 - 0.1 pi)
    msgs = [_phase(str(v), 0, NOW_NS, 1.0 + 2 * math.pi * v) for v in range(3)]
    msgs.append(_phase("3", 0, NOW_NS - 100_000_000, 1.0 - 0.1 * math.pi))
    assert bc.take_phases(_items(msgs), NOW_NS) == 4
    r, psi, n = bc.mean_field(NOW_NS)
    assert (r, psi, n) == (pytest.approx(1.0), pytest.approx(1.0), 4)
    out = bc.tick(NOW_NS)
    assert len(out) == len(specs) and not any(m.failsafe for m in out)
    for m, spec in zip(out, specs, strict=True):
        assert m.spat.intersections[0].status == NORMAL_STATUS
        assert conflicting_green_pairs(m.spat, [spec]) == []
        key = wire.spat_key(NET, m.intersection_id)
        assert wire.decode(key, wire.encode(m), registry=SPAT_REGISTRY) == m
        assert sn.register_wire_model(SPAT_REGISTRY).model is sn.SpatWireMsg  # idempotent
    rev = out[0].spat.intersections[0].revision
    # silence beyond the feed timeout -> failsafe with a new revision; recovery bumps it again
    out = bc.tick(NOW_NS + 400_000_000)
    assert all(m.failsafe for m in out) and bc.counts["feed_lost"] == 1
    assert out[0].spat.intersections[0].revision == rev + 1
    later = NOW_NS + 500_000_000
    bc.take_phases(_items([_phase("0", 1, later, 1.0)]), later)
    out = bc.tick(later)
    assert not any(m.failsafe for m in out) and bc.counts["feed_recovered"] == 2
    # incoherent phases (r = 0 < min_coherence) -> failsafe
    t = later + 10_000_000
    bc.take_phases(_items([_phase("1", 1, t, 1.0 + math.pi)]), t)
    out = bc.tick(t)
    assert all(m.failsafe for m in out) and "coherence" in bc.failsafe_reason


def _both_green(spec: Any) -> SpatMessage:
    """Every signal group of ``spec`` green (a forged, unsafe SPaT)."""
    return SpatMessage(
        intersections=(
            IntersectionState(
                id=IntersectionReferenceId(id=spec.j2735_id),
                revision=0,
                status=NORMAL_STATUS,
                states=tuple(
                    MovementState(
                        signal_group=g.signal_group_id,
                        state_time_speed=(MovementEvent(event_state=GREEN),),
                    )
                    for g in spec.signal_groups
                ),
            ),
        )
    )


def test_broadcaster_refuses_conflicting_greens(monkeypatch: pytest.MonkeyPatch) -> None:
    _, specs, timing = _dsg_specs_timing()
    bc = sn.SpatBroadcaster(specs, timing, feed_timeout_ns=300_000_000)

    def both_green(specs_: Any, *args: Any, **kw: Any) -> SpatMessage:
        return _both_green(specs_[0])

    monkeypatch.setattr(spat_broadcast, "build_spat", both_green)
    bc.take_phases(_items([_phase("0", 0, NOW_NS, 1.0)]), NOW_NS)
    out = bc.tick(NOW_NS)
    assert bc.counts["refused"] == len(specs)
    for m in out:
        assert m.failsafe
        states = {
            e.event_state for ms in m.spat.intersections[0].states for e in ms.state_time_speed
        }
        assert states == {FLASHING_RED}


def test_audit_counts_published_payloads_and_catches_conflicting_greens() -> None:
    _, specs, timing = _dsg_specs_timing()
    audit = sn.SpatAudit(specs, registry=SPAT_REGISTRY)
    bc = sn.SpatBroadcaster(specs, timing, feed_timeout_ns=300_000_000)

    def publish(msgs: list[sn.SpatWireMsg]) -> int:
        found = 0
        for m in msgs:
            found += len(audit.record(wire.spat_key(NET, m.intersection_id), wire.encode(m)))
        return found

    assert publish(bc.tick(NOW_NS)) == 0  # no feed yet: all flashing red
    bc.take_phases(_items([_phase(str(v), 0, NOW_NS, 1.0) for v in range(3)]), NOW_NS)
    assert publish(bc.tick(NOW_NS)) == 0  # locked: normal
    rep = audit.report()
    n = len(specs)
    assert (rep["messages"], rep["all_red_flash"], rep["normal"]) == (2 * n, n, n)
    assert rep["conflicting_green_messages"] == 0 and rep["first_conflict"] is None
    assert all(c["messages"] == 2 for c in rep["per_intersection"].values())
    # a forged both-green message on I00's key is caught, named and counted
    spec = specs[0]
    forged = msgspec.structs.replace(bc.tick(NOW_NS)[0], spat=_both_green(spec), failsafe=False)
    found = audit.record(wire.spat_key(NET, spec.intersection_id), wire.encode(forged))
    assert [(f.signal_group_a, f.signal_group_b) for f in found] == [(sp.GROUP_H, sp.GROUP_V)]
    rep = audit.report()
    assert rep["conflicting_green_messages"] == 1
    assert rep["per_intersection"][spec.intersection_id]["conflicting_green_messages"] == 1
    assert rep["first_conflict"] is not None and spec.intersection_id in rep["first_conflict"]
    # bytes that are not a SPaT, or a SPaT on another intersection's key
    audit.record(wire.spat_key(NET, spec.intersection_id), b'{"schema_version": 1')
    audit.record(wire.spat_key(NET, specs[1].intersection_id), wire.encode(forged))
    assert audit.report()["undecodable"] == 2
    assert audit.report()["messages"] == 2 * n + 1


def test_feed_clock_sim_follows_stamps_and_measures_silence_on_wall() -> None:
    mono = [0]
    clock = sn.FeedClock("sim", wall_ns=lambda: NOW_NS, mono_ns=lambda: mono[0])
    assert clock.now_ns() == NOW_NS  # wall clock until a stamp is seen
    clock.observe(5_000_000_000)
    clock.observe(4_900_000_000)  # older: ignored
    mono[0] = 40_000_000
    assert clock.now_ns() == 5_000_000_000
    assert clock.silence_ns(clock.now_ns()) == 40_000_000
    wall = sn.FeedClock("wall", wall_ns=lambda: NOW_NS)
    wall.observe(5_000_000_000)
    assert wall.now_ns() == NOW_NS and wall.silence_ns(NOW_NS) == NOW_NS
    # a broadcaster on simulation stamps: frozen sim time, silence counted on the wall clock
    _, specs, timing = _dsg_specs_timing()
    bc = sn.SpatBroadcaster(specs, timing, feed_timeout_ns=300_000_000)
    bc.take_phases(_items([_phase("0", 0, 5_000_000_000, 1.0)]), 5_000_000_000, silence_ns=0)
    assert not bc.tick(5_000_000_000, silence_ns=200_000_000)[0].failsafe
    assert bc.tick(5_000_000_000, silence_ns=400_000_000)[0].failsafe


def test_cli_rejects_bad_arguments(capsys: pytest.CaptureFixture[str]) -> None:
    assert sn.main(["--connect", "tcp/127.0.0.1:99999", "--network", NET]) == 2
    assert sn.main(["--connect", "tcp/127.0.0.1:7447", "--rate-hz", "0"]) == 2
    assert sn.main(["--connect", "tcp/127.0.0.1:7447", "--network", "a/b"]) == 2
    assert "kv2x spat: error" in capsys.readouterr().err


# --------------------------------------------------------------------------------------------
# Network
# --------------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def router_endpoint(module_router: RouterProc) -> str:
    return module_router.endpoint


@dataclass
class Received:
    key: str
    msg: sn.SpatWireMsg
    recv_ns: int


class SpatListener:
    """Test-side subscriber of every intersection's SPaT (the callback only appends)."""

    def __init__(self, session: Any) -> None:
        self._cond = threading.Condition()
        self.raw: list[tuple[str, bytes, int]] = []
        self._decoded: list[Received] = []
        self._sub = session.declare_subscriber(f"kv2x/{NET}/spat/*", self._on_sample)

    def _on_sample(self, sample: Any) -> None:
        with self._cond:
            self.raw.append((str(sample.key_expr), sample.payload.to_bytes(), time.time_ns()))
            self._cond.notify_all()

    def decoded(self) -> list[Received]:
        with self._cond:
            raw = self.raw[len(self._decoded) :]
        self._decoded.extend(Received(k, _decode_spat(k, p), t) for k, p, t in raw)
        return list(self._decoded)

    def wait(self, pred: Callable[[list[Received]], bool], timeout_s: float = TIMEOUT_S) -> bool:
        """Re-check ``pred`` on every arrival until it holds; False on timeout."""
        end = time.monotonic() + timeout_s
        while True:
            rx = self.decoded()
            seen = len(rx)
            if pred(rx):
                return True
            left = end - time.monotonic()
            if left <= 0:
                return False
            with self._cond:
                if len(self.raw) <= seen:
                    self._cond.wait(timeout=left)

    def close(self) -> None:
        self._sub.undeclare()


def _decode_spat(key: str, payload: bytes) -> sn.SpatWireMsg:
    msg = wire.decode(key, payload, registry=SPAT_REGISTRY)
    assert isinstance(msg, sn.SpatWireMsg)
    return msg


class FakeVehicles:
    """Publishes locked phases (all on one beacon of Psi(t) = omega t) from the test session."""

    def __init__(self, node: Any, n: int, seq0: int = 0) -> None:
        self.pubs = {
            str(v): node.phase_publisher(wire.phase_key(NET, "I00", str(v))) for v in range(n)
        }
        self.seq = seq0
        self.stop = threading.Event()
        self.last_stamp_ns = 0
        self._thread = threading.Thread(target=self._run, daemon=True)

    def start(self) -> None:
        for pub in self.pubs.values():
            assert pub.wait_matching(TIMEOUT_S)
        self._thread.start()

    def _run(self) -> None:
        while not self.stop.is_set():
            now = time.time_ns()
            psi = wire.wrap_phase(math.pi * (now % 2_000_000_000) * 1e-9)
            for vid, pub in self.pubs.items():
                pub.publish(_phase(vid, self.seq, now, psi))
            self.last_stamp_ns = now
            self.seq += 1
            self.stop.wait(1.0 / FAKE_RATE_HZ)

    def halt(self) -> int:
        self.stop.set()
        self._thread.join(timeout=TIMEOUT_S)
        return self.last_stamp_ns


def _start_spat(
    endpoint: str, report: Path, *extra: str
) -> tuple[subprocess.Popen[str], LineWatcher]:
    return spawn_module(
        [
            "infrastructure.spat.node",
            "--connect",
            endpoint,
            "--network",
            NET,
            "--rate-hz",
            str(RATE_HZ),
            "--feed-timeout-ms",
            str(FEED_TIMEOUT_MS),
            "--report",
            str(report),
            *extra,
        ]
    )


def _all_normal(n_each: int, after_ns: int = 0) -> Callable[[list[Received]], bool]:
    ids = {i.id for i in design(PAPER).network.intersections}

    def pred(rx: list[Received]) -> bool:
        counts = dict.fromkeys(ids, 0)
        for r in rx:
            if not r.msg.failsafe and r.msg.stamp_ns > after_ns:
                counts[r.msg.intersection_id] += 1
        return min(counts.values()) >= n_each

    return pred


def _check_no_conflicts(rx: list[Received]) -> None:
    _, specs, _ = _dsg_specs_timing()
    for r in rx:
        assert r.key == wire.spat_key(NET, r.msg.intersection_id)
        assert conflicting_green_pairs(r.msg.spat, specs) == [], r.msg


@pytest.fixture
def session_factory(router_endpoint: str) -> Iterator[Callable[[], Any]]:
    with client_nodes(router_endpoint) as factory:
        yield factory


def _wait_spat_alive(node: Any) -> None:
    presence = node.presence(wire.alive_subscription(NET, "spat"))
    assert presence.wait_until(lambda keys: len(keys) >= 1, timeout_s=TIMEOUT_S)


@dataclass
class SpatRun:
    """A broadcaster child, a session with a SPaT listener, and fake vehicles publishing."""

    proc: subprocess.Popen[str]
    log: LineWatcher
    report: Path
    node: Any = None
    listener: Any = None
    fake: Any = None
    rc: int | None = None


@contextlib.contextmanager
def spat_with_vehicles(
    router_endpoint: str, session_factory: Callable[[], Any], report: Path,
    stop_signal: int = signal.SIGTERM,
) -> Iterator[SpatRun]:
    """Start the broadcaster and :data:`N_FAKE` fake vehicles; stop both on exit (``rc``)."""
    proc, log = _start_spat(router_endpoint, report)
    run = SpatRun(proc, log, report)
    try:
        run.node = session_factory()
        run.listener = SpatListener(run.node.session)
        _wait_spat_alive(run.node)
        run.fake = FakeVehicles(run.node, N_FAKE)
        run.fake.start()
        yield run
    finally:
        if run.fake is not None:
            run.fake.halt()
        run.rc = stop_process(proc, stop_signal)
        log.join()


StartSpat = Callable[..., contextlib.AbstractContextManager[SpatRun]]


@pytest.fixture
def start_spat(
    router_endpoint: str, session_factory: Callable[[], Any], tmp_path: Path
) -> StartSpat:
    """``start_spat(normal_each, stop_signal=SIGTERM)``: :func:`spat_with_vehicles` reporting
    to ``tmp_path / "spat.json"``, entered once every intersection sent ``normal_each`` normal
    SPaT messages."""

    @contextlib.contextmanager
    def start(normal_each: int, stop_signal: int = signal.SIGTERM) -> Iterator[SpatRun]:
        report = tmp_path / "spat.json"
        with spat_with_vehicles(router_endpoint, session_factory, report, stop_signal) as run:
            assert run.listener.wait(_all_normal(normal_each)), run.log.text()
            yield run

    return start


def _check_counts(normal: list[Any]) -> None:
    """Normal SPaT counts only the fake vehicles, coherent, and (nearly always) all of them.

    No message may count more than :data:`N_FAKE` phases or lose coherence (a spoofed, stale or
    malformed phase that counted would do either). A phase the broadcaster saw later than its
    feed timeout (a stall of the loaded test machine) is rightly left out of one message, so
    all :data:`N_FAKE` are required of nine messages in ten, not of every one."""
    assert normal
    assert all(r.msg.coherence_r > 0.99 and 1 <= r.msg.n_phases <= N_FAKE for r in normal), [
        (r.msg.n_phases, r.msg.coherence_r) for r in normal]
    full = sum(r.msg.n_phases == N_FAKE for r in normal)
    assert full >= 0.9 * len(normal), (full, len(normal))


@pytest.mark.network
def test_spat_broadcast_decodes_no_conflicts_and_late_join(
    start_spat: StartSpat, session_factory: Callable[[], Any]
) -> None:
    with start_spat(normal_each=10, stop_signal=signal.SIGINT) as run:
        listener = run.listener
        rx = listener.decoded()
        _check_no_conflicts(rx)
        normal = [r for r in rx if not r.msg.failsafe]
        _check_counts(normal)
        # rate and latency per intersection over the normal messages
        rates = []
        for iid in {r.msg.intersection_id for r in normal}:
            stamps = sorted(r.msg.stamp_ns for r in normal if r.msg.intersection_id == iid)
            rates.append((len(stamps) - 1) / ((stamps[-1] - stamps[0]) / 1e9))
        rate = min(rates)
        lat_ms = sorted((r.recv_ns - r.msg.stamp_ns) / 1e6 for r in normal)
        print(
            f"spat rate {rate:.2f} msg/s per intersection; latency median "
            f"{lat_ms[len(lat_ms) // 2]:.2f} ms, max {lat_ms[-1]:.2f} ms"
        )
        assert 0.7 * RATE_HZ < rate < 1.3 * RATE_HZ
        # a late joiner gets the latest SPaT of every intersection
        seen_seq = {r.msg.intersection_id: r.msg.seq for r in rx}
        late = session_factory()
        replies = list(late.session.get(f"kv2x/{NET}/spat/**", timeout=5.0))
        got = {}
        for reply in replies:
            assert reply.ok is not None
            m = _decode_spat(str(reply.ok.key_expr), reply.ok.payload.to_bytes())
            got[m.intersection_id] = m
        assert set(got) == set(seen_seq)
        assert all(got[i].seq >= seen_seq[i] and not got[i].failsafe for i in got)
        one = list(late.session.get(wire.spat_key(NET, "I11"), timeout=5.0))
        assert len(one) == 1 and one[0].ok is not None
    assert run.rc == 0, run.log.text()
    rep = json.loads(run.report.read_text())
    assert rep["counts"]["refused"] == 0 and rep["counts"]["normal"] > 0
    assert rep["phase_rx"]["accepted"] > 0 and rep["queries"] >= 2
    audit = rep["audit"]
    assert audit["messages"] == rep["sent"] and audit["undecodable"] == 0
    assert audit["conflicting_green_messages"] == 0
    assert audit["normal"] == rep["counts"]["normal"] > 0
    assert audit["all_red_flash"] == rep["counts"]["failsafe"]


@pytest.mark.network
def test_spat_feed_loss_failsafe_and_recovery(start_spat: StartSpat) -> None:
    with start_spat(normal_each=3) as run:
        node, listener, log = run.node, run.listener, run.log
        last_ns = run.fake.halt()
        ids = {i.id for i in design(PAPER).network.intersections}
        first_fs: dict[str, int] = {}

        def failsafe_everywhere(rx: list[Received]) -> bool:
            for r in rx:
                ist = r.msg.spat.intersections[0]
                if r.msg.failsafe and r.msg.stamp_ns > last_ns:
                    assert ist.status == FAILSAFE_STATUS
                    assert all(
                        ms.state_time_speed[0].event_state == FLASHING_RED for ms in ist.states
                    )
                    first_fs.setdefault(r.msg.intersection_id, r.recv_ns)
            return set(first_fs) == ids

        assert listener.wait(failsafe_everywhere, timeout_s=5.0), log.text()
        delay_s = (max(first_fs.values()) - last_ns) / 1e9
        print(f"failsafe on every intersection {delay_s * 1e3:.0f} ms after the last phase")
        assert delay_s < LOSS_BOUND_S
        assert log.wait_for("phase feed lost"), log.text()
        # the feed returns -> normal SPaT again
        run.fake = FakeVehicles(node, N_FAKE, seq0=run.fake.seq)
        run.fake.start()
        assert listener.wait(_all_normal(2, after_ns=time.time_ns())), log.text()
        assert log.wait_for("phase feed recovered")
        _check_no_conflicts(listener.decoded())
    assert run.rc == 0, run.log.text()
    rep = json.loads(run.report.read_text())
    assert rep["counts"]["feed_lost"] >= 1 and rep["counts"]["feed_recovered"] >= 2


@pytest.mark.network
def test_spat_drops_malformed_spoofed_and_stale_and_keeps_running(start_spat: StartSpat) -> None:
    with start_spat(normal_each=2) as run:
        node, listener, log = run.node, run.listener, run.log
        import zenoh

        # Reliable puts: this test is about screening, not about congestion drops under load.
        block = {"congestion_control": zenoh.CongestionControl.BLOCK}
        malformed = node.publisher(wire.phase_key(NET, "I00", "intruder"), **block)
        spoofed = node.publisher(wire.phase_key(NET, "I00", "9"), **block)
        stale = node.publisher(wire.phase_key(NET, "I00", "old"), **block)
        for pub in (malformed, spoofed, stale):
            assert pub.wait_matching(TIMEOUT_S)
        now = time.time_ns()
        malformed.put(b'{"schema_version": 1, "sender_id": ')
        # key says vehicle 9, payload says 2 (a real one) in anti-phase: must not count. (Not on
        # an active vehicle's key: the latest-value inbox would let that vehicle's next beacon
        # supersede the spoof before it is screened.)
        spoofed.publish(_phase("9", 10**6, now, 0.0, vehicle_id="2"))
        stale.publish(_phase("old", 0, now - 10 * 10**9, 0.0))
        injected_ns = time.time_ns()
        # still broadcasting normal, coherent SPaT a few periods after the injection
        assert listener.wait(_all_normal(3, after_ns=injected_ns)), log.text()
        after = [r for r in listener.decoded() if r.msg.stamp_ns > injected_ns]
        _check_counts(after)
        assert run.proc.poll() is None
    assert run.rc == 0, run.log.text()
    rx = json.loads(run.report.read_text())["phase_rx"]
    assert rx["malformed"] >= 1 and rx["spoofed"] >= 1 and rx["stale"] >= 1, rx


class EtsiListener:
    """Test-side subscriber of the ``etsi`` keys (the callback only appends bytes)."""

    def __init__(self, session: Any) -> None:
        self.cond = threading.Condition()
        self.raw: list[tuple[str, bytes]] = []
        self._sub = session.declare_subscriber(wire.etsi_subscription(NET), self._on_sample)

    def _on_sample(self, sample: Any) -> None:
        with self.cond:
            self.raw.append((str(sample.key_expr), sample.payload.to_bytes()))
            self.cond.notify_all()

    def wait(self, pred: Callable[[list[tuple[str, bytes]]], bool]) -> bool:
        with self.cond:
            return self.cond.wait_for(lambda: pred(list(self.raw)), timeout=TIMEOUT_S)

    def close(self) -> None:
        self._sub.undeclare()


@pytest.mark.network
def test_spat_publishes_spatem_and_mapem_beside_the_json(
    start_spat: StartSpat, session_factory: Callable[[], Any]
) -> None:
    """Every SPATEM decodes to the ``spat`` of a JSON message of its intersection (message
    for message), from the intersection's station; every intersection's MAPEM arrives and is
    served to a late joiner."""
    from infrastructure.spat.etsi_mapem import decode_mapem
    from infrastructure.spat.etsi_spatem import decode_spatem

    net = design(PAPER).network
    ids = {i.id: i.index + 1 for i in net.intersections}
    spatem_of = {wire.spatem_key(NET, i): i for i in ids}
    mapem_of = {wire.mapem_key(NET, i): i for i in ids}

    def enough(raw: list[tuple[str, bytes]]) -> bool:
        n_spat = dict.fromkeys(ids, 0)
        n_map = dict.fromkeys(ids, 0)
        for key, _ in raw:
            if key in spatem_of:
                n_spat[spatem_of[key]] += 1
            elif key in mapem_of:
                n_map[mapem_of[key]] += 1
        return min(n_spat.values()) >= 5 and min(n_map.values()) >= 1

    with start_spat(normal_each=2) as run:
        etsi = EtsiListener(run.node.session)
        try:
            assert etsi.wait(enough), run.log.text()
        finally:
            etsi.close()
        spatems = [(spatem_of[k], decode_spatem(p)) for k, p in etsi.raw if k in spatem_of]
        mapems = [(mapem_of[k], decode_mapem(p)) for k, p in etsi.raw if k in mapem_of]
        assert len(spatems) + len(mapems) == len(etsi.raw)  # nothing else on the etsi keys

        def json_has_all(rx: list[Received]) -> bool:
            seen = {(r.msg.intersection_id, r.msg.spat) for r in rx}
            return all((iid, msg) in seen for iid, (_, msg) in spatems)

        assert run.listener.wait(json_has_all), "a SPATEM without its JSON message"
        for iid, (station, msg) in spatems:
            assert station == ids[iid]
            assert [ist.name for ist in msg.intersections] == [iid]
        assert any(msg.intersections[0].status == NORMAL_STATUS for _, (_, msg) in spatems)
        for iid, value in mapems:
            (geo,) = value["map"]["intersections"]
            assert geo["name"] == iid and value["header"]["stationID"] == ids[iid]
        late = session_factory()
        replies = list(late.session.get(wire.etsi_subscription(NET, wire.EtsiMessage.MAPEM),
                                        timeout=5.0))
        got = {}
        for reply in replies:
            assert reply.ok is not None
            got[mapem_of[str(reply.ok.key_expr)]] = decode_mapem(reply.ok.payload.to_bytes())
        assert set(got) == set(ids)
    assert run.rc == 0, run.log.text()
    rep = json.loads(run.report.read_text())
    assert rep["etsi"]["spatem"] == rep["sent"] > 0
    assert rep["etsi"]["errors"] == 0 and rep["etsi"]["mapem"] >= len(ids)


@pytest.mark.network
def test_spat_no_etsi_publishes_json_only(
    router_endpoint: str, session_factory: Callable[[], Any], tmp_path: Path
) -> None:
    report = tmp_path / "spat.json"
    proc, log = _start_spat(router_endpoint, report, "--no-etsi")
    fake = None
    try:
        node = session_factory()
        etsi = EtsiListener(node.session)
        listener = SpatListener(node.session)
        _wait_spat_alive(node)
        fake = FakeVehicles(node, N_FAKE)
        fake.start()
        assert listener.wait(_all_normal(3)), log.text()
        etsi.close()
        assert etsi.raw == []
    finally:
        if fake is not None:
            fake.halt()
        rc = stop_process(proc, signal.SIGTERM)
        log.join()
    assert rc == 0, log.text()
    rep = json.loads(report.read_text())
    assert rep["etsi"] is None and rep["sent"] > 0
