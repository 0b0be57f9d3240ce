"""Wall time of ``kv2x sumo run --sumocfg`` with the signal baselines (and with Kuramoto)
against plain SUMO on the same scenario, side by side in one run (issue 23: within 3x).

Run: ``.venv/bin/python bench/bench_sumocfg.py [CFG ...] [--city] [--end S] [--repeat N]
[--kuramoto] [--devices]``. ``--city`` adds the city scenario
(:mod:`simulator_bridge.sumo.scenario_city`, built into a temporary folder: the wheel's
``game/DRT/osm.net.xml``, signals on, ``randomTrips.py --period 1.5 --seed 7 --end 900``).
Without ``--end`` every run ends at the config's end. Each repeat times, one after the other
on the same host:

* ``plain``: ``sumo -c CFG`` as configured (the scenario's own signal programs), its outputs
  off except a tripinfo file, no Python in the loop;
* ``same programs``: after each kv2x baseline run, its own SUMO command without the outputs
  and devices kv2x adds (:func:`same_programs_command`): plain SUMO with that baseline's
  signal programs (the same traffic as the run, where ``plain`` runs the scenario's own
  programs, which may be a human player's);
* ``plain+ssm``: ``plain`` with SUMO's SSM device on every vehicle as ``kv2x`` sets it (the
  device behind the SSM conflicts every controller reports; SUMO's own cost of that figure);
* ``baseline``: ``kv2x sumo run --sumocfg CFG --controller baseline`` (every signal baseline:
  SUMO with tripinfo, vehroute, statistics, emissions, SSM and edge-data outputs, plus the
  retiming tools and reading the outputs);
* ``kuramoto`` (``--kuramoto``): ``kv2x sumo run --sumocfg CFG --controller kuramoto``.

Printed per scenario (one JSON object): the best of ``--repeat`` of each, wall [s] and CPU
[s] (user + system of the command and every process it waited for: less sensitive than wall
time to the other jobs on a shared host); each baseline run's own SUMO wall time (``wall_s``
of its block) and its ratio to plain SUMO, to plain SUMO with the SSM device and to the same
programs run plain; the whole command's wall time over plain SUMO times
the number of baseline runs (``command_ratio_per_run``), the same in CPU time; the
kuramoto command's wall and CPU ratio to one plain run (or why it did not run); and with
``--devices`` plain SUMO with each group of the outputs and devices kv2x's baseline runs add
(:func:`device_options`), alone, all but the SSM device, and all together, against plain SUMO
in the same loop (the profile of where a baseline run's time over plain SUMO goes;
``--devices-only``: that alone).
"""

from __future__ import annotations

import argparse
import json
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from simulator_bridge.sumo.scenario_city import build_city_scenario
from simulator_bridge.sumo.ssm import ssm_options
from simulator_bridge.sumo.tools import fmt_num, sumo_binary

Timing = tuple[float, float]
"""(wall [s], CPU [s]) of one command."""


def _child_cpu_s() -> float:
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


def _timed(cmd: list[str], cwd: Path | None = None, check: bool = True) -> Timing:
    cpu0, t0 = _child_cpu_s(), time.perf_counter()
    subprocess.run(cmd, cwd=cwd, check=check, stdout=subprocess.DEVNULL,
                   stderr=subprocess.DEVNULL)
    return time.perf_counter() - t0, _child_cpu_s() - cpu0


def _end(end_s: float | None) -> list[str]:
    return [] if end_s is None else ["--end", fmt_num(end_s)]


def plain_sumo(cfg: Path, end_s: float | None, work: Path, ssm: bool = False) -> Timing:
    """Plain SUMO on the scenario as configured, cut at ``end_s`` (if given), a tripinfo
    output to ``work``; with ``ssm`` SUMO's SSM device as ``kv2x`` equips every vehicle."""
    cmd = [str(sumo_binary("sumo")), "-c", str(cfg), *_end(end_s),
           "--no-step-log", "true", "--no-warnings", "true",
           "--tripinfo-output", str(work / "plain_tripinfo.xml")]
    if ssm:
        cmd += ssm_options(work / "plain_ssm.xml")
    return _timed(cmd, cwd=cfg.parent)


#: Options of a kv2x baseline run's SUMO command that write its outputs or equip devices
#: (:func:`simulator_bridge.sumo.scenario_run.sumo_command`), with their count of values.
KV2X_OUTPUTS = {
    "--tripinfo-output": 1, "--tripinfo-output.write-unfinished": 1,
    "--tripinfo-output.write-undeparted": 1, "--device.emissions.probability": 1,
    "--statistic-output": 1, "--collision.action": 1, "--collision.check-junctions": 1,
    "--log": 1, "--device.ssm.probability": 1, "--device.ssm.measures": 2,
    "--device.ssm.thresholds": 2, "--device.ssm.trajectories": 1, "--device.ssm.file": 1,
    "--vehroute-output": 1, "--vehroute-output.write-unfinished": 1,
}


def same_programs_command(sumo_command: str) -> list[str]:
    """A kv2x baseline run's SUMO command (its block's ``sumo_command``) without the outputs
    and devices kv2x adds (:data:`KV2X_OUTPUTS`, and the edge-data additional file): plain SUMO
    on the same scenario with the same signal programs. (The command is split at blanks: the
    paths in it must have none.)"""
    words = sumo_command.split()
    out: list[str] = []
    k = 0
    while k < len(words):
        w = words[k]
        if w in KV2X_OUTPUTS:
            k += 1 + KV2X_OUTPUTS[w]
            continue
        if out and out[-1] == "-a":
            w = ",".join(f for f in w.split(",") if not f.endswith("kv2x_edgedata.add.xml"))
            if not w:  # no additional file left
                out.pop()
                k += 1
                continue
        out.append(w)
        k += 1
    for opt in ("--no-step-log", "--no-warnings"):
        if opt not in out:
            out += [opt, "true"]
    return out


def device_options(work: Path) -> dict[str, list[str]]:
    """The outputs and devices ``kv2x``'s baseline runs add to SUMO
    (:func:`simulator_bridge.sumo.scenario_run.sumo_command`), in groups, for ``--devices``."""
    groups = {
        "tripinfo unfinished": ["--tripinfo-output.write-unfinished", "true",
                                "--tripinfo-output.write-undeparted", "true"],
        "emissions": ["--device.emissions.probability", "1"],
        "ssm": ssm_options(work / "dev_ssm.xml"),
        "statistics, junction collisions": [
            "--statistic-output", str(work / "dev_stats.xml"), "--collision.action", "warn",
            "--collision.check-junctions", "true"],
        "vehroute": ["--vehroute-output", str(work / "dev_vehroutes.xml"),
                     "--vehroute-output.write-unfinished", "true"],
    }
    groups["all but ssm"] = [o for n, g in list(groups.items()) if n != "ssm" for o in g]
    groups["all of these"] = [o for g in list(groups.values())[:-1] for o in g]
    return groups


def device_costs(cfg: Path, end_s: float | None, work: Path, repeat: int) -> dict[str, object]:
    """Plain SUMO with each group of :func:`device_options` added alone (and all together):
    the best wall and CPU time of ``repeat`` and the ratio to plain SUMO (the same runs)."""
    base = [str(sumo_binary("sumo")), "-c", str(cfg), *_end(end_s), "--no-step-log", "true",
            "--no-warnings", "true", "--tripinfo-output", str(work / "dev_tripinfo.xml")]
    runs: dict[str, list[Timing]] = {"plain": []}
    groups = device_options(work)
    for _ in range(repeat):
        runs["plain"].append(_timed(base, cwd=cfg.parent))
        for name, opts in groups.items():
            runs.setdefault(name, []).append(_timed(base + opts, cwd=cfg.parent))
    pw, pc = _best(runs["plain"])
    out: dict[str, object] = {}
    for name, ts in runs.items():
        w, c = _best(ts)
        out[name] = {"wall_s": round(w, 3), "cpu_s": round(c, 3),
                     "ratio": round(w / pw, 2), "cpu_ratio": round(c / pc, 2)}
    return out


def kv2x_run(cfg: Path, end_s: float | None, out: Path, controller: str,
             ) -> tuple[Timing, dict[str, Any]]:
    """``kv2x sumo run --sumocfg CFG --controller C``: its timing and its summary."""
    t = _timed([sys.executable, "-m", "kv2x.cli", "sumo", "run", "--sumocfg", str(cfg),
                *_end(end_s), "--controller", controller, "--out", str(out)], check=False)
    path = out / "summary.json"
    summary = json.loads(path.read_text()) if path.is_file() else {}
    return t, summary


def _best(ts: list[Timing]) -> Timing:
    return min(t[0] for t in ts), min(t[1] for t in ts)


def bench_one(cfg: Path, end_s: float | None, repeat: int, kuramoto: bool,
              devices: bool = False) -> dict[str, object]:
    """Every timing of one scenario (module docstring)."""
    plain: list[Timing] = []
    plain_ssm: list[Timing] = []
    base: list[Timing] = []
    kur: list[Timing] = []
    per: dict[str, float] = {}
    same: dict[str, list[Timing]] = {}
    k_summary: dict[str, Any] = {}
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp)
        for r in range(repeat):
            plain.append(plain_sumo(cfg, end_s, work))
            plain_ssm.append(plain_sumo(cfg, end_s, work, ssm=True))
            t, s = kv2x_run(cfg, end_s, work / f"b{r}", "baseline")
            base.append(t)
            runs = s.get("runs", {})
            for b in s.get("baselines", []):
                per[b] = min(per.get(b, float("inf")), float(runs[b]["wall_s"]))
                same.setdefault(b, []).append(
                    _timed(same_programs_command(runs[b]["sumo_command"])))
            if kuramoto:
                t, k_summary = kv2x_run(cfg, end_s, work / f"k{r}", "kuramoto")
                kur.append(t)
        dev = device_costs(cfg, end_s, work, repeat) if devices else None
    (pw, pc), (sw, scpu), (bw, bc) = _best(plain), _best(plain_ssm), _best(base)
    n = max(len(per), 1)
    out: dict[str, object] = {
        "scenario": str(cfg), "end_s": end_s, "repeat": repeat,
        "plain_sumo_s": round(pw, 3), "plain_sumo_cpu_s": round(pc, 3),
        "plain_ssm_s": round(sw, 3), "plain_ssm_cpu_s": round(scpu, 3),
        "baseline_run_s": {b: round(w, 3) for b, w in per.items()},
        "baseline_run_ratio": {b: round(w / pw, 2) for b, w in per.items()},
        "baseline_run_ratio_to_plain_ssm": {b: round(w / sw, 2) for b, w in per.items()},
        "same_programs_s": {b: round(_best(ts)[0], 3) for b, ts in same.items()},
        "same_programs_cpu_s": {b: round(_best(ts)[1], 3) for b, ts in same.items()},
        "baseline_run_ratio_to_same_programs": {
            b: round(w / _best(same[b])[0], 2) for b, w in per.items()},
        "command_s": round(bw, 3), "command_cpu_s": round(bc, 3), "baseline_runs": n,
        "command_ratio_per_run": round(bw / (pw * n), 2),
        "command_cpu_ratio_per_run": round(bc / (pc * n), 2),
    }
    if dev is not None:
        out["devices"] = dev
    if kuramoto:
        kw, kc = _best(kur)
        k_runs = k_summary.get("runs", {})
        ran = isinstance(k_runs, dict) and "kuramoto" in k_runs
        out["kuramoto"] = {
            "ran": ran, "command_s": round(kw, 3), "command_cpu_s": round(kc, 3),
            "ratio": round(kw / pw, 2), "cpu_ratio": round(kc / pc, 2),
            **({} if ran else {"not_run": k_summary.get("not_run", {}).get(
                "kuramoto", "no summary")}),
        }
    return out


def main(argv: list[str] | None = None) -> int:
    """Time every scenario; print one JSON object per scenario."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("configs", nargs="*", type=Path)
    p.add_argument("--city", action="store_true",
                   help="also the city scenario (bench/city_scenario.py's defaults)")
    p.add_argument("--end", type=float, default=None, help="[s] (default: each config's)")
    p.add_argument("--repeat", type=int, default=3)
    p.add_argument("--kuramoto", action="store_true", help="also time --controller kuramoto")
    p.add_argument("--devices", action="store_true",
                   help="also time plain SUMO with each of kv2x's outputs and devices alone")
    p.add_argument("--devices-only", action="store_true",
                   help="only the --devices timings (no kv2x command)")
    a = p.parse_args(argv)
    if not a.configs and not a.city:
        p.error("give a .sumocfg or --city")
    if a.devices_only and a.kuramoto:
        p.error("--devices-only runs no kv2x command: drop --kuramoto")
    with tempfile.TemporaryDirectory() as city_dir:
        cfgs = [c.resolve() for c in a.configs]
        if a.city:
            cfgs.append(build_city_scenario(city_dir))
        for cfg in cfgs:
            if a.devices_only:
                with tempfile.TemporaryDirectory() as tmp:
                    row: dict[str, object] = {
                        "scenario": str(cfg), "end_s": a.end, "repeat": a.repeat,
                        "devices": device_costs(cfg, a.end, Path(tmp), a.repeat)}
            else:
                row = bench_one(cfg, a.end, a.repeat, a.kuramoto, a.devices)
            print(json.dumps(row), flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
