"""The agent's side of misbehaviour detection (agent/onboard/control.py): roadside reports exclude a
vehicle from the mean field and the leader's claims; foreign reports are dropped and counted;
the fault-injection option makes an agent lie in its beacons only."""

from __future__ import annotations

import math

import pytest

from agent import wire
from agent.onboard.control import AgentRun
from agent.runtime.process_config import AgentConfig
from agent.scenario.model import PAPER

NET = "n"
CFG = AgentConfig(vehicle="0", connect=("tcp/127.0.0.1:1",), network=NET)


def _state(run: AgentRun, step: int, s_m: float, **kw: object) -> wire.StateMsg:
    return wire.StateMsg(**dict(
        sender_id="plant", epoch=1, seq=step, stamp_ns=round(step * 0.1e9), vehicle_id="0",
        step=step, t_s=step * 0.1, segment_id=run.dsg.network.segments[0].id, s_m=s_m,
        speed_mps=8.0, accel_mps2=0.0, entered_network=step == 0, entered_segment=step == 0,
        active_ids=("0", "1"), **kw,
    ))


def _peer(run: AgentRun, step: int, theta: float, s_m: float, plan: tuple[float, ...] | None
          ) -> tuple[str, bytes]:
    seg = run.dsg.network.segments[0]
    inter = run.dsg.network.intersections[seg.downstream].id
    msg = wire.PhaseMsg(
        sender_id="1", epoch=2, seq=step, stamp_ns=round(step * 0.1e9), vehicle_id="1",
        intersection_id=inter, segment_id=seg.id, phase_rad=theta, phase_unwrapped_rad=theta,
        omega_rad_s=3.0, speed_mps=8.0, s_m=s_m, step=step, plan_s_m=plan,
    )
    return wire.key_for(NET, msg), wire.encode(msg)


def _report(sender: str, flagged: bool, seq: int = 0) -> tuple[str, bytes]:
    msg = wire.MisbehaviourReport(
        sender_id=sender, epoch=5, seq=seq, stamp_ns=0, vehicle_id="1", flagged=flagged,
        step=3, t_s=0.3, since_step=0, reasons=("position",) if flagged else (),
    )
    return wire.key_for(NET, msg), wire.encode(msg)


def test_foreign_reports_dropped_and_counted_roadside_ones_taken() -> None:
    run = AgentRun(CFG, PAPER)
    run.take_reports([_report("vehicle-7", True)], 0)
    assert run.excluded == {} and run.reports.foreign == 1
    run.take_reports([_report("plant", True)], 1)
    assert run.excluded == {"1": 3} and run.reports.accepted == 1
    run.take_reports([_report("plant", False, seq=1)], 2)
    assert run.excluded == {} and run.reports.excluded_ever == {"1": -1}
    rep = run.report()["misbehaviour"]
    assert rep["reports_foreign"] == 1 and rep["reports_accepted"] == 2


def _one_step(reported: bool, with_peer: bool, leader: bool) -> tuple[float, AgentRun]:
    run = AgentRun(CFG, PAPER)
    if reported:
        run.take_reports([_report("plant", True)], 0)
    lead = dict(leader_id="1", leader_gap_m=20.0, leader_speed_mps=8.0, leader_s_m=-126.0,
                leader_accel_mps2=0.0, leader_same_segment=True) if leader else {}
    st = _state(run, 0, -150.0, **lead)
    run.begin_step(st)
    if with_peer:  # a bogus claim: far behind, and a plan that stops short
        run.take_phases([_peer(run, 0, 1.0, -126.0, tuple(-126.0 for _ in range(50)))], 0)
    return run.finish_step(st).jerk_mps3, run


def test_a_reported_peer_leaves_the_mean_field() -> None:
    _, honest = _one_step(reported=False, with_peer=True, leader=False)
    _, excl = _one_step(reported=True, with_peer=True, leader=False)
    assert honest.peer_last_step == {"1": 0} and honest.peers_used_sum == 1
    assert excl.peer_last_step == {} and excl.peers_used_sum == 0
    assert excl.excluded_peer_steps == 1


def test_a_reported_leader_is_planned_from_its_perceived_state_only() -> None:
    """With the leader reported, its claims (phase, plan) change nothing: the command is the
    one of a leader that sent no beacon at all."""
    jerk_excl, _ = _one_step(reported=True, with_peer=True, leader=True)
    jerk_silent, _ = _one_step(reported=False, with_peer=False, leader=True)
    jerk_trusted, _ = _one_step(reported=False, with_peer=True, leader=True)
    assert jerk_excl == jerk_silent
    assert jerk_trusted != jerk_silent  # the bogus plan does matter when trusted


@pytest.mark.parametrize("fault", ["frozen_phase", "phase_plus_pi"])
def test_a_lying_agent_lies_in_its_beacons_only(fault: str) -> None:
    liar = AgentRun(CFG.model_copy(update={"fault": fault, "fault_start_s": 0.2}), PAPER)
    honest = AgentRun(CFG, PAPER)
    published, true = [], []
    for k in range(6):
        st_l, st_h = _state(liar, k, -150.0 + 0.8 * k), _state(honest, k, -150.0 + 0.8 * k)
        pl, cl = liar.on_state(st_l)
        ph_, ch = honest.on_state(st_h)
        assert cl.jerk_mps3 == ch.jerk_mps3  # it drives honestly
        assert pl is not None and ph_ is not None
        published.append(pl.phase_unwrapped_rad)
        true.append(ph_.phase_unwrapped_rad)
    assert published[:2] == true[:2]  # t < fault_start_s
    if fault == "frozen_phase":
        assert published[2:] == [true[2]] * 4
    else:
        pairs = zip(published[2:], true[2:], strict=True)
        assert all(abs(p - t - math.pi) < 1e-12 for p, t in pairs)


def test_fault_only_for_listed_vehicles_and_validated() -> None:
    cfg = CFG.model_copy(update={"fault": "frozen_phase", "fault_vehicles": ("3",)})
    assert not cfg.lies
    assert AgentConfig(vehicle="3", connect=("tcp/127.0.0.1:1",), fault="frozen_phase",
                       fault_vehicles=("3",)).lies
    with pytest.raises(ValueError, match="fault"):
        AgentConfig(vehicle="3", connect=("tcp/127.0.0.1:1",), fault="lie")


def test_kv2x_up_validates_the_fault_vehicles_too() -> None:
    """kv2x up offers the agents' fields as its own (derived model): a bad id is refused there,
    before any child starts, not by the child."""
    from pydantic import ValidationError as PydanticError

    from kv2x.up_config import UpConfig

    with pytest.raises(PydanticError, match="vehicle id 'a/b'"):
        UpConfig.from_flat(fault="frozen_phase", fault_vehicles=("a/b",))
    assert UpConfig.from_flat(fault_vehicles=("2",)).agent.fault_vehicles == ("2",)
