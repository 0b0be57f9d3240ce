"""The probes of ``bench/bench_runtime.py`` (a run's processes, messages and one agent's
profile), apart so that the benchmark's module stays readable: :class:`ProcSampler` (CPU and
memory per process from ``/proc``), :class:`SizeSniffer` (payload sizes per message family)
and :class:`AgentProfile` (``--py-spy``)."""

from __future__ import annotations

import os
import statistics
import sys
import threading
import time
from pathlib import Path
from typing import Any

TICKS = os.sysconf("SC_CLK_TCK")


def _proc_sample(pid: int) -> tuple[float, int, int, int, int] | None:
    """(CPU seconds user+system, VmRSS kB, VmHWM kB, RssAnon kB, RssFile kB) of a live
    process, None if gone. RssAnon is the process's own memory (heap, Python objects, stacks);
    RssFile the pages of its code and libraries it has mapped (shared with every process
    that maps the same files)."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
        status = Path(f"/proc/{pid}/status").read_text()
    except OSError:
        return None
    fields = stat.rsplit(")", 1)[1].split()
    cpu_s = (int(fields[11]) + int(fields[12])) / TICKS
    mem = {}
    for line in status.splitlines():
        key, _, val = line.partition(":")
        if key in ("VmRSS", "VmHWM", "RssAnon", "RssFile"):
            mem[key] = int(val.split()[0])
    return (cpu_s, mem.get("VmRSS", 0), mem.get("VmHWM", 0), mem.get("RssAnon", 0),
            mem.get("RssFile", 0))


def _thread_samples(pid: int) -> dict[int, tuple[str, float]]:
    """CPU seconds (user+system) and name of each live thread of ``pid`` (``/proc/PID/task``);
    empty if the process is gone. The process's own tid is named ``main``; zenoh's tokio
    workers are ``app-N`` (the agent's ``ZENOH_RUNTIME``); other Python-created threads and
    native ones (zenoh-python's handler threads, numpy's BLAS) are all ``python``."""
    out: dict[int, tuple[str, float]] = {}
    try:
        tids = os.listdir(f"/proc/{pid}/task")
    except OSError:
        return out
    for tid in tids:
        try:
            stat = Path(f"/proc/{pid}/task/{tid}/stat").read_text()
        except OSError:
            continue
        head, _, tail = stat.rpartition(")")
        fields = tail.split()
        name = "main" if int(tid) == pid else head.partition("(")[2]
        out[int(tid)] = (name, (int(fields[11]) + int(fields[12])) / TICKS)
    return out


def role_of(name: str) -> str:
    """A child's role from its name: ``agent-3`` -> agent, ``router-b`` -> router."""
    return name.split("-", 1)[0]


class ProcSampler:
    """Samples /proc for a set of named pids every ``period_s`` in a thread (first and last
    kept): CPU [% of one core] and memory per process, summarised per role."""

    def __init__(self, period_s: float = 0.5, threads_of: str | None = None) -> None:
        self.period_s = period_s
        self.threads_of = threads_of
        """The name of one process whose threads are sampled apart (e.g. ``agent-5``)."""
        self._threads_pid: int | None = None
        self.threads_first: tuple[float, dict[int, tuple[str, float]]] | None = None
        self.threads_last: tuple[float, dict[int, tuple[str, float]]] | None = None
        self.stop = threading.Event()
        self.first: dict[int, tuple[float, float]] = {}
        self.last: dict[int, tuple[float, float, int, int, int, int]] = {}
        self._pids: dict[int, str] = {}
        self._thread: threading.Thread | None = None
        self.reset_at: float | None = None
        """Monotonic time from which the CPU shares count (:meth:`measure_from`)."""

    def start(self, pids_by_name: dict[str, int]) -> None:
        self._pids = {pid: role_of(name) for name, pid in pids_by_name.items()}
        self._threads_pid = pids_by_name.get(self.threads_of or "")
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def add(self, pids_by_name: dict[str, int]) -> None:
        """More processes to sample (started after :meth:`start`)."""
        self._pids = {**self._pids, **{pid: role_of(n) for n, pid in pids_by_name.items()}}

    def measure_from(self, t_mono: float) -> None:
        """Count the CPU shares from ``t_mono`` (monotonic clock) on: the first samples are
        taken again then (the end of a warm-up)."""
        self.reset_at = t_mono

    def _run(self) -> None:
        while not self.stop.is_set():
            now = time.monotonic()
            if self.reset_at is not None and now >= self.reset_at:
                self.first.clear()
                self.threads_first = None
                self.reset_at = None
            for pid in list(self._pids):
                got = _proc_sample(pid)
                if got is None:
                    continue
                cpu_s, rss, hwm, anon, file = got
                if rss == 0:  # exiting (zombie): keep the last live sample
                    continue
                self.first.setdefault(pid, (now, cpu_s))
                self.last[pid] = (now, cpu_s, rss, hwm, anon, file)
                if pid == self._threads_pid:
                    threads = _thread_samples(pid)
                    if threads:
                        if self.threads_first is None:
                            self.threads_first = (now, threads)
                        self.threads_last = (now, threads)
            self.stop.wait(self.period_s)

    def thread_cpu_pct(self) -> dict[str, float]:
        """The sampled process's CPU [% of one core] per thread name over the measured time
        (threads of one name summed; a thread started after the first sample counts from
        zero), and ``total``."""
        if self.threads_first is None or self.threads_last is None:
            return {}
        (t0, first), (t1, last) = self.threads_first, self.threads_last
        if t1 <= t0:
            return {}
        out: dict[str, float] = {}
        for tid, (name, cpu_s) in last.items():
            base = first.get(tid, (name, 0.0))[1]
            out[name] = out.get(name, 0.0) + 100.0 * (cpu_s - base) / (t1 - t0)
        out["total"] = sum(out.values())
        return {k: round(v, 3) for k, v in sorted(out.items())}

    def finish(self) -> dict[str, float]:
        """Agents: CPU median and max over the agent processes, VmRSS median, VmHWM max, the
        median of VmRSS's two parts at the last sample (RssAnon: the agent's own memory;
        RssFile: mapped code and libraries); every other role: its processes' CPU summed
        (``<role>_cpu_pct``) and VmHWM max."""
        self.stop.set()
        if self._thread is not None:
            self._thread.join(timeout=5.0)
        cpu: dict[str, list[float]] = {}
        rss: dict[str, list[float]] = {}
        hwm: dict[str, list[float]] = {}
        anon: list[float] = []
        file: list[float] = []
        for pid, (t1, c1, r, h, a, f) in self.last.items():
            role = self._pids.get(pid, "?")
            t0, c0 = self.first.get(pid, (t1, c1))  # gone before a sample after the reset
            if t1 > t0:
                cpu.setdefault(role, []).append(100.0 * (c1 - c0) / (t1 - t0))
            rss.setdefault(role, []).append(r / 1024.0)
            hwm.setdefault(role, []).append(h / 1024.0)
            if role == "agent":
                anon.append(a / 1024.0)
                file.append(f / 1024.0)
        med = statistics.median
        nan = float("nan")
        a_cpu, a_rss, a_hwm = cpu.get("agent", []), rss.get("agent", []), hwm.get("agent", [])
        out = {
            "cpu_pct_median": round(med(a_cpu), 2) if a_cpu else nan,
            "cpu_pct_max": round(max(a_cpu), 2) if a_cpu else nan,
            "rss_mb_median": round(med(a_rss), 1) if a_rss else nan,
            "hwm_mb_max": round(max(a_hwm), 1) if a_hwm else nan,
            "rss_anon_mb_median": round(med(anon), 1) if anon else nan,
            "rss_file_mb_median": round(med(file), 1) if file else nan,
        }
        for role in sorted(set(cpu) - {"agent"}):
            out[f"{role}_cpu_pct"] = round(sum(cpu[role]), 2)
            out[f"{role}_hwm_mb"] = round(max(hwm[role]), 1)
        return out


FAMILIES = ("state", "phase", "cmd", "aggregate", "spat")

class SizeSniffer:
    """A client of the measured run (plain TCP only) that records the payload sizes of each
    family for ``window_s`` after the first state, then leaves (so that it loads the router
    only briefly). ``sizes()``: the median size per family; ``keys()``: distinct keys."""

    def __init__(self, network: str, window_s: float = 4.0,
                 on_first_state: Any = None) -> None:
        self.network = network
        self.window_s = window_s
        self.on_first_state = on_first_state
        """Called with the monotonic time of the first state seen."""
        self.lengths: dict[str, list[int]] = {f: [] for f in FAMILIES}
        self.seen_keys: dict[str, set[str]] = {f: set() for f in FAMILIES}
        self.stop = threading.Event()
        self._thread: threading.Thread | None = None

    def start(self, endpoint: str) -> None:
        self._thread = threading.Thread(target=self._run, args=(endpoint,), daemon=True)
        self._thread.start()

    def _run(self, endpoint: str) -> None:
        from agent.runtime.zenoh_io import ZenohNode, make_config

        net = self.network
        with ZenohNode(make_config("client", connect=[endpoint])) as node:
            boxes = {f: node.inbox(f"kv2x/{net}/{f}/{'**' if f == 'phase' else '*'}",
                                   keep_all=True) for f in FAMILIES}
            end: float | None = None
            while not self.stop.is_set() and (end is None or time.monotonic() < end):
                boxes["state"].wait_for_arrival(0.2)
                for fam, box in boxes.items():
                    for item in box.drain():
                        self.lengths[fam].append(len(item.payload))
                        self.seen_keys[fam].add(item.key_expr)
                if end is None and self.lengths["state"]:
                    end = time.monotonic() + self.window_s
                    if self.on_first_state is not None:
                        self.on_first_state(time.monotonic())

    def finish(self) -> None:
        self.stop.set()
        if self._thread is not None:
            self._thread.join(timeout=10.0)

    def sizes(self) -> dict[str, int]:
        return {f: int(statistics.median(v)) for f, v in self.lengths.items() if v}

    def keys(self, family: str) -> int:
        return len(self.seen_keys[family])


class AgentProfile:
    """``--py-spy OUT``: py-spy samples one agent process (``name``, its pid set once spawned)
    for ``duration_s`` from the warm-up's end on, every thread on its own
    (``py-spy record --threads --format raw``: collapsed stacks, a line per stack with its
    count, to ``OUT.<name>.txt``); on-CPU samples only (py-spy's default without ``--idle``)."""

    def __init__(self, out: Path, name: str, duration_s: float) -> None:
        self.out = out.with_name(f"{out.name}.{name}.txt")
        self.name = name
        self.duration_s = duration_s
        self.pid: int | None = None
        self._timer: threading.Timer | None = None
        self._proc: Any = None

    def start_at(self, t_mono: float) -> None:
        self._timer = threading.Timer(max(0.0, t_mono - time.monotonic()), self._record)
        self._timer.daemon = True
        self._timer.start()

    def _record(self) -> None:
        import shutil
        import subprocess

        exe = shutil.which("py-spy") or str(Path(sys.executable).with_name("py-spy"))
        if self.pid is None:
            return
        self._proc = subprocess.Popen(
            [exe, "record", "--pid", str(self.pid), "--threads", "--format", "raw",
             "--rate", "200", "--duration", str(max(1, round(self.duration_s))),
             "--output", str(self.out), "--nonblocking"],
            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)

    def finish(self) -> None:
        if self._timer is not None:
            self._timer.cancel()
        if self._proc is not None:
            try:
                self._proc.wait(timeout=30.0)
            except Exception:  # noqa: BLE001 - a stuck profiler must not fail the bench
                self._proc.kill()
        print(f"py-spy {self.name}: {self.out}" if self.out.is_file()
              else f"py-spy {self.name}: no profile", flush=True)
