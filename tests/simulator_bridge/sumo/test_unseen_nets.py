"""The held-out random networks of issue 22: ``netgenerate --rand`` seeds fixed in
:data:`simulator_bridge.sumo.example_nets.UNSEEN_RAND_SEEDS` before any run on them, never tuned
on. The runs on them are ``bench/bench_unseen_nets.py`` (minutes each); here: the seeds stay
pinned, the networks build reproducibly with the development network's options, and they are
other networks than the ones developed on.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from infrastructure.roads.graph import road_graph
from simulator_bridge.sumo.example_nets import (
    EXAMPLES,
    UNSEEN_RAND_SEEDS,
    build_unseen,
    example_net,
    net_body,
    unseen_options,
)
from simulator_bridge.sumo.net_import import read_sumo_net

pytestmark = pytest.mark.sumo

DEVELOPED_ON = {11}
"""netgenerate seeds of the networks developed on (the shipped ``rand-seed11``)."""


def test_unseen_seeds_are_pinned_and_not_developed_on() -> None:
    assert UNSEEN_RAND_SEEDS == (2027, 4242, 31337)  # changing them needs fresh held-out nets
    assert not DEVELOPED_ON & set(UNSEEN_RAND_SEEDS)
    for seed in UNSEEN_RAND_SEEDS:
        opts = unseen_options(seed)
        assert opts[opts.index("--seed") + 1] == str(seed)
        dev = list(EXAMPLES["rand-seed11"])
        assert [o for o in opts if o != str(seed)] == [o for o in dev if o != "11"]


@pytest.mark.parametrize("seed", UNSEEN_RAND_SEEDS)
def test_unseen_nets_build_reproducibly_and_differ(tmp_path: Path, seed: int) -> None:
    first = build_unseen(seed, tmp_path / "a")
    again = build_unseen(seed, tmp_path / "b")
    assert first.name == f"rand-seed{seed}.net.xml"
    assert net_body(first) == net_body(again)
    assert net_body(first) != net_body(example_net("rand-seed11"))
    graph = road_graph(read_sumo_net(first))
    assert len(graph.junctions) >= 10 and graph.segments
