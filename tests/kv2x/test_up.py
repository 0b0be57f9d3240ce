"""``kv2x up`` with the SPaT broadcaster: the children it starts, its exit status, and the whole
system over Zenoh with a test subscriber that checks every SPaT message it receives.

The integration test runs ``kv2x up`` (router, SPaT broadcaster, plant node, 12 agent OS
processes) on 127.0.0.1 with a port picked by binding port 0 and multicast scouting off. A
subscriber in the test process decodes every SPaT message published during the run and checks
it against the conflict relation of the network design (two approaches of one intersection
whose movements cross), independently of the broadcaster's own check; no child survives.
"""

from __future__ import annotations

import json
import math
import threading
from pathlib import Path
from typing import Any

import msgspec
import pytest

from agent import wire
from agent.design.network_design import design
from agent.scenario.model import PAPER
from agent.wire.spat_model import TIME_MARK_UNKNOWN, MovementPhaseState
from infrastructure.spat import node as sn
from infrastructure.spat import plan as sp
from tests.helpers import capture_up_children, close_zenoh_objects, pid_alive

NET = "kvupspat"
N_AGENTS = 8
RUN_TIMEOUT_S = 120.0
GREEN_STATES = frozenset(
    {
        MovementPhaseState.PERMISSIVE_MOVEMENT_ALLOWED,
        MovementPhaseState.PROTECTED_MOVEMENT_ALLOWED,
    }
)
"""Permissive or protected green: two conflicting approaches must never share one."""
SPAT_REGISTRY = wire.Registry(
    {k: b for k in wire.REGISTRY.kinds() if (b := wire.REGISTRY.get(k)) is not None}
)
"""The default bindings plus SPaT; the default registry of this process is left alone."""
sn.register_wire_model(SPAT_REGISTRY)




def _conflicts_from_design() -> dict[str, set[frozenset[str]]]:
    """Per intersection id, the pairs of approach segment ids whose movements cross.

    Read from the network itself (the movements' source segments), not from the broadcaster's
    signal groups: every movement enters the box from its approach, and in this grid of one-way
    roads the movements of two different approaches meet at the collision point."""
    net = design(PAPER).network
    out: dict[str, set[frozenset[str]]] = {}
    for inter in net.intersections:
        approaches = sorted(
            {net.segments[net.movements[m].from_segment].id for m in inter.movements}
        )
        assert len(approaches) == 2, inter.id
        out[inter.id] = {
            frozenset((a, b)) for i, a in enumerate(approaches) for b in approaches[i + 1 :]
        }
    return out


def _green_intervals(events: Any, now_tenths: int) -> list[tuple[float, float]]:
    """Announced green ``[from, to)`` of one signal group [0.1 s after the message time]:
    each event runs from the previous event's likely end (the first from now) to its own
    likely end (``minEndTime`` if no likely time; unknown: forever)."""
    out = []
    start = 0.0
    for ev in events:
        t = ev.timing
        mark = None if t is None else (t.likely_time if t.likely_time is not None
                                       else t.min_end_time)
        if mark is None or mark == TIME_MARK_UNKNOWN:
            end = math.inf
        else:
            end = float((mark - now_tenths + 18000) % 36000 - 18000)
        if ev.event_state in GREEN_STATES:
            out.append((start, end))
        if math.isinf(end):
            break
        start = end
    return out


def _check_message(msg: sn.SpatWireMsg, conflicts: dict[str, set[frozenset[str]]]) -> int:
    """Assert no two conflicting approaches are green at once (now or announced); return the
    number of groups green now."""
    (ist,) = msg.spat.intersections
    assert ist.name == msg.intersection_id
    by_approach = {ms.movement_name: ms for ms in ist.states}
    assert set().union(*conflicts[msg.intersection_id]) <= set(by_approach), msg
    green_now = [a for a, ms in by_approach.items()
                 if ms.state_time_speed[0].event_state in GREEN_STATES]
    if msg.failsafe:
        assert green_now == [], msg
        assert {e.event_state for ms in ist.states for e in ms.state_time_speed} == {
            MovementPhaseState.STOP_THEN_PROCEED
        }, msg
        return 0
    moy = ist.moy if ist.moy is not None else msg.spat.moy
    assert moy is not None and ist.time_stamp is not None, msg
    now_tenths = (moy % 60) * 600 + ist.time_stamp // 100
    for pair in conflicts[msg.intersection_id]:
        a, b = sorted(pair)
        assert not (a in green_now and b in green_now), (a, b, msg)
        for a0, a1 in _green_intervals(by_approach[a].state_time_speed, now_tenths):
            for b0, b1 in _green_intervals(by_approach[b].state_time_speed, now_tenths):
                assert max(a0, b0) >= min(a1, b1), (a, b, (a0, a1), (b0, b1), msg)
    return len(green_now)


class _Recorder:
    """Every SPaT sample of the network, as received (the callback only appends)."""

    def __init__(self) -> None:
        self.lock = threading.Lock()
        self.samples: list[tuple[str, bytes]] = []

    def __call__(self, sample: Any) -> None:
        with self.lock:
            self.samples.append((str(sample.key_expr), sample.payload.to_bytes()))


@pytest.mark.network
@pytest.mark.slow
def test_up_spat_never_greens_two_conflicting_movements(tmp_path: Path) -> None:
    from agent.runtime.zenoh_io import ZenohNode, make_config
    from kv2x.up import run_up, spat_problem

    rec = _Recorder()
    nodes: list[Any] = []
    listening: dict[str, bool] = {}

    def listen(endpoint: str) -> None:
        node = ZenohNode(make_config("client", connect=[endpoint]))
        nodes.append(node)
        nodes.append(node.session.declare_subscriber(f"kv2x/{NET}/spat/*", rec))
        presence = node.presence(wire.alive_subscription(NET, "spat"))
        listening["spat_alive"] = presence.wait_until(lambda keys: len(keys) >= 1, timeout_s=60)

    try:
        res = run_up(N_AGENTS, tmp_path / "run", network=NET, timeout_s=RUN_TIMEOUT_S,
                     on_started=listen, trajectories=False)
    finally:
        close_zenoh_objects(nodes)
    s = res.summary
    assert listening == {"spat_alive": True}
    assert s["collisions"] == 0 and s["conflicts"] == 0
    assert s["vehicles_finished"] == N_AGENTS
    assert [p["returncode"] for p in s["processes"] if p["role"] == "spat"] == [0]
    assert [p for p in res.pids if pid_alive(p)] == []

    # the broadcaster's report, in summary.json
    assert json.loads((tmp_path / "run" / "summary.json").read_text())["spat"] == s["spat"]
    rep = s["spat"]
    audit = rep["audit"]
    assert spat_problem(rep) is None
    assert audit["conflicting_green_messages"] == 0 and audit["undecodable"] == 0
    assert audit["messages"] == rep["sent"] == audit["normal"] + audit["all_red_flash"]
    assert audit["all_red_flash"] == rep["counts"]["failsafe"] >= 1  # before the first phase
    assert rep["counts"]["feed_recovered"] >= 1
    assert rep["counts"]["refused"] == 0 and rep["clock"] == "sim"
    conflicts = _conflicts_from_design()
    assert set(audit["per_intersection"]) == set(conflicts)
    assert all(c["normal"] > 0 for c in audit["per_intersection"].values())

    # every message the test received, decoded and checked independently
    with rec.lock:
        samples = list(rec.samples)
    received: dict[str, list[int]] = {iid: [] for iid in conflicts}
    green_now = 0
    for key, payload in samples:
        msg = wire.decode(key, payload, registry=SPAT_REGISTRY)
        assert isinstance(msg, sn.SpatWireMsg)
        assert key == wire.spat_key(NET, msg.intersection_id)
        received[msg.intersection_id].append(msg.seq)
        green_now += _check_message(msg, conflicts)
    assert green_now > 0  # the check saw real greens, not only red and flashing red
    for iid, seqs in received.items():
        sent = audit["per_intersection"][iid]["messages"]
        assert seqs == sorted(set(seqs)), iid
        assert 0 < len(seqs) <= sent and seqs[-1] < sent, iid
    n_rx, n_sent = sum(map(len, received.values())), audit["messages"]
    print(f"kv2x up {N_AGENTS} vehicles: SPaT sent {n_sent}, received and checked {n_rx}, "
          f"all-red flash {audit['all_red_flash']}, conflicting greens 0")
    assert n_rx >= 0.8 * n_sent  # the subscriber joined before the feed started


# --------------------------------------------------------------------------------------------
# Without processes
# --------------------------------------------------------------------------------------------


def _normal_messages() -> list[sn.SpatWireMsg]:
    dsg = design(PAPER)
    bc = sn.SpatBroadcaster(
        sp.signal_specs(dsg), sp.timing_params(dsg, PAPER, sp.SpatNodeConfig()),
        feed_timeout_ns=500_000_000,
    )
    now_ns = 1_700_000_000 * 10**9
    phase = wire.PhaseMsg(
        sender_id="0", epoch=1, seq=0, stamp_ns=now_ns, vehicle_id="0", intersection_id="I00",
        segment_id="H0-0", phase_rad=0.3, omega_rad_s=dsg.omega_rad_s, speed_mps=10.0, s_m=-50.0,
    )
    key = wire.phase_key(NET, "I00", "0")
    assert bc.take_phases([(key, wire.encode(phase))], now_ns) == 1
    out = bc.tick(now_ns)
    assert not any(m.failsafe for m in out)
    return out


def _forge(msg: sn.SpatWireMsg, approach: str, state_of: Any) -> sn.SpatWireMsg:
    """``msg`` with the events of ``approach``'s group re-stated by ``state_of(i, state)``."""
    (ist,) = msg.spat.intersections
    states = tuple(
        ms if ms.movement_name != approach else ms.model_copy(update={
            "state_time_speed": tuple(
                e.model_copy(update={"event_state": state_of(i, e.event_state)})
                for i, e in enumerate(ms.state_time_speed)
            )
        })
        for ms in ist.states
    )
    forged = ist.model_copy(update={"states": states})
    spat = msg.spat.model_copy(update={"intersections": (forged,)})
    return msgspec.structs.replace(msg, spat=spat)


def test_independent_check_accepts_the_broadcaster_and_catches_forged_greens() -> None:
    conflicts = _conflicts_from_design()
    msgs = _normal_messages()
    assert sum(_check_message(m, conflicts) for m in msgs) > 0
    msg = msgs[0]
    a, b = sorted(next(iter(conflicts[msg.intersection_id])))
    green = MovementPhaseState.PROTECTED_MOVEMENT_ALLOWED
    permissive = MovementPhaseState.PERMISSIVE_MOVEMENT_ALLOWED
    both_now = _forge(_forge(msg, a, lambda i, st: green if i == 0 else st),
                      b, lambda i, st: permissive if i == 0 else st)
    with pytest.raises(AssertionError):
        _check_message(both_now, conflicts)
    # green now only on the one that was green, but the other announces green for every
    # later event: overlaps the first one's next green
    (ist,) = msg.spat.intersections
    now = {ms.movement_name: ms.state_time_speed[0].event_state for ms in ist.states}
    red = a if now[a] not in GREEN_STATES else b
    later = _forge(msg, red, lambda i, st: st if i == 0 else green)
    with pytest.raises(AssertionError):
        _check_message(later, conflicts)


def _captured_argv(tmp_path: Path, monkeypatch: pytest.MonkeyPatch, **kw: Any) -> list[list[str]]:
    """The argv ``run_up`` gives its children, captured without starting any process."""
    return capture_up_children(monkeypatch, 2, tmp_path / "up", network=NET, **kw)[2]


def test_up_starts_spat_on_the_router_with_sim_clock_unless_no_spat(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    from kv2x.up import build_parser, up_config

    argv = _captured_argv(tmp_path, monkeypatch)
    modules = [a[2] for a in argv]
    assert modules == [
        "infrastructure.roadside.router", "infrastructure.spat.node", "agent.onboard.node",
        "agent.onboard.node", "simulator_bridge.plant_process.node",
    ]
    router, spat = argv[0], argv[1]
    endpoint = router[router.index("--listen") + 1]
    assert spat[spat.index("--connect") + 1] == endpoint
    assert spat[spat.index("--network") + 1] == NET
    assert spat[spat.index("--clock") + 1] == "sim"
    assert spat[spat.index("--report") + 1] == str(tmp_path / "up" / "spat.json")
    # the argv parses with the broadcaster's own CLI
    args = sn.build_parser().parse_args(spat[3:])
    assert args.clock == "sim" and args.network == NET
    assert "--wait-spat" in argv[-1]  # the plant starts once the broadcaster listens
    off = _captured_argv(tmp_path, monkeypatch, spat=False)
    assert "infrastructure.spat.node" not in [a[2] for a in off] and len(off) == 4
    assert "--wait-spat" not in off[-1]
    assert up_config(build_parser().parse_args([])).spat is True
    assert up_config(build_parser().parse_args(["--no-spat"])).spat is False


def _report(conflicting: int, undecodable: int = 0) -> dict[str, Any]:
    return {"audit": {"conflicting_green_messages": conflicting, "undecodable": undecodable,
                      "first_conflict": "I00 seq 3: groups 1 and 2" if conflicting else None,
                      "messages": 10, "normal": 9, "all_red_flash": 1,
                      "per_intersection": {"I00": {}}}}


def test_up_exits_1_naming_the_count_when_spat_sent_conflicting_greens(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    import kv2x.up as up

    reports: list[dict[str, Any] | None] = []

    def fake_run_up(*args: Any, **kw: Any) -> up.UpResult:
        summary = {"vehicles_finished": 2, "vehicles_total": 2, "collisions": 0,
                   "conflicts": 0, "missed_deadlines": 0, "spat": reports[-1],
                   "up": {"security": up.SECURITY_INSECURE, "wall_s": 1.0}}
        return up.UpResult(summary, [], tmp_path)

    monkeypatch.setattr(up, "run_up", fake_run_up)
    reports.append(_report(0))
    assert up.main(["--vehicles", "2"]) == 0
    assert "conflicting greens 0" in capsys.readouterr().out
    reports.append(_report(2))
    assert up.main(["--vehicles", "2"]) == 1
    err = capsys.readouterr().err
    assert "conflicting_green_messages=2 (limit 0)" in err and "I00 seq 3" in err
    reports.append(_report(0, undecodable=1))
    assert up.main(["--vehicles", "2"]) == 1
    assert "undecodable=1" in capsys.readouterr().err
    reports.append(None)
    assert up.main(["--vehicles", "2"]) == 1
    assert "no report" in capsys.readouterr().err
    assert up.main(["--vehicles", "2", "--no-spat"]) == 0  # not run: nothing to check


def test_up_settings_layer_flags_over_env_over_file(tmp_path: Path) -> None:
    """``kv2x up`` resolves its own settings as the children do: flags > ``KV2X_UP_*`` >
    the settings file (``--config-file`` or ``KV2X_UP_CONFIG_FILE``) > defaults."""
    from agent.runtime.process_config import ConfigError
    from kv2x.up import build_parser, up_config
    from kv2x.up_config import UpConfig

    cfg_file = tmp_path / "up.toml"
    cfg_file.write_text("[up]\nvehicles = 7\nlatency_ms = 20.0\nspat = false\n")
    p = build_parser()
    c = up_config(p.parse_args(["--config-file", str(cfg_file)]), {})
    assert (c.vehicles, c.settings("agent")["latency_ms"], c.spat) == (7, 20.0, False)
    env = {"KV2X_UP_VEHICLES": "5", "KV2X_UP_LATENCY_MS": "30", "KV2X_UP_CONFIG_FILE":
           str(cfg_file)}
    c = up_config(p.parse_args([]), env)
    assert (c.vehicles, c.settings("agent")["latency_ms"], c.spat) == (5, 30.0, False)
    c = up_config(p.parse_args(["--vehicles", "3", "--spat"]), env)
    assert (c.vehicles, c.spat) == (3, True)
    defaults = up_config(p.parse_args([]), {})
    assert defaults.vehicles == UpConfig().vehicles
    with pytest.raises(ConfigError, match=r"env KV2X_UP_LATENCY_MS='nan'.*finite"):
        up_config(p.parse_args([]), {"KV2X_UP_LATENCY_MS": "nan"})
    bad = tmp_path / "bad.toml"
    bad.write_text("vehicle = 3\n")
    with pytest.raises(ConfigError, match=r"'vehicle' \(file .*bad.toml\): kv2x up has no"):
        up_config(p.parse_args(["--config-file", str(bad)]), {})


def test_kuramoto_slots_with_secure_needs_the_plant_identitys_manager_id(tmp_path: Path) -> None:
    """Under the fleet's ACL the plant sends slot grants only as manager ``plant`` (its
    identity's name): another ``--plant-id`` is refused before any child starts, naming why;
    the default passes the checks, with or without ``--secure``."""
    from agent.runtime.process_config import ConfigError
    from kv2x.up import UpConfig, UpError, check_up, method_problem, run_up

    with pytest.raises(UpError, match="--plant-id='rsu-7'"):
        run_up(2, tmp_path / "run", secure=True, controller="kuramoto-slots", plant_id="rsu-7")
    assert not (tmp_path / "run").exists()
    cfg = UpConfig.from_flat(vehicles=2, out=tmp_path / "run", secure=True,
                             controller="kuramoto-slots", plant_id="rsu-7")
    with pytest.raises(ConfigError, match="controller"):
        check_up(cfg)
    for secure in (False, True):
        ok = UpConfig.from_flat(vehicles=2, out=tmp_path / "run", secure=secure,
                                controller="kuramoto-slots")
        assert method_problem(ok) is None
        check_up(ok)
    # without the slot scheduler another plant id is fine under the ACL too
    assert method_problem(UpConfig.from_flat(vehicles=2, out=tmp_path / "run", secure=True,
                                             plant_id="rsu-7")) is None


def test_up_refuses_the_papers_method_over_capacity_before_any_child_starts(
    tmp_path: Path,
) -> None:
    """Every agent would refuse ``kuramoto`` over capacity at start; ``kv2x up`` says so first,
    naming the flag and the reason, and starts nothing; ``kuramoto-slots`` passes the check."""
    import json

    from agent.runtime.process_config import ConfigError
    from kv2x.up import UpConfig, check_up, method_problem

    scen = tmp_path / "busy.json"
    scen.write_text(json.dumps({"design": {"target_gap_s": 1.0},
                                "demand": {"rate_veh_h": 1000, "duration_s": 20.0}}))
    cfg = UpConfig.from_flat(vehicles=2, out=tmp_path / "run", scenario=str(scen))
    with pytest.raises(ConfigError, match="kuramoto is refused over capacity"):
        check_up(cfg)
    assert not (tmp_path / "run").exists()
    slots = UpConfig.from_flat(vehicles=2, out=tmp_path / "run", scenario=str(scen),
                               controller="kuramoto-slots")
    assert method_problem(slots) is None
    assert method_problem(UpConfig.from_flat(vehicles=2, out=tmp_path / "run")) is None
