"""Phase-beacon latency through the router with and without mutual TLS (and the ACL).

Starts ``python -m infrastructure.roadside.router`` as a separate process on 127.0.0.1 (scouting
off)
for each mode -- ``tcp`` (no security), ``mtls`` (TLS with client certificates) and
``mtls+acl`` (plus the fleet's access control) -- connects ``--clients`` vehicle sessions (each
its own certificate from a throw-away ``kv2x pki init``), and per round every vehicle publishes
one :class:`wire.PhaseMsg` on its own key with the phase QoS while every vehicle
subscribes to ``phase/**`` (all-to-all, as the agents do). One-way latency = arrival
(``time.time_ns`` in the callback, which only stores) minus the message's ``stamp_ns``.
Usage::

    python bench/bench_security.py [--clients 10] [--rounds 300] [--period-ms 10]
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import zenoh

from agent import wire
from agent.runtime.zenoh_io import declare_phase_publisher
from infrastructure.security import acl, pki
from kv2x.up import free_port

NET = "bench"
ROOT = Path(__file__).resolve().parents[1]


class _Router:
    """``python -m infrastructure.roadside.router --config FILE``; waits for its "listening"
    line."""

    def __init__(self, conf: dict[str, Any], path: Path, endpoint: str, *extra: str) -> None:
        path.write_text(json.dumps(conf), encoding="utf-8")
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "infrastructure.roadside.router", "--config", str(path),
             "--listen", endpoint, "--log-level", "INFO", *extra],
            cwd=ROOT, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
            stderr=subprocess.PIPE, text=True,
        )
        ready = threading.Event()

        def read() -> None:
            assert self.proc.stderr is not None
            for line in self.proc.stderr:
                if "router listening" in line:
                    ready.set()
            ready.set()

        threading.Thread(target=read, daemon=True).start()
        if not ready.wait(30.0) or self.proc.poll() is not None:
            self.stop()
            raise RuntimeError("router did not start")

    def stop(self) -> None:
        if self.proc.poll() is None:
            self.proc.terminate()
        try:
            self.proc.wait(timeout=10.0)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait(timeout=10.0)


class _Rx:
    def __init__(self) -> None:
        self.lock = threading.Lock()
        self.items: list[tuple[int, bytes]] = []

    def __call__(self, sample: Any) -> None:
        t = time.time_ns()
        with self.lock:
            self.items.append((t, sample.payload.to_bytes()))


_EPOCH = wire.new_epoch()


def _phase(vid: str, seq: int) -> wire.PhaseMsg:
    return wire.PhaseMsg(
        sender_id=vid, epoch=_EPOCH, seq=seq, stamp_ns=time.time_ns(), vehicle_id=vid,
        intersection_id="I1",
        segment_id="S1", phase_rad=1.0, omega_rad_s=0.6, speed_mps=12.0, s_m=-30.0,
    )


def _pct(values: list[float], q: float) -> float:
    ordered = sorted(values)
    return ordered[min(len(ordered) - 1, int(q * len(ordered)))]


def run_mode(mode: str, d: Path, n: int, rounds: int, period_s: float) -> dict[str, Any]:
    fleet = pki.load_fleet(d)
    port = free_port()
    proto = "tcp" if mode == "tcp" else "tls"
    endpoint = f"{proto}/127.0.0.1:{port}"
    if mode == "tcp":
        rconf: dict[str, Any] = {
            "mode": "router", "listen": {"endpoints": [endpoint]},
            "scouting": {"multicast": {"enabled": False}, "gossip": {"enabled": False}},
        }
    else:
        rconf = acl.router_config(fleet, d, listen=[endpoint], acl=mode == "mtls+acl")
    # plain TCP and mTLS without ACL are insecure: the router needs --insecure for them
    insecure = () if mode == "mtls+acl" else ("--insecure",)
    router = _Router(rconf, d / f"router-{port}.json5", endpoint, *insecure)
    sessions: list[Any] = []
    try:
        rxs, pubs = [], []
        for i in range(n):
            vid = str(i)
            if mode == "tcp":
                conf = {"mode": "client", "connect": {"endpoints": [endpoint]},
                        "scouting": {"multicast": {"enabled": False}}}
            else:
                conf = acl.client_config(fleet, pki.vehicle_name(vid), d, connect=[endpoint])
            s = zenoh.open(zenoh.Config.from_json5(json.dumps(conf)))
            sessions.append(s)
            rx = _Rx()
            s.declare_subscriber(wire.phase_subscription(NET), rx)
            rxs.append(rx)
            pubs.append(declare_phase_publisher(s, wire.phase_key(NET, "I1", vid)))
        pause = threading.Event()
        # warm up until every vehicle hears every other one
        seq = 0
        deadline = time.monotonic() + 15.0
        while True:
            for i, p in enumerate(pubs):
                p.put(wire.encode(_phase(str(i), seq)))
            seq += 1
            pause.wait(0.02)
            heard = []
            for rx in rxs:
                with rx.lock:
                    heard.append({json.loads(b)["sender_id"] for _, b in rx.items})
            if all(len(h) >= n for h in heard) or time.monotonic() > deadline:
                break
        for rx in rxs:
            with rx.lock:
                rx.items.clear()
        t0 = time.monotonic()
        for k in range(rounds):
            for i, p in enumerate(pubs):
                p.put(wire.encode(_phase(str(i), seq)))
            seq += 1
            pause.wait(max(0.0, t0 + (k + 1) * period_s - time.monotonic()))
        pause.wait(0.2)  # stragglers
        lat_ms: list[float] = []
        for rx in rxs:
            with rx.lock:
                for t, b in rx.items:
                    lat_ms.append((t - json.loads(b)["stamp_ns"]) * 1e-6)
        expected = rounds * n * n  # each subscriber also hears itself (same session)
        return {
            "mode": mode, "clients": n, "samples": len(lat_ms), "expected": expected,
            "p50_ms": _pct(lat_ms, 0.5), "p99_ms": _pct(lat_ms, 0.99), "max_ms": max(lat_ms),
        }
    finally:
        for s in sessions:
            s.close()
        router.stop()


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--clients", type=int, default=10)
    parser.add_argument("--rounds", type=int, default=300)
    parser.add_argument("--period-ms", type=float, default=10.0)
    parser.add_argument("--modes", default="tcp,mtls,mtls+acl")
    args = parser.parse_args(argv)
    with tempfile.TemporaryDirectory(prefix="kv2x-bench-pki-") as tmp:
        d = Path(tmp)
        pki.init_pki(d, args.clients, network=NET, zenoh_configs=False)
        print(f"{'mode':<10} {'clients':>7} {'samples':>9} {'p50_ms':>8} {'p99_ms':>8} "
              f"{'max_ms':>8}")
        for mode in args.modes.split(","):
            r = run_mode(mode, d, args.clients, args.rounds, args.period_ms / 1000.0)
            print(f"{r['mode']:<10} {r['clients']:>7} {r['samples']:>4}/{r['expected']:<4} "
                  f"{r['p50_ms']:>8.3f} {r['p99_ms']:>8.3f} {r['max_ms']:>8.3f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
