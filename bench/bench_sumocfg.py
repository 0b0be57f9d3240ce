"""Wall time of ``kv2x sumo run --sumocfg`` with the signal baselines against plain SUMO on the
same scenario (issue 23: within 3x).

Run: ``.venv/bin/python bench/bench_sumocfg.py CFG [CFG ...] [--end S] [--repeat N]``. For each
scenario it times plain SUMO (``sumo -c CFG --end S``, the scenario's own outputs off, no Python
in the loop) and ``kv2x sumo run --sumocfg CFG --end S --controller baseline`` (every signal
baseline: SUMO with tripinfo, vehroute, statistics, emissions and SSM outputs, plus the
retiming tools), and prints per scenario: plain SUMO's wall time, each baseline run's own wall
time (``wall_s`` of its block: the SUMO run of that baseline with our outputs) and its ratio to
plain SUMO, and the whole command's wall time and its ratio to plain SUMO times the number of
baseline runs. The best of ``--repeat`` runs of each (the host is shared).
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from simulator_bridge.sumo.tools import sumo_binary


def _timed(cmd: list[str], cwd: Path | None = None) -> float:
    t0 = time.perf_counter()
    subprocess.run(cmd, cwd=cwd, check=True, stdout=subprocess.DEVNULL,
                   stderr=subprocess.DEVNULL)
    return time.perf_counter() - t0


def plain_sumo_s(cfg: Path, end_s: float, work: Path) -> float:
    """Plain SUMO on the scenario as configured, cut at ``end_s``, its outputs to ``work``."""
    return _timed([str(sumo_binary("sumo")), "-c", str(cfg), "--end", f"{end_s:g}",
                   "--no-step-log", "true", "--no-warnings", "true",
                   "--tripinfo-output", str(work / "plain_tripinfo.xml")], cwd=cfg.parent)


def kv2x_baselines(cfg: Path, end_s: float, out: Path) -> tuple[float, dict[str, float]]:
    """The whole ``kv2x sumo run --controller baseline`` wall time and each baseline's."""
    wall = _timed([sys.executable, "-m", "kv2x.cli", "sumo", "run", "--sumocfg", str(cfg),
                   "--end", f"{end_s:g}", "--controller", "baseline", "--out", str(out)])
    s = json.loads((out / "summary.json").read_text())
    return wall, {b: float(s["runs"][b]["wall_s"]) for b in s["baselines"]}


def main(argv: list[str] | None = None) -> int:
    """Time every scenario; print one JSON object per scenario."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("configs", nargs="+", type=Path)
    p.add_argument("--end", type=float, default=300.0)
    p.add_argument("--repeat", type=int, default=3)
    a = p.parse_args(argv)
    for cfg in a.configs:
        with tempfile.TemporaryDirectory() as tmp:
            work = Path(tmp)
            plain = min(plain_sumo_s(cfg.resolve(), a.end, work) for _ in range(a.repeat))
            best_wall = float("inf")
            per: dict[str, float] = {}
            for r in range(a.repeat):
                wall, runs = kv2x_baselines(cfg.resolve(), a.end, work / f"k{r}")
                if wall < best_wall:
                    best_wall = wall
                per = {b: min(per.get(b, float("inf")), w) for b, w in runs.items()}
        print(json.dumps({
            "scenario": str(cfg), "end_s": a.end, "plain_sumo_s": round(plain, 3),
            "baseline_run_s": {b: round(w, 3) for b, w in per.items()},
            "baseline_run_ratio": {b: round(w / plain, 2) for b, w in per.items()},
            "command_s": round(best_wall, 3),
            "command_ratio_per_run": round(best_wall / (plain * max(len(per), 1)), 2),
        }))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
