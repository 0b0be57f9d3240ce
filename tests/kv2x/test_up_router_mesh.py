"""``kv2x up --routers 3``: three roadside routers meshed, every client given every endpoint
(its own router first), on plain TCP and with mutual TLS + ACL. One router is killed mid-run and
not restarted: the clients it served (the plant among them) fail over to the others, the
lockstep goes on, the SPaT stream continues and the run completes with zero collisions and
conflicts."""

from __future__ import annotations

import os
import signal
import socket
import threading
import time
from pathlib import Path
from typing import Any

import pytest

from agent import wire
from kv2x.up_children import child_configs, preferred, router_names
from kv2x.up_config import UpConfig
from tests.helpers import pid_alive

NET = "kvmesh"
N_AGENTS = 8
KILL_AT_STEP = 120
AFTER_KILL_STEPS = 60
"""The plant's steps that must follow the kill (seen through a surviving router)."""


def _free_run(lo: int, hi: int, n: int) -> int:
    """The first port ``p`` of ``lo..hi`` with ``p .. p+n-1`` all free on 127.0.0.1."""
    for base in range(lo, hi - n + 2):
        socks = []
        try:
            for p in range(base, base + n):
                s = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
                socks.append(s)
                s.bind(("127.0.0.1", p))
            return base
        except OSError:
            continue
        finally:
            for s in socks:
                s.close()
    raise RuntimeError(f"no {n} consecutive free ports in {lo}..{hi}")


def test_mesh_configs_every_router_connects_to_the_others_clients_prefer_their_own() -> None:
    cfg = UpConfig.from_flat(vehicles=5, routers=3)
    eps = ["tcp/127.0.0.1:1001", "tcp/127.0.0.1:1002", "tcp/127.0.0.1:1003"]
    configs = child_configs(cfg, eps, Path("/tmp/unused"))
    assert router_names(3) == ["router-a", "router-b", "router-c"]
    assert router_names(1) == ["router"]
    for name, ep in zip(router_names(3), eps, strict=True):
        r = configs[name]
        assert r.listen == (ep,)  # type: ignore[union-attr]
        assert set(r.connect) == set(eps) - {ep}
    for i in range(5):
        c = configs[f"agent-{i}"].connect
        assert c[0] == eps[i % 3] and sorted(c) == sorted(eps)
    assert configs["plant"].connect == tuple(eps)
    assert preferred(eps, 4) == (eps[1], eps[2], eps[0])
    # one router: the single endpoint everywhere, as before
    one = child_configs(UpConfig.from_flat(vehicles=2), "tcp/127.0.0.1:9", Path("/tmp/unused"))
    assert one["router"].listen == ("tcp/127.0.0.1:9",) and one["router"].connect == ()
    assert one["agent-1"].connect == ("tcp/127.0.0.1:9",)


def test_mesh_refuses_ports_past_the_range() -> None:
    with pytest.raises(ValueError, match="65536 > 65535"):
        UpConfig.from_flat(vehicles=2, routers=3, port=65534)


def test_secure_mesh_routers_link_with_the_rsu_certificate(tmp_path: Path) -> None:
    """Each router of a secure mesh listens on its own endpoint and connects to the others with
    the rsu certificate; only then does its ACL carry the rsu mesh rule (a single router's ACL
    keeps the rsu identity to its aggregator keys)."""
    import json

    from infrastructure.security import acl
    from kv2x.up_children import make_pki

    eps = ["tls/127.0.0.1:1001", "tls/127.0.0.1:1002", "tls/127.0.0.1:1003"]
    conf_of = make_pki(tmp_path / "pki", 2, NET, eps)
    for name, ep in zip(router_names(3), eps, strict=True):
        conf = json.loads(conf_of(name).read_text().split("\n", 1)[1])
        assert conf["listen"]["endpoints"] == [ep]
        assert sorted(conf["connect"]["endpoints"]) == sorted(set(eps) - {ep})
        tls = conf["transport"]["link"]["tls"]
        assert tls["connect_certificate"].endswith("rsu.pem")
        assert tls["listen_certificate"].endswith("rsu.pem")
        ids = {r["id"] for r in conf["access_control"]["rules"]}
        assert "rsu:mesh" in ids
    fleet = acl.load_fleet(tmp_path / "pki")
    single = acl.router_config(fleet, tmp_path / "pki", listen=eps[:1])
    assert "rsu:mesh" not in {r["id"] for r in single["access_control"]["rules"]}
    assert "connect" not in single


@pytest.mark.network
@pytest.mark.slow
@pytest.mark.parametrize("secure", [False, True], ids=["tcp", "mtls-acl"])
def test_mesh_survives_a_router_killed_mid_run(tmp_path: Path, secure: bool) -> None:
    import json

    import zenoh

    from agent.runtime.zenoh_config import make_config
    from agent.runtime.zenoh_io import ZenohNode
    from infrastructure.security import acl
    from kv2x.up import run_up

    base = _free_run(28400, 28999, 3)
    survivor = f"{'tls' if secure else 'tcp'}/127.0.0.1:{base + 2}"  # router-c: never killed

    def watcher_config() -> zenoh.Config:
        if not secure:
            return make_config("client", connect=[survivor])
        # the test watches with the roadside identity (the mesh rule lets it see every key)
        pki_dir = tmp_path / "run" / "pki"
        conf = acl.client_config(acl.load_fleet(pki_dir), "rsu", pki_dir, connect=[survivor])
        return make_config("client", connect=[survivor],
                           base=zenoh.Config.from_json5(json.dumps(conf)))
    pids: dict[str, int] = {}
    killed = threading.Event()
    info: dict[str, Any] = {"spat_after": 0, "step_after": -1}

    def watch_and_kill(endpoint: str) -> None:
        big = wire.MAX_INT64 // 2
        filt = wire.ReceiveFilter(max_age_ns=big, max_skew_ns=big)
        with ZenohNode(watcher_config()) as node:
            states = node.inbox(f"kv2x/{NET}/state/*")
            spat = node.inbox(f"kv2x/{NET}/spat/*", keep_all=True)
            step = -1
            # (the plant steps once every agent is up: under load that can take a while)
            deadline = time.monotonic() + 180.0
            while time.monotonic() < deadline:
                if not states.wait_for_arrival(1.0):
                    continue
                for item in states.drain():
                    m = filt.accept(item.key_expr, item.payload, 0)
                    if isinstance(m, wire.StateMsg) and m.step is not None:
                        step = max(step, m.step)
                if not killed.is_set() and step >= KILL_AT_STEP:
                    info["kill_step"] = step
                    os.kill(pids["router-a"], signal.SIGKILL)  # the plant's own router
                    spat.drain()
                    killed.set()
                elif killed.is_set():
                    info["spat_after"] += len(spat.drain())
                    info["step_after"] = step
                    if step >= info["kill_step"] + AFTER_KILL_STEPS and info["spat_after"]:
                        break

    res = run_up(
        N_AGENTS, tmp_path / "run", network=NET, timeout_s=240.0, trajectories=False,
        routers=3, port=base, restart_router=False, secure=secure,
        on_children=pids.update, on_started=watch_and_kill,
    )
    s = res.summary
    assert killed.is_set(), info
    assert [r["name"] for r in s["up"]["routers"]] == ["router-a", "router-b", "router-c"]
    assert s["up"]["router_restarts"] == 0 and s["up"]["secure"] is secure
    by_name = {p["name"]: p for p in s["processes"]}
    assert by_name["router-a"]["returncode"] == -signal.SIGKILL
    # the lockstep and the SPaT stream went on through the surviving routers
    assert info["step_after"] >= info["kill_step"] + AFTER_KILL_STEPS, info
    assert info["spat_after"] > 0, info
    assert s["complete"] is True
    assert s["collisions"] == 0 and s["conflicts"] == 0
    assert s["vehicles_finished"] == N_AGENTS
    assert all(rep["exit_reason"] == "left_network" for rep in s["agents"].values())
    assert [p for p in res.pids if pid_alive(p)] == []
