"""``kv2x up --clock realtime`` / ``kv2x plant --clock realtime``: the plant steps on the wall
clock and counts the commands that miss the step period; bad flags are rejected by name."""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

import pytest

from tests.helpers import pid_alive, point_queue_scenario

NET = "kvclock"
N_AGENTS = 6




@pytest.mark.parametrize(
    ("argv", "plant_needle", "up_needle"),
    [
        (["--clock", "realtime", "--rate-hz", "-1"], "greater than or equal to 0",
         "(flag --rate-hz='-1')"),
        (["--clock", "realtime", "--rate-hz", "5000"], "less than or equal to 1000",
         "(flag --rate-hz='5000')"),
        (["--rate-hz", "10"], "needs clock 'realtime'", "(flag --rate-hz=10.0)"),
    ],
)
def test_plant_and_up_reject_bad_clock_flags(
    argv: list[str], plant_needle: str, up_needle: str, capsys: Any
) -> None:
    """kv2x up validates with the plant's model and checks: the same message, its flag."""
    from kv2x.up import main as up_main
    from simulator_bridge.plant_process.node import main as plant_main

    assert plant_main(["--connect", "tcp/127.0.0.1:1", *argv]) == 2
    err = capsys.readouterr().err
    assert "setting 'rate_hz'" in err and plant_needle in err
    assert up_main(["--out", "unused", *argv]) == 2
    up_err = capsys.readouterr().err
    assert "setting 'rate_hz'" in up_err and plant_needle in up_err and up_needle in up_err


def test_clock_choice_is_checked(capsys: Any) -> None:
    from simulator_bridge.plant_process.node import main as plant_main

    with pytest.raises(SystemExit):
        plant_main(["--connect", "tcp/127.0.0.1:1", "--clock", "sundial"])
    assert "--clock" in capsys.readouterr().err


@pytest.mark.network
@pytest.mark.slow
def test_up_realtime_10hz_paces_on_the_wall_clock(tmp_path: Path) -> None:
    from kv2x.up import run_up

    steps, rate = 60, 10.0
    res = run_up(
        N_AGENTS, tmp_path / "run", network=NET, timeout_s=120.0, clock="realtime",
        scenario=point_queue_scenario(tmp_path), rate_hz=rate, max_steps=steps, trajectories=False,
    )
    s = res.summary
    lock = s["lockstep"]
    assert lock["clock"] == "realtime" and lock["rate_hz"] == rate
    assert s["steps"] == steps
    # paced: the loop cannot finish faster than the wall clock allows
    assert lock["loop_wall_s"] >= (steps - 1) / rate - 1e-3
    assert s["collisions"] == 0 and s["conflicts"] == 0
    assert lock["cmds_expected"] > 0
    assert 0.0 <= s["missed_deadline_fraction"] <= 1.0
    assert s["missed_deadline_fraction"] == pytest.approx(
        lock["missed_deadlines"] / lock["cmds_expected"], abs=1e-6
    )
    assert s["up"]["barrier_ms"] <= 50.0  # capped at half the period
    assert [p for p in res.pids if pid_alive(p)] == []


@pytest.mark.network
@pytest.mark.slow
def test_up_realtime_too_fast_reports_missed_deadlines(tmp_path: Path) -> None:
    """At 1 kHz (1 ms per step) no agent answers through the router in time: the plant keeps
    its clock, holds the commands and counts every miss."""
    from kv2x.up import run_up

    steps, rate = 200, 1000.0
    t0 = time.monotonic()
    res = run_up(
        N_AGENTS, tmp_path / "run", network=NET, timeout_s=120.0, clock="realtime",
        scenario=point_queue_scenario(tmp_path), rate_hz=rate, max_steps=steps,
        trajectories=False, allow_agent_failures=True,
    )
    s = res.summary
    lock = s["lockstep"]
    # agents that miss 10 deadlines in a row are orphaned: the fallback law holds their
    # vehicles (never towed, their agents are alive) until they answer in time
    assert 0 < s["steps"] <= steps
    assert lock["missed_deadlines"] > 0 and s["missed_deadline_fraction"] > 0.1
    assert lock["steps_with_miss"] > 0
    assert any(o["reason"] == "missed_deadlines" for o in s["orphans"].values())
    assert all(o["towed_step"] is None for o in s["orphans"].values()
               if o["reason"] == "missed_deadlines")
    assert s["collisions"] == 0 and s["conflicts"] == 0
    # the plant did not wait for the commands (deadline 500 ms would take >= 100 s)
    assert lock["loop_wall_s"] < 0.5 * steps * 0.5 and time.monotonic() - t0 < 120.0
    assert [p for p in res.pids if pid_alive(p)] == []
