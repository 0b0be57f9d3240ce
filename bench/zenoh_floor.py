"""The bare-Zenoh floor of ``bench/bench_runtime.py``: the lockstep traffic of a ``kv2x up`` run
with nothing but Zenoh (no kv2x messages, codec, filters or control).

Processes on 127.0.0.1, each ``python bench/zenoh_floor.py ROLE ...``:

* ``router``: a zenoh router (``zenoh.open`` in router mode, scouting off);
* ``plant``: at ``--rate-hz`` on the wall clock, tick ``k`` puts one state-sized payload on
  ``floor/state/<i>`` for every agent active at ``k`` (the schedule of the measured run), then
  waits until the end of the period for their cmd-sized answers on ``floor/cmd/*``; an answer
  missing then is a missed deadline (the measured run's definition), counted from tick
  ``--measure-from`` on (the run's warm-up);
* ``agent``: waits for its state, puts a phase-sized payload on ``floor/phase/<i>``, waits for
  the step's phases of every active peer (``--topology all``) or for the step's aggregates
  (``aggregate``), then puts its command; it exits after its last state;
* ``aggregator`` (``aggregate``): takes ``floor/phase/**`` and ``floor/state/*`` and, once it
  has every active agent's phase of a step, puts one aggregate-sized payload per intersection;
* ``spat``: takes ``floor/phase/**`` (the SPaT broadcaster's subscription) and puts one
  spat-sized payload per intersection and step.

Every subscription is a callback that only enqueues (a deque under a condition), taken by the
process's loop with a deadline, as the kv2x inboxes (``agent.runtime.zenoh_inbox``) do; every
publisher is declared once. A payload starts with ``(step, active count, sender, flags)`` and
is padded to the size measured in the kv2x run. The plant writes its counts to ``--report``.
"""

from __future__ import annotations

import argparse
import json
import math
import struct
import sys
import threading
import time
from collections import defaultdict, deque
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import zenoh

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # script: the repo's packages

from agent.runtime.zenoh_config import make_config  # noqa: E402

HEADER = struct.Struct("<qiiI")
"""step, active agents at the step, sender, flags."""
LEAVE = 1
"""Flag of an agent's last state (and of the end state, step -1)."""
RING = 4096
BARRIER_S = 0.3
"""The agents' barrier timeout (kv2x's ``barrier_ms`` default)."""


def payload(size: int, step: int, active: int, sender: int, flags: int = 0) -> bytes:
    """A header padded to ``size`` bytes."""
    head = HEADER.pack(step, active, sender, flags)
    return head + b"\x00" * max(0, size - len(head))


def header(sample: Any) -> tuple[int, int, int, int]:
    """The header of a received sample (None-safe callers check the attachment first)."""
    return HEADER.unpack_from(sample.payload.to_bytes())


class Waker:
    """Nothing to wake: the callback inboxes wait on a condition with a timeout (kept so that
    the roles below read as before; :meth:`close` does nothing)."""

    def close(self) -> None:
        """Nothing to stop."""


class Ring:
    """A callback subscription that only enqueues, with a deadline wait (the kv2x inboxes'
    way)."""

    def __init__(self, session: zenoh.Session, waker: Waker, key_expr: str) -> None:
        self._cv = threading.Condition(threading.Lock())
        self._q: deque[Any] = deque(maxlen=RING)

        def on_sample(sample: Any) -> None:
            with self._cv:
                self._q.append(sample)
                self._cv.notify_all()

        self.sub = session.declare_subscriber(key_expr, on_sample)

    def take(self) -> list[Any]:
        with self._cv:
            out = list(self._q)
            self._q.clear()
        return out

    def wait(self, deadline: float) -> list[Any]:
        """Samples available now, or the next ones before ``deadline`` (monotonic); [] at it."""
        with self._cv:
            while not self._q:
                left = deadline - time.monotonic()
                if left <= 0:
                    return []
                self._cv.wait(left)
            out = list(self._q)
            self._q.clear()
        return out


def _session(connect: str) -> tuple[zenoh.Session, Waker]:
    session = zenoh.open(make_config("client", connect=[connect]))
    return session, Waker()


def _pub(session: zenoh.Session, key: str) -> zenoh.Publisher:
    return session.declare_publisher(key, congestion_control=zenoh.CongestionControl.BLOCK,
                                     priority=zenoh.Priority.REAL_TIME, express=True)


def run_router(port: int) -> int:
    session = zenoh.open(make_config("router", listen=[f"tcp/127.0.0.1:{port}"]))
    print("floor router listening", flush=True)
    try:
        sys.stdin.read()  # until the driver closes stdin
    finally:
        session.close()
    return 0


def run_agent(connect: str, me: int, topology: str, sizes: dict[str, int],
              n_aggregates: int) -> int:
    session, waker = _session(connect)
    states = Ring(session, waker, f"floor/state/{me}")
    peers = Ring(session, waker, "floor/phase/**" if topology == "all" else "floor/aggregate/*")
    phase_pub = _pub(session, f"floor/phase/{me}")
    cmd_pub = _pub(session, f"floor/cmd/{me}")
    token = session.liveliness().declare_token(f"floor/alive/agent/{me}")
    seen: dict[int, int] = defaultdict(int)  # step -> phases (or aggregates) taken
    try:
        while True:
            got = states.wait(time.monotonic() + 3600.0)
            if not got:
                continue
            step, active, _sender, flags = header(got[-1])  # the latest, as the agents do
            if step < 0:
                return 0
            phase_pub.put(payload(sizes["phase"], step, active, me))
            # all: every active agent's phase of the step, the own one included (delivered
            # to the own session's subscription, as in kv2x)
            need = active if topology == "all" else n_aggregates
            end = time.monotonic() + BARRIER_S
            while seen[step] < need and time.monotonic() < end:
                for s in peers.wait(end):
                    seen[header(s)[0]] += 1
            for old in [k for k in seen if k <= step]:
                del seen[old]
            cmd_pub.put(payload(sizes["cmd"], step, active, me))
            if flags & LEAVE:
                return 0
    finally:
        token.undeclare()
        waker.close()
        session.close()


def run_roadside(connect: str, role: str, sizes: dict[str, int], n_aggregates: int) -> int:
    """The aggregator or the SPaT broadcaster's traffic."""
    session, waker = _session(connect)
    phases = Ring(session, waker, "floor/phase/**")
    states = Ring(session, waker, "floor/state/*") if role == "aggregator" else None
    out = "aggregate" if role == "aggregator" else "spat"
    pubs = [_pub(session, f"floor/{out}/I{j}") for j in range(n_aggregates)]
    end_sub = Ring(session, waker, "floor/end")
    token = session.liveliness().declare_token(f"floor/alive/{role}/0")
    count: dict[int, int] = defaultdict(int)
    active_of: dict[int, int] = {}
    done = -1
    try:
        while not end_sub.take():
            for s in phases.wait(time.monotonic() + 0.25):
                step, active, _sender, _flags = header(s)
                if step <= done:
                    continue  # late: its step went out without it
                count[step] += 1
                active_of[step] = active
                # a step goes out once complete, or once a later step began (an agent that
                # skipped it, as kv2x's aggregator publishes at its deadline)
                for k in sorted(count):
                    if count[k] >= active_of[k] or k < step:
                        for pub in pubs:
                            pub.put(payload(sizes[out], k, active_of[k], 0))
                        done = k
                for k in [k for k in count if k <= done]:
                    del count[k], active_of[k]
            if states is not None:
                states.take()
    finally:
        token.undeclare()
        waker.close()
        session.close()
    return 0


def _wait_alive(session: zenoh.Session, want: int, timeout_s: float) -> bool:
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        replies = session.liveliness().get("floor/alive/**", timeout=1.0)
        if sum(1 for r in replies if r.ok is not None) >= want:
            return True
    return False


def run_plant(connect: str, schedule: list[tuple[int, int]], steps: int, rate_hz: float,
              sizes: dict[str, int], expect_alive: int, report: Path,
              measure_from: int = 0) -> int:
    """Tick the schedule; the commands needed and missed counted from step ``measure_from``
    on (the measured run's warm-up is not counted)."""
    session, waker = _session(connect)
    cmds = Ring(session, waker, "floor/cmd/*")
    pubs = [_pub(session, f"floor/state/{i}") for i in range(len(schedule))]
    end_pub = _pub(session, "floor/end")
    if not _wait_alive(session, expect_alive, 120.0):
        print("floor plant: not every process alive", file=sys.stderr)
        return 1
    period = 1.0 / rate_hz
    expected = missed = 0
    wall: list[float] = []
    t0 = time.monotonic() + 0.2
    for k in range(steps):
        start = t0 + k * period
        now = time.monotonic()
        if now < start:
            time.sleep(start - now)  # pacing the ticks, as the realtime plant paces its steps
        active = [i for i, (lo, hi) in enumerate(schedule) if lo <= k <= hi]
        t_step = time.monotonic()
        for i in active:
            pubs[i].put(payload(sizes["state"], k, len(active), -1,
                                LEAVE if k == schedule[i][1] else 0))
        want = set(active)
        deadline = start + period
        while want and time.monotonic() < deadline:
            for s in cmds.wait(deadline):
                step, _a, sender, _f = header(s)
                if step == k:
                    want.discard(sender)
        wall.append(time.monotonic() - t_step)
        if k >= measure_from:
            expected += len(active)
            missed += len(want)
    for i, (lo, hi) in enumerate(schedule):
        if hi < lo:  # never active: tell it to stop
            pubs[i].put(payload(sizes["state"], -1, 0, -1, LEAVE))
    end_pub.put(b"end")
    wall.sort()
    report.write_text(json.dumps({
        "steps": steps, "cmds_expected": expected, "missed_deadlines": missed,
        "missed_fraction": round(missed / expected, 5) if expected else None,
        "step_wall_ms_p50": round(1e3 * wall[len(wall) // 2], 3) if wall else None,
        "step_wall_ms_p99": round(1e3 * wall[min(len(wall) - 1, math.ceil(0.99 * len(wall)) - 1)],
                                  3) if wall else None,
    }))
    waker.close()
    session.close()
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("role", choices=["router", "plant", "agent", "aggregator", "spat"])
    p.add_argument("--port", type=int, default=0)
    p.add_argument("--connect", default="")
    p.add_argument("--id", type=int, default=0)
    p.add_argument("--topology", choices=["all", "aggregate"], default="all")
    p.add_argument("--sizes", type=json.loads, default={})
    p.add_argument("--n-aggregates", type=int, default=10)
    p.add_argument("--schedule", type=Path)
    p.add_argument("--steps", type=int, default=300)
    p.add_argument("--measure-from", type=int, default=0)
    p.add_argument("--rate-hz", type=float, default=10.0)
    p.add_argument("--expect-alive", type=int, default=0)
    p.add_argument("--report", type=Path)
    a = p.parse_args(argv)
    if a.role == "router":
        return run_router(a.port)
    if a.role == "agent":
        return run_agent(a.connect, a.id, a.topology, a.sizes, a.n_aggregates)
    if a.role in ("aggregator", "spat"):
        return run_roadside(a.connect, a.role, a.sizes, a.n_aggregates)
    schedule = [tuple(x) for x in json.loads(a.schedule.read_text())]
    return run_plant(a.connect, schedule, a.steps, a.rate_hz, a.sizes, a.expect_alive,
                     a.report, a.measure_from)


if __name__ == "__main__":
    sys.exit(main())
