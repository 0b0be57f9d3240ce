"""Loopback latency of phase beacons through a router, using the project's own adapter layer.

Runs an in-process router and two client sessions on 127.0.0.1 (scouting off). Client A
publishes a :class:`wire.PhaseMsg` with the phase QoS; client B's control thread drains
its :class:`agent.runtime.zenoh_inbox.PeerPhaseInbox`, decodes through a :class:`wire.ReceiveFilter`
and echoes on another key; A does the same. Reports round-trip percentiles and the cost of
encode/decode. Usage::

    python bench/bench_zenoh_latency.py [--count 2000] [--port 0]
"""

from __future__ import annotations

import argparse
import socket
import statistics
import threading
import time
from collections.abc import Sequence

from agent import wire
from agent.runtime.zenoh_io import ZenohNode, make_config
from infrastructure.roadside.router import run_router

NET = "bench"
TIMEOUT_S = 5.0


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


_EPOCH = wire.new_epoch()


def _phase(sender: str, seq: int) -> wire.PhaseMsg:
    return wire.PhaseMsg(
        sender_id=sender, epoch=_EPOCH, seq=seq, stamp_ns=time.time_ns(), vehicle_id=sender,
        intersection_id="I1", segment_id="S1", phase_rad=1.0, omega_rad_s=0.6, speed_mps=12.0,
        s_m=-30.0,
    )


def _percentile(values: list[float], q: float) -> float:
    ordered = sorted(values)
    return ordered[min(len(ordered) - 1, int(q * len(ordered)))]


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--count", type=int, default=2000, help="round trips to time")
    parser.add_argument("--port", type=int, default=0, help="router port (0: pick a free one)")
    args = parser.parse_args(argv)
    endpoint = f"tcp/127.0.0.1:{args.port or _free_port()}"

    stop, ready = threading.Event(), threading.Event()
    router = threading.Thread(
        target=run_router,
        args=(make_config("router", listen=[endpoint]), stop),
        kwargs={"listen": [endpoint], "on_ready": lambda _s: ready.set()},
        daemon=True,
    )
    router.start()
    if not ready.wait(TIMEOUT_S):
        print("router did not start")
        return 1
    rtts_us: list[float] = []
    try:
        with (
            ZenohNode(make_config("client", connect=[endpoint])) as a,
            ZenohNode(make_config("client", connect=[endpoint])) as b,
        ):
            a_in = a.inbox(wire.phase_subscription(NET, "I2"))
            b_in = b.inbox(wire.phase_subscription(NET, "I1"))
            ping = a.phase_publisher(wire.phase_key(NET, "I1", "a"))
            pong = b.phase_publisher(wire.phase_key(NET, "I2", "b"))
            if not (ping.wait_matching(TIMEOUT_S) and pong.wait_matching(TIMEOUT_S)):
                print("no match")
                return 1
            b_filter = wire.ReceiveFilter(max_age_ns=1_000_000_000)
            a_filter = wire.ReceiveFilter(max_age_ns=1_000_000_000)
            done = threading.Event()

            def echo() -> None:
                seq = 0
                while not done.is_set():
                    if not b_in.wait_for_arrival(0.2):
                        continue
                    for item in b_in.drain():
                        if b_filter.accept(item.key_expr, item.payload, time.time_ns()):
                            msg = _phase("b", seq).model_copy(update={"intersection_id": "I2"})
                            pong.publish(msg)
                            seq += 1

            echoer = threading.Thread(target=echo, daemon=True)
            echoer.start()
            for seq in range(args.count):
                t0 = time.perf_counter_ns()
                ping.publish(_phase("a", seq))
                if not a_in.wait_for_arrival(TIMEOUT_S):
                    print(f"lost round trip {seq}")
                    break
                for item in a_in.drain():
                    a_filter.accept(item.key_expr, item.payload, time.time_ns())
                rtts_us.append((time.perf_counter_ns() - t0) / 1e3)
            done.set()
            echoer.join(TIMEOUT_S)
    finally:
        stop.set()
        router.join(TIMEOUT_S)

    msg = _phase("a", 0)
    key = wire.phase_key(NET, "I1", "a")
    n = 20_000
    t0 = time.perf_counter_ns()
    for _ in range(n):
        data = wire.encode(msg)
    t1 = time.perf_counter_ns()
    for _ in range(n):
        wire.decode(key, data)
    t2 = time.perf_counter_ns()
    if rtts_us:
        print(
            f"round trips: {len(rtts_us)}  rtt us: p50 {statistics.median(rtts_us):.0f}  "
            f"p90 {_percentile(rtts_us, 0.9):.0f}  p99 {_percentile(rtts_us, 0.99):.0f}  "
            f"max {max(rtts_us):.0f}"
        )
    print(
        f"payload {len(data)} B  encode {(t1 - t0) / n / 1e3:.1f} us  "
        f"decode {(t2 - t1) / n / 1e3:.1f} us"
    )
    return 0 if len(rtts_us) == args.count else 1


if __name__ == "__main__":
    raise SystemExit(main())
