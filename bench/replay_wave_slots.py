"""The scheduler of ``kuramoto-slots`` replayed without the plant (issue 22): seconds, not
minutes, per setting of the admission search.

Run: ``.venv/bin/python bench/replay_wave_slots.py --seeds 1000003 1000004 ... [--link-waves
E] [--link-cost C] [--defer D]`` (calibration seeds only). For each seed the scenario's demand
(``paper-safe`` by default) is fed to a fresh scheduler
(:func:`simulator_bridge.runs.kuramoto_episode.wave_slot_reservation`, every other setting
shipped) on an ideal clock (``Psi = omega_n t``): each vehicle reaches its entry's asking point
after the entry link at the link speed; the head of each entry asks every step (0.1 s) from
then on, at most one admission per ``--headway`` seconds per entry, until it is granted; the
vehicles behind it wait. No vehicle moves, misses a crest or is re-granted. Printed per seed
and as means over the counted vehicles: ``wait`` (asking to granted) [s], ``shift`` (granted
entry crest after the first one offered, times the crest period) [s], their sum ``entry``, and
``link`` (crests waited on links, times the period) [s].

Checked against the plant on calibration seeds 1000003-1000010 (``bench/decompose_wave_slots.py``,
whose ``spill + link`` is the wait here): shipped rule wait 0.76 / shift 4.33 s (plant 0.68 /
4.10), one link wave 0.58 / 3.36 (plant 3.27), two 0.53 / 2.78 (plant 2.72): a proxy for the
scheduler's part of the entry delay, not for the tracking (``speed``) part, fuel or safety,
which only the plant measures.
"""

from __future__ import annotations

import argparse
import math

import numpy as np

from agent.coordination.phase import TWO_PI
from agent.design.network_design import design
from agent.scenario.model import PRESETS
from agent.scenario.seed_sets import CALIBRATION
from simulator_bridge.plant.demand import generate_demand
from simulator_bridge.runs.kuramoto_episode import wave_slot_design, wave_slot_reservation


def replay(
    scenario_name: str, seed: int, *, settings: dict[str, float | int | None],
    headway_s: float = 1.5, link_speed_mps: float | None = None,
) -> dict[str, float]:
    """One seed's means over the counted vehicles (module docstring)."""
    base = PRESETS[scenario_name]
    sc = base.model_copy(update={"demand": base.demand.model_copy(update={"seed": seed})})
    dsg = design(sc)
    half = wave_slot_design(sc, dsg)
    dem = generate_demand(dsg.network, sc.demand)
    wave = wave_slot_reservation(sc, half)
    for key, val in settings.items():
        setattr(wave, key, val)
    dt, om = sc.sim.dt_s, wave.omega_rad_s
    period = TWO_PI / om
    v_link = float(dsg.speed_mps) if link_speed_mps is None else link_speed_mps
    t_ask = dem.arrival_s + sc.demand.entry_link_length_m / v_link
    queues: dict[int, list[int]] = {}
    for v in np.argsort(t_ask, kind="stable").tolist():
        queues.setdefault(int(dem.routes[v, 0]), []).append(int(v))
    head = dict.fromkeys(queues, 0)
    last = dict.fromkeys(queues, -math.inf)
    granted = np.full(dem.n, np.nan)
    shift, link = np.zeros(dem.n), np.zeros(dem.n)
    t, t_end = 0.0, float(t_ask.max()) + 900.0
    while t < t_end and any(head[e] < len(q) for e, q in queues.items()):
        wave.observe(t, math.remainder(om * t, TWO_PI))
        for e, q in queues.items():
            if head[e] >= len(q):
                continue
            v = q[head[e]]
            if t_ask[v] > t or t - last[e] < headway_s:
                continue
            k0 = wave.wave_slots(dem.routes[v], dem.route_moves[v], t)[0]
            if not wave.admit(v, dem.routes[v], dem.route_moves[v], t):
                continue
            ks = [k for _s, k in wave.grants[v]]
            incs = wave._incs[v]
            granted[v], shift[v] = t, (ks[0] - k0) * period
            link[v] = sum(b - a - i for a, b, i in zip(ks, ks[1:], incs[1:], strict=False)) * period
            head[e] += 1
            last[e] = t
        t += dt
    idx = np.arange(dem.n)
    c = (idx >= sc.metrics.first_vehicle) & (idx <= sc.metrics.last_vehicle)
    wait = granted - t_ask
    return {"wait": float(np.nanmean(wait[c])), "shift": float(np.mean(shift[c])),
            "entry": float(np.nanmean(wait[c] + shift[c])), "link": float(np.mean(link[c])),
            "never_granted": float(np.isnan(granted[c]).sum())}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--scenario", choices=sorted(PRESETS), default="paper-safe")
    p.add_argument("--seeds", type=int, nargs="+", default=[1000003, 1000004, 1000005, 1000006])
    p.add_argument("--link-waves", type=int, default=None)
    p.add_argument("--link-cost", type=float, default=None)
    p.add_argument("--defer", type=int, default=None)
    p.add_argument("--headway", type=float, default=1.5,
                   help="least time between two admissions of one entry [s]")
    args = p.parse_args()
    bad = [s for s in args.seeds if s not in CALIBRATION]
    if bad:
        p.error(f"--seeds {bad}: not calibration seeds (1000 and up)")
    settings: dict[str, float | int | None] = {}
    if args.link_waves is not None:
        settings["max_link_waves"] = args.link_waves
    if args.link_cost is not None:
        settings["link_wave_cost"] = args.link_cost
    if args.defer is not None:
        settings["max_defer_waves"] = args.defer
    rows = []
    for seed in args.seeds:
        r = replay(args.scenario, seed, settings=settings, headway_s=args.headway)
        rows.append(r)
        print(seed, " ".join(f"{k}={v:.3f}" for k, v in r.items()), flush=True)
    print("mean", " ".join(f"{k}={np.mean([r[k] for r in rows]):.3f}" for k in rows[0]))


if __name__ == "__main__":
    main()
