"""Report plots and report.md from a tiny two-controller scenario."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from agent.scenario.model import PAPER, Scenario
from simulator_bridge.report.markdown import write_report_md
from simulator_bridge.report.plots import junction_window, write_plots
from simulator_bridge.runs.simulate import CONTROLLERS, RunResult, run, summarize

TINY: Scenario = PAPER.model_copy(
    update={
        "name": "tiny",
        "demand": PAPER.demand.model_copy(update={"duration_s": 40.0}),
        "sim": PAPER.sim.model_copy(update={"drain_s": 40.0}),
        "metrics": PAPER.metrics.model_copy(update={"first_vehicle": 1, "last_vehicle": 20}),
    }
)

PNGS = (
    "junction_kuramoto.png",
    "junction_baseline.png",
    "junction_actuated.png",
    "state_trajectory.png",
    "fuel_vs_delay.png",
    "energy_losses.png",
    "coherence.png",
)


@pytest.fixture(scope="module")
def results() -> dict[str, RunResult]:
    out = {}
    for c in CONTROLLERS:
        out[c] = run(TINY, c)
    return out


def _summary(results: dict[str, RunResult], **extra: object) -> dict[str, object]:
    return {
        "schema_version": 1,
        "scenario": {"name": TINY.name},
        "runs": {c: summarize(r) for c, r in results.items()},
        **extra,
    }


def test_report_module_import_is_cheap() -> None:
    # matplotlib is imported lazily by the plotting functions, not by the module import.
    for module in ("simulator_bridge.report.markdown", "simulator_bridge.report.plots"):
        code = f"import sys, {module}; assert 'matplotlib' not in sys.modules"
        subprocess.run([sys.executable, "-c", code], check=True)


def test_write_plots_and_report(results: dict[str, RunResult], tmp_path: Path) -> None:
    plots = write_plots(results, tmp_path)
    # the paper's figures, plus the fair-comparison figures of report_fair
    assert set(PNGS) <= {p.name for p in plots}
    for name in PNGS:
        p = tmp_path / name
        assert p.is_file() and p.stat().st_size > 1000, name
        assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"

    summary = _summary(results, notes=["tiny scenario: not the paper's numbers"])
    md_path = write_report_md(summary, tmp_path, plots)
    assert md_path == tmp_path / "report.md"
    md = md_path.read_text(encoding="utf-8")
    assert "| metric | baseline | kuramoto |" in md
    for label in ("fuel mean, energy-neutral [g]", "fuel mean, raw [g]", "exit speed mean [m/s]",
                  "vehicles counted (= in window)", "PET min [s] (interpolated)",
                  "delay mean [s/km]", "collisions", "conflicts (continuous occupancy)",
                  "wall time [s]"):
        assert f"| {label} |" in md
    runs = summary["runs"]
    assert isinstance(runs, dict)
    fuel_red = 1.0 - runs["kuramoto"]["fuel_g_mean"] / runs["baseline"]["fuel_g_mean"]
    delay_red = 1.0 - runs["kuramoto"]["delay_s_per_km_mean"] / runs["baseline"][
        "delay_s_per_km_mean"
    ]
    assert f"| fuel (mean) | {100 * fuel_red:.1f} % |" in md
    assert f"| delay (mean) | {100 * delay_red:.1f} % |" in md
    assert "-48.0 %" in md and "-57.0 %" in md
    assert "- tiny scenario: not the paper's numbers" in md
    assert "Single seed" in md
    for name in PNGS:
        assert f"]({name})" in md


def test_report_uses_given_reduction_and_seeds(
    results: dict[str, RunResult], tmp_path: Path
) -> None:
    summary = _summary(
        results,
        reduction={"fuel": 0.25, "delay": 0.5},
        seeds={
            "seeds": [1, 2, 3],
            "kuramoto": {"fuel_g_mean": [10.0, 11.0, 12.0]},
            "baseline": {"fuel_g_mean": {"mean": 17.0, "std": 1.5}},
        },
    )
    md = write_report_md(summary, tmp_path, []).read_text(encoding="utf-8")
    assert "| fuel (mean) | 25.0 % | -25.0 % | -48.0 % |" in md
    assert "| delay (mean) | 50.0 % | -50.0 % | -57.0 % |" in md
    assert "seeds: 1, 2, 3" in md
    assert "| kuramoto.fuel_g_mean | 10.000, 11.000, 12.000 | 11.000 | 1.000 |" in md
    assert "| baseline.fuel_g_mean | – | 17.000 | 1.500 |" in md
    assert "_No notes._" in md and "_No plots._" in md


def test_absent_controller_is_skipped(results: dict[str, RunResult], tmp_path: Path) -> None:
    plots = write_plots({"baseline": results["baseline"]}, tmp_path)
    names = {p.name for p in plots}
    assert {"junction_baseline.png", "fuel_vs_delay.png", "energy_losses.png"} <= names
    assert not names & {"junction_kuramoto.png", "state_trajectory.png", "coherence.png"}
    only_base = {"baseline": summarize(results["baseline"])}
    md = write_report_md(
        {"schema_version": 1, "scenario": "tiny", "runs": only_base},
        tmp_path,
        plots,
    ).read_text(encoding="utf-8")
    assert "| metric | baseline |" in md
    assert "| fuel (mean) | – | – | -48.0 % |" in md


def test_junction_window() -> None:
    assert junction_window(900.0) == (200.0, 260.0)
    assert junction_window(80.0) == (10.0, 70.0)
    assert junction_window(40.0) == (0.0, 40.0)


def test_report_first_lines_flag_unfinished_and_name_the_seed_set(
    results: dict[str, RunResult], tmp_path: Path
) -> None:
    """TINY drains for 40 s only: some counted vehicles are unfinished, and the report says so
    before anything else; the seed set of the run is named."""
    from agent.scenario.seed_sets import seed_sets_block

    summary = _summary(results, seed_sets=seed_sets_block([1], 1_000_003))
    runs = summary["runs"]
    assert isinstance(runs, dict)
    late = {c: r["vehicles_unfinished"] for c, r in runs.items() if r["vehicles_unfinished"]}
    assert late, "TINY is meant to leave some counted vehicles unfinished"
    for r in runs.values():
        assert r["vehicles_counted"] == r["vehicles_in_window"] == 20
    md = write_report_md(summary, tmp_path, []).read_text(encoding="utf-8").splitlines()
    assert md[2].startswith("> **Unfinished counted vehicles:**")
    for c, n in late.items():
        assert f"{c} {n} of 20" in md[2]
    seeds_line = next(x for x in md if x.startswith("- seeds:"))
    assert "**development** set" in seeds_line and "evaluation 101-120" in seeds_line
    assert "1000003 (calibration set)" in seeds_line
