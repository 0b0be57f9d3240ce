"""The settings of ``kuramoto-slots`` tried on calibration seeds (issue 22): the entry shift
``MAX_DEFER_WAVES`` (D), the tracking margin on the design speed ``WAVE_SLOT_SPEED_MARGIN`` (M),
the extra crests a vehicle may take on a link ``MAX_LINK_WAVES`` (E) and the clock's speed
headroom below the limit ``WAVE_SLOT_SPEED_HEADROOM`` (H; scenarios with a target gap).

Run: ``.venv/bin/python bench/tune_wave_slots.py --scenario paper-safe --seeds 1000003 1000004
1000005 1000006 --defer 3 5 8 --margin 0.01 0.02 0.03 --link 0 2 --headroom 0 0.1``. Prints,
per combination, the mean delay [s/km], fuel [g], entry delay [s] over the seeds, the least
interpolated PET, the summed collisions + conflicts + headway violations, unfinished vehicles,
re-grants and link waits. Seeds must be calibration seeds (1000 and up): the shipped settings
are chosen here (docs/results/wave_slots.md), never on development or evaluation seeds.
"""

from __future__ import annotations

import argparse
import itertools
from typing import Any

import numpy as np

import agent.safety.wave_clock as wsr
import simulator_bridge.runs.kuramoto_episode as episode
import simulator_bridge.runs.simulate as simulate
from agent.safety.wave_slot_reservation import WaveSlotReservation
from agent.scenario.model import PRESETS
from agent.scenario.seed_sets import CALIBRATION
from simulator_bridge.runs.summary import summarize


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--scenario", choices=sorted(PRESETS), default="paper-safe")
    p.add_argument("--seeds", type=int, nargs="+", default=[1000003, 1000004, 1000005, 1000006])
    p.add_argument("--defer", type=int, nargs="+", default=[5])
    p.add_argument("--margin", type=float, nargs="+", default=[None],
                   help="the clock's speed margin (default: the scenario's)")
    p.add_argument("--link", type=int, nargs="+", default=[None],
                   help="link waves (default: the scenario's)")
    p.add_argument("--headroom", type=float, nargs="+", default=[wsr.WAVE_SLOT_SPEED_HEADROOM])
    args = p.parse_args()
    bad = [s for s in args.seeds if s not in CALIBRATION]
    if bad:
        p.error(f"--seeds {bad}: not calibration seeds (1000 and up)")
    base = PRESETS[args.scenario]
    build = episode.wave_slot_reservation
    for defer, margin, link, head in itertools.product(
        args.defer, args.margin, args.link, args.headroom
    ):
        made: list[WaveSlotReservation] = []

        def reservation(sc: Any, dsg: Any, defer: int = defer, link: int | None = link,
                        made: list[WaveSlotReservation] = made) -> WaveSlotReservation:
            r = build(sc, dsg)
            r.max_defer_waves = defer
            if link is not None:
                r.max_link_waves = link
            made.append(r)
            return r

        simulate.wave_slot_reservation = reservation  # type: ignore[assignment]
        if margin is not None:
            wsr.WAVE_SLOT_SPEED_MARGIN = wsr.GAP_DESIGN_SPEED_MARGIN = margin
        wsr.WAVE_SLOT_SPEED_HEADROOM = head
        rows = []
        for seed in args.seeds:
            sc = base.model_copy(update={"demand": base.demand.model_copy(update={"seed": seed})})
            s: dict[str, Any] = summarize(simulate.run(sc, "kuramoto-slots", record=False))
            rows.append(s)
        a = np.array([[r["delay_s_per_km_mean"], r["fuel_g_mean"], r["entry_delay_s_mean"]]
                      for r in rows], dtype=float)
        unsafe = sum(int(r["collisions"]) + int(r["conflicts"]) + int(r["headway_violations"])
                     for r in rows)
        print(f"D={defer} M={margin} E={link} H={head}: delay {a[:, 0].mean():.1f} fuel "
              f"{a[:, 1].mean():.2f} entry {a[:, 2].mean():.1f} pet_min "
              f"{min(float(r['pet_s_min']) for r in rows):.3f} unsafe {unsafe} unfinished "
              f"{sum(int(r['counted_unfinished']) for r in rows)} regrants "
              f"{sum(r.regrants for r in made)} link_waits {sum(r.link_waits for r in made)}",
              flush=True)


if __name__ == "__main__":
    main()
