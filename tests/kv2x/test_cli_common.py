"""The CLI's shared "run it, or report the error and exit 2" helper (kv2x.cli_common.reported)."""

from __future__ import annotations

from pathlib import Path

import pytest

from kv2x.cli import main
from kv2x.cli_common import reported


def _fail(kind: type[Exception], text: str) -> int:
    raise kind(text)


def test_reported_returns_the_value_of_a_call_that_succeeds() -> None:
    assert reported("x", (ValueError,), divmod, 7, 2) == (3, 1)
    assert reported("x", (ValueError,), int, "ff", base=16) == 255


def test_reported_names_the_command_and_the_error_in_one_line(
    capsys: pytest.CaptureFixture[str],
) -> None:
    assert reported("sumo run", (KeyError, ValueError), _fail, ValueError, "bad lane") is None
    assert capsys.readouterr().err == "kv2x sumo run: bad lane\n"


def test_reported_lets_an_unlisted_error_through() -> None:
    with pytest.raises(RuntimeError, match="not mine"):
        reported("simulate", (ValueError,), _fail, RuntimeError, "not mine")


def test_simulate_reports_a_design_that_fails_and_exits_2(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """A grid whose offsets cannot be designed fails in the run, before any episode: one
    prefixed message and status 2, no summary written."""
    p = tmp_path / "tight.toml"
    p.write_text(
        '[grid]\nrows = 2\ncols = 2\nlink_length_m = 120.0\n'
        'link_length_overrides_m = { "H0-1" = 125.0 }\n'
        '[design]\noffsets = "optimise"\nwavelength_band_ratio = 0.0\n'
    )
    out = tmp_path / "out"
    code = main(["simulate", "--scenario", str(p), "--no-plots", "--no-hbefa", "--out", str(out)])
    assert code == 2
    assert capsys.readouterr().err.startswith("kv2x simulate: no offsets and wavelengths in")
    assert not (out / "summary.json").exists()
