"""`kv2x design --json` writes only JSON to stdout: solver logs go to stderr."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

NET = Path(__file__).resolve().parents[2] / "simulator_bridge" / "nets" / "rand-seed11.net.xml"
FAKE_LOG = "Running HiGHS 9.9.9 (fake MIP log line written to fd 1)"


def _child(code: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          timeout=300, check=False)


def test_stdout_to_stderr_moves_c_level_and_python_writes() -> None:
    proc = _child(
        "import os\n"
        "from kv2x.cli_streams import stdout_to_stderr\n"
        "print('before', flush=True)\n"
        "with stdout_to_stderr():\n"
        "    os.write(1, b'c-level\\n')\n"
        "    print('python-level')\n"
        "print('after')\n"
    )
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.split() == ["before", "after"]
    assert proc.stderr.split() == ["c-level", "python-level"]


@pytest.mark.sumo
def test_design_net_json_parses_although_the_solver_logs_to_fd_1() -> None:
    """A MILP solve that writes its log to file descriptor 1 (as HiGHS does with its log on)
    leaves stdout a single JSON document; the log is on stderr."""
    proc = _child(
        "import os, sys\n"
        "import scipy.optimize as so\n"
        "real = so.milp\n"
        "def noisy(*a, **k):\n"
        f"    os.write(1, {FAKE_LOG!r}.encode() + b'\\n')\n"
        "    print('python log line')\n"
        "    return real(*a, **k)\n"
        "so.milp = noisy\n"
        "from kv2x.cli import main\n"
        f"sys.exit(main(['design', '--net', {str(NET)!r}, '--json']))\n"
    )
    assert proc.returncode == 0, proc.stderr
    assert FAKE_LOG in proc.stderr  # the solver ran, and its log went to stderr
    rep = json.loads(proc.stdout)
    assert rep["source"].endswith("rand-seed11.net.xml") and rep["segments"]


@pytest.mark.sumo
def test_design_net_json_pipes_into_json_tool() -> None:
    """The issue's command: ``kv2x design --net rand-seed11.net.xml --json | python -m
    json.tool``."""
    design = subprocess.run([sys.executable, "-m", "kv2x.cli", "design", "--net", str(NET),
                             "--json"], capture_output=True, timeout=300, check=False)
    assert design.returncode == 0, design.stderr
    tool = subprocess.run([sys.executable, "-m", "json.tool"], input=design.stdout,
                          capture_output=True, timeout=60, check=False)
    assert tool.returncode == 0, tool.stderr


def test_grid_design_json_is_the_only_stdout() -> None:
    proc = _child(
        "import os, sys\n"
        "import agent.design.network_design as cd\n"
        "real = cd.design\n"
        "def noisy(*a, **k):\n"
        f"    os.write(1, {FAKE_LOG!r}.encode() + b'\\n')\n"
        "    return real(*a, **k)\n"
        "cd.design = noisy\n"
        "from kv2x.cli import main\n"
        "sys.exit(main(['design', '--json']))\n"
    )
    assert proc.returncode == 0, proc.stderr
    assert FAKE_LOG in proc.stderr
    assert json.loads(proc.stdout)["wavelength_m"] == 20.0
