"""The README's two commands: the test command is the one ``.ci/run`` runs, the main-job
command calls an installed entry point with arguments its parser accepts, and ``.ci/run`` names
only files and packages that exist."""

from __future__ import annotations

import re
import shlex
import tomllib
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
README = (REPO / "README.md").read_text(encoding="utf-8")
CI = (REPO / ".ci" / "run").read_text(encoding="utf-8")
PYPROJECT = tomllib.loads((REPO / "pyproject.toml").read_text(encoding="utf-8"))


def two_commands() -> tuple[str, str]:
    """The bash blocks of the README's "Two commands" section: (main job, tests)."""
    section = README.split("## Two commands", 1)[1].split("\n## ", 1)[0]
    blocks = re.findall(r"```bash\n(.*?)\n```", section, flags=re.S)
    assert len(blocks) == 2, blocks
    return blocks[0].strip(), blocks[1].strip()


def ci_lines() -> list[str]:
    return [ln.strip() for ln in CI.splitlines() if ln.strip() and not ln.startswith("#")]


def test_readme_test_command_is_what_ci_runs() -> None:
    _, tests = two_commands()
    assert tests in ci_lines()
    # two workers (CI's two cores), grouped by tests/conftest.py: the plugin is in the test extra
    assert tests.endswith("-m pytest -q -n 2 --dist loadgroup")
    extra = PYPROJECT["project"]["optional-dependencies"]["test"]
    assert any(d.startswith("pytest-xdist") for d in extra), extra


def test_readme_main_job_command_runs_the_simulate_entry_point() -> None:
    main, _ = two_commands()
    steps = [shlex.split(part) for part in main.split("&&")]
    assert steps[0] == ["python3", "-m", "venv", ".venv"]
    # with SUMO: the report's HBEFA fuel runs SUMO's emissionsDrivingCycle
    assert steps[1][:3] == [".venv/bin/pip", "install", "-q"] and steps[1][-1] == ".[sim,sumo]"
    exe, *argv = steps[2]
    assert exe == ".venv/bin/kv2x"
    assert PYPROJECT["project"]["scripts"]["kv2x"] == "kv2x.cli:main"
    from kv2x.cli import build_parser

    args = build_parser().parse_args(argv)
    assert args.command == "simulate" and Path(args.out) == Path("out")


def test_ci_names_only_existing_files_and_packages() -> None:
    named = set()
    for line in ci_lines():
        for word in shlex.split(line.replace("&&", " ")):
            if re.fullmatch(r"[\w./-]+\.(py|toml|md)", word) or word.startswith("tests/"):
                named.add(word)
        if line.startswith((".venv/bin/ruff", ".venv/bin/mypy")):
            pkgs = [w for w in shlex.split(line)[1:] if not w.startswith("-") and w != "check"]
            assert pkgs, line
            for pkg in pkgs:
                # a package, or (ruff only) the folders of scripts and tests
                folder = line.startswith(".venv/bin/ruff") and pkg in {"bench", "tests"}
                assert folder or (REPO / pkg / "__init__.py").is_file(), f"{pkg} is no package"
            named.update(pkgs)
    for comment in re.findall(r"tests/[\w/]+\.py", CI):
        named.add(comment)
    missing = sorted(n for n in named if not (REPO / n).exists())
    assert not missing, f".ci/run names missing files: {missing}"
    assert "tests/kv2x/test_readme.py" in named


@pytest.mark.parametrize("tool", ["ruff", "mypy"])
def test_ci_lints_every_package(tool: str) -> None:
    packages = {
        p.parent.name for p in REPO.glob("*/__init__.py") if p.parent.name not in {"tests"}
    }
    line = next(ln for ln in ci_lines() if ln.startswith(f".venv/bin/{tool}"))
    assert packages <= set(shlex.split(line)), f"{tool} misses {packages - set(line.split())}"
