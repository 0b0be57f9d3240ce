"""CPU of the onboard agent's control step without Zenoh: :class:`agent.onboard.control.AgentRun`
fed in-process, so that the maths and message handling of a step can be told apart from what
the running agent (``bench/bench_runtime.py``: ``agent_loop_cpu_ms_per_step``) spends around it
(waits, wake-ups, Zenoh's threads).

``python bench/bench_agent_step.py [--peers 0 24 49] [--steps 250]``

Per step, on the paper scenario: the own state (vehicle ``0`` on the first segment at 10 m/s),
then ``--peers`` peer phases of the same step (encoded, as they arrive) screened by
:meth:`AgentRun.take_phases`, then :meth:`AgentRun.finish_step`; the CPU time of the calling
thread [ms per step] of ``begin_step``, ``take_phases`` and ``finish_step``, and of encoding
the phase and command (what the publishers do).
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Sequence

from agent import wire
from agent.onboard.control import AgentRun
from agent.runtime.process_config import AgentConfig
from agent.scenario.model import PAPER

DT_S = 0.1


def run(peers: int, steps: int) -> dict[str, float]:
    """CPU [ms per step] of each part of ``steps`` steps with ``peers`` peers."""
    cfg = AgentConfig.model_validate(
        {"vehicle": "0", "connect": ("tcp/127.0.0.1:1",), "network": "bench"})
    agent = AgentRun(cfg, PAPER)
    seg = agent.dsg.network.segments[0].id
    ids = tuple(str(i) for i in range(peers + 1))
    s_m, v_mps = -300.0, 10.0
    cpu = dict.fromkeys(("begin_step", "take_phases", "finish_step", "encode"), 0.0)
    for k in range(steps):
        now_ns = round(k * DT_S * 1e9)
        st = wire.StateMsg(
            sender_id="plant0", epoch=1, seq=k, stamp_ns=1 + k, vehicle_id="0", step=k,
            t_s=k * DT_S, segment_id=seg, s_m=s_m, speed_mps=v_mps, accel_mps2=0.0,
            entered_network=k == 0, entered_segment=k == 0, active_ids=ids,
        )
        items = []
        for j in range(1, peers + 1):
            th = 1.0 + 0.01 * j
            peer = wire.PhaseMsg(
                sender_id=str(j), epoch=1, seq=k, stamp_ns=now_ns, vehicle_id=str(j),
                intersection_id="I01", segment_id=seg, phase_rad=th, phase_unwrapped_rad=th,
                omega_rad_s=0.5, speed_mps=10.0, s_m=-400.0 - 20.0 * j, step=k,
            )
            items.append((wire.key_for(cfg.network, peer), wire.encode(peer)))
        t0 = time.thread_time()
        phase = agent.begin_step(st)
        t1 = time.thread_time()
        agent.take_phases(items, now_ns)
        t2 = time.thread_time()
        cmd = agent.finish_step(st)
        t3 = time.thread_time()
        wire.encode(phase)
        wire.encode(cmd)
        t4 = time.thread_time()
        for part, dt in zip(cpu, (t1 - t0, t2 - t1, t3 - t2, t4 - t3), strict=True):
            cpu[part] += dt
        s_m += v_mps * DT_S
    out = {part: round(1e3 * v / steps, 3) for part, v in cpu.items()}
    out["total"] = round(sum(out.values()), 3)
    return out


def main(argv: Sequence[str] | None = None) -> int:
    """Print one line per peer count."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--peers", type=int, nargs="+", default=[0, 24, 49])
    p.add_argument("--steps", type=int, default=250)
    args = p.parse_args(argv)
    for n in args.peers:
        res = run(n, args.steps)
        print(f"peers={n} steps={args.steps} " + " ".join(f"{k}_ms={v}" for k, v in res.items()),
              flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
