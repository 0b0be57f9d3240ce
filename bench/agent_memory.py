"""Where the onboard agent's resident memory goes: by import stage, and by mapping of a live
process.

``python bench/agent_memory.py`` imports, in a fresh interpreter, one stage after another
(:data:`STAGES`: the libraries first, then our packages, the agent's entry module last; then
whether pydantic came in) and
prints after each the growth of VmRSS and of its two parts, RssAnon (the process's own memory:
heap, Python objects) and RssFile (pages of code and libraries mapped from files, shared with
every process mapping the same file).

``python bench/agent_memory.py --pid PID`` prints VmHWM, VmRSS, RssAnon, RssFile and the
threads of a live process (e.g. an agent of ``kv2x up``) and its resident memory per mapped
file (``[anon]`` / ``[heap]`` for anonymous memory), largest first.

``python bench/agent_memory.py --chains`` says who brings what in: for each library of
:data:`HEAVY`, the chain of imports that first loads it when the agent's entry module is
imported (``-X importtime``), or that it is not imported; then every module of ours on that
path that imports pydantic itself (none for the agent process: ``--entry MODULE`` for another).

``python bench/agent_memory.py --floor`` measures the agent's libraries without pydantic (numpy,
msgspec, zenoh, daqp and the standard library modules the agent uses) and its settings
(:mod:`agent.runtime.agent_settings`, checked to load no pydantic) with a Zenoh session
open (peer mode, no listener, no scouting), then what importing pydantic and building one
model adds to that: the floor a pydantic-free agent process starts from, and pydantic's price.
"""

from __future__ import annotations

import argparse
import collections
import subprocess
import sys
from collections.abc import Sequence

STAGES = (
    "numpy", "msgspec", "zenoh", "daqp", "agent.wire", "agent.scenario.lean",
    "agent.design.network_design", "agent.runtime.agent_settings", "agent.controller.factory",
    "agent.onboard.control", "agent.onboard.node", "agent.onboard.resolved",
)
"""Import stages (each includes what it imports that is not loaded yet)."""

ENTRY = "agent.onboard.resolved"
"""The agent process's entry module (``python -m agent.onboard.resolved PAYLOAD``, what ``kv2x up``
runs; ``kv2x agent`` is ``agent.onboard.node``, which imports pydantic only to parse its flags)."""

HEAVY = (
    "pydantic", "pydantic_core", "importlib.metadata", "hashlib", "_hashlib", "secrets",
    "tomllib", "zoneinfo", "email", "scipy", "osqp", "numba", "daqp", "zenoh", "numpy.random",
    "numpy.ma",
)
"""Libraries whose import chain ``--chains`` reports (``_hashlib`` maps OpenSSL's libcrypto,
``importlib.metadata`` comes with pydantic's plugin loader)."""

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
print(f"{'pydantic imported':32s} {'yes' if 'pydantic' in sys.modules else 'no'}")
"""


_CHAINS_PROBE = """
import ast, sys
__import__(sys.argv[1])
for name, mod in sorted(sys.modules.items()):
    path = getattr(mod, "__file__", None)
    if name.split(".")[0] != "agent" or not path:
        continue
    with open(path, encoding="utf-8") as f:
        tree = ast.parse(f.read())
    for node in ast.walk(tree):
        mods = ([a.name for a in node.names] if isinstance(node, ast.Import)
                else [node.module or ""] if isinstance(node, ast.ImportFrom) else [])
        if any(m.split(".")[0] == "pydantic" for m in mods):
            print(name)
            break
"""

_FLOOR_PROBE = """
import json, re, sys, time
def mem():
    st = open("/proc/self/status").read()
    return {k: int(re.search(k + r":\\s+(\\d+)", st).group(1)) / 1024
            for k in ("VmRSS", "VmHWM", "RssAnon", "RssFile")}
def show(what, m):
    print(f"{what:44s} " + "  ".join(f"{k}={v:5.1f}" for k, v in m.items()) + " MB")
import argparse, logging, random, signal, threading, tomllib
import numpy, msgspec, daqp, zenoh
import agent.runtime.agent_settings  # the agent's settings twin: no pydantic
assert not any(m.split(".")[0] == "pydantic" for m in sys.modules)
conf = zenoh.Config()
conf.insert_json5("mode", json.dumps("peer"))
conf.insert_json5("scouting/multicast/enabled", "false")
conf.insert_json5("listen/endpoints", "[]")
session = zenoh.open(conf)
time.sleep(0.5)
lean = mem()
show("numpy msgspec daqp zenoh settings + session", lean)
import pydantic, pydantic.types
class Probe(pydantic.BaseModel):
    model_config = pydantic.ConfigDict(frozen=True, extra="forbid", strict=True)
    x_m: float = pydantic.Field(0.0, ge=0.0)
Probe(x_m=1.0)
full = mem()
show("  + pydantic and one model", full)
print(f"{'  pydantic adds':44s} " + "  ".join(
    f"{k}=+{full[k] - lean[k]:4.1f}" for k in lean) + " MB")
session.close()
"""


def _run(code: str, *args: str) -> str:
    return subprocess.run([sys.executable, "-c", code, *args], capture_output=True, text=True,
                          check=True, timeout=120).stdout


def import_chains(entry: str = ENTRY, heavy: Sequence[str] = HEAVY) -> dict[str, list[str]]:
    """For each module of ``heavy``: the import chain that first loads it when ``entry`` is
    imported in a fresh interpreter (the module first, ``entry`` last), or ``[]`` if it is not
    imported; from ``python -X importtime``."""
    err = subprocess.run([sys.executable, "-X", "importtime", "-c", f"import {entry}"],
                         capture_output=True, text=True, check=True, timeout=120).stderr
    rows: list[tuple[int, str]] = []
    for line in err.splitlines():
        if not line.startswith("import time:") or "|" not in line:
            continue
        name = line.rsplit("|", 1)[1].rstrip()
        if name.strip() == "imported package":
            continue
        rows.append(((len(name) - len(name.lstrip())) // 2, name.strip()))
    chains: dict[str, list[str]] = {}
    for mod in heavy:
        at = next((i for i, (_, n) in enumerate(rows) if n == mod), None)
        chain: list[str] = []
        if at is not None:  # importtime prints a module after its imports, one level deeper
            depth = rows[at][0]
            chain.append(mod)
            for d, n in rows[at + 1:]:
                if d < depth:
                    chain.append(n)
                    depth = d
        chains[mod] = chain
    return chains


def pydantic_importers(entry: str = ENTRY) -> list[str]:
    """Our modules loaded by importing ``entry`` that import pydantic themselves."""
    return _run(_CHAINS_PROBE, entry).split()


def chains_report(entry: str = ENTRY) -> str:
    """The ``--chains`` text."""
    lines = [f"import chains of `import {entry}` (first importer, innermost first):"]
    for mod, chain in import_chains(entry).items():
        lines.append(f"  {mod:20s} " + (" <- ".join(chain[1:]) if chain else "not imported"))
    own = pydantic_importers(entry)
    lines.append(f"our modules on that path importing pydantic themselves ({len(own)}):")
    lines += [f"  {m}" for m in own]
    return "\n".join(lines)


def floor() -> str:
    """The ``--floor`` table."""
    return _run(_FLOOR_PROBE)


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
    """Print the import stages, a live process's mappings (``--pid``), the import chains
    (``--chains``) or the pydantic-free floor (``--floor``)."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--pid", type=int, nargs="+", help="live processes to break down")
    p.add_argument("--chains", action="store_true",
                   help="which import brings each heavy library in, and our pydantic importers")
    p.add_argument("--entry", default=ENTRY,
                   help=f"the entry module whose chains --chains reports (default {ENTRY})")
    p.add_argument("--floor", action="store_true",
                   help="the agent's libraries and a session without pydantic; pydantic's price")
    args = p.parse_args(argv)
    if args.chains:
        print(chains_report(args.entry))
    elif args.floor:
        print(floor(), end="")
    elif args.pid:
        for pid in args.pid:
            print(mappings(pid))
    else:
        print(stages(), end="")
    return 0


if __name__ == "__main__":
    sys.exit(main())
