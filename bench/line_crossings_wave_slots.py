"""How ``kuramoto-slots`` vehicles reach the stop lines behind a box, per hop kind (issue 22).

Run: ``.venv/bin/python bench/line_crossings_wave_slots.py --seeds 1000003 [--margin M]
[--link-waves E] [--reach-accel A]`` (calibration seeds 1000 and up or development seeds 0-99;
evaluation seeds refused). The settings are the design-gap constants of
:mod:`agent.safety.wave_clock` and :mod:`agent.safety.wave_slot_reservation` (default: the
scenario's). For every crossing of the stop line at the end of a segment that starts at a box,
it takes the speed at the line (the step's state, linear in time) and the crossing's offset
from its granted crest on the scheduler's clock (``psi_at``, the mean phase the controller
used, at the crossing time), and groups them by the box instants between the hop's two lines
(the nominal increment, and one more per crest waited on the link). It also prints how far the
clock itself moves per step beyond ``omega dt`` (vehicles entering and leaving the mean
phase), in ms of clock time. Nothing here changes the run.
"""

from __future__ import annotations

import argparse
from collections import defaultdict
from typing import Any

import numpy as np

import agent.safety.wave_clock as wc
import agent.safety.wave_slot_reservation as wsrv
import simulator_bridge.runs.simulate as simulate
from agent.coordination.phase import TWO_PI
from agent.safety.wave_clock import box_instant
from agent.safety.wave_slot_reservation import WaveSlotReservation
from agent.scenario.model import PRESETS
from agent.scenario.seed_sets import CALIBRATION
from simulator_bridge.evaluation.episode import Command, Control
from simulator_bridge.plant.protocol import Observation

#: a vehicle's granted slot is read once it is this close to its line [m]
NEAR_LINE_M = 20.0


def crossings(scenario: Any) -> tuple[dict[int | None, list[tuple[float, float]]], np.ndarray]:
    """``{instants between the hop's lines: [(speed - v_d, offset [s])]}`` and the clock's
    per-step moves beyond ``omega dt`` [s] of one run."""
    prev: dict[int, tuple[int, float, float, float, float, int]] = {}
    slot_near: dict[int, int] = {}
    last_instant: dict[int, int] = {}
    rows: dict[int | None, list[tuple[float, float]]] = defaultdict(list)
    clock: list[tuple[float, float]] = []
    omega: list[float] = []

    def tap(wave: WaveSlotReservation, control: Control) -> Control:
        omega.append(wave.omega_rad_s)

        def wrapped(obs: Observation, step: int) -> Command:
            cmd = control(obs, step)
            for j in range(obs.ids.size):
                vid, seg = int(obs.ids[j]), int(obs.seg[j])
                p = prev.get(vid)
                if p is not None and p[0] != seg and vid in slot_near:
                    pseg, ps, pv, pa, pt, pmove = p
                    tau = -ps / pv if pv > 0 else 0.0
                    k = slot_near.pop(vid)
                    phi = float(wave.offsets_rad[pseg])
                    inst = box_instant(phi, k)
                    psi = wave.psi_at(pt + tau)
                    if pmove >= 0 and psi is not None:
                        li = last_instant.get(vid)
                        rows[None if li is None else inst - li].append(
                            (pv + pa * tau - wave.design_speed_mps(pseg),
                             (psi - phi - TWO_PI * k) / wave.omega_rad_s))
                    last_instant[vid] = inst
                if obs.s_m[j] > -NEAR_LINE_M:
                    k_now = wave.slot_of(vid, seg)
                    if k_now is not None:
                        slot_near[vid] = k_now
                prev[vid] = (seg, float(obs.s_m[j]), float(obs.v_mps[j]),
                             float(obs.a_mps2[j]), obs.t_s, int(obs.move[j]))
            psi_now = wave.psi_at(obs.t_s + scenario.sim.dt_s)
            if psi_now is not None:
                clock.append((obs.t_s, psi_now))
            return cmd

        return wrapped

    simulate.run(scenario, "kuramoto-slots", record=False, wave_tap=tap)
    c = np.array(clock)
    om = omega[0]
    return rows, (np.diff(c[:, 1]) - om * np.diff(c[:, 0])) / om


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--seeds", type=int, nargs="+", default=[1000003])
    p.add_argument("--margin", type=float, default=None)
    p.add_argument("--link-waves", type=int, default=None)
    p.add_argument("--reach-accel", type=float, default=None)
    args = p.parse_args()
    bad = [s for s in args.seeds if s not in CALIBRATION and not 0 <= s <= 99]
    if bad:
        p.error(f"--seeds {bad}: not calibration (1000 and up) or development (0-99) seeds")
    if args.margin is not None:
        wc.GAP_DESIGN_SPEED_MARGIN = args.margin
    if args.link_waves is not None:
        wsrv.GAP_DESIGN_LINK_WAVES = args.link_waves
    if args.reach_accel is not None:
        wsrv.GAP_DESIGN_REACH_ACCEL_MPS2 = args.reach_accel
    base = PRESETS["paper-safe"]
    for seed in args.seeds:
        sc = base.model_copy(update={"demand": base.demand.model_copy(update={"seed": seed})})
        rows, moves = crossings(sc)
        for d in sorted(rows, key=lambda x: (x is None, x or 0)):
            a = np.array(rows[d])
            dv, off_ms = a[:, 0], 1e3 * a[:, 1]
            print(f"{seed} instants {d}: n={len(a)} dv mean={dv.mean():+.4f} "
                  f"min={dv.min():+.4f} p5={np.percentile(dv, 5):+.4f} m/s; offset "
                  f"mean={off_ms.mean():+.2f} |.| p95={np.percentile(abs(off_ms), 95):.2f} "
                  f"max={abs(off_ms).max():.2f} ms", flush=True)
        mv = 1e3 * abs(moves)
        print(f"{seed} clock moves per step beyond omega dt: sd={1e3 * moves.std():.2f} "
              f"|.| p95={np.percentile(mv, 95):.2f} max={mv.max():.1f} ms over {moves.size} "
              "steps", flush=True)


if __name__ == "__main__":
    main()
