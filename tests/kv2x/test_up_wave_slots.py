"""``kv2x up --controller kuramoto-slots``: the half-wave slot scheduler runs in the roadside
wave-slot manager process (``python -m infrastructure.slots.wave_node``, role ``roadside``,
identity ``rsu`` with ``--secure``), started before the agents and stopped with the others; and
what happens when that process is killed mid-run: the plant notices (its questions time out or
the manager's token goes), counts it, admits nobody from then on, and every vehicle in the
network crosses at most the stop line it already held a grant for: no vehicle enters a segment
without a grant, nothing collides."""

from __future__ import annotations

import os
import signal
import threading
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from tests.helpers import pid_alive

NET = "kvupwave"


def test_the_wave_slot_manager_is_a_roadside_child_before_the_agents(tmp_path: Path) -> None:
    from agent.runtime.process_config import config_argv
    from infrastructure.slots.wave_config import WaveSlotsConfig
    from kv2x.up_children import ROLE, child_argv, child_configs
    from kv2x.up_config import UpConfig

    pki = tmp_path / "pki"

    def identity(name: str) -> Path:
        return pki / f"{name}.json5"

    for secure in (False, True):
        cfg = UpConfig.from_flat(vehicles=3, out=tmp_path, controller="kuramoto-slots",
                                 secure=secure, scenario="paper-safe")
        confs = child_configs(cfg, "tcp/127.0.0.1:7447", tmp_path,
                              identity if secure else (lambda name: None))
        names = list(confs)
        assert "wave-slots" in names
        assert names.index("wave-slots") < names.index("agent-0") < names.index("plant")
        wave = confs["wave-slots"]
        assert isinstance(wave, WaveSlotsConfig) and ROLE[type(wave)] == "roadside"
        plant_id = confs["plant"].plant_id  # type: ignore[union-attr]
        assert wave.node_id == plant_id == confs["agent-0"].roadside_id  # type: ignore[union-attr]
        assert wave.plant_id == plant_id and wave.vehicles == 3
        assert wave.scenario == confs["plant"].scenario  # type: ignore[union-attr]
        assert wave.zenoh_config == (pki / "rsu.json5" if secure else None)
        assert child_argv(wave)[:1] == ["infrastructure.slots.wave_node"]
        assert "--vehicles" in config_argv(wave)
    # no manager for another controller
    other = UpConfig.from_flat(vehicles=3, out=tmp_path, controller="kuramoto")
    assert "wave-slots" not in child_configs(other, "tcp/127.0.0.1:7447", tmp_path)


KILL_STEP = 960
"""The step at which the test kills the manager (96 s: two of the 8 vehicles in, admitted at
95.1 and 95.8 s at the end of their 1000 m entry links, the others to come from 96.4 s)."""
MAX_STEPS = KILL_STEP + 430


@pytest.mark.network
@pytest.mark.slow
def test_killing_the_wave_slot_manager_stops_admissions_and_grants_safely(
    tmp_path: Path,
) -> None:
    import zenoh

    from agent import wire
    from agent.design.network_design import design
    from agent.runtime.zenoh_io import make_config
    from agent.scenario.model import PAPER_SAFE
    from kv2x.up import run_up

    pids: dict[str, int] = {}
    killed = threading.Event()
    seen_step: list[int] = []
    sessions: list[Any] = []
    subscribers: list[Any] = []

    def on_children(by_name: dict[str, int]) -> None:
        pids.update(by_name)

    def on_started(endpoint: str) -> None:
        # watch the plant's states; kill the manager (SIGKILL) once step KILL_STEP is out
        session = zenoh.open(make_config("client", connect=[endpoint]))
        sessions.append(session)

        def on_state(sample: Any) -> None:  # zenoh thread: decode, and signal once
            if killed.is_set():
                return
            try:
                msg = wire.decode(str(sample.key_expr), sample.payload.to_bytes())
            except wire.WireError:
                return
            if isinstance(msg, wire.StateMsg) and msg.step >= KILL_STEP:
                os.kill(pids["wave-slots"], signal.SIGKILL)
                seen_step.append(msg.step)
                killed.set()

        subscribers.append(session.declare_subscriber(wire.kind_subscription(
            NET, wire.KeyKind.STATE), on_state))

    try:
        res = run_up(
            8, tmp_path / "run", network=NET, timeout_s=600.0, scenario="paper-safe",
            controller="kuramoto-slots", spat=False, max_steps=MAX_STEPS,
            allow_roadside_failure=True, on_children=on_children, on_started=on_started,
        )
    finally:
        for sub in subscribers:
            sub.undeclare()
        for session in sessions:
            session.close()
    assert killed.is_set(), "the run ended before the kill step"
    s = res.summary
    assert [p for p in res.pids if pid_alive(p)] == []
    wave_proc = [p for p in s["processes"] if p["name"] == "wave-slots"]
    assert len(wave_proc) == 1 and wave_proc[0]["role"] == "roadside"
    assert wave_proc[0]["returncode"] == -signal.SIGKILL
    link = s["slot_reservation"]["link"]
    assert link["lost"], link
    assert link["steps_without_manager"] > 0
    cut = min(x for x in (link["lost_step"], link["first_unanswered_step"]) if x is not None)
    assert KILL_STEP - 2 <= cut <= seen_step[0] + 5, (cut, seen_step, link)
    # safety first: nothing collides, nobody is admitted after the manager is gone
    assert s["collisions"] == 0 and s["conflicts"] == 0 and s["headway_violations"] == 0
    tr = np.load(tmp_path / "run" / "trajectories.npz")
    net = design(PAPER_SAFE).network
    dt = 0.1
    step = np.rint(tr["t_s"] / dt).astype(np.int64)
    first = {int(v): int(step[tr["vehicle"] == v].min()) for v in np.unique(tr["vehicle"])}
    assert max(first.values()) <= cut, (first, cut)
    assert 0 < len(first) < 8, first  # some in before the kill, the others never admitted
    assert s["vehicles_finished"] < 8
    # and each vehicle in the network crosses at most the one stop line it held a grant for
    for v in first:
        mine = tr["vehicle"] == v
        seg = tr["segment"][mine][step[mine] > cut]
        changes = int(np.count_nonzero(np.diff(seg))) if seg.size else 0
        assert changes <= 1, (v, changes)
        # ... and then stands before the next one, for want of a grant (none left), unless
        # that stop line was its last: then it left the network on a segment without a box
        # ahead (measured at a load average of 40, where the kill landed later: vehicle 0)
        last = np.flatnonzero(mine)[-1]
        if step[last] < MAX_STEPS - 1:
            assert net.segments[int(tr["segment"][last])].downstream == -1, (v, step[last])
            continue
        assert tr["s_m"][last] < 0.0 and tr["speed_mps"][last] < 0.05, \
            (v, tr["s_m"][last], tr["speed_mps"][last])
    held = [rep["crest_grants"]["hold_steps"] for rep in s["agents"].values()
            if "crest_grants" in rep]
    assert max(held) > 0, held  # some agent held its vehicle for want of a grant
