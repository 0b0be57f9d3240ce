"""agent.design.network.build_grid: intersection ids are unique on every allowed grid size."""

from __future__ import annotations

import pytest

from agent.design.network import build_grid
from agent.scenario.specs import GridSpec


@pytest.mark.parametrize(("rows", "cols"), [(3, 3), (10, 10), (11, 11), (12, 2), (2, 20), (20, 20)])
def test_intersection_ids_are_unique(rows: int, cols: int) -> None:
    net = build_grid(GridSpec(rows=rows, cols=cols))
    ids = [i.id for i in net.intersections]
    assert len(ids) == rows * cols == len(set(ids))


def test_small_grids_keep_their_ids() -> None:
    assert [i.id for i in build_grid(GridSpec()).intersections][:2] == ["I00", "I01"]
    big = {i.id for i in build_grid(GridSpec(rows=12, cols=12)).intersections}
    assert {"I0111", "I1101", "I0000", "I1111"} <= big
