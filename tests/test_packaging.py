"""The base install is what an onboard unit needs (issue 24): the agent's dependencies only; the
simulator, SUMO, plots, PKI and ETSI come as extras, and the agent process imports none of them."""

from __future__ import annotations

import tomllib
from pathlib import Path

from kv2x.cli_common import missing_extra
from tests.helpers import assert_python_ok

REPO = Path(__file__).resolve().parents[1]
PROJECT = tomllib.loads((REPO / "pyproject.toml").read_text(encoding="utf-8"))["project"]
ONBOARD = {"eclipse-zenoh", "numpy", "scipy", "osqp", "daqp", "pydantic", "msgspec"}


def names(reqs: list[str]) -> set[str]:
    return {r.split(">")[0].split("<")[0].split("=")[0].split("[")[0].strip() for r in reqs}


def test_the_base_install_is_the_onboard_unit_s() -> None:
    assert names(PROJECT["dependencies"]) == ONBOARD


def test_the_simulator_pieces_are_extras_and_the_tests_have_them_all() -> None:
    extras = PROJECT["optional-dependencies"]
    assert {"numba", "matplotlib", "tqdm"} <= names(extras["sim"])
    assert {"cryptography", "pyyaml"} <= names(extras["roadside"])
    every = set().union(*(names(v) for k, v in extras.items() if k not in ("test", "ray")))
    assert every <= names(extras["test"]), every - names(extras["test"])


def test_the_agent_process_imports_no_simulator_library() -> None:
    assert_python_ok(
        "import sys\n"
        "import agent.onboard.node, agent.onboard.control\n"
        "heavy = [m for m in sys.modules if m.split('.')[0] in ('numba', 'matplotlib', 'sumo',\n"
        "         'libsumo', 'traci', 'sumolib', 'cryptography', 'yaml', 'tqdm', 'pycrate',\n"
        "         'simulator_bridge', 'infrastructure', 'kv2x')]\n"
        "assert not heavy, heavy\n"
    )


def test_a_missing_extra_is_named() -> None:
    assert missing_extra("numpy", "sim", "x") is None
    msg = missing_extra("no_such_module_kv2x", "sim", "the plots")
    assert msg is not None and "kuramoto-v2x[sim]" in msg and "no_such_module_kv2x" in msg
