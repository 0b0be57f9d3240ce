"""Write the city scenario of issue 23 (:mod:`simulator_bridge.sumo.scenario_city`): the
wheel's ``game/DRT/osm.net.xml`` with its signals on and ``randomTrips.py --period 1.5
--seed 7 --end 900 --validate``.

Run: ``.venv/bin/python bench/city_scenario.py OUT [--period S] [--seed N] [--end S]``; prints
the ``.sumocfg`` written (``OUT/city.sumocfg``), to pass to ``kv2x sumo run --sumocfg``.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from simulator_bridge.sumo.scenario_city import CityDemand, build_city_scenario


def main(argv: list[str] | None = None) -> int:
    """Build the scenario; print its config's path."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("out", type=Path)
    d = CityDemand()
    p.add_argument("--period", type=float, default=d.period_s, help="[s] between trips")
    p.add_argument("--seed", type=int, default=d.seed)
    p.add_argument("--end", type=float, default=d.end_s, help="last departure and end [s]")
    p.add_argument("--sumo-home", default=None)
    a = p.parse_args(argv)
    cfg = build_city_scenario(a.out, CityDemand(period_s=a.period, seed=a.seed, end_s=a.end),
                              a.sumo_home)
    print(cfg)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
