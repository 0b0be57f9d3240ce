"""Micro-benchmark of the wire codec: the msgspec codec of ``wire`` against the pydantic JSON
codec it replaced (kept as the test oracle ``tests/agent/wire/pydantic_oracle.py``).

Run: ``nice .venv/bin/python bench/bench_codec.py [--number N] [--repeat R]``. For one realistic
message of each kind (a phase beacon with a 50-position plan, a state with a leader, a command,
an aggregate, one intersection's SPaT, a proxy, a misbehaviour report) it prints, side by side
from one run, the time per message [us] of

* ``build``: constructing the message from keyword arguments (both codecs validate then);
* ``encode``: message -> bytes;
* ``decode``: bytes -> validated message (what a receiver pays; ``wire.decode`` without the
  key checks, which are the same code for both);

for the old codec (pydantic JSON), the new one (msgspec JSON, what ``wire`` uses) and, for the
choice of encoding, MessagePack with the same msgspec structs (``mp``), with the payload sizes
and the ratios old/new. Times are process CPU time, the best of ``repeat`` runs of ``number``
calls (the machine is shared: waiting for a core is not counted, and the best run is the least
disturbed).
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import time
import timeit
from collections.abc import Callable
from pathlib import Path
from typing import Any

import msgspec

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from agent import wire  # noqa: E402
from agent.wire.codec import decode_as  # noqa: E402
from agent.wire.struct_state import STATE  # noqa: E402
from tests.agent.wire import pydantic_oracle as oracle  # noqa: E402

NOW_NS = 1_766_000_000_123_456_789


def _spat_kwargs() -> dict[str, Any]:
    from agent.design.network_design import design
    from agent.scenario.model import PAPER
    from infrastructure.spat.build import build_spat
    from infrastructure.spat.plan import SpatNodeConfig, signal_specs, timing_params

    dsg = design(PAPER)
    specs = signal_specs(dsg)
    timing = timing_params(dsg, PAPER, SpatNodeConfig())
    spat = build_spat([specs[4]], timing, 1.234, 0.97, NOW_NS / 1e9, 17)
    return dict(
        sender_id="spat0", epoch=77, seq=1234, stamp_ns=NOW_NS,
        intersection_id=specs[4].intersection_id, failsafe=False, coherence_r=0.97,
        mean_phase_rad=1.234, n_phases=42, spat=spat,
    )  # fmt: skip


def cases() -> dict[str, dict[str, Any]]:
    """Keyword arguments of one realistic message per kind, by ``wire`` class name."""
    hdr = dict(epoch=3_141_592_653, seq=1234, stamp_ns=NOW_NS)
    theta = -123.456789012345
    return {
        "PhaseMsg": dict(
            hdr, sender_id="17", vehicle_id="17", intersection_id="I11", segment_id="H1_2",
            phase_rad=theta, phase_unwrapped_rad=theta, omega_rad_s=3.14159, speed_mps=11.98765,
            s_m=-87.654321, step=1234, plan_s_m=tuple(-87.65 + 1.2 * k for k in range(1, 51)),
            x_m=412.3456, y_m=-17.25, wall_ns=NOW_NS + 5_000,
        ),
        "StateMsg": dict(
            hdr, sender_id="plant", vehicle_id="17", step=1234, t_s=123.4, segment_id="H1_2",
            s_m=-87.654321, speed_mps=11.98765, accel_mps2=-0.4321, leader_id="16",
            leader_gap_m=14.567, leader_speed_mps=12.1, leader_s_m=-68.5, leader_accel_mps2=0.1,
            leader_same_segment=True, x_m=412.3456, y_m=-17.25, next_segment_id="H1_3",
            active_ids=tuple(str(i) for i in range(10)),
        ),
        "CmdMsg": dict(
            hdr, sender_id="17", vehicle_id="17", step=1234, jerk_mps3=-1.23456789,
            tracker=wire.TrackerPath.QP, phase_next_rad=2.3456789,
        ),
        "AggregateMsg": dict(
            hdr, sender_id="rsu0", intersection_id="I11", r=0.987654, psi_rad=1.2345678,
            n_vehicles=12, window_start_ns=NOW_NS - 100_000_000, window_end_ns=NOW_NS,
            sum_cos=3.9, sum_sin=11.2, step=1234, complete=True, wall_ns=NOW_NS + 1000,
        ),
        "SpatWireMsg": _spat_kwargs(),
        "ProxyMsg": dict(
            hdr, sender_id="plant", vehicle_id="9", step=1234, t_s=123.4, segment_id="V2_1",
            s_m=-40.5, speed_mps=7.25, accel_mps2=-2.0, from_segment_id="V2_0",
            next_segment_id="V2_2", reason=wire.ProxyReason.MISSED_DEADLINES, orphaned_step=1200,
        ),
        "MisbehaviourReport": dict(
            hdr, sender_id="plant", vehicle_id="9", flagged=True, step=1234, t_s=123.4,
            since_step=1200, reasons=("position",),
        ),
    }


def best_us(fn: Callable[[], object], number: int, repeat: int) -> float:
    """Best CPU time per call [us] over ``repeat`` runs of ``number`` calls (process CPU time,
    not wall time: on a shared machine the time the process waits for a core is not counted)."""
    runs = timeit.repeat(fn, number=number, repeat=repeat, timer=time.process_time)
    return min(runs) / number * 1e6


def time_case(
    name: str, kwargs: dict[str, Any], mp_enc: msgspec.msgpack.Encoder, n: int, r: int
) -> tuple[dict[str, float], str]:
    """Times [us] of one message kind, and its payload sizes old/new/msgpack [bytes]."""
    new_cls, old_cls = getattr(wire, name), oracle.MODELS[name]
    new, old = new_cls(**kwargs), old_cls(**kwargs)
    new_bytes, old_bytes, mp_bytes = wire.encode(new), oracle.encode(old), mp_enc.encode(new)
    assert decode_as(new_cls, new_bytes) == new and oracle.decode(old_cls, old_bytes) == old
    mp_dec = msgspec.msgpack.Decoder(new_cls, dec_hook=lambda t, o: t.model_validate(o))

    def mp_decode() -> object:
        STATE.decoding = True
        try:
            return mp_dec.decode(mp_bytes)
        finally:
            STATE.decoding = False

    mp_decode()
    times = {
        "build_old": best_us(lambda: old_cls(**kwargs), n, r),
        "build_new": best_us(lambda: new_cls(**kwargs), n, r),
        "enc_old": best_us(lambda: oracle.encode(old), n, r),
        "enc_new": best_us(lambda: wire.encode(new), n, r),
        "enc_mp": best_us(lambda: mp_enc.encode(new), n, r),
        "dec_old": best_us(lambda: oracle.decode(old_cls, old_bytes), n, r),
        "dec_new": best_us(lambda: decode_as(new_cls, new_bytes), n, r),
        "dec_mp": best_us(mp_decode, n, r),
    }
    assert all(math.isfinite(v) for v in times.values())
    return times, f"{len(old_bytes)}/{len(new_bytes)}/{len(mp_bytes)}"


def main(argv: list[str] | None = None) -> int:
    """Print the table; 0 on success."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--number", type=int, default=2000, help="calls per timed run")
    p.add_argument("--repeat", type=int, default=7, help="timed runs (the best is kept)")
    args = p.parse_args(argv)
    n, r = args.number, args.repeat
    mp_enc = msgspec.msgpack.Encoder(enc_hook=lambda o: o.model_dump(mode="json"))
    print(f"load average {' '.join(f'{x:.1f}' for x in os.getloadavg())} on {os.cpu_count()} cores")
    print(f"msgspec {msgspec.__version__}; CPU us per message, best of {r} x {n}")
    print(
        f"{'message':<19}{'bytes old/new/mp':>17} | {'build old':>9} {'new':>6} {'x':>5} | "
        f"{'encode old':>10} {'new':>6} {'mp':>6} {'x':>5} | "
        f"{'decode old':>10} {'new':>6} {'mp':>6} {'x':>5}"
    )
    for name, kwargs in cases().items():
        t, sizes = time_case(name, kwargs, mp_enc, n, r)
        print(
            f"{name:<19}{sizes:>17} | {t['build_old']:9.2f} {t['build_new']:6.2f} "
            f"{t['build_old'] / t['build_new']:5.1f} | {t['enc_old']:10.2f} {t['enc_new']:6.2f} "
            f"{t['enc_mp']:6.2f} {t['enc_old'] / t['enc_new']:5.1f} | {t['dec_old']:10.2f} "
            f"{t['dec_new']:6.2f} {t['dec_mp']:6.2f} {t['dec_old'] / t['dec_new']:5.1f}"
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
