"""Interleaved A/B of ``bench/bench_runtime.py``: a baseline checkout (A) against this one (B),
side by side in one run, so that the noise of a shared machine falls on both alike.

``python bench/bench_runtime_ab.py --baseline DIR [--repeat 2] [bench_runtime flags ...]``

``DIR`` is another checkout of the project (e.g. ``git worktree add DIR <commit>``). Both arms
run this checkout's ``bench_runtime.py`` (one measurement for both: its scenario, warm-up and
idle-agent check), each on its own packages, with this interpreter and its installed
libraries (separate installs of the same wheels differ in how many of their pages the page
cache holds, which shows in RSS), each with its checkout first on ``PYTHONPATH`` and as
working directory, so that the arm's launcher and children import that checkout's packages.
The baseline's plant must report its per-step command counts (``lockstep.by_step``, on main
since the bench measured a warm-up): for an older commit, apply that change to it first.
For each repeat, N and topology it runs
``bench_runtime.py --no-floor`` of A and of B (each a fresh process with its own children;
the order alternates between repeats: A B, B A, ...), and prints

* ``A`` / ``B``: the ``agent-import`` and ``kv2x`` figures of each arm (:data:`KEYS`),
* ``B/A``: their ratios,

and at the end, per N and topology, each figure's range over the repeats for A and B and the
median of the ratios. The other flags (``--agents``, ``--steps``, ``--clock``, ``--topology``,
``--pace-hz``, ``--no-spat``) are passed to both arms.
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

HERE = Path(__file__).resolve()

KEYS = (
    "active_share", "import_cpu_s", "import_rss_mb", "agent_cpu_ms_per_step",
    "agent_loop_cpu_ms_per_step",
    "agent_cpu_start_s", "cpu_pct_median", "hwm_mb_max", "rss_mb_median", "missed_fraction",
    "plant_step_p50_ms", "plant_step_p99_ms", "phase_lat_p50_ms", "router_cpu_pct",
    "loop_p50_ms", "msgs_rx_per_agent_per_plant_step", "collisions", "conflicts",
    "fallback_steps", "orphaned", "agent_threads_ms_per_step",
)
"""The figures compared (``import_*`` from the ``agent-import`` line, the rest ``kv2x``)."""


def parse_line(line: str) -> dict[str, Any]:
    """``k=v k=v ...`` (after the line's tag) as a dict; numbers as floats, ``None`` as None."""
    out: dict[str, Any] = {}
    for tok in line.split()[1:]:
        key, sep, val = tok.partition("=")
        if not sep:
            continue
        try:
            out[key] = None if val == "None" else float(val)
        except ValueError:
            out[key] = val
    return out


def run_arm(root: Path, n: int, topology: str, flags: Sequence[str],
            timeout_s: float) -> dict[str, Any]:
    """One ``bench_runtime.py`` run of the checkout ``root`` for one N and topology; its
    figures (empty on failure)."""
    cmd = [sys.executable, str(HERE.parent / "bench_runtime.py"), "--agents", str(n),
           "--topology", topology, "--no-floor", *flags]
    env = {**os.environ, "PYTHONPATH": str(root)}  # the children inherit it (kv2x up)
    try:
        res = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout_s,
                             check=False, cwd=root, env=env)
    except subprocess.TimeoutExpired:
        print(f"  timeout after {timeout_s:.0f} s: {' '.join(cmd)}", flush=True)
        return {}
    figs: dict[str, Any] = {}
    for line in res.stdout.splitlines():
        if line.startswith("agent-import "):
            imp = parse_line(line)
            figs["import_cpu_s"] = imp.get("import_cpu_s")
            figs["import_rss_mb"] = imp.get("rss_mb")
        elif line.startswith("kv2x "):
            figs.update(parse_line(line))
    if res.returncode != 0 or "agent_cpu_ms_per_step" not in figs:
        print(f"  arm failed (exit {res.returncode}): {' '.join(cmd)}\n"
              f"  {res.stderr.strip()[-600:]}", flush=True)
    return figs


def ratio(b: Any, a: Any) -> float | None:
    """``b / a`` for positive numbers, else None."""
    if isinstance(a, float) and isinstance(b, float) and a > 0:
        return round(b / a, 3)
    return None


def show(tag: str, figs: dict[str, Any]) -> None:
    print(f"{tag:5s} " + " ".join(f"{k}={figs.get(k)}" for k in KEYS), flush=True)


def summary(rows: dict[tuple[int, str], list[tuple[dict[str, Any], dict[str, Any]]]]) -> None:
    """Per N and topology: ``key=A min..max | B min..max | B/A median`` over the repeats."""
    for (n, topo), pairs in rows.items():
        print(f"summary agents={n} topology={topo} repeats={len(pairs)}", flush=True)
        for key in KEYS:
            a_vals = [a[key] for a, _ in pairs if isinstance(a.get(key), float)]
            b_vals = [b[key] for _, b in pairs if isinstance(b.get(key), float)]
            rats = [r for a, b in pairs if (r := ratio(b.get(key), a.get(key))) is not None]

            def rng(v: list[float]) -> str:
                return f"{min(v):g}..{max(v):g}" if v else "-"

            med = f"{statistics.median(rats):.3f}" if rats else "-"
            print(f"  {key:28s} A {rng(a_vals):>18s} | B {rng(b_vals):>18s} | B/A {med}",
                  flush=True)


def main(argv: Sequence[str] | None = None) -> int:
    """Run the interleaved A/B and print it."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--baseline", type=Path, required=True,
                   help="checkout of the baseline (A)")
    p.add_argument("--repeat", type=int, default=2)
    p.add_argument("--agents", type=int, nargs="+", default=[10])
    p.add_argument("--topology", nargs="+", default=["all"], choices=["all", "aggregate"])
    p.add_argument("--steps", type=int, default=300)
    p.add_argument("--pace-hz", type=float, default=10.0)
    p.add_argument("--clock", choices=["lockstep", "realtime"], default="lockstep")
    p.add_argument("--no-spat", dest="spat", action="store_false")
    args = p.parse_args(argv)
    base = args.baseline.resolve()
    if not (base / "bench" / "bench_runtime.py").is_file():
        p.error(f"--baseline {args.baseline}: no bench/bench_runtime.py there")
    arms = {"A": base, "B": HERE.parents[1]}
    flags = ["--steps", str(args.steps), "--pace-hz", str(args.pace_hz), "--clock", args.clock,
             *([] if args.spat else ["--no-spat"])]
    timeout_s = args.steps / max(args.pace_hz, 1.0) + 600.0
    rows: dict[tuple[int, str], list[tuple[dict[str, Any], dict[str, Any]]]] = {}
    for rep in range(args.repeat):
        order = ("A", "B") if rep % 2 == 0 else ("B", "A")
        for n in args.agents:
            for topo in args.topology:
                got = {arm: run_arm(arms[arm], n, topo, flags, timeout_s) for arm in order}
                print(f"repeat={rep} agents={n} topology={topo} order={''.join(order)}",
                      flush=True)
                show("A", got["A"])
                show("B", got["B"])
                print("B/A   " + " ".join(f"{k}={ratio(got['B'].get(k), got['A'].get(k))}"
                                          for k in KEYS), flush=True)
                rows.setdefault((n, topo), []).append((got["A"], got["B"]))
    summary(rows)
    return 0


if __name__ == "__main__":
    sys.exit(main())
