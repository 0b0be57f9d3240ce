"""Record real QP problems of the tracker from a development-seed paper run (seed 11) into
``tests/agent/tracker/data/qp_recorded_seed11.npz`` (the fixture of ``test_tracker_qp_batch.py``).

Run: ``.venv/bin/python -m tests.agent.tracker.record_qp_problems``. Every ``stride``-th batched
DAQP
attempt of the run is kept, one vehicle of it: state, time to go, desired speed, leader
prediction (NaN: none) and terminal form.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

import agent.tracker.qp_batch as tqb
from agent.scenario.model import PAPER
from simulator_bridge.runs import simulate

OUT = Path(__file__).parent / "data" / "qp_recorded_seed11.npz"


def main(stride: int = 53, keep: int = 40) -> None:
    rec: dict[str, list[np.ndarray]] = {"x0": [], "t_go": [], "v_d": [], "lead": [], "relaxed": []}
    orig = tqb.BatchDenseQp.solve
    calls = [0]

    def spy(self, memories, x0, t_go, v_d, lead, relaxed, max_iter, tick):  # type: ignore[no-untyped-def]
        calls[0] += 1
        if calls[0] % stride == 0 and len(rec["x0"]) < keep:
            j = calls[0] // stride % x0.shape[0]
            h = self._h
            rec["x0"].append(x0[j].copy())
            rec["t_go"].append(np.array(t_go[j]))
            rec["v_d"].append(np.array(v_d))
            rec["lead"].append(np.full(h, np.nan) if lead is None else lead[j].copy())
            rec["relaxed"].append(np.array(bool(relaxed[j])))
        return orig(self, memories, x0, t_go, v_d, lead, relaxed, max_iter, tick)

    tqb.BatchDenseQp.solve = spy  # type: ignore[method-assign]
    scenario = PAPER.model_copy(update={"demand": PAPER.demand.model_copy(update={"seed": 11})})
    simulate.run(scenario, "kuramoto", record=False)
    OUT.parent.mkdir(exist_ok=True)
    np.savez_compressed(OUT, **{k: np.stack(v) for k, v in rec.items()})
    print(f"{len(rec['x0'])} problems of {calls[0]} batched attempts -> {OUT}")


if __name__ == "__main__":
    main()
