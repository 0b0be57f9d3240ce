"""Bad input, everywhere (issue 13): each bad flag, file or endpoint exits 2 with one line on
stderr naming the flag or field and the value, and no traceback; ``kv2x up`` refuses a bad
flag before any child starts (its output directory is never created)."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest

from kv2x.cli import main

_LOG_LINE = re.compile(r"^\d{4}-\d\d-\d\d \d\d:\d\d:\d\d,\d+ \S+ (WARNING|INFO) ")
"""A logging line (e.g. the plain-TCP warning a client prints before it connects)."""

NOWHERE = "tcp/127.0.0.1:1"
"""Nothing listens on port 1 of loopback (needs root to bind)."""


@pytest.fixture(scope="module")
def files(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    d = tmp_path_factory.mktemp("bad")
    out = {
        "nonutf8": d / "nonutf8.json",
        "strnum": d / "strnum.json",
        "boolrows": d / "boolrows.json",
        "dir": d / "adir.json",
    }
    out["nonutf8"].write_bytes(b'\xff\xfe{"name": "x"}')
    out["strnum"].write_text('{"design": {"wavelength_m": "20"}}')
    out["boolrows"].write_text('{"grid": {"rows": true}}')
    out["nan"] = d / "nan.json"
    out["nan"].write_text('{"design": {"wavelength_m": NaN}}')
    out["dir"].mkdir()
    return out


# (argv with {placeholders}, substrings the one error line must contain)
CASES: list[tuple[str, tuple[str, ...]]] = [
    ("simulate --scenario {nonutf8}", ("nonutf8.json", "not UTF-8")),
    ("design --scenario {nonutf8}", ("nonutf8.json", "not UTF-8")),
    ("simulate --scenario {dir}", ("adir.json", "not a regular file")),
    ("design --scenario {strnum}", ("design.wavelength_m", "'20'", "valid number")),
    ("design --scenario {boolrows}", ("grid.rows", "True", "valid integer")),
    ("agent --vehicle 0 --connect " + NOWHERE, ("--connect", NOWHERE)),
    ("agent --vehicle 0 --connect foo/1.2.3.4:7447", ("--connect", "foo/1.2.3.4:7447", "foo")),
    ("agent --vehicle 0 --connect tcp/127.0.0.1:99999", ("--connect", "99999", "0..65535")),
    ("agent --vehicle 0 --connect " + NOWHERE + " --scenario {nonutf8}",
     ("scenario", "nonutf8.json", "not UTF-8")),
    ("up --latency-ms nan --out {never}", ("--latency-ms", "nan", "finite")),
    ("up --port 99999 --out {never}", ("--port", "99999", "65535")),
    ("up --deadline-ms -1 --out {never}", ("--deadline-ms", "-1", "greater than 0")),
    ("up --max-steps -1 --out {never}", ("--max-steps", "-1", "greater than or equal to 1")),
    ("up --timeout-s 0 --out {never}", ("--timeout-s", "0", "greater than 0")),
    ("up --vehicles abc --out {never}", ("--vehicles", "abc", "integer")),
    ("up --scenario {boolrows} --out {never}", ("scenario", "grid.rows", "True")),
    ("tune-baseline --scenario {nonutf8}", ("nonutf8.json", "not UTF-8")),
    ("router --listen foo/1.2.3.4:7447", ("--listen", "foo/1.2.3.4:7447", "foo")),
    ("design --target-gap-s nan", ("target_gap_s", "nan", "finite number")),
    ("design --scenario {nan}", ("design.wavelength_m", "nan", "finite number")),
    ("simulate --controller foo", ("--controller", "'foo'", "invalid choice", "--help")),
    ("simulate --seed abc", ("--seed", "'abc'", "invalid int")),
    ("up --routers 9 --out {never}", ("--routers", "9", "less than or equal to 8")),
]
# a client that cannot reach its router, an output directory that cannot be made
CASES += [
    (f"{cmd} --connect {NOWHERE}", ("--connect", NOWHERE)) for cmd in ("plant", "aggregate", "spat")
]
CASES += [
    (f"{cmd} --out /dev/null/x", ("--out", "/dev/null/x", "Not a directory"))
    for cmd in ("up", "compose", "simulate", "sweep", "spat-export", "sumo run")
]


def _error_lines(err: str) -> list[str]:
    return [ln for ln in err.splitlines() if ln.strip() and not _LOG_LINE.match(ln)]


@pytest.mark.parametrize(("argv", "needles"), CASES, ids=[c[0].split(" {")[0] for c in CASES])
def test_bad_input_is_one_line_and_exit_2(
    argv: str, needles: tuple[str, ...], files: dict[str, Path], tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
) -> None:
    never = tmp_path / "never"
    args = argv.format(**{k: str(v) for k, v in files.items()}, never=never).split()
    try:
        rc = main(args)
    except SystemExit as exc:  # argparse's own errors
        rc = exc.code
    err = capsys.readouterr().err
    assert rc == 2, err
    assert "Traceback" not in err
    lines = _error_lines(err)
    assert len(lines) == 1, lines
    assert lines[0].startswith(f"kv2x {args[0]}"), lines[0]
    for needle in needles:
        assert needle in lines[0], (needle, lines[0])
    if args[0] == "up":
        assert not never.exists()  # validated before any child (or directory) was made


def test_console_script_bad_scenario(files: dict[str, Path]) -> None:
    """The installed entry point, as a user runs it: exit 2, one line, no traceback."""
    proc = subprocess.run(
        [sys.executable, "-m", "kv2x.cli", "simulate", "--scenario", str(files["nonutf8"])],
        capture_output=True, text=True, timeout=120,
    )
    assert proc.returncode == 2, proc.stderr
    assert "Traceback" not in proc.stderr
    assert _error_lines(proc.stderr) == [
        f"kv2x simulate: scenario file {files['nonutf8']} is not UTF-8 text "
        "(byte 0: invalid start byte)"
    ]
