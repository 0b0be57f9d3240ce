"""`kv2x --help`, `kv2x` and every command's and nested command's `--help` work, and fast."""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from collections.abc import Iterator

import pytest

from kv2x.cli import LAZY_COMMANDS, build_parser, main
from kv2x.cli_lazy import LazySubParsersAction

#: Modules that building the parser (``kv2x --help``) must not import.
HEAVY = ("numba", "zenoh", "sumo", "sumolib", "libsumo", "traci", "scipy", "numpy", "osqp",
         "matplotlib")


def _subparsers(parser: argparse.ArgumentParser) -> Iterator[argparse._SubParsersAction]:
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            yield action


def _command_paths(parser: argparse.ArgumentParser, path: list[str]) -> Iterator[list[str]]:
    """Every command path of ``parser`` (``["sumo", "run"]`` ...), loading lazy commands."""
    for action in _subparsers(parser):
        for name in list(action.choices):
            sub = (action.parser_for(name) if isinstance(action, LazySubParsersAction)
                   else action.choices[name])
            yield [*path, name]
            yield from _command_paths(sub, [*path, name])


ALL_PATHS = list(_command_paths(build_parser(), []))


def test_the_walk_finds_every_command_and_the_nested_ones() -> None:
    tops = {p[0] for p in ALL_PATHS}
    assert tops == {"design", "router"} | {name for name, _, _ in LAZY_COMMANDS}
    assert ["sumo", "run"] in ALL_PATHS and ["sumo", "export"] in ALL_PATHS


@pytest.mark.parametrize("path", ALL_PATHS, ids=" ".join)
def test_every_command_help_exits_0_without_a_traceback(
    path: list[str], capsys: pytest.CaptureFixture[str]
) -> None:
    with pytest.raises(SystemExit) as exc:
        main([*path, "--help"])
    assert exc.value.code in (0, None)
    out = capsys.readouterr()
    assert "usage:" in out.out.lower()
    assert "Traceback" not in out.err


def test_lazy_help_is_the_modules_own_help() -> None:
    """The one-line help listed without importing a module is the one that module registers."""
    parser = build_parser()
    action = next(_subparsers(parser))
    assert isinstance(action, LazySubParsersAction)
    for name, _, help_text in LAZY_COMMANDS:
        action.parser_for(name)
        assert action.registered_help[name] == help_text, name


def _run(code: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          timeout=60, check=False)


def test_kv2x_help_and_no_command_in_a_fresh_process() -> None:
    help_run = subprocess.run([sys.executable, "-m", "kv2x.cli", "--help"], capture_output=True,
                              text=True, timeout=60, check=False)
    assert help_run.returncode == 0, help_run.stderr
    assert "sweep" in help_run.stdout and "95 % CI" in help_run.stdout
    bare = subprocess.run([sys.executable, "-m", "kv2x.cli"], capture_output=True, text=True,
                          timeout=60, check=False)
    assert bare.returncode == 2
    assert "Traceback" not in bare.stderr and "simulate" in bare.stderr


def test_building_the_parser_imports_no_heavy_module() -> None:
    proc = _run(
        "import json, sys\n"
        "from kv2x.cli import build_parser\n"
        "p = build_parser()\n"
        "try:\n"
        "    p.parse_args(['--help'])\n"
        "except SystemExit:\n"
        "    pass\n"
        "print(json.dumps(sorted(m.split('.')[0] for m in sys.modules)), file=sys.stderr)\n"
    )
    assert proc.returncode == 0, proc.stderr
    loaded = set(json.loads(proc.stderr.strip().splitlines()[-1]))
    assert not loaded.intersection(HEAVY), sorted(loaded.intersection(HEAVY))


def test_a_command_still_loads_its_module_when_parsed() -> None:
    """Parsing a command's arguments gives the full parser (its flags and handler)."""
    args = build_parser().parse_args(["sweep", "--executor", "dask", "--demands", "300"])
    assert args.executor == "dask" and args.demands == [300.0] and callable(args.func)
    args = build_parser().parse_args(["sumo", "run", "--controller", "both"])
    assert args.sumo_command == "run" and args.controller == "both"
