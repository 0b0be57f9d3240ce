"""The agent's control step (agent/onboard/control.py) applies the bundled run's safety
supervisor."""

from __future__ import annotations

from agent import wire
from agent.onboard.control import AgentRun
from agent.runtime.process_config import AgentConfig
from agent.scenario.model import PAPER, Scenario

CFG = AgentConfig(vehicle="0", connect=("tcp/127.0.0.1:1",), network="n")


def _closing_in(scenario: Scenario) -> tuple[float, AgentRun]:
    """One step at 10 m/s towards a stopped leader 10 m ahead (front to front)."""
    run = AgentRun(CFG, scenario)
    st = wire.StateMsg(
        sender_id="plant0", epoch=1, seq=0, stamp_ns=1, vehicle_id="0", step=0, t_s=0.0,
        segment_id=run.dsg.network.segments[0].id, s_m=-150.0, speed_mps=10.0, accel_mps2=0.0,
        leader_id="1", leader_gap_m=6.0, leader_speed_mps=0.0, leader_s_m=-140.0,
        leader_accel_mps2=0.0, entered_network=True, entered_segment=True,
    )
    _phase, cmd = run.on_state(st)
    return cmd.jerk_mps3, run


def test_agent_brakes_as_the_supervisor_demands() -> None:
    jerk, run = _closing_in(PAPER)
    off = PAPER.model_copy(
        update={"supervisor": PAPER.supervisor.model_copy(update={"enabled": False})}
    )
    jerk_off, run_off = _closing_in(off)
    # the tracker alone brakes at its comfort bound; the stopping invariant needs an emergency
    # application (the distance to the stopped leader is below the emergency stop distance)
    assert jerk_off == PAPER.tracker.jerk_min_mps3
    assert jerk == -PAPER.supervisor.emergency_jerk_mps3
    assert run.report()["supervisor"]["interventions"] == 1
    assert run_off.report()["supervisor"] is None


def test_barrier_counts_down_as_the_peers_phases_come_in() -> None:
    run = AgentRun(CFG, PAPER)
    seg = run.dsg.network.segments[0].id
    st = wire.StateMsg(
        sender_id="plant0", epoch=1, seq=0, stamp_ns=1, vehicle_id="0", step=3, t_s=0.3,
        segment_id=seg, s_m=-150.0, speed_mps=10.0, accel_mps2=0.0, entered_network=True,
        entered_segment=True, active_ids=("0", "1", "2"),
    )
    run.begin_step(st)
    assert run.barrier_wanted(st) == 2 and not run.barrier_complete(st)
    for n, vid in enumerate(("2", "1")):
        peer = wire.PhaseMsg(
            sender_id=vid, epoch=1, seq=0, stamp_ns=300_000_000, vehicle_id=vid,
            intersection_id="I01", segment_id=seg, phase_rad=1.0, phase_unwrapped_rad=1.0,
            omega_rad_s=0.5, speed_mps=10.0, s_m=-100.0, step=3,
        )
        run.take_phases([(wire.key_for("n", peer), wire.encode(peer))], 300_000_000)
        assert run.barrier_wanted(st) == 1 - n
        assert run.barrier_complete(st) == (n == 1)
        assert run.barrier_complete(st) == (not run.barrier_missing(st))


def test_a_plant_driven_vehicle_takes_its_phase_from_its_position() -> None:
    """Out of its states' barrier list (the plant's orphan: the plant drives the vehicle) the
    agent still runs its steps, but its phase is the vehicle's position's (as on entering a
    segment), so its beacons stay true to the vehicle; on the first state back in the barrier
    once more, and from then on the controller's again. Off its slot, it yields to every
    crossing peer at that segment's box."""
    import numpy as np

    from agent.coordination.phase import position_to_phase

    run = AgentRun(CFG, PAPER)
    seg = run.dsg.network.segments[0]
    off, lam = float(run.dsg.offsets_rad[0]), float(run.dsg.wavelengths_m[0])

    def step(k: int, s_m: float, inside: bool) -> tuple[float, float]:
        st = wire.StateMsg(
            sender_id="plant0", epoch=1, seq=k, stamp_ns=round(k * 1e8), vehicle_id="0",
            step=k, t_s=k * 0.1, segment_id=seg.id, s_m=s_m, speed_mps=0.0 if k > 5 else 10.0,
            accel_mps2=0.0, entered_network=k == 0, entered_segment=k == 0,
            active_ids=("0", "1") if inside else ("1",),
        )
        phase, _cmd = run.on_state(st)
        assert phase is not None
        return phase.phase_rad, float(position_to_phase(np.array([s_m]), off, lam)[0]) % (
            2 * np.pi)

    for k in range(6):
        step(k, -150.0 + k, True)
    theta, at_s = step(6, -140.0, True)  # the controller's phase, not the position's
    assert abs(theta - at_s) > 0.05
    for k in (7, 8, 9):  # plant-driven, standing
        theta, at_s = step(k, -140.0, False)
        assert theta == at_s
    theta, at_s = step(10, -140.0, True)  # back: once more from the position
    assert theta == at_s
    theta, at_s = step(11, -140.0, True)  # the controller's again (it moved on at omega)
    assert abs(theta - at_s) > 0.05
    assert run.report()["plant_driven"] == {"steps": 3, "rejoins": 1}
    # braked by the plant, it is off its slot on the segment: it yields at the segment's box
    assert run.px.disrupted_seg == seg.id and run.report()["proxy"]["disrupted_segments"] == 1
