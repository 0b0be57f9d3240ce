"""``design.offsets`` (the refusal under 'paper' is in test_design_opt.py): 'auto' (default) designs
with the paper's offsets where they hold and with
the MILP where they fail; 'paper' refuses a network they cannot serve; the legacy
``optimise = true|false`` still reads."""

from __future__ import annotations

import numpy as np
import pytest
from pydantic import ValidationError

from agent.design.network_design import design
from agent.scenario.model import PAPER, scenario_from_mapping

GRID_120 = {"grid": {"link_length_m": 120.0}}


def test_auto_designs_a_grid_the_paper_offsets_cannot_serve() -> None:
    dsg = design(scenario_from_mapping(GRID_120))
    assert dsg.method == "milp"
    assert max(abs(r.residual_rad) for r in dsg.residuals) <= 1e-6


def test_auto_keeps_the_paper_design_of_the_paper_grid() -> None:
    auto = design(PAPER)
    paper = design(PAPER.model_copy(update={
        "design": PAPER.design.model_copy(update={"offsets": "paper"})}))
    assert auto.method != "milp"
    np.testing.assert_array_equal(auto.offsets_rad, paper.offsets_rad)
    assert auto.segment_wavelengths_m is None


def test_legacy_optimise_reads_as_offsets() -> None:
    on = scenario_from_mapping({"design": {"optimise": True}})
    off = scenario_from_mapping({"design": {"optimise": False}})
    assert (on.design.offsets, off.design.offsets) == ("optimise", "paper")


@pytest.mark.parametrize("bad", [{"optimise": True, "offsets": "auto"}, {"optimise": "yes"},
                                 {"offsets": "best"}])
def test_bad_offsets_settings_are_refused(bad: dict[str, object]) -> None:
    with pytest.raises((ValidationError, ValueError)):
        scenario_from_mapping({"design": bad})
