"""Where ``kv2x simulate --controller kuramoto --no-plots --no-hbefa`` spends its time outside
the episode: imports, design, kernels, plant, writing, the rest.

Run: ``.venv/bin/python bench/bench_overhead.py [--repeat N] [--scenario paper] [--seed 1]``
(``--json`` for a machine-readable line; ``--keep DIR`` keeps the last run's output;
``--against DIR`` measures another checkout too, e.g. ``git worktree add /tmp/main-wt main``, its
runs interleaved with this tree's so that both see the same load).

Each repeat is one fresh process (``python bench/bench_overhead.py --child ...``) that runs the
command's own code path, ``kv2x.cli.main([...])`` as the console script does, with timers around
its parts. The parent measures the process as a whole: wall from spawn to exit, CPU (user +
system) from ``os.wait4``. The child splits its time into *exclusive* phases (a phase nested in
another is subtracted from the outer one):

- ``startup``: the interpreter's start before the child's first line (CPU from ``getrusage``;
  wall: the parent's spawn to that line); ``exit``: after ``main`` returned (the parent's
  totals less the child's last reading: the interpreter's shutdown);
- ``imports``: every module loaded, wherever (``importlib._bootstrap._find_and_load``, the
  function the import statement calls for a module not yet in ``sys.modules``; outermost only);
- ``imports_numba``: of those, the loads of numba or llvmlite modules, wherever, with what they
  import in turn (such as yaml, cffi, scipy's BLAS module), and :func:`agent.jit.numba_module`
  (numba's first import, after scipy's BLAS module for Cython loaded alone): numba's price;
- ``kernels``: numba kernels loaded from the on-disk cache or compiled, wherever
  (``Dispatcher.compile``, which runs the cache look-up and, on a miss, the compiler; the first
  one also sets numba's target up, ~0.2 s, whose imports count in ``imports_numba``);
- ``design`` (``agent.design.network_design.design``, every call: the count is printed),
  ``demand``, ``plant`` (``grid_plant``), ``controller`` (``grid_controller``),
  ``episode`` (``Episode.run``: the stepping itself), ``result`` (the run's result, the
  trajectories' columns), ``summarize``, ``write_csv`` (the trajectories' ``.csv.gz``),
  ``write_summary`` (``summary.json``: the summary built and written), ``write_report``
  (``report.md``);
- ``gc``: the cyclic garbage collector's runs outside the episode (``gc.callbacks``), wherever
  they fall (mostly in the imports);
- ``other``: the rest of ``main`` (argument parsing, the scenario file, the table printed) and
  the timers' own cost.

"Outside the episode" is the total less ``episode``. Kernels loaded and modules imported inside
the episode are counted outside it (they are caches, not stepping); the table says how many
kernels loaded there. The median and the best (least) of the repeats are printed, each phase and
the phases grouped as the command's parts (``import``: startup, imports and numba's import;
``kernels``; ``setup``: design, demand, plant, controller; ``episode``; ``output``: result,
summarize and the files; ``rest``: the collector, the exit and ``other``), with the load average
of the host before and after; with ``--against``, this tree's seconds outside the episode over the
other's. The project's modules load from their ``.pyc`` as in an installed package
(``PYTHONDONTWRITEBYTECODE`` is dropped for the children unless ``--env-bytecode``); run once
before measuring so that the numba cache is warm (``--warm``, default 1 unreported run).

Measured 2026-12-24 on this 2-core shared host, ``--repeat 5 --against`` a worktree of main
55181c0 (load 8 -> 4 during the runs; CPU seconds, median; the host's CPU seconds for the same
work vary by ~35% with its load, so compare within one interleaved run): outside the episode
1.74 s -> 1.05 s (wall 1.72 -> 1.02), of which the exit 0.42 -> 0.05 (``gc.freeze`` at exit),
the collector 0.18 -> 0.003 (paused while the modules load and numba sets up), the trajectories'
CSV 0.39 -> 0.14 (ISA-L, NUL-deleted text, no stacked copy); numba's import, target set-up and
13 cache loads (~0.4 s), the other imports (~0.3 s) and the trajectories' columns (~0.07 s) are
what is left. Earlier the same day (load ~5, episode 3.6 s instead of 4.9 s) main measured 1.14 s.

Later that day, ``--repeat 5 --against`` a worktree of main 529a69c (load 45 -> 35: only the CPU
seconds compare): outside the episode 1.48 -> 1.30 s, numba's import 0.45 -> 0.29 s, from
loading scipy's BLAS module for Cython alone before numba (:func:`agent.jit.numba_module`)
instead of the ``scipy.linalg`` package numba's set-up imports for it (its array-API layer
clones numpy: ``numpy.f2py``, ``numpy.testing``, ``unittest``); the rest unchanged (the
trajectories' blocks are now compressed on a worker thread, a saving of wall time only).

Late that day, ``--repeat 5 --warm 1 --against`` a worktree of main 2921666 (load 23 -> 22;
CPU seconds, median / best of 5): outside the episode 0.98 / 0.95 s (main 1.00 / 0.97; ratio
0.98), from the run's result 0.076 -> 0.062 (the trajectories' time column expanded once, their
plane positions per coordinate). What is left, medians: the imports 0.30 (numpy ~0.08,
pydantic-core's first validator ~0.02, the scenario's models, the project's modules and their
dataclasses, the 33 kernel dispatchers ~0.02-0.04), numba 0.35 (its import 0.25; its typing and
target set-up on the first kernel loaded from the cache ~0.07, then ~3 ms a kernel for 15), the
files 0.14 (CSV text ~0.06 and ISA-L ~0.06 for 23 MB), the result 0.06, the exit 0.045 (numba's
libraries finalised), the rest ~0.06. The design is 2 ms (a cache of it would not show).
"""

from __future__ import annotations

# only what Python's start-up has loaded already, and resource: the child's timers start before
# the command imports anything else (the parent's modules are imported in its functions)
import os
import resource
import sys
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from collections.abc import Callable

ROOT = Path(__file__).resolve().parents[1]

#: The phases, in the order of the table.
PHASES = (
    "startup", "exit", "imports", "imports_numba", "kernels", "design", "demand", "plant",
    "controller", "episode", "result", "summarize", "write_csv", "write_summary", "write_report",
    "gc", "other",
)

#: The phases grouped as the command's parts: loading code, numba's kernels, setting the run up,
#: the episode, writing the results, and the rest (the collector, the exit, the argument parsing).
GROUPS: dict[str, tuple[str, ...]] = {
    "import": ("startup", "imports", "imports_numba"),
    "kernels": ("kernels",),
    "setup": ("design", "demand", "plant", "controller"),
    "episode": ("episode",),
    "output": ("result", "summarize", "write_csv", "write_summary", "write_report"),
    "rest": ("gc", "exit", "other"),
}


# ---------------------------------------------------------------------------------------------
# child: one run of the command with exclusive phase timers
# ---------------------------------------------------------------------------------------------
class _Clock:
    """Exclusive wall and CPU time per phase: a stack of open phases; entering one charges the
    time since the last event to the phase on top."""

    def __init__(self) -> None:
        self.wall: dict[str, float] = dict.fromkeys(PHASES, 0.0)
        self.cpu: dict[str, float] = dict.fromkeys(PHASES, 0.0)
        self.calls: dict[str, int] = dict.fromkeys(PHASES, 0)
        self.stack = ["other"]
        self.kernels_in_episode = 0
        self._w, self._c = time.perf_counter(), time.process_time()

    def _charge(self) -> None:
        w, c = time.perf_counter(), time.process_time()
        top = self.stack[-1]
        self.wall[top] += w - self._w
        self.cpu[top] += c - self._c
        self._w, self._c = w, c

    def enter(self, phase: str) -> None:
        self._charge()
        self.stack.append(phase)
        self.calls[phase] += 1
        if phase == "kernels" and "episode" in self.stack:
            self.kernels_in_episode += 1

    def leave(self) -> None:
        self._charge()
        self.stack.pop()

    def timed(self, phase: str, fn: Callable[..., Any]) -> Callable[..., Any]:
        """``fn`` charging its exclusive time to ``phase`` (the outermost such call only)."""

        def wrapper(*a: Any, **kw: Any) -> Any:
            if phase in self.stack:
                return fn(*a, **kw)
            self.enter(phase)
            try:
                return fn(*a, **kw)
            finally:
                self.leave()

        wrapper.__wrapped__ = fn  # type: ignore[attr-defined]
        return wrapper


def _hook_gc(clock: _Clock) -> None:
    """Charge the cyclic collector's own runs to ``gc`` (and count them), wherever they run;
    those in the episode are the episode's."""
    import gc

    def on_gc(phase: str, info: dict[str, int]) -> None:
        if "episode" in clock.stack and clock.stack[-1] != "gc":
            return
        if phase == "start":
            clock.enter("gc")
        elif clock.stack[-1] == "gc":
            clock.leave()

    gc.callbacks.append(on_gc)


def _patch(clock: _Clock, module: Any, name: str, phase: str) -> None:
    if hasattr(module, name):  # (another checkout may not have it)
        setattr(module, name, clock.timed(phase, getattr(module, name)))


#: The timers put on the command's parts, by module: applied as each module finishes loading
#: (where and when the command itself imports it, so that imports are measured as they run).
PATCHES: dict[str, tuple[tuple[str, str], ...]] = {
    "agent.design.network_design": (("design", "design"),),
    "agent.controller.factory": (("design", "design"),),  # kuramoto_refusal's
    "simulator_bridge.runs.simulate": (
        ("design", "design"), ("generate_demand", "demand"), ("grid_plant", "plant"),
        ("grid_controller", "controller"), ("_result", "result"), ("summarize", "summarize"),
    ),
    "simulator_bridge.evaluation.episode": (("Episode.run", "episode"),),
    "simulator_bridge.report.markdown": (
        ("write_trajectories_csv", "write_csv"), ("write_report_md", "write_report"),
    ),
    "kv2x.cli_simulate": (("_summary", "write_summary"),),
    "numba.core.dispatcher": (("Dispatcher.compile", "kernels"),),
    "agent.jit": (("numba_module", "imports_numba"),),  # numba's import, with its BLAS module
}


def _patch_module(clock: _Clock, name: str, mod: Any) -> None:
    for path, phase in PATCHES.get(name, ()):
        *owner, attr = path.split(".")
        obj = getattr(mod, owner[0]) if owner else mod
        _patch(clock, obj, attr, phase)
    if name == "kv2x.cli_simulate":  # summary.json's json.dumps in _cmd_simulate
        real_json = mod.json
        real_dumps = real_json.dumps

        class _Json:
            def __getattr__(self, attr: str) -> Any:
                return getattr(real_json, attr)

            @staticmethod
            def dumps(*a: Any, **kw: Any) -> str:
                return str(clock.timed("write_summary", real_dumps)(*a, **kw))

        mod.json = _Json()


def _hook_imports(clock: _Clock) -> None:
    """Time every module load; put the timers of :data:`PATCHES` on a module once loaded."""
    import importlib._bootstrap as boot

    find_and_load = boot._find_and_load  # type: ignore[attr-defined]
    timed = clock.timed("imports", find_and_load)
    timed_numba = clock.timed("imports_numba", find_and_load)

    def load(name: str, import_: Any) -> Any:
        if "imports_numba" in clock.stack:  # what numba imports is numba's
            mod = find_and_load(name, import_)
        elif name.split(".")[0] in ("numba", "llvmlite"):
            mod = timed_numba(name, import_)
        else:
            mod = timed(name, import_)
        _patch_module(clock, name, mod)
        return mod

    boot._find_and_load = load  # type: ignore[attr-defined]


def child(argv: list[str], report: str) -> int:
    """Run ``kv2x`` with ``argv`` under the timers; the phases written to ``report`` (JSON)."""
    ru = resource.getrusage(resource.RUSAGE_SELF)
    start_cpu = ru.ru_utime + ru.ru_stime
    start_wall = time.time()
    clock = _Clock()
    _hook_gc(clock)
    _hook_imports(clock)
    clock.enter("imports")
    from kv2x.cli import main

    clock.leave()
    with open(os.devnull, "w") as null:
        out, sys.stdout = sys.stdout, null
        try:
            rc = main(argv)
        finally:
            sys.stdout = out
    clock._charge()
    ru = resource.getrusage(resource.RUSAGE_SELF)
    import json  # (loaded by the command already)

    Path(report).write_text(json.dumps({
        "rc": rc, "start_cpu": start_cpu, "end_cpu": ru.ru_utime + ru.ru_stime,
        "start_wall": start_wall, "end_wall": time.time(),
        "wall": clock.wall, "cpu": clock.cpu, "calls": clock.calls,
        "kernels_in_episode": clock.kernels_in_episode,
    }))
    return rc


# ---------------------------------------------------------------------------------------------
# parent: N fresh processes, medians
# ---------------------------------------------------------------------------------------------
def one_run(cmd: list[str], out: Path, env: dict[str, str]) -> dict[str, Any]:
    """One fresh child process: its phases, total wall and CPU."""
    import json
    import subprocess
    import tempfile

    with tempfile.NamedTemporaryFile(suffix=".json", delete=False) as fh:
        report = fh.name
    argv = [sys.executable, str(Path(__file__).resolve()), "--child", report, "--", *cmd,
            "--out", str(out)]
    t0 = time.time()
    proc = subprocess.Popen(argv, cwd=ROOT, stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE, text=True, env=env)
    _, status, ru = os.wait4(proc.pid, 0)
    t1 = time.time()
    proc.returncode = os.waitstatus_to_exitcode(status)
    err = proc.stderr.read() if proc.stderr else ""
    if proc.returncode != 0:
        raise SystemExit(f"child failed ({proc.returncode}):\n{err}")
    rep = json.loads(Path(report).read_text())
    os.unlink(report)
    total_cpu = ru.ru_utime + ru.ru_stime
    wall, cpu = rep["wall"], rep["cpu"]
    # the timers' set-up and the report: the child's CPU not charged to a phase
    cpu["other"] += rep["end_cpu"] - rep["start_cpu"] - sum(cpu.values())
    # startup: before the child's first line; exit: after main returned (and the report)
    wall["startup"], wall["exit"] = rep["start_wall"] - t0, t1 - rep["end_wall"]
    cpu["startup"], cpu["exit"] = rep["start_cpu"], total_cpu - rep["end_cpu"]
    return {"wall": wall, "cpu": cpu, "total_wall": t1 - t0, "total_cpu": total_cpu,
            "calls": rep["calls"], "kernels_in_episode": rep["kernels_in_episode"]}


def _stat(runs: list[dict[str, Any]], key: str, phase: str | None = None,
          how: str = "median") -> float:
    """The median (``how="median"``) or the least (``"best"``) of one quantity over the runs."""
    import statistics

    vals = [r[key] if phase is None else r[key][phase] for r in runs]
    return float(min(vals) if how == "best" else statistics.median(vals))


def _outside(r: dict[str, Any], kind: str) -> float:
    return float(r[f"total_{kind}"] - r[kind]["episode"])


def outside(runs: list[dict[str, Any]], kind: str, how: str = "median") -> float:
    """The seconds outside the episode (``kind`` "cpu" or "wall"), median or best of the runs."""
    import statistics

    vals = [_outside(r, kind) for r in runs]
    return float(min(vals) if how == "best" else statistics.median(vals))


def table(runs: list[dict[str, Any]]) -> str:
    """Each phase's CPU and wall seconds, median and best (least) of the runs (a row's best is
    that phase's least over the runs, so the bests do not add up; the outside line's best is the
    run with the least time outside)."""
    lines = [f"{'phase':<14}{'CPU med':>9}{'best':>8}{'wall med':>10}{'best':>8}"
             f"   (of {len(runs)} runs)"]
    for p in (*PHASES, None):
        key_c, key_w = ("cpu", "wall") if p is not None else ("total_cpu", "total_wall")
        calls = runs[0]["calls"].get(p, 0) if p is not None else 0
        note = f"   {calls} calls" if p in ("design", "kernels", "gc") else ""
        if p == "kernels":
            note += f", {runs[0]['kernels_in_episode']} in the episode"
        lines.append(f"{p or 'total':<14}{_stat(runs, key_c, p):>9.3f}"
                     f"{_stat(runs, key_c, p, 'best'):>8.3f}{_stat(runs, key_w, p):>10.3f}"
                     f"{_stat(runs, key_w, p, 'best'):>8.3f}" + note)
    for g, members in GROUPS.items():
        grouped = [{"cpu": {g: sum(r["cpu"][p] for p in members)},
                    "wall": {g: sum(r["wall"][p] for p in members)}} for r in runs]
        lines.append(f"{'= ' + g:<14}{_stat(grouped, 'cpu', g):>9.3f}"
                     f"{_stat(grouped, 'cpu', g, 'best'):>8.3f}"
                     f"{_stat(grouped, 'wall', g):>10.3f}{_stat(grouped, 'wall', g, 'best'):>8.3f}")
    lines.append(f"{'outside ep.':<14}{outside(runs, 'cpu'):>9.3f}"
                 f"{outside(runs, 'cpu', 'best'):>8.3f}{outside(runs, 'wall'):>10.3f}"
                 f"{outside(runs, 'wall', 'best'):>8.3f}   (total less episode)")
    lines.append("outside, each run: CPU " + " ".join(f"{_outside(r, 'cpu'):.2f}" for r in runs)
                 + " | wall " + " ".join(f"{_outside(r, 'wall'):.2f}" for r in runs))
    return "\n".join(lines)


def ratios(this: list[dict[str, Any]], other: list[dict[str, Any]]) -> str:
    """This tree's seconds outside the episode over the other tree's (runs interleaved)."""
    parts = [f"{kind} {how} {outside(this, kind, how) / outside(other, kind, how):.3f}"
             for kind in ("cpu", "wall") for how in ("median", "best")]
    return "outside the episode, this tree / --against: " + ", ".join(parts)


def main(argv: list[str] | None = None) -> int:
    args_in = sys.argv[1:] if argv is None else argv
    if args_in[:1] == ["--child"]:
        return child(args_in[3:], args_in[1])
    import argparse
    import json
    import tempfile

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0] if __doc__ else None)
    ap.add_argument("--repeat", type=int, default=5, help="fresh processes (default 5)")
    ap.add_argument("--scenario", default="paper")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--controller", default="kuramoto")
    ap.add_argument("--warm", type=int, default=1,
                    help="unreported runs first, to fill the kernel cache (default 1)")
    ap.add_argument("--keep", default=None, help="keep the last run's output in this directory")
    ap.add_argument("--json", action="store_true", help="also print the runs as one JSON line")
    ap.add_argument("--env-bytecode", action="store_true",
                    help="keep PYTHONDONTWRITEBYTECODE as the environment has it (default: "
                    "unset for the children, so that the project's modules load from their "
                    ".pyc as in an installed package or a normal shell)")
    ap.add_argument("--against", default=None, metavar="DIR",
                    help="another checkout of the project (e.g. a git worktree of main) measured "
                    "the same way, its runs interleaved with this tree's")
    args = ap.parse_args(args_in)
    trees = [ROOT] + ([Path(args.against).resolve()] if args.against else [])
    envs = []
    for tree in trees:
        env = dict(os.environ)
        # the code of that tree (imported ahead of the installed package)
        env["PYTHONPATH"] = os.pathsep.join([str(tree), *filter(None, [env.get("PYTHONPATH")])])
        if not args.env_bytecode:
            env.pop("PYTHONDONTWRITEBYTECODE", None)
        envs.append(env)
    bytecode = "off" if envs[0].get("PYTHONDONTWRITEBYTECODE") else "on"
    cmd = ["simulate", "--scenario", args.scenario, "--seed", str(args.seed), "--seeds", "1",
           "--controller", args.controller, "--no-plots", "--no-hbefa", "--jobs", "1"]
    print("command: kv2x " + " ".join(cmd))
    print(f"python {sys.version.split()[0]}, bytecode cache {bytecode}, "
          f"{args.warm} warm-up run(s) not reported")
    print(f"load before: {os.getloadavg()[0]:.2f} {os.getloadavg()[1]:.2f}")
    runs: list[list[dict[str, Any]]] = [[] for _ in trees]
    with tempfile.TemporaryDirectory() as tmp:
        for i in range(args.warm + args.repeat):
            for k, env in enumerate(envs):
                out = Path(args.keep) / str(k) if args.keep else Path(tmp) / f"run{i}-{k}"
                r = one_run(cmd, out, env)
                if i >= args.warm:
                    runs[k].append(r)
    print(f"load after: {os.getloadavg()[0]:.2f} {os.getloadavg()[1]:.2f}")
    for tree, tree_runs in zip(trees, runs, strict=True):
        print(f"\n{tree}")
        print(table(tree_runs))
    if len(runs) > 1:
        print("\n" + ratios(runs[0], runs[1]))
    if args.json:
        print(json.dumps(runs))
    return 0

if __name__ == "__main__":
    raise SystemExit(main())
