"""The layering of docs/architecture.md, checked on the code.

- Top-level packages: a package imports only packages below it (``agent`` < ``infrastructure``
  < ``simulator_bridge`` < ``kv2x``), at module level or inside functions.
- Subpackages: each subpackage's ``__init__`` docstring ends with a ``May import:`` line; every
  import of a file in it names its own subpackage or one the line allows (an entry allows the
  package and everything below it; ``.x`` is relative to the top-level package).
- No import circles between files (module-level, function-level and ``TYPE_CHECKING`` imports all
  count).
- Sizes: no package module over 500 lines; at most :data:`MAX_LONG_FUNCTIONS` functions over
  :data:`LONG_FUNCTION_LINES` lines (each ``def`` by its span in the syntax tree), so the count
  cannot grow back.
"""

from __future__ import annotations

import ast
import functools
import os
import re
from collections.abc import Iterable, Iterator
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
#: top-level package -> layer (higher imports lower)
LAYER = {"agent": 0, "infrastructure": 1, "simulator_bridge": 2, "kv2x": 3}
MAX_MODULE_LINES = 500
LONG_FUNCTION_LINES = 80
#: The functions over LONG_FUNCTION_LINES lines in package modules today (issue 20's target is
#: 5): lower it as functions are split, never raise it.
MAX_LONG_FUNCTIONS = 0


def module_name(path: Path) -> str:
    rel = path.relative_to(REPO).with_suffix("")
    parts = list(rel.parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


def package_files() -> Iterator[Path]:
    for top in LAYER:
        yield from sorted((REPO / top).rglob("*.py"))


@functools.cache
def all_modules() -> frozenset[str]:
    """The package modules (scanned once per process: the checks' probes live in ``tests/``)."""
    return frozenset(module_name(p) for p in package_files())


@functools.cache
def _tree(path: Path, mtime_ns: int, size: int) -> ast.Module:
    return ast.parse(path.read_text(encoding="utf-8"), str(path))


def syntax_tree(path: Path) -> ast.Module:
    """``path`` parsed, once per process and file version (its modification time and size)."""
    st = path.stat()
    return _tree(path, st.st_mtime_ns, st.st_size)


def imported_names(path: Path) -> set[tuple[str, int]]:
    """Every dotted name of ours that ``path`` imports anywhere, with the line: for ``from X
    import y`` both ``X`` and ``X.y`` (the latter kept only where it is a module)."""
    out: set[tuple[str, int]] = set()
    mods = all_modules()
    for node in ast.walk(syntax_tree(path)):
        if isinstance(node, ast.Import):
            for a in node.names:
                if a.name.split(".")[0] in LAYER:
                    out.add((a.name, node.lineno))
        elif isinstance(node, ast.ImportFrom) and node.module:
            base = node.module
            if node.level:
                pkg = module_name(path).split(".")
                if path.name != "__init__.py":
                    pkg = pkg[:-1]
                pkg = pkg[: len(pkg) - (node.level - 1)]
                base = ".".join([*pkg, node.module])
            if base.split(".")[0] not in LAYER:
                continue
            hit = False
            for a in node.names:
                if f"{base}.{a.name}" in mods:
                    out.add((f"{base}.{a.name}", node.lineno))
                    hit = True
            if not hit:
                out.add((base, node.lineno))
    return out


def unit_of(name: str) -> str:
    """The subpackage (``agent.tracker``) or root module (``agent.jit``) a module belongs to."""
    parts = name.split(".")
    return ".".join(parts[:2]) if len(parts) >= 2 else parts[0]


def may_import(unit: str) -> list[str] | None:
    """The ``May import:`` rule of a subpackage (None for a root module or a top package)."""
    init = REPO / unit.replace(".", "/") / "__init__.py"
    if not init.exists() or "." not in unit:
        return None
    doc = ast.get_docstring(ast.parse(init.read_text(encoding="utf-8"))) or ""
    m = re.search(r"May import:(.*?)(?:\.\s*$|\Z)", doc.replace("\n", " "), re.S)
    assert m, f"{init.relative_to(REPO)}: its docstring has no 'May import:' line"
    top = unit.split(".")[0]
    allowed = []
    for tok in m.group(1).split(","):
        tok = tok.strip().rstrip(".").split(" ")[0]
        if not tok:
            continue
        allowed.append(f"{top}{tok}" if tok.startswith(".") else tok)
    return allowed


def test_every_subpackage_states_what_it_may_import() -> None:
    for top in LAYER:
        for init in sorted((REPO / top).glob("*/__init__.py")):
            unit = module_name(init)
            assert may_import(unit) is not None, unit


@pytest.mark.parametrize("package", sorted(LAYER))
def test_package_imports_only_lower_layers(package: str) -> None:
    bad = []
    for path in sorted((REPO / package).rglob("*.py")):
        for name, line in imported_names(path):
            top = name.split(".")[0]
            if top != package and LAYER[top] >= LAYER[package]:
                bad.append(f"{path.relative_to(REPO)}:{line} imports {name}")
    assert not bad, "\n".join(bad)


def test_subpackages_import_only_what_they_may() -> None:
    bad = []
    for path in package_files():
        unit = unit_of(module_name(path))
        rule = may_import(unit)
        if rule is None:
            continue
        for name, line in imported_names(path):
            if unit_of(name) == unit or any(name == a or name.startswith(a + ".") for a in rule):
                continue
            bad.append(f"{path.relative_to(REPO)}:{line} imports {name} (may: {rule})")
    assert not bad, "\n".join(bad)


def import_graph() -> dict[str, set[str]]:
    mods = all_modules()
    graph: dict[str, set[str]] = {}
    for path in package_files():
        me = module_name(path)
        graph[me] = {n for n, _ in imported_names(path) if n in mods and n != me}
    return graph


def circles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components with more than one file (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    out: list[list[str]] = []
    counter = [0]

    def visit(v: str) -> None:
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on.add(v)
        for w in graph.get(v, ()):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return out


def test_no_import_circles_between_files() -> None:
    found = circles(import_graph())
    assert not found, "\n".join(" <-> ".join(c) for c in found)


def test_the_circle_check_finds_a_circle() -> None:
    assert circles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]


def probe_path() -> Path:
    """A scratch module for the checks' own tests: in ``tests/`` (no package the checks scan,
    so a test scanning ``agent/`` on another pytest-xdist worker never meets it), one per
    process."""
    return REPO / "tests" / f"_probe_for_test_{os.getpid()}.py"


def test_the_check_sees_imports_inside_functions(tmp_path: Path) -> None:
    src = probe_path()
    src.write_text("def f():\n    from agent.onboard import node\n    import kv2x.cli\n")
    try:
        names = {n for n, _ in imported_names(src)}
    finally:
        src.unlink()
    assert {"agent.onboard.node", "kv2x.cli"} <= names


def test_no_package_module_over_the_size_limit() -> None:
    big = [
        f"{p.relative_to(REPO)}: {n} lines"
        for p in package_files()
        if (n := len(p.read_text(encoding="utf-8").splitlines())) > MAX_MODULE_LINES
    ]
    assert not big, "\n".join(big)


def long_functions(paths: Iterable[Path]) -> list[str]:
    """Every function (``def`` or ``async def``, methods and nested ones included) over
    :data:`LONG_FUNCTION_LINES` lines in ``paths``, by its span in the syntax tree
    (``end_lineno - lineno + 1``), as ``path:line name: N lines``."""
    out = []
    for path in paths:
        for node in ast.walk(syntax_tree(path)):
            if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
                assert node.end_lineno is not None
                n = node.end_lineno - node.lineno + 1
                if n > LONG_FUNCTION_LINES:
                    out.append(f"{path.relative_to(REPO)}:{node.lineno} {node.name}: {n} lines")
    return out


def test_functions_over_80_lines_do_not_grow_in_number() -> None:
    long = long_functions(package_files())
    assert len(long) <= MAX_LONG_FUNCTIONS, (
        f"{len(long)} functions over {LONG_FUNCTION_LINES} lines (limit {MAX_LONG_FUNCTIONS}); "
        "split the new one into well-named helpers:\n" + "\n".join(sorted(long))
    )


def test_the_long_function_count_sees_every_def_by_its_span() -> None:
    n = LONG_FUNCTION_LINES

    def body(indent: int, lines: int) -> str:
        return "".join(f"{' ' * indent}x{k} = {k}\n" for k in range(lines))

    src = probe_path()
    src.write_text(
        "def short():\n" + body(4, n - 1)  # n lines: not counted
        + "\n\nclass C:\n    async def long(self):\n" + body(8, 1)
        + "        def inner():\n" + body(12, n)  # n + 1 lines
        + "        return 1\n"  # long: 1 + 1 + (n + 1) + 1 lines
    )
    try:
        found = long_functions([src])
    finally:
        src.unlink()
    rel = src.relative_to(REPO)
    assert sorted(found) == sorted([
        f"{rel}:{n + 4} long: {n + 4} lines", f"{rel}:{n + 6} inner: {n + 1} lines",
    ])


def test_loading_a_scenario_imports_no_solver_network_or_simulator() -> None:
    from tests.helpers import assert_python_ok

    assert_python_ok(
        "import sys\n"
        "from agent.scenario.model import load_scenario\n"
        "for name in ('paper', 'paper-safe'):\n"
        "    load_scenario(name)\n"
        "heavy = [m for m in sys.modules if m.split('.')[0] in\n"
        "         ('osqp', 'daqp', 'zenoh', 'sumo', 'libsumo', 'traci', 'numba')]\n"
        "assert not heavy, heavy\n"
    )
