"""The layering of docs/architecture.md, checked on the code: a package imports only packages
below it (a layer may skip down), never one of its own layer or above, at module level or
inside functions."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
#: package -> layer (higher imports lower); one layer's packages never import each other
LAYER = {
    "core": 0, "wire": 1, "runtime": 2,
    "agent": 3, "infrastructure": 3, "simulator_bridge": 3,
    "kv2x": 4,
}


def imported_packages(path: Path) -> set[tuple[str, int]]:
    """Our top-level packages that ``path`` imports anywhere (with the line)."""
    out: set[tuple[str, int]] = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"), str(path))):
        names: list[str] = []
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            names = [node.module]
        for name in names:
            top = name.split(".")[0]
            if top in LAYER:
                out.add((top, node.lineno))
    return out


@pytest.mark.parametrize("package", sorted(LAYER))
def test_package_imports_only_lower_layers(package: str) -> None:
    bad = []
    for path in sorted((REPO / package).rglob("*.py")):
        for top, line in imported_packages(path):
            if top != package and LAYER[top] >= LAYER[package]:
                bad.append(f"{path.relative_to(REPO)}:{line} imports {top}")
    assert not bad, "\n".join(bad)


def test_the_check_sees_imports_inside_functions(tmp_path: Path) -> None:
    src = tmp_path / "m.py"
    src.write_text("def f():\n    from agent.node import x\n    import kv2x.cli\n")
    assert imported_packages(src) == {("agent", 2), ("kv2x", 3)}


def test_loading_a_scenario_imports_no_solver_network_or_simulator() -> None:
    from tests.conftest import assert_python_ok

    assert_python_ok(
        "import sys\n"
        "from core.scenario import load_scenario\n"
        "for name in ('paper', 'paper-safe'):\n"
        "    load_scenario(name)\n"
        "heavy = [m for m in sys.modules if m.split('.')[0] in\n"
        "         ('osqp', 'daqp', 'zenoh', 'sumo', 'libsumo', 'traci', 'numba')]\n"
        "assert not heavy, heavy\n"
    )
