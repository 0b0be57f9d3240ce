"""The example SUMO networks shipped as package data (``simulator_bridge/nets/``), and how to
rebuild them with the ``eclipse-sumo`` wheel's ``netgenerate``::

    python -m simulator_bridge.sumo.example_nets            # rewrite simulator_bridge/nets/
    python -m simulator_bridge.sumo.example_nets --out DIR  # anywhere else

* ``rand-seed11``: ``netgenerate --rand`` with seed 11 (a development seed), 25 iterations,
  edges 80-160 m, one lane per direction, no U-turns (18 junctions, 64 segments);
* ``two-way-grid``: ``netgenerate --grid`` 2 x 2, 100 m blocks and 100 m attached roads, one lane
  per direction: four four-arm boxes with two-way roads, left and right turns.

Every file starts with netgenerate's comment (its date and options); :func:`net_body` is the
rest, which a rebuild reproduces byte for byte.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
from pathlib import Path

from simulator_bridge.sumo.tools import SumoError, sumo_binary, sumo_home

NETS_DIR = Path(__file__).resolve().parents[1] / "nets"

_COMMON = [
    "--default.lanenumber", "1",
    "--default.speed", "13.89",
    "--no-turnarounds", "true",
]
EXAMPLES: dict[str, list[str]] = {
    "rand-seed11": [
        "--rand", "--seed", "11", "--rand.iterations", "25",
        "--rand.min-distance", "80", "--rand.max-distance", "160", *_COMMON,
    ],
    "two-way-grid": [
        "--grid", "--grid.x-number", "2", "--grid.y-number", "2", "--grid.length", "100",
        "--grid.attach-length", "100", *_COMMON,
    ],
}


#: netgenerate ``--rand`` seeds of the held-out random networks (issue 22: "random networks you
#: did not develop on"), fixed on 2026-12-24 before any run on them and never tuned on; built
#: with ``rand-seed11``'s options and another seed (:func:`build_unseen`), not shipped.
UNSEEN_RAND_SEEDS: tuple[int, ...] = (2027, 4242, 31337)


def unseen_options(seed: int) -> list[str]:
    """netgenerate options of the held-out random network of ``seed``: ``rand-seed11``'s with
    ``--seed seed``."""
    opts = list(EXAMPLES["rand-seed11"])
    opts[opts.index("--seed") + 1] = str(int(seed))
    return opts


def build_unseen(seed: int, out_dir: str | Path, home: str | Path | None = None) -> Path:
    """Run netgenerate for the held-out random network of ``seed``; returns
    ``out_dir/rand-seed<seed>.net.xml``."""
    return _netgenerate(f"rand-seed{int(seed)}", unseen_options(seed), out_dir, home)


def example_net(name: str) -> Path:
    """Path of a shipped example network."""
    if name not in EXAMPLES:
        raise KeyError(f"unknown example network {name!r}; known: {sorted(EXAMPLES)}")
    return NETS_DIR / f"{name}.net.xml"


def build_example(name: str, out_dir: str | Path, home: str | Path | None = None) -> Path:
    """Run netgenerate for example ``name``; returns ``out_dir/<name>.net.xml``."""
    return _netgenerate(name, EXAMPLES[name], out_dir, home)


def _netgenerate(name: str, options: list[str], out_dir: str | Path,
                 home: str | Path | None) -> Path:
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    file = f"{name}.net.xml"
    cmd = [str(sumo_binary("netgenerate", home)), *options, "--output-file", file]
    env = {**os.environ, "SUMO_HOME": str(sumo_home(home))}
    proc = subprocess.run(cmd, cwd=out, capture_output=True, text=True, check=False, env=env)
    if proc.returncode != 0 or not (out / file).is_file():
        raise SumoError(f"netgenerate failed for {name} (exit {proc.returncode}): "
                        f"{(proc.stderr or proc.stdout)[-500:]}")
    return out / file


def net_body(path: Path) -> str:
    """The file without netgenerate's leading comment (date and options)."""
    text = path.read_text(encoding="utf-8")
    head, sep, rest = text.partition("-->")
    return rest if sep and "generated on" in head else text


def main(argv: list[str] | None = None) -> int:
    """Rebuild every example network into ``--out`` (default: the package's nets/)."""
    parser = argparse.ArgumentParser(prog="python -m simulator_bridge.sumo.example_nets")
    parser.add_argument("--out", default=str(NETS_DIR))
    args = parser.parse_args(argv)
    try:
        for name in EXAMPLES:
            print(build_example(name, args.out))
    except SumoError as err:
        print(f"sumo_example_nets: {err}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
