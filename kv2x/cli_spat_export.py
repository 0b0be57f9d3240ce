"""``kv2x spat-export``: the SPaT schedule of a design as SUMO tlLogic programs and CSV timetables
(``--format sumo``, the default) or as ETSI MAPEM/SPATEM UPER files (``--format etsi``: a MAPEM
per intersection, a SPATEM and its JSON per intersection and instant, see
:mod:`infrastructure.spat.etsi_export`; needs the ``etsi`` extra, pycrate).

The schedule is the one the broadcaster (``kv2x spat``) announces once the vehicles are locked
(r = 1): a static program per intersection whose phases follow the windows derived from the mean
phase, anchored so that the mean phase is ``--psi-ref`` at ``t = 0``.

``--controller kuramoto-slots``: the lights follow the slot grants, which depend on the traffic;
the scenario is run in-process (``--seed``, ``--duration-s``) and the grant-derived SPaT of every
intersection is built, checked and audited at ``--rate-hz``; CSV timetables of what the lights
showed and ``spat_grants.json`` (:mod:`kv2x.cli_spat_export_slots`).
"""

from __future__ import annotations

import argparse
import sys

from kv2x.cli_common import out_dir_or_none


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Add the ``spat-export`` subcommand."""
    p = sub.add_parser("spat-export", help="write the SPaT schedule as SUMO tlLogic XML and CSV")
    p.add_argument("--scenario", default="paper", help="'paper' or a .toml/.json scenario file")
    p.add_argument("--out", required=True, help="output directory")
    p.add_argument("--cycles", type=int, default=1, help="cycles in each CSV timetable (1..1000)")
    p.add_argument("--psi-ref", type=float, default=0.0, help="mean phase at t = 0 [rad]")
    p.add_argument("--format", choices=("sumo", "etsi"), default="sumo",
                   help="sumo: tlLogic XML + CSV; etsi: MAPEM/SPATEM .uper files + JSON")
    p.add_argument("--utc-start", default=ETSI_DEFAULT_UTC_START,
                   help="etsi: UTC instant of t = 0, ISO 8601 (default %(default)s)")
    p.add_argument("--step-s", type=float, default=0.1,
                   help="etsi: time between SPATEM instants [s] (0.01 .. one cycle)")
    p.add_argument("--ref-lat-deg", type=float, default=None,
                   help="etsi: latitude of the grid origin [deg] (default 48.0)")
    p.add_argument("--ref-lon-deg", type=float, default=None,
                   help="etsi: longitude of the grid origin [deg] (default 11.0)")
    p.add_argument("--controller", choices=("kuramoto", "kuramoto-slots"), default="kuramoto",
                   help="kuramoto: the static windows of the mean phase; kuramoto-slots: run the "
                   "scenario and export the SPaT that follows the slot grants")
    p.add_argument("--seed", type=int, default=None,
                   help="kuramoto-slots: demand seed (overrides the scenario)")
    p.add_argument("--duration-s", type=float, default=None,
                   help="kuramoto-slots: demand duration [s] (overrides the scenario)")
    p.add_argument("--rate-hz", type=float, default=10.0,
                   help="kuramoto-slots: SPaT messages per second (0.1 .. 100)")
    p.add_argument("--horizon-s", type=float, default=60.0,
                   help="kuramoto-slots: announced events reach this far ahead [s]")
    p.set_defaults(func=_cmd)


ETSI_DEFAULT_UTC_START = "2026-01-01T00:00:00Z"
"""``--utc-start`` default: a fixed instant, so that the export is reproducible."""


def _cmd(args: argparse.Namespace) -> int:
    from agent.design.network_design import DesignError, design
    from agent.scenario.model import ScenarioError, load_scenario
    from infrastructure.spat.export import timetable_csv, tl_logic_xml
    from infrastructure.spat.plan import (
        GROUP_H,
        GROUP_V,
        SpatNodeConfig,
        signal_specs,
        timing_params,
    )

    if not 1 <= args.cycles <= 1000:
        print(
            f"kv2x spat-export: --cycles must be in [1, 1000], got {args.cycles}", file=sys.stderr
        )
        return 2
    try:
        scenario = load_scenario(args.scenario)
        if args.controller == "kuramoto-slots":
            from kv2x.cli_spat_export_slots import write_slots

            return write_slots(args, scenario)
        dsg = design(scenario)
        timing = timing_params(dsg, scenario, SpatNodeConfig())
    except (ScenarioError, DesignError, ValueError) as err:
        print(f"kv2x spat-export: {err}", file=sys.stderr)
        return 2
    if args.format == "etsi":
        from kv2x.cli_spat_export_etsi import write_etsi

        return write_etsi(args, scenario, dsg, timing)
    out = out_dir_or_none("spat-export", args.out)
    if out is None:
        return 2
    net = dsg.network
    programs = []
    for inter, spec in zip(net.intersections, signal_specs(dsg), strict=True):
        # One link per movement of the intersection, in network order.
        links = [
            GROUP_H if net.movements[m].from_segment == inter.approach_h else GROUP_V
            for m in inter.movements
        ]
        programs.append(
            tl_logic_xml(spec, timing, links, psi_ref_rad=args.psi_ref, tls_id=inter.id)
        )
        (out / f"timetable_{inter.id}.csv").write_text(
            timetable_csv(spec, timing, psi_ref_rad=args.psi_ref, t_ref_s=0.0, n_cycles=args.cycles)
        )
    (out / "kuramoto.tll.xml").write_text(
        "<additional>\n" + "\n".join(programs) + "\n</additional>\n"
    )
    print(
        f"wrote {len(programs)} tlLogic programs and timetables to {out}/ "
        f"(cycle {timing.cycle_s:.3f} s)"
    )
    return 0
