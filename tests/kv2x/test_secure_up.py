"""``--zenoh-config`` of the client processes and ``kv2x up --secure`` (mutual TLS + ACL).

The integration test runs ``kv2x up --secure`` (a fresh PKI, the router with the generated mTLS
+ ACL config on ``tls/127.0.0.1:<port picked by binding port 0>``, plant and agents each with
its own certificate; multicast scouting off) through the Python API, checks that clients without
a fleet certificate are refused while it runs, and that the run completes safely with no child
process left.
"""

from __future__ import annotations

import json
import logging
from pathlib import Path
from typing import Any

import cryptography  # noqa: E402,F401 - the [roadside] extra, in [test]: fails loudly if missing
import pytest

from tests.helpers import capture_up_children, pid_alive

NET = "kvsecup"
N_AGENTS = 6
RUN_TIMEOUT_S = 75.0




# --------------------------------------------------------------------------------------------
# --zenoh-config
# --------------------------------------------------------------------------------------------


@pytest.mark.parametrize("module", ["agent.onboard.node", "simulator_bridge.plant_process.node",
                                    "infrastructure.spat.node"])
def test_bad_zenoh_config_exits_2_naming_flag_and_path(
    module: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    import importlib

    main = importlib.import_module(module).main
    extra = ["--vehicle", "0"] if module == "agent.onboard.node" else []
    missing = tmp_path / "missing.json5"
    assert main([*extra, "--zenoh-config", str(missing)]) == 2
    err = capsys.readouterr().err
    assert "--zenoh-config" in err and str(missing) in err
    broken = tmp_path / "broken.json5"
    broken.write_text('{mode: "client", connect: {endpoints: [', encoding="utf-8")
    assert main([*extra, "--zenoh-config", str(broken), "--connect", "tcp/127.0.0.1:7447"]) == 2
    err = capsys.readouterr().err
    assert "--zenoh-config" in err and str(broken) in err
    # neither --connect nor --zenoh-config
    assert main(extra) == 2
    assert "--connect" in capsys.readouterr().err


def test_session_config_starts_from_the_file_and_connect_replaces_endpoints(
    tmp_path: Path,
) -> None:
    from agent.runtime.session import session_config
    from infrastructure.security import pki

    pki.init_pki(tmp_path, 2, network=NET)
    path = str(tmp_path / "vehicle-1.json5")

    def get(conf: Any, key: str) -> Any:
        return json.loads(conf.get_json(key))

    conf = session_config((), path)
    assert get(conf, "connect/endpoints") == ["tls/router:7447"]  # the file's
    assert get(conf, "transport/link/tls/connect_certificate") == str(
        (tmp_path / "vehicle-1.pem").resolve()
    )
    conf = session_config(("tls/127.0.0.1:40001",), path)
    assert get(conf, "connect/endpoints") == ["tls/127.0.0.1:40001"]
    assert get(conf, "mode") == "client"
    assert get(conf, "scouting/multicast/enabled") is False
    assert get(conf, "transport/link/tls/enable_mtls") is True


def test_up_secure_gives_every_process_its_own_identity(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, caplog: pytest.LogCaptureFixture
) -> None:
    """The argv ``kv2x up --secure`` gives its children, captured without starting any."""
    caplog.set_level(logging.INFO, logger="kv2x.up")
    spawned: list[list[str]] = []
    port = 0
    for secure in (False, True):
        endpoint, port, argv = capture_up_children(
            monkeypatch, 3, tmp_path / "up", network=NET, secure=secure,
            **({"port": port} if port else {}),
        )
        assert endpoint == f"{'tls' if secure else 'tcp'}/127.0.0.1:{port}"
        spawned += argv
    assert any("security: insecure (plain TCP)" in r.getMessage() for r in caplog.records)
    assert any("security: mTLS + ACL" in r.getMessage() for r in caplog.records)
    # router, SPaT broadcaster, 3 agents, plant per run
    insecure, secure_cmds = spawned[:6], spawned[6:]
    assert len(secure_cmds) == 6
    assert not any("--zenoh-config" in a or "--config" in a for a in insecure)
    pki_dir = (tmp_path / "up" / "pki").resolve()
    by_module = {}
    for argv in secure_cmds:
        name = argv[argv.index("--vehicle") + 1] if "--vehicle" in argv else argv[2]
        by_module[name] = argv
    router = by_module["infrastructure.roadside.router"]
    assert router[router.index("--config") + 1] == str(pki_dir / "router.json5")
    assert router[router.index("--listen") + 1] == f"tls/127.0.0.1:{port}"
    rconf = json.loads((pki_dir / "router.json5").read_text().split("\n", 1)[1])
    assert rconf["listen"]["endpoints"] == [f"tls/127.0.0.1:{port}"]
    assert rconf["access_control"]["enabled"] is True
    assert rconf["transport"]["link"]["tls"]["enable_mtls"] is True
    plant = by_module["simulator_bridge.plant_process.node"]
    assert plant[plant.index("--zenoh-config") + 1] == str(pki_dir / "plant.json5")
    spat = by_module["infrastructure.spat.node"]
    assert spat[spat.index("--zenoh-config") + 1] == str(pki_dir / "spat.json5")
    assert spat[spat.index("--connect") + 1] == f"tls/127.0.0.1:{port}"
    assert spat[spat.index("--network") + 1] == NET
    assert spat[spat.index("--clock") + 1] == "sim"
    assert (pki_dir / "spat.json5").is_file()
    for v in range(3):
        argv = by_module[str(v)]
        assert argv[argv.index("--zenoh-config") + 1] == str(pki_dir / f"vehicle-{v}.json5")
        assert argv[argv.index("--connect") + 1] == f"tls/127.0.0.1:{port}"


# --------------------------------------------------------------------------------------------
# The whole system over mutual TLS
# --------------------------------------------------------------------------------------------


@pytest.mark.network
@pytest.mark.slow
def test_up_secure_runs_the_fleet_over_mtls_and_acl(
    tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    import zenoh

    from kv2x.up import run_up

    probes: dict[str, Any] = {}
    scouting_off = {"multicast": {"enabled": False}, "gossip": {"enabled": False}}

    def probe(endpoint: str) -> None:
        # While the system starts: no certificate over TLS, and plain TCP, are both refused.
        ca = tmp_path / "run" / "pki" / "ca.pem"
        attempts = {
            "no_cert": {"mode": "client", "connect": {"endpoints": [endpoint]},
                        "scouting": scouting_off,
                        "transport": {"link": {"tls": {"root_ca_certificate": str(ca)}}}},
            "plain_tcp": {"mode": "client",
                          "connect": {"endpoints": [endpoint.replace("tls/", "tcp/")]},
                          "scouting": scouting_off},
        }
        for name, conf in attempts.items():
            try:
                zenoh.open(zenoh.Config.from_json5(json.dumps(conf))).close()
                probes[name] = "opened"
            except zenoh.ZError:
                probes[name] = "refused"

    caplog.set_level(logging.INFO, logger="kv2x.up")
    res = run_up(
        N_AGENTS, tmp_path / "run", network=NET, timeout_s=4 * RUN_TIMEOUT_S, secure=True,
        on_started=probe, trajectories=False,
    )
    s = res.summary
    assert probes == {"no_cert": "refused", "plain_tcp": "refused"}
    assert any("security: mTLS + ACL" in r.getMessage() for r in caplog.records)
    assert s["up"]["security"] == "mTLS + ACL" and s["up"]["secure"] is True
    assert s["up"]["endpoint"].startswith("tls/127.0.0.1:")
    assert s["collisions"] == 0 and s["conflicts"] == 0
    assert s["vehicles_total"] == N_AGENTS
    assert s["vehicles_finished"] == N_AGENTS
    assert s["up"]["agent_reports"] == N_AGENTS
    assert all(p["returncode"] == 0 for p in s["processes"] if p["role"] != "router")
    for vid, rep in s["agents"].items():
        assert rep["exit_reason"] == "left_network", vid
        assert rep["step_errors"] == 0, vid
        assert rep["phase_rx"]["accepted"] > 0, vid
    assert s["lockstep"]["cmd_rx"]["accepted"] > 0
    # the broadcaster, with its own certificate, heard the phases and published SPaT (ACL)
    assert s["up"]["spat"] is True
    spat = s["spat"]
    assert spat["phase_rx"]["accepted"] > 0 and spat["counts"]["normal"] > 0
    assert spat["audit"]["messages"] == spat["sent"] > 0
    assert spat["audit"]["conflicting_green_messages"] == 0
    assert [pid for pid in res.pids if pid_alive(pid)] == []


@pytest.mark.parametrize("secure", [False, True])
def test_up_without_secure_warns_once_that_plain_tcp_is_for_development(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, caplog: pytest.LogCaptureFixture,
    secure: bool,
) -> None:
    """Exactly one WARNING names plain TCP without mTLS as development-only (none with
    ``--secure``)."""
    import kv2x.up as up

    caplog.set_level(logging.INFO)
    capture_up_children(monkeypatch, 2, tmp_path / "up", network=NET, secure=secure)
    notices = [r for r in caplog.records if up.DEV_ONLY_NOTICE in r.getMessage()]
    if secure:
        assert notices == []
    else:
        assert len(notices) == 1
        assert notices[0].levelno == logging.WARNING
        assert notices[0].name == "kv2x.up"
        assert "--secure" in notices[0].getMessage()


SLOTS_AGENTS = 6
"""The first 6 arrivals of paper-safe (grants at every segment entry)."""


@pytest.mark.network
@pytest.mark.slow
def test_secure_up_runs_kuramoto_slots_under_the_acl(tmp_path: Path) -> None:
    """``kv2x up --secure --controller kuramoto-slots``: the plant's grants and the agents'
    requests pass the fleet's ACL (no denial at the router), every agent rides its granted
    crests and the run is the insecure one's (the in-process run's) delay, safe."""
    from agent.scenario.model import PAPER_SAFE
    from kv2x.up import run_up
    from simulator_bridge.plant_process.plant_run import small_scenario
    from simulator_bridge.runs.simulate import run, summarize
    from tests.helpers import GENEROUS_WAITS

    res = run_up(
        SLOTS_AGENTS, tmp_path / "run", network=NET, timeout_s=600.0, secure=True,
        scenario="paper-safe", controller="kuramoto-slots", spat=False, trajectories=False,
        **GENEROUS_WAITS,
    )
    s = res.summary
    assert [pid for pid in res.pids if pid_alive(pid)] == []
    assert s["up"]["security"] == "mTLS + ACL"
    assert s["router"]["acl"]["denied"] == 0, s["router"]["acl"]
    assert s["collisions"] == 0 and s["conflicts"] == 0 and s["headway_violations"] == 0
    assert s["vehicles_finished"] == SLOTS_AGENTS
    assert s["lockstep"]["missed_deadlines"] == 0
    wave = s["slot_reservation"]
    assert wave["admitted"] == SLOTS_AGENTS, wave
    assert wave["wire"]["grants_sent"] > SLOTS_AGENTS and wave["wire"]["grants_unsendable"] == 0
    for vid, rep in s["agents"].items():
        grants = rep["crest_grants"]
        assert grants["taken"] == grants["grants"] > 0, (vid, grants)
        assert grants["hold_steps"] == 0 and grants["missing"] == 0, (vid, grants)
    scenario, dem = small_scenario(SLOTS_AGENTS, scenario=PAPER_SAFE)
    want = summarize(run(scenario, "kuramoto-slots", demand=dem, record=False))
    assert s["delay_s_per_km_mean"] == pytest.approx(want["delay_s_per_km_mean"], rel=1e-6)
