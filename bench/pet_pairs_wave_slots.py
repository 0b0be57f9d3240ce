"""Which crossing pairs give ``kuramoto-slots`` its least PET (issue 22): one run, its pairs.

Run: ``.venv/bin/python bench/pet_pairs_wave_slots.py --seed 1000003 [--scenario paper-safe]
[--demand VEH_H] [--link-waves E] [--hold-box 0|1] [--hold-follow 0|1] [--space-entries 0|1]
[--below T] [--top N]``
(calibration seeds, or development seeds 0-99 for checks; evaluation seeds refused). For every
consecutive crossing pair of a conflict zone (the plant's own interpolated zone intervals, those of
its PET) whose PET is under ``T`` (default the design's gap ``g`` + 0.035 s) it prints both
vehicles, A leaving the zone and B entering it, each with: the hop ``h`` of its route whose box
this is and its box instant ``n``; ``e_in`` / ``e_out``, its zone entry / exit against its granted
instant crossed at the design speed ``v_d`` ([s], positive: late); ``vz``, its mean speed through
the zone [m/s]; ``wait``, the crests it was granted after the nominal one on the link into this
box, and ``wnext`` on the link after it; ``rg``, whether it was ever re-granted; ``t_k``, the
granted instant's time [s]. The granted instant is timed on the scheduler's own mean phase,
logged every step; each pair's line gives the clock's period between the two instants
against the ideal ``(lambda/2)/v_d``.
"""

from __future__ import annotations

import argparse
import math
from typing import Any

import numpy as np

import simulator_bridge.evaluation.safety as safety
import simulator_bridge.runs.simulate as simulate
from agent.coordination.phase import TWO_PI
from agent.design.network import MovementKind
from agent.safety.wave_slot_reservation import WaveSlotReservation
from agent.scenario.model import PRESETS
from agent.scenario.seed_sets import CALIBRATION
from simulator_bridge.evaluation.episode import Command, Control
from simulator_bridge.plant.protocol import Observation
from simulator_bridge.runs.kuramoto_episode import wave_slot_design

#: --space-entries (None: the shipped rule)
SPACE: bool | None = None


def pairs(scenario: Any, link_waves: int | None, hold_box: bool | None,
          below_s: float, hold_follow: bool | None = None,
          ) -> tuple[list[tuple[float, int, dict[str, Any], dict[str, Any]]], int]:
    """The run's crossing pairs under ``below_s`` (module docstring), least first, and the
    number of pairs."""
    grants: dict[int, tuple[list[tuple[int, int]], list[int]]] = {}
    regranted: set[int] = set()
    psi_log: list[tuple[float, float]] = []
    made: list[WaveSlotReservation] = []
    captured: dict[str, Any] = {}
    finish = safety.SafetyMonitor.finish

    def finish_keep(self: safety.SafetyMonitor, t_end_s: float) -> safety.SafetyReport:
        rep = finish(self, t_end_s)
        captured["intervals"] = list(self.crossings.intervals)
        return rep

    def tap(wave: WaveSlotReservation, control: Control) -> Control:
        made.append(wave)
        if link_waves is not None:
            wave.max_link_waves = link_waves
        wave.hold_box = hold_box
        if hold_follow is not None:
            wave.hold_for_follower = hold_follow
        if SPACE is not None:
            wave.space_entries = SPACE
        take, regrant = wave._take, wave.regrant

        def take_log(vid: int, segs: list[int], slots: list[int], h0: int, order0: float,
                     extra0: int = 0) -> None:
            take(vid, segs, slots, h0, order0, extra0)
            grants[vid] = (list(wave.grants[vid]), list(wave._incs.get(vid, [])))

        def regrant_log(vid: int, segment: int, *a: Any, **kw: Any) -> list[int]:
            out = regrant(vid, segment, *a, **kw)
            regranted.update(out)
            return out

        wave._take = take_log  # type: ignore[method-assign]
        wave.regrant = regrant_log  # type: ignore[method-assign,assignment]

        def wrapped(obs: Observation, step: int) -> Command:
            cmd = control(obs, step)
            t = obs.t_s + scenario.sim.dt_s
            psi = wave.psi_at(t)
            if psi is not None:
                psi_log.append((t, psi))
            return cmd

        return wrapped

    safety.SafetyMonitor.finish = finish_keep  # type: ignore[method-assign]
    try:
        simulate.run(scenario, "kuramoto-slots", record=False, wave_tap=tap)
    finally:
        safety.SafetyMonitor.finish = finish  # type: ignore[method-assign]
    wave = made[0]
    network = simulate.design(scenario).network
    log = np.array(psi_log)
    down = np.array([s.downstream for s in network.segments])
    conf = {(m.intersection, int(network.segments[m.from_segment].axis)): m.to_conflict_m
            for m in network.movements if m.kind == MovementKind.STRAIGHT}
    veh = scenario.vehicle
    v_d = wave.design_speed_mps(0)

    def info(vid: int, inter: int, t_in: float, t_out: float) -> dict[str, Any]:
        grant, incs = grants[vid]
        best: tuple[int, float, int, int] | None = None
        for h, (seg, k) in enumerate(grant):
            if down[seg] != inter:
                continue
            t_k = float(np.interp(float(wave.offsets_rad[seg]) + TWO_PI * k, log[:, 1], log[:, 0]))
            if best is None or abs(t_k - t_in) < abs(best[1] - t_in):
                best = (h, t_k, seg, k)
        assert best is not None
        h, t_k, seg, k = best
        c = conf[(inter, int(network.segments[seg].axis))]
        waits = [grant[i][1] - grant[i - 1][1] - incs[i] for i in range(1, len(grant))]
        return {
            "v": vid, "h": h, "n": wave.instant(seg, k),
            "e_in": round(t_in - (t_k + (c - veh.width_m / 2) / v_d), 3),
            "e_out": round(t_out - (t_k + (c + veh.width_m / 2 + veh.length_m) / v_d), 3),
            "vz": round((veh.length_m + veh.width_m) / max(t_out - t_in, 1e-9), 2),
            "wait": waits[h - 1] if h >= 1 else 0, "wnext": waits[h] if h < len(waits) else -1,
            "rg": vid in regranted, "t_k": round(t_k, 4),
        }

    by: dict[int, list[tuple[float, float, int, int]]] = {}
    for inter, ax, t_in, t_out, vid in captured["intervals"]:
        by.setdefault(inter, []).append((t_in, t_out, ax, vid))
    rows = []
    n_pairs = 0
    for inter, ivs in by.items():
        ivs.sort()
        last: dict[int, tuple[float, float, int, int] | None] = {0: None, 1: None}
        for iv in ivs:
            other = last[1 - iv[2]]
            if other is not None:
                n_pairs += 1
                pet = iv[0] - other[1]
                if pet < below_s:
                    rows.append((pet, inter, info(other[3], inter, other[0], other[1]),
                                 info(iv[3], inter, iv[0], iv[1])))
            mine = last[iv[2]]
            if mine is None or iv[1] > mine[1]:
                last[iv[2]] = iv
    rows.sort(key=lambda r: r[0])
    return rows, n_pairs


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--scenario", choices=sorted(PRESETS), default="paper-safe")
    p.add_argument("--seed", type=int, default=1000003)
    p.add_argument("--demand", type=float, default=None,
                   help="demand per entry [veh/h] (default: the scenario's)")
    p.add_argument("--link-waves", type=int, default=None)
    p.add_argument("--hold-box", type=int, choices=[0, 1], default=None)
    p.add_argument("--hold-follow", type=int, choices=[0, 1], default=None,
                   help="the box hold lasts lane_sep half waves longer (default: shipped)")
    p.add_argument("--space-entries", type=int, choices=[0, 1], default=None,
                   help="entries into one link lane_sep box instants apart (default: shipped)")
    p.add_argument("--below", type=float, default=None, help="PET threshold [s]")
    p.add_argument("--top", type=int, default=25)
    args = p.parse_args()
    if not (args.seed in CALIBRATION or 0 <= args.seed <= 99):
        p.error(f"--seed {args.seed}: not a calibration (1000 and up) or development (0-99) seed")
    base = PRESETS[args.scenario]
    dem: dict[str, Any] = {"seed": args.seed}
    if args.demand is not None:
        dem["rate_veh_h"] = args.demand
    sc = base.model_copy(update={"demand": base.demand.model_copy(update=dem)})
    g = float(simulate.design(sc).safety_gap_s)  # the design's gap
    below = args.below if args.below is not None else g + 0.035
    hold = None if args.hold_box is None else bool(args.hold_box)
    global SPACE
    SPACE = None if args.space_entries is None else bool(args.space_entries)
    follow = None if args.hold_follow is None else bool(args.hold_follow)
    rows, n = pairs(sc, args.link_waves, hold, below, follow)
    half = wave_slot_design(sc, simulate.design(sc))
    period = half.wavelength_m / half.speed_mps  # (lambda/2) / v_d of the half-wave clock
    print(f"{args.scenario} seed {args.seed}: {n} crossing pairs, {len(rows)} under {below:.3f} s"
          + (f", least {rows[0][0]:.3f} s" if rows else ""))
    for pet, inter, a, b in rows[: args.top]:
        # the clock's interval between the two instants against the ideal one
        dt_clock = (b["t_k"] - a["t_k"]) / max(b["n"] - a["n"], 1) if b["n"] > a["n"] else 0.0
        print(f"PET {pet:.3f} box {inter} clock period {dt_clock:.4f} s (ideal {period:.4f})"
              f"\n  A {a}\n  B {b}")
    if not rows and math.isfinite(below):
        print("none")


if __name__ == "__main__":
    main()
