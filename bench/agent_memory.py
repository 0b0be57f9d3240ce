"""Where the onboard agent's resident memory goes: by import stage, and by mapping of a live
process.

``python bench/agent_memory.py`` imports, in a fresh interpreter, one stage after another
(:data:`STAGES`: the libraries first, then our packages, the agent's entry module last) and
prints after each the growth of VmRSS and of its two parts, RssAnon (the process's own memory:
heap, Python objects) and RssFile (pages of code and libraries mapped from files, shared with
every process mapping the same file).

``python bench/agent_memory.py --pid PID`` prints VmHWM, VmRSS, RssAnon, RssFile and the
threads of a live process (e.g. an agent of ``kv2x up``) and its resident memory per mapped
file (``[anon]`` / ``[heap]`` for anonymous memory), largest first.
"""

from __future__ import annotations

import argparse
import collections
import subprocess
import sys
from collections.abc import Sequence

STAGES = (
    "numpy", "pydantic", "pydantic.main", "pydantic.types", "msgspec", "zenoh", "daqp",
    "agent.wire", "agent.scenario.model", "agent.design.network_design",
    "agent.runtime.process_config", "agent.controller.factory", "agent.onboard.control",
    "agent.onboard.node",
)
"""Import stages (each includes what it imports that is not loaded yet)."""

_PROBE = """
import re, sys
def mem():
    st = open("/proc/self/status").read()
    return [int(re.search(k + r":\\s+(\\d+)", st).group(1)) / 1024
            for k in ("VmRSS", "RssAnon", "RssFile")]
prev = mem()
print(f"{'interpreter':32s} rss={prev[0]:6.1f} MB  anon={prev[1]:5.1f}  file={prev[2]:5.1f}")
for name in sys.argv[1:]:
    __import__(name)
    cur = mem()
    print(f"{name:32s} rss={cur[0]:6.1f} MB  anon=+{cur[1] - prev[1]:4.1f}  "
          f"file=+{cur[2] - prev[2]:4.1f}")
    prev = cur
"""


def stages() -> str:
    """The import-stage table of a fresh interpreter."""
    return subprocess.run([sys.executable, "-c", _PROBE, *STAGES], capture_output=True,
                          text=True, check=True, timeout=120).stdout


def mappings(pid: int, top: int = 14) -> str:
    """VmHWM, VmRSS, RssAnon, RssFile and threads of ``pid``, and its resident memory per
    mapped file, largest first."""
    rss: collections.Counter[str] = collections.Counter()
    name = "[anon]"
    with open(f"/proc/{pid}/smaps") as f:
        for line in f:
            parts = line.split()
            if parts and "-" in parts[0] and not parts[0].endswith(":"):
                name = parts[5].rsplit("/", 1)[-1] if len(parts) > 5 else "[anon]"
            elif parts and parts[0] == "Rss:":
                rss[name] += int(parts[1])
    status = {}
    with open(f"/proc/{pid}/status") as f:
        for line in f:
            key, _, val = line.partition(":")
            status[key] = val.split()[0] if val.split() else ""
    head = " ".join(f"{k}={int(status[k]) / 1024:.1f} MB"
                    for k in ("VmHWM", "VmRSS", "RssAnon", "RssFile") if k in status)
    lines = [f"pid {pid}: {head} threads={status.get('Threads')}"]
    lines += [f"  {kb / 1024:6.1f} MB  {n}" for n, kb in rss.most_common(top)]
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    """Print the import stages, or a live process's mappings with ``--pid``."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--pid", type=int, nargs="+", help="live processes to break down")
    args = p.parse_args(argv)
    if args.pid:
        for pid in args.pid:
            print(mappings(pid))
    else:
        print(stages(), end="")
    return 0


if __name__ == "__main__":
    sys.exit(main())
