"""Which flags of ``kv2x sumo run`` each of its modes applies: a flag given where it would be
ignored is an error naming it, never a silent default.

The modes: ``net`` (``--net FILE``: an imported network, :mod:`kv2x.cli_sumo_net`), ``mixed``
(``--controller mixed``: the penetration sweep on the grid) and ``grid`` (the scenario's grid
exported to SUMO).
"""

from __future__ import annotations

import argparse
from collections.abc import Mapping

#: Per flag (its argparse ``dest``): the flag as typed and the modes that apply it. Flags not
#: listed (``--scenario``, ``--seed``, ``--duration``, ``--out``, ``--sumo-home``,
#: ``--controller``) apply in every mode.
RUN_FLAG_MODES: dict[str, tuple[str, frozenset[str]]] = {
    "rate_veh_h": ("--rate-veh-h", frozenset({"net"})),
    "lanes": ("--lanes", frozenset({"net"})),
    "fallback_slots": ("--fallback-slots/--no-fallback-slots", frozenset({"net"})),
    "penetration": ("--penetration", frozenset({"mixed"})),
    "agent_seed": ("--agent-seed", frozenset({"mixed"})),
    "pacemaker_weight": ("--pacemaker-weight", frozenset({"mixed"})),
    "amber": ("--amber", frozenset({"mixed"})),
    "compare": ("--compare", frozenset({"grid"})),
    # the --net run drives SUMO through libsumo with the default Krauss drivers and seed
    "backend": ("--backend", frozenset({"grid", "mixed"})),
    "sigma": ("--sigma", frozenset({"grid", "mixed"})),
    "tau": ("--tau", frozenset({"grid", "mixed"})),
    "sumo_seed": ("--sumo-seed", frozenset({"grid", "mixed"})),
    # the penetration sweep always draws its penetration.png
    "no_plots": ("--no-plots", frozenset({"grid", "net"})),
}

#: The modes in words, for the error message.
MODE_WORDS = {
    "net": "with --net",
    "mixed": "with --controller mixed",
    "grid": "on the scenario's grid (no --net)",
}


def run_mode(args: argparse.Namespace) -> str:
    """The mode of a parsed ``kv2x sumo run``: ``net``, ``mixed`` or ``grid``."""
    if getattr(args, "net", None) is not None:
        return "net"
    return "mixed" if getattr(args, "controller", None) == "mixed" else "grid"


def parser_defaults(parser: argparse.ArgumentParser) -> dict[str, object]:
    """Every ``dest`` of ``parser`` with its default (to tell a given flag from an unset one)."""
    return {a.dest: a.default for a in parser._actions if a.dest != argparse.SUPPRESS}


def unapplied_flags(args: argparse.Namespace, defaults: Mapping[str, object]) -> str | None:
    """The problem in words when ``args`` sets a flag (a value other than its default) that
    its mode does not apply, else None."""
    mode = run_mode(args)
    bad: list[str] = []
    where: set[str] = set()
    for dest, (flag, modes) in RUN_FLAG_MODES.items():
        if mode in modes or not hasattr(args, dest):
            continue
        if getattr(args, dest) != defaults.get(dest):
            bad.append(flag)
            where |= modes
    if not bad:
        return None
    applies = " or ".join(MODE_WORDS[m].split(" (")[0] for m in ("net", "mixed", "grid")
                          if m in where)
    one = len(bad) == 1
    return (
        f"{', '.join(bad)}: not applied {MODE_WORDS[mode]} ({'it applies' if one else 'they apply'}"
        f" only {applies}); remove {'it' if one else 'them'}"
    )
