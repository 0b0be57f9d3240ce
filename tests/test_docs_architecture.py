"""docs/architecture.md is true to the code: every package it names exists, every package is in
it, and every dotted name of ours it cites (``agent.tracker.batch.BatchTracker``) resolves to a
module and, for the rest, to a top-level definition of that module (read from the syntax tree)."""

from __future__ import annotations

import ast
import re
from functools import cache
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
DOC = (REPO / "docs" / "architecture.md").read_text(encoding="utf-8")
TOPS = ("agent", "infrastructure", "simulator_bridge", "kv2x")
ANY_TOP = "(?:" + "|".join(TOPS) + ")"


def packages() -> set[str]:
    return {
        str(p.parent.relative_to(REPO)) + "/"
        for top in TOPS
        for p in (REPO / top).rglob("__init__.py")
    }


def test_every_package_is_in_the_architecture() -> None:
    missing = sorted(p for p in packages() if p not in DOC and p.count("/") > 1)
    missing += sorted(t + "/" for t in TOPS if t + "/" not in DOC)
    assert not missing, f"docs/architecture.md does not name {missing}"


def test_every_package_the_architecture_names_exists() -> None:
    named = set(re.findall("`(" + ANY_TOP + r"(?:/\w+)*/)`", DOC))
    named |= {m + "/" for m in re.findall(r"\b(" + ANY_TOP + r"(?:/\w+)+)/ :", DOC)}
    missing = sorted(n for n in named if n not in packages() and n.rstrip("/") not in TOPS)
    assert not missing, f"docs/architecture.md names packages that do not exist: {missing}"


@cache
def top_level_names(path: Path) -> frozenset[str]:
    tree = ast.parse(path.read_text(encoding="utf-8"))
    names: set[str] = set()
    for n in tree.body:
        if isinstance(n, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
            names.add(n.name)
        elif isinstance(n, ast.Assign):
            names |= {t.id for t in n.targets if isinstance(t, ast.Name)}
        elif isinstance(n, ast.AnnAssign) and isinstance(n.target, ast.Name):
            names.add(n.target.id)
        elif isinstance(n, (ast.Import, ast.ImportFrom)):
            names |= {(a.asname or a.name).split(".")[0] for a in n.names}
    return frozenset(names)


def resolves(dotted: str) -> bool:
    parts = dotted.split(".")
    for i in range(len(parts), 0, -1):
        base = REPO.joinpath(*parts[:i])
        for path in (base.with_suffix(".py"), base / "__init__.py"):
            if path.is_file():
                rest = parts[i:]
                return not rest or rest[0] in top_level_names(path)
    return False


def test_every_dotted_name_in_the_architecture_resolves() -> None:
    cited = set(re.findall(r"\b(" + ANY_TOP + r"(?:\.\w+)+)", DOC))
    stale = sorted(c for c in cited if not resolves(c))
    assert not stale, f"docs/architecture.md cites names that do not exist: {stale}"


def test_every_file_path_in_the_architecture_exists() -> None:
    where = "(?:" + "|".join((*TOPS, "tests", "bench", "deploy")) + ")"
    cited = set(re.findall(r"\b(" + where + r"/[\w/]+\.(?:py|toml|yaml|md))", DOC))
    missing = sorted(c for c in cited if not (REPO / c).is_file())
    assert not missing, f"docs/architecture.md cites files that do not exist: {missing}"


def test_the_resolver_rejects_what_does_not_exist() -> None:
    assert resolves("agent.tracker.batch.BatchTracker")
    assert not resolves("agent.tracker.batch.NoSuchThing")
    assert not resolves("agent.no_such_module")
