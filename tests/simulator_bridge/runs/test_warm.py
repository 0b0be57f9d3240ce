"""Which runs a pool warms first, and the short copy of a scenario it warms them on
(simulator_bridge/runs/warm.py)."""

from __future__ import annotations

import pytest

from agent.scenario.model import PAPER
from simulator_bridge.runs.warm import WARM_DEMAND_S, runs_to_warm, warm_scenario


@pytest.mark.parametrize(
    ("started", "jobs", "warmed"),
    [
        (["aim", "kuramoto", "kuramoto-slots", "actuated", "baseline"], 2, [0]),
        (["aim", "kuramoto", "kuramoto-slots", "actuated", "baseline"], 3, [0, 1]),
        (["aim", "aim", "kuramoto", "kuramoto"], 3, [0]),  # one per controller
        (["aim", "kuramoto"], 8, [0]),  # the last of the runs started together: not warmed
        (["kuramoto"], 2, []),
        ([], 2, []),
        (["aim", "kuramoto"], 1, []),
    ],
)
def test_runs_to_warm_are_the_first_jobs_minus_one(
    started: list[str], jobs: int, warmed: list[int]
) -> None:
    assert runs_to_warm(started, jobs) == warmed


def test_warm_scenario_shortens_only_the_demand_and_the_drain() -> None:
    short = warm_scenario(PAPER)
    assert short.demand.duration_s == WARM_DEMAND_S and short.sim.drain_s == 0.0
    assert short.demand.model_copy(update={"duration_s": PAPER.demand.duration_s}) == PAPER.demand
    assert short.sim.model_copy(update={"drain_s": PAPER.sim.drain_s}) == PAPER.sim
    rest = set(type(PAPER).model_fields) - {"demand", "sim"}
    assert all(getattr(short, k) == getattr(PAPER, k) for k in rest)
    brief = PAPER.model_copy(update={"demand": PAPER.demand.model_copy(update={"duration_s": 2.0})})
    assert warm_scenario(brief).demand.duration_s == 2.0  # never longer than the scenario's


def test_a_local_sweep_warms_its_first_runs_and_skips_a_refused_design(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """The sweep's local pool warms the runs it starts together (all but the last); a run whose
    design is refused is not warmed (its task records why) and does not stop the others."""
    from agent.design.network_design import DesignError
    from simulator_bridge.runs import sweep, warm

    seen: list[tuple[str, float]] = []

    def fake_warm(sc: object, controller: str, *, record: bool) -> None:
        seen.append((controller, sc.demand.rate_veh_h))  # type: ignore[attr-defined]
        if controller == "kuramoto":
            raise DesignError("refused")

    monkeypatch.setattr(warm, "warm_kernels", fake_warm)
    busy = PAPER.model_copy(update={"demand": PAPER.demand.model_copy(update={"rate_veh_h": 900})})
    calls = [(sweep.Task("paper", r, 1, c), sc, None)
             for r, sc, c in [(900, busy, "kuramoto"), (750, PAPER, "aim"), (750, PAPER, "aim"),
                              (750, PAPER, "baseline")]]
    sweep._warm_first(calls, 4)
    assert seen == [("kuramoto", 900), ("aim", 750)]  # one per controller, the last not


def test_warming_actuated_shows_none_of_the_short_runs_numpy_warnings() -> None:
    """The short copy's few vehicles give ``actuated`` a mean of no cycles (numpy's "Mean of
    empty slice"); the warm-up's result is discarded and so are its warnings."""
    import warnings

    from simulator_bridge.runs.warm import warm_kernels

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        warm_kernels(PAPER, "actuated", record=False)
    assert not [w for w in caught if issubclass(w.category, RuntimeWarning)]
