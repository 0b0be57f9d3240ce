"""The ``kv2x`` command line: one console script with subcommands.

Only this layer reads argv and the environment; every subcommand calls library functions.
Heavy modules are imported lazily: a command's module only when that command is parsed
(:data:`LAZY_COMMANDS`, :mod:`kv2x.cli_lazy`), so ``kv2x --help`` and small commands start fast.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import sys
from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING

from agent.runtime.process import ArgumentParser
from kv2x.cli_lazy import LazySubParsersAction

if TYPE_CHECKING:  # the parser imports none of these (``kv2x --help`` stays fast)
    from agent.design.network_design import Design
    from agent.design.operating_point import OperatingPoint
    from agent.scenario.model import Scenario


def _cmd_design(args: argparse.Namespace) -> int:
    if args.net is not None:
        from kv2x.cli_design_net import design_net

        return design_net(args)
    from agent.design.network_design import DesignError, design, design_report, operating_point
    from agent.scenario.model import ScenarioError, load_scenario, with_target_gap
    from kv2x.cli_streams import stdout_to_stderr

    try:
        # with --json, stdout carries the document only: a solver's log goes to stderr
        with stdout_to_stderr() if args.json else contextlib.nullcontext():
            scenario = load_scenario(args.scenario or "paper")
            if args.target_gap_s is not None:
                scenario = with_target_gap(scenario, args.target_gap_s, args.capacity_margin)
            dsg = design(scenario)
            op = operating_point(scenario) if scenario.design.target_gap_s is not None else None
    except (ScenarioError, DesignError, ValueError) as err:
        print(f"kv2x design: {err}", file=sys.stderr)
        return 2
    report = design_report(dsg)
    if op is not None:
        report["operating_point"] = {
            "target_gap_s": op.target_gap_s,
            "capacity_margin": op.capacity_margin,
            "busiest_segment_demand_veh_h": op.demand_veh_h,
            "candidates": [c.__dict__ for c in op.candidates],
        }
    if args.json:
        json.dump(report, sys.stdout, indent=2)
        sys.stdout.write("\n")
        return 0
    _print_segments(dsg)
    _print_design_figures(dsg)
    if op is not None:
        _print_operating_point(op, dsg, scenario)
    elif dsg.safety_gap_s < 1.0:
        print(
            f"note: g = {dsg.safety_gap_s:.2f} s is below the ~1 s post-encroachment time that "
            "practice treats as a serious conflict; try --target-gap-s 1.0 (preset paper-safe)"
        )
    return 0


def _print_segments(dsg: Design) -> None:
    """``kv2x design``'s network line and its table of segments."""
    net = dsg.network
    print(
        f"network: {len(net.intersections)} intersections, {len(net.segments)} segments, "
        f"{len(net.movements)} movements"
    )
    print(
        f"{'segment':<8} {'kind':<6} {'head':<4} {'length_m':>9} {'offset_rad':>10} "
        f"{'lambda_m':>9} {'v_mps':>6} {'gap_s':>6}  from -> to"
    )
    per_seg = zip(
        net.segments, dsg.offsets_rad, dsg.wavelengths_m, dsg.speeds_mps, dsg.segment_gaps_s,
        strict=True,
    )
    for seg, off, lam, v, gap in per_seg:
        up = net.intersections[seg.upstream].id if seg.upstream >= 0 else "-"
        dn = net.intersections[seg.downstream].id if seg.downstream >= 0 else "-"
        print(
            f"{seg.id:<8} {seg.kind.name.lower():<6} {seg.heading:<4} {seg.length_m:>9.2f} "
            f"{off:>10.4f} {lam:>9.4f} {v:>6.3f} {gap:>6.3f}  {up} -> {dn}"
        )


def _print_design_figures(dsg: Design) -> None:
    """``kv2x design``'s lines after the table: right turns, method, band, lambda, v_d, the
    residuals, capacity and gap."""
    turns = [m for m in dsg.network.movements if m.kind.name == "RIGHT"]
    if turns:
        print(
            f"right turns            {len(turns)} without a phase constraint; fallback: "
            "crossed in the approach's slot, spaced on the exit by the spacing reset and headway"
        )
    print(f"design method          {dsg.method}")
    if dsg.band is not None:
        b = dsg.band
        print(
            f"wavelength band        [{b.min_m:.4g}, {b.max_m:.4g}] m "
            f"(lower: {b.min_reason}; upper: {b.max_reason})"
        )
    print(f"wavelength lambda      {dsg.wavelength_m:g} m" + (
        "" if dsg.uniform_wavelength else " nominal; per segment: see lambda_m"
    ))
    print(f"desired speed v_d      {dsg.speed_mps:g} m/s (omega_n = {dsg.omega_rad_s:.4f} rad/s)")
    print(f"max servicing residual {dsg.max_servicing_residual_rad:.3e} rad")
    print(f"max continuity resid.  {dsg.max_continuity_residual_rad:.3e} rad")
    print(
        f"capacity q             {dsg.capacity_veh_h:.0f} veh/h per road "
        f"(max expected segment demand {dsg.max_segment_demand_veh_h:.0f} veh/h)"
    )
    print(f"safety gap g           {dsg.safety_gap_s:.3f} s")
    if dsg.over_capacity_note is not None:
        print(f"warning                {dsg.over_capacity_note}")


def _print_operating_point(op: OperatingPoint, dsg: Design, scenario: Scenario) -> None:
    """The operating point's target and every candidate wavelength (the chosen one starred)."""
    print(
        f"operating point for G = {op.target_gap_s:g} s, capacity >= {op.capacity_margin:g} x "
        f"{op.demand_veh_h:.0f} veh/h, v_d <= speed limit {scenario.speed_limit_mps:g} m/s"
        f" / (1 + headroom {scenario.design.speed_headroom_ratio:g}):"
    )
    for c in op.candidates:
        mark = "*" if c.wavelength_m == dsg.wavelength_m else " "
        print(
            f" {mark} lambda {c.wavelength_m:7.3f} m  v_d {c.speed_mps:6.2f} m/s  "
            f"q {c.capacity_veh_h:6.0f} veh/h  g {c.gap_s:5.2f} s  {c.reason}"
        )


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``kv2x`` (all subcommands)."""
    parser: argparse.ArgumentParser = ArgumentParser(
        prog="kv2x",
        description="Kuramoto self-synchronisation of connected automated vehicles over V2X.",
    )
    sub = parser.add_subparsers(
        dest="command", required=True, metavar="COMMAND", action=LazySubParsersAction
    )

    p = sub.add_parser("design", help="design and validate a network (offsets, capacity, gap)")
    p.add_argument(
        "--scenario", default=None,
        help="'paper', 'paper-safe' or a .toml/.json scenario file (default: paper on the grid, "
        "paper-safe with --net)",
    )
    p.add_argument("--json", action="store_true", help="print the design as JSON")
    p.add_argument(
        "--target-gap-s", type=float, default=None, metavar="G",
        help="choose lambda and v_d for a safety gap >= G [s] (overrides design.target_gap_s)",
    )
    p.add_argument(
        "--capacity-margin", type=float, default=None,
        help="required capacity / busiest segment demand with --target-gap-s (default: scenario)",
    )
    p.add_argument(
        "--net", default=None, metavar="FILE.net.xml",
        help="design a SUMO network instead of the scenario's grid (the scenario gives lambda, "
        "v_d, S, the band and the demand)",
    )
    p.add_argument(
        "--lanes", choices=["single", "rightmost"], default="single",
        help="with --net: 'single' refuses a multi-lane edge; 'rightmost' models every edge by "
        "its rightmost lane (links from or to other lanes are listed, not designed)",
    )
    p.set_defaults(func=_cmd_design)

    p = sub.add_parser("router", help="the roadside Zenoh router", add_help=False)
    p.add_argument("router_args", nargs=argparse.REMAINDER)
    p.set_defaults(func=_cmd_router)

    assert isinstance(sub, LazySubParsersAction)
    _register_extra(sub)
    return parser


def _cmd_router(args: argparse.Namespace) -> int:
    from infrastructure.roadside.router import main as router_main

    return router_main(args.router_args)


def _register_extra(sub: LazySubParsersAction) -> None:
    """Subcommands defined in other modules, listed now and imported when parsed."""
    for name, modname, help_text in LAZY_COMMANDS:
        sub.add_lazy(name, modname, help_text)


#: Commands defined in other modules: name, module (its ``register(sub)`` adds the parser and
#: handler), and the one-line help of ``kv2x --help`` (the module's own, checked equal by
#: tests/kv2x/test_cli_help.py; ``%%`` is argparse's ``%``).
LAZY_COMMANDS: tuple[tuple[str, str, str], ...] = (
    ("simulate", "kv2x.cli_simulate",
     "run a scenario in-process (default: the paper; kuramoto, baseline, actuated, aim)"),
    ("tune-baseline", "kv2x.cli_simulate",
     "compute (or show the cached) fixed-time baseline plan: discharge test, Webster at "
     "the measured flow, cycle/split/offset search"),
    ("sweep", "kv2x.cli_sweep",
     "demand sweep: demand levels x seeds x controllers (parallel, resumable, 95 %% CI)"),
    ("agent", "agent.onboard.node", "run one vehicle's onboard agent (Zenoh client)"),
    ("plant", "simulator_bridge.plant_process.node", "run the grid plant as a lockstep Zenoh node"),
    ("up", "kv2x.up",
     "run router, SPaT broadcaster, plant node and one agent process per vehicle"),
    ("compose", "kv2x.compose", "write the Docker compose file from the process config models"),
    ("spat", "infrastructure.spat.node",
     "broadcast SPaT derived from the vehicles' mean phase, or with --controller kuramoto-slots "
     "from the plant's slot grants"),
    ("sumo", "kv2x.cli_sumo", "export the scenario to SUMO and run it there"),
    ("pki", "infrastructure.security.pki", "create the CA and certificates for mutual TLS"),
    ("acl", "infrastructure.security.acl",
     "generate the router's access control from the fleet list"),
    ("spat-export", "kv2x.cli_spat_export",
     "write the SPaT schedule as SUMO tlLogic XML and CSV"),
    ("aggregate", "infrastructure.roadside.aggregator",
     "run the roadside aggregator (per-intersection order parameters for --topology "
     "aggregate)"),
    ("slots", "infrastructure.slots.manager_node",
     "run a roadside slot manager (grants wave slots of its boxes to the agents' requests)"),
    ("wave-slots", "infrastructure.slots.wave_node",
     "run the half-wave slot scheduler of kuramoto-slots as a roadside Zenoh node"),
)


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``kv2x`` console script."""
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv[:1] == ["router"]:
        # The router owns its flags (it is also `python -m infrastructure.roadside.router`).
        from infrastructure.roadside.router import main as router_main

        return router_main(argv[1:])
    parser = build_parser()
    if not argv:  # no command: the list of commands, not just "see kv2x --help"
        parser.print_help(sys.stderr)
        return 2
    args = parser.parse_args(argv)
    func: Callable[[argparse.Namespace], int] = args.func
    return func(args)


if __name__ == "__main__":
    raise SystemExit(main())
