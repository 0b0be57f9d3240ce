"""PKI and router ACL; mutual TLS and the ACL against a real router process.

Integration tests start ``python -m infrastructure.roadside.router --config <generated>.json5`` on
127.0.0.1 (port picked by binding port 0, multicast scouting off), wait for its "listening" log
line (an event, with a timeout), open client sessions in this process and stop the router at
the end (its exit code is checked).
"""

from __future__ import annotations

import json
import os
import stat
import subprocess
import sys
import threading
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from agent import wire
from infrastructure.security import acl, pki
from tests.helpers import free_port

NET = "kvsec"
FLEET = 3
ROOT = Path(__file__).resolve().parents[3]
TIMEOUT_S = 10.0



@pytest.fixture(scope="module")
def pki_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    d = tmp_path_factory.mktemp("pki")
    pki.init_pki(d, FLEET, network=NET)
    return d


# --------------------------------------------------------------------------------------------
# PKI
# --------------------------------------------------------------------------------------------


def _load_cert(path: Path) -> Any:
    from cryptography import x509

    return x509.load_pem_x509_certificate(path.read_bytes())


def test_pki_init_writes_ca_and_one_certificate_per_identity(pki_dir: Path) -> None:
    from cryptography import x509
    from cryptography.x509.oid import ExtendedKeyUsageOID, NameOID

    fleet = pki.load_fleet(pki_dir)
    assert fleet.network == NET
    names = [i.name for i in fleet.identities]
    assert names == ["rsu", "plant", "spat"] + [f"vehicle-{v}" for v in range(FLEET)]
    ca = _load_cert(pki_dir / "ca.pem")
    assert ca.extensions.get_extension_for_class(x509.BasicConstraints).value.ca
    for ident in fleet.identities:
        cert = _load_cert(pki_dir / ident.cert_file)
        cn = cert.subject.get_attributes_for_oid(NameOID.COMMON_NAME)[0].value
        assert cn == ident.name
        cert.verify_directly_issued_by(ca)
        eku = cert.extensions.get_extension_for_class(x509.ExtendedKeyUsage).value
        assert {ExtendedKeyUsageOID.SERVER_AUTH, ExtendedKeyUsageOID.CLIENT_AUTH} <= set(eku)
        key_mode = stat.S_IMODE((pki_dir / ident.key_file).stat().st_mode)
        assert key_mode == 0o600, ident.name
        assert (ident.role is pki.Role.RSU) == (not (pki_dir / f"{ident.name}.json5").exists())
    assert stat.S_IMODE((pki_dir / "ca-key.pem").stat().st_mode) == 0o600
    san = _load_cert(pki_dir / "rsu.pem").extensions.get_extension_for_class(
        x509.SubjectAlternativeName
    ).value
    assert {"router", "localhost"} <= set(san.get_values_for_type(x509.DNSName))
    # never overwrite a CA by accident
    with pytest.raises(pki.PkiError, match="--force"):
        pki.init_pki(pki_dir, FLEET, network=NET)


def test_pki_cli(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    import argparse

    root = argparse.ArgumentParser(prog="kv2x")
    sub = root.add_subparsers(dest="command")
    pki.register(sub)
    acl.register(sub)
    args = root.parse_args(["pki", "init", str(tmp_path / "p"), "--fleet", "2",
                            "--router-host", "rsu.example", "--mount-dir", "/pki"])
    assert args.func(args) == 0
    conf = json.loads((tmp_path / "p" / "vehicle-1.json5").read_text().split("\n", 1)[1])
    assert conf["connect"]["endpoints"] == ["tls/rsu.example:7447"]
    assert conf["transport"]["link"]["tls"]["connect_certificate"] == "/pki/vehicle-1.pem"
    assert args.func(args) == 2  # exists, no --force
    assert "--force" in capsys.readouterr().err
    args = root.parse_args(["acl", str(tmp_path / "p"), "--out", str(tmp_path / "acl.json5")])
    assert args.func(args) == 0
    import zenoh

    conf = zenoh.Config.from_file(str(tmp_path / "acl.json5"))
    assert json.loads(conf.get_json("access_control/enabled")) is True
    assert pki.main(["init", str(tmp_path / "bad"), "--fleet", "-1"]) == 2


# --------------------------------------------------------------------------------------------
# ACL generation
# --------------------------------------------------------------------------------------------


def _allowed(conf: dict[str, Any], name: str, message: str, flow: str, key: str) -> bool:
    """Would the ACL allow ``message`` on ``key`` for subject ``name`` (rule includes key)?"""
    import zenoh

    rules = {r["id"]: r for r in conf["rules"]}
    (policy,) = [p for p in conf["policies"] if name in p["subjects"]]
    target = zenoh.KeyExpr(key)
    for rid in policy["rules"]:
        r = rules[rid]
        if message in r["messages"] and flow in r["flows"]:
            if any(zenoh.KeyExpr(k).includes(target) for k in r["key_exprs"]):
                return True
    return False


def test_acl_vehicles_put_only_their_own_keys() -> None:
    fleet = pki.make_fleet(4, NET)
    conf = acl.access_control(fleet)
    assert conf["default_permission"] == "deny"
    for v in range(4):
        me = pki.vehicle_name(str(v))
        for w in range(4):
            mine = v == w
            for key in (wire.phase_key(NET, "I11", str(w)), wire.cmd_key(NET, str(w))):
                assert _allowed(conf, me, "put", "ingress", key) is mine, (me, key)
            assert _allowed(conf, me, "put", "egress", wire.state_key(NET, str(w))) is mine
            assert _allowed(conf, me, "liveliness_token", "ingress",
                            wire.alive_key(NET, "agent", str(w))) is mine
        for key in (wire.state_key(NET, str(v)), wire.spat_key(NET, "I11")):
            assert not _allowed(conf, me, "put", "ingress", key)
        assert _allowed(conf, me, "declare_subscriber", "ingress", wire.phase_subscription(NET))
        assert _allowed(conf, me, "declare_subscriber", "ingress", wire.state_key(NET, str(v)))
        assert not _allowed(conf, me, "declare_subscriber", "ingress", f"kv2x/{NET}/cmd/*")
        assert _allowed(conf, me, "put", "egress", wire.phase_key(NET, "I11", "9"))
    # plant alone puts states and proxies (the roadside's perception), spat alone puts spat
    for ident in fleet.identities:
        st = _allowed(conf, ident.name, "put", "ingress", wire.state_key(NET, "2"))
        sp = _allowed(conf, ident.name, "put", "ingress", wire.spat_key(NET, "I11"))
        px = _allowed(conf, ident.name, "put", "ingress", wire.proxy_key(NET, "2"))
        assert st is (ident.role is pki.Role.PLANT), ident.name
        assert px is (ident.role is pki.Role.PLANT), ident.name
        if ident.role is pki.Role.VEHICLE:  # every agent hears every proxy
            assert _allowed(conf, ident.name, "declare_subscriber", "ingress",
                            wire.proxy_subscription(NET))
            assert _allowed(conf, ident.name, "put", "egress", wire.proxy_key(NET, "2"))
        assert sp is (ident.role is pki.Role.SPAT), ident.name
    assert _allowed(conf, "plant", "declare_subscriber", "ingress", f"kv2x/{NET}/cmd/*")
    assert _allowed(conf, "spat", "declare_queryable", "ingress", f"kv2x/{NET}/spat/*")
    # the SPATEM and MAPEM beside the JSON: spat alone puts them, vehicles hear and query them
    for ident in fleet.identities:
        for key in (wire.spatem_key(NET, "I11"), wire.mapem_key(NET, "I11")):
            ok = _allowed(conf, ident.name, "put", "ingress", key)
            assert ok is (ident.role is pki.Role.SPAT), (ident.name, key)
            if ident.role is pki.Role.VEHICLE:
                assert _allowed(conf, ident.name, "put", "egress", key)
                assert _allowed(conf, ident.name, "declare_subscriber", "ingress",
                                wire.etsi_subscription(NET))
                assert _allowed(conf, ident.name, "query", "ingress", key)
    assert _allowed(conf, "spat", "declare_queryable", "ingress", wire.etsi_subscription(NET))


def test_acl_and_configs_are_valid_zenoh_configs(pki_dir: Path, tmp_path: Path) -> None:
    import zenoh

    fleet = pki.load_fleet(pki_dir)
    for mode in ("cert", "usrpwd"):
        zenoh.Config().insert_json5("access_control", json.dumps(acl.access_control(fleet, mode)))
    for f in pki_dir.glob("*.json5"):
        zenoh.Config.from_file(str(f))
    users = acl.write_usrpwd_dev(fleet, tmp_path / "dev")
    assert set(users) == {i.name for i in fleet.identities} - {"rsu"}
    zenoh.Config.from_file(str(tmp_path / "dev" / "router.json5"))
    assert stat.S_IMODE((tmp_path / "dev" / "usrpwd.txt").stat().st_mode) == 0o600
    with pytest.raises(ValueError):
        acl.access_control(fleet, "nope")  # type: ignore[arg-type]


def test_fleet_file_with_a_wildcard_id_is_refused(tmp_path: Path) -> None:
    data = pki.make_fleet(2, NET).to_json()
    data["identities"][-1]["vehicle_id"] = "*"  # would grant every vehicle's phase keys
    (tmp_path / pki.FLEET_FILE).write_text(json.dumps(data))
    with pytest.raises(pki.PkiError, match="vehicle id"):
        pki.load_fleet(tmp_path)


# --------------------------------------------------------------------------------------------
# Against a real router
# --------------------------------------------------------------------------------------------


class RouterProc:
    """``python -m infrastructure.roadside.router`` with a config file; stopped by :meth:`stop`."""

    def __init__(
        self, config: dict[str, Any], path: Path, endpoint: str, *extra: str,
        rust_log: str | None = "error",
    ) -> None:
        path.write_text(json.dumps(config), encoding="utf-8")
        self.endpoint = endpoint
        self.lines: list[str] = []
        self._ready = threading.Event()
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "infrastructure.roadside.router", "--config", str(path),
             "--listen", endpoint, "--log-level", "INFO", *extra],
            cwd=ROOT, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
            stderr=subprocess.PIPE, text=True, env=_router_env(rust_log),
        )
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()
        if not self._ready.wait(30.0):
            self.stop()
            raise AssertionError(f"router did not start: {self.lines}")

    def _read(self) -> None:
        assert self.proc.stderr is not None
        for line in self.proc.stderr:
            self.lines.append(line)
            if "router listening" in line:
                self._ready.set()
        self._ready.set()  # exited: let the waiter look at the lines

    def stop(self) -> int:
        if self.proc.poll() is None:
            self.proc.terminate()
        try:  # its exit closes the session and writes the report: slow on a loaded host
            return self.proc.wait(timeout=30.0)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            return self.proc.wait(timeout=10.0)
        finally:
            self._reader.join(timeout=5.0)


def _router_env(rust_log: str | None) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if k != "RUST_LOG"}
    return env if rust_log is None else {**env, "RUST_LOG": rust_log}


def _client(conf: dict[str, Any]) -> Any:
    import zenoh

    return zenoh.open(zenoh.Config.from_json5(json.dumps(conf)))


@pytest.fixture(scope="module")
def tls_router(pki_dir: Path, tmp_path_factory: pytest.TempPathFactory) -> Iterator[RouterProc]:
    fleet = pki.load_fleet(pki_dir)
    endpoint = f"tls/127.0.0.1:{free_port()}"
    conf = acl.router_config(fleet, pki_dir, listen=[endpoint])
    router = RouterProc(conf, tmp_path_factory.mktemp("router") / "router.json5", endpoint)
    yield router
    assert router.stop() == 0


def _vehicle(pki_dir: Path, router: RouterProc, vid: str) -> Any:
    fleet = pki.load_fleet(pki_dir)
    return _client(acl.client_config(fleet, pki.vehicle_name(vid), pki_dir,
                                     connect=[router.endpoint]))


def _reliable_publisher(session: Any, key: str) -> Any:
    import zenoh

    # Reliable puts (BLOCK): these tests are about access control, not about congestion drops.
    return session.declare_publisher(key, congestion_control=zenoh.CongestionControl.BLOCK)


def _matched_publishers(session: Any, *keys: str) -> list[Any]:
    """A reliable publisher on each key, each matched by a subscriber before it returns."""
    from agent.runtime.zenoh_io import wait_matching

    publishers = [_reliable_publisher(session, key) for key in keys]
    for key, publisher in zip(keys, publishers, strict=True):
        assert wait_matching(publisher, TIMEOUT_S), f"no subscriber matched {key}"
    return publishers


class _Collector:
    def __init__(self) -> None:
        self.keys: list[str] = []
        self.cond = threading.Condition()

    def __call__(self, sample: Any) -> None:  # zenoh thread: only store
        with self.cond:
            self.keys.append(str(sample.key_expr))
            self.cond.notify_all()

    def wait_for(self, key: str, timeout_s: float) -> bool:
        with self.cond:
            return self.cond.wait_for(lambda: key in self.keys, timeout=timeout_s)


@pytest.mark.network
def test_acl_denies_a_vehicle_publishing_on_another_vehicles_key(
    pki_dir: Path, tls_router: RouterProc
) -> None:
    from agent.runtime.zenoh_io import wait_matching

    own, foreign = wire.phase_key(NET, "I11", "1"), wire.phase_key(NET, "I11", "2")
    watcher = _vehicle(pki_dir, tls_router, "0")
    intruder = _vehicle(pki_dir, tls_router, "1")
    try:
        got = _Collector()
        sub = watcher.declare_subscriber(wire.phase_subscription(NET), got)
        p_foreign = _reliable_publisher(intruder, foreign)
        p_own = _reliable_publisher(intruder, own)
        assert wait_matching(p_own, TIMEOUT_S)
        # same session, link and priority: the denied put is sent first and would arrive first
        for k in range(3):
            p_foreign.put(b"spoof %d" % k)
            p_own.put(b"mine %d" % k)
        p_own.put(b"last")
        with got.cond:
            assert got.cond.wait_for(lambda: len(got.keys) >= 4, timeout=TIMEOUT_S)
        assert got.keys == [own] * 4
        # the plant's state key is not the vehicle's to write either
        state_got = _Collector()
        s2 = watcher.declare_subscriber(wire.state_key(NET, "0"), state_got)
        p_state = intruder.declare_publisher(wire.state_key(NET, "0"))
        assert wait_matching(p_state, TIMEOUT_S)  # the router knows the state subscriber
        p_state.put(b"fake state")
        p_own.put(b"marker")  # sent after the fake state on the same link
        with got.cond:
            assert got.cond.wait_for(lambda: len(got.keys) >= 5, timeout=TIMEOUT_S)
        assert state_got.keys == []
        sub.undeclare()
        s2.undeclare()
    finally:
        intruder.close()
        watcher.close()


@pytest.mark.network
def test_tls_router_refuses_clients_without_a_fleet_certificate(
    pki_dir: Path, tls_router: RouterProc, tmp_path: Path
) -> None:
    import zenoh

    no_cert = {
        "mode": "client",
        "connect": {"endpoints": [tls_router.endpoint]},
        "scouting": {"multicast": {"enabled": False}, "gossip": {"enabled": False}},
        "transport": {"link": {"tls": {"root_ca_certificate": str(pki_dir / "ca.pem")}}},
    }
    with pytest.raises(zenoh.ZError):
        _client(no_cert)
    plain = {**no_cert, "connect": {"endpoints": [tls_router.endpoint.replace("tls/", "tcp/")]}}
    del plain["transport"]
    with pytest.raises(zenoh.ZError):
        _client(plain)
    # a certificate with a fleet name, issued by another CA
    other = tmp_path / "other"
    pki.init_pki(other, 2, network=NET, zenoh_configs=False)
    fleet = pki.load_fleet(other)
    foreign = acl.client_config(fleet, "vehicle-1", other, connect=[tls_router.endpoint])
    foreign["transport"]["link"]["tls"]["root_ca_certificate"] = str(pki_dir / "ca.pem")
    with pytest.raises(zenoh.ZError):
        _client(foreign)
    # and the genuine certificate works
    ok = _vehicle(pki_dir, tls_router, "1")
    ok.close()
    assert tls_router.proc.poll() is None


@pytest.mark.network
def test_usrpwd_dev_mode(pki_dir: Path, tmp_path: Path) -> None:
    import zenoh

    fleet = pki.load_fleet(pki_dir)
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    users = acl.write_usrpwd_dev(fleet, tmp_path, listen=[endpoint])
    conf = json.loads((tmp_path / "router.json5").read_text().split("\n", 1)[1])
    # passwords over plain TCP: the router runs only with --insecure, and says so
    router = RouterProc(conf, tmp_path / "router-run.json5", endpoint, "--insecure")
    assert any("INSECURE" in line and "plain (non-TLS)" in line for line in router.lines)
    sessions = []
    try:
        def user(name: str, password: str) -> Any:
            return _client({
                "mode": "client",
                "connect": {"endpoints": [endpoint]},
                "scouting": {"multicast": {"enabled": False}, "gossip": {"enabled": False}},
                "transport": {"auth": {"usrpwd": {"user": name, "password": password}}},
            })

        with pytest.raises(zenoh.ZError):
            user("vehicle-1", "wrong")
        v0 = user("vehicle-0", users["vehicle-0"])
        v1 = user("vehicle-1", users["vehicle-1"])
        sessions += [v0, v1]
        got = _Collector()
        v0.declare_subscriber(wire.phase_subscription(NET), got)
        own = v1.declare_publisher(wire.phase_key(NET, "I11", "1"))
        spoof = v1.declare_publisher(wire.phase_key(NET, "I11", "2"))
        from agent.runtime.zenoh_io import wait_matching

        assert wait_matching(own, TIMEOUT_S)
        spoof.put(b"x")
        own.put(b"y")
        assert got.wait_for(wire.phase_key(NET, "I11", "1"), TIMEOUT_S)
        assert got.keys == [wire.phase_key(NET, "I11", "1")]
    finally:
        for s in sessions:
            s.close()
        assert router.stop() == 0


def test_acl_only_the_plant_puts_misbehaviour_reports() -> None:
    """The roadside detector runs in the plant node: its identity alone may put reports; every
    vehicle subscribes to (and receives) them."""
    fleet = pki.make_fleet(3, NET)
    conf = acl.access_control(fleet)
    key = wire.misbehaviour_key(NET, "1")
    for ident in fleet.identities:
        assert _allowed(conf, ident.name, "put", "ingress", key) is (
            ident.role is pki.Role.PLANT), ident.name
    for v in range(3):
        me = pki.vehicle_name(str(v))
        assert _allowed(conf, me, "declare_subscriber", "ingress",
                        wire.misbehaviour_subscription(NET))
        assert _allowed(conf, me, "put", "egress", key)


@pytest.mark.network
def test_acl_denies_a_vehicle_forging_a_misbehaviour_report(
    pki_dir: Path, tls_router: RouterProc
) -> None:
    """Vehicle 1 (valid certificate) puts a report on vehicle 2: the router drops it; its own
    phase put after it on the same link arrives."""
    watcher = _vehicle(pki_dir, tls_router, "0")
    intruder = _vehicle(pki_dir, tls_router, "1")
    try:
        reports, phases = _Collector(), _Collector()
        s1 = watcher.declare_subscriber(wire.misbehaviour_subscription(NET), reports)
        s2 = watcher.declare_subscriber(wire.phase_subscription(NET), phases)
        own = wire.phase_key(NET, "I11", "1")
        p_report, p_own = _matched_publishers(intruder, wire.misbehaviour_key(NET, "2"), own)
        p_report.put(b"forged report")
        p_own.put(b"marker")
        assert phases.wait_for(own, TIMEOUT_S)
        assert reports.keys == []
        s1.undeclare()
        s2.undeclare()
    finally:
        intruder.close()
        watcher.close()


@pytest.mark.network
def test_router_logs_every_denied_put_with_identity_key_and_action(
    pki_dir: Path, tmp_path: Path
) -> None:
    """The router reads zenoh's access-control trace (its default filter, RUST_LOG unset) and
    logs each denied message; vehicle-1's 5 puts on vehicle 0's state key are 5 denials in its
    report, its allowed phase puts none."""
    fleet = pki.load_fleet(pki_dir)
    endpoint = f"tls/127.0.0.1:{free_port()}"
    report = tmp_path / "router.json"
    router = RouterProc(acl.router_config(fleet, pki_dir, listen=[endpoint]),
                        tmp_path / "router.json5", endpoint, "--report", str(report),
                        rust_log=None)
    try:
        watcher = _vehicle(pki_dir, router, "0")
        intruder = _vehicle(pki_dir, router, "1")
        try:
            phases = _Collector()
            s1 = watcher.declare_subscriber(wire.phase_subscription(NET), phases)
            s2 = watcher.declare_subscriber(wire.state_key(NET, "0"), _Collector())
            own = wire.phase_key(NET, "I11", "1")
            forged, p_own = _matched_publishers(intruder, wire.state_key(NET, "0"), own)
            for k in range(5):
                forged.put(b"forged %d" % k)
                p_own.put(b"own %d" % k)
            with phases.cond:
                assert phases.cond.wait_for(lambda: len(phases.keys) >= 5, timeout=TIMEOUT_S)
            s1.undeclare()
            s2.undeclare()
        finally:
            intruder.close()
            watcher.close()
    finally:
        assert router.stop() == 0
    state0 = wire.state_key(NET, "0")
    denied = [ln for ln in router.lines if "ACL denied" in ln]
    assert len([ln for ln in denied if f"identity vehicle-1, Put (ingress) on {state0}" in ln]
               ) == 5, router.lines[-20:]
    rep = json.loads(report.read_text(encoding="utf-8"))["acl"]
    puts = [d for d in rep["denied_by"] if d["action"] == "Put" and d["flow"] == "ingress"]
    assert puts == [{"identity": "vehicle-1", "action": "Put", "flow": "ingress",
                     "key": state0, "count": 5}]
    assert rep["acl_log_lines"] > rep["denied"]


def test_acl_denial_log_parses_zenoh_trace_lines() -> None:
    """Lines as zenoh 1.10.2 writes them (colours included): the subject line names the
    identity, each cached-result denial is one denied message; allowed ones count nothing."""
    from infrastructure.security.acl_log import AclDenialLog

    zid = "9e0c75570799e108219d89bcb485ca60"
    head = ("\x1b[2m2026-12-18T19:16:46.138797Z\x1b[0m \x1b[35mTRACE\x1b[0m rx-1 ThreadId(10) "
            "\x1b[2mzenoh::net::routing::interceptor::access_control\x1b[0m\x1b[2m:\x1b[0m ")
    subject = (f"{zid} on Interface(lo)+CertCommonName(vehicle-1)+Transport(Tls)+{zid} is "
               "unauthorized to Put (ingress) on kv2x/n/state/0")
    log = AclDenialLog()
    assert log.feed(head + subject + "\n") is None  # the decision table, not a message
    assert log.identities == {zid: "vehicle-1"}
    cached = f"Using cached result: {zid} is unauthorized to Put (ingress) on kv2x/n/state/0\n"
    allowed = f"Using cached result: {zid} is authorized to Put (ingress) on kv2x/n/phase/I1/1\n"
    d = log.feed(head + cached)
    assert d is not None and (d.identity, d.action, d.flow, d.key) == (
        "vehicle-1", "Put", "ingress", "kv2x/n/state/0")
    assert log.feed(head + allowed) is None
    assert log.feed("some other zenoh line\n") is None
    assert log.report()["denied"] == 1 and log.report()["acl_log_lines"] == 3


def test_acl_slot_keys_least_privilege() -> None:
    """Slot keys (``P/<kind>/<manager>/<vehicle>``): a vehicle sends requests, confirms and
    releases only as itself and hears only the answers to it; the roadside (``rsu``, the slot
    managers of ``kv2x slots`` and the wave-slot manager of ``kuramoto-slots``) answers under
    any manager id; the plant and spat send nothing of the family, and the plant hears none of
    the requests. The plant's lockstep link to the wave-slot manager
    (``P/wave_<tick|admit|ack>/<manager>/<plant>``): only the plant asks, only under its own
    name, and hears only the answers to it; only the roadside answers."""
    from infrastructure.slots.manager_node import ALIVE_ROLE

    fleet = pki.make_fleet(3, NET)
    conf = acl.access_control(fleet)
    k = wire.KeyKind
    for ident in fleet.identities:
        n, role = ident.name, ident.role
        for kind in wire.SLOT_TO_AGENT:  # grant, deny, revoke: the managers' answers
            for mgr in ("plant", "slots-1"):
                ok = _allowed(conf, n, "put", "ingress", wire.slot_key(NET, kind, mgr, "1"))
                assert ok is (role is pki.Role.RSU), (n, kind, mgr)
        for kind in wire.SLOT_TO_MANAGER:  # request, confirm, release: the vehicles' asks
            for vid in ("0", "1"):
                ok = _allowed(conf, n, "put", "ingress", wire.slot_key(NET, kind, "plant", vid))
                assert ok is (role is pki.Role.VEHICLE and ident.vehicle_id == vid), (n, kind)
    for v in ("0", "1", "2"):
        me = pki.vehicle_name(v)
        for kind in wire.SLOT_TO_AGENT:
            assert _allowed(conf, me, "declare_subscriber", "ingress",
                            wire.slot_vehicle_subscription(NET, kind, v))
            assert not _allowed(conf, me, "declare_subscriber", "ingress",
                                wire.slot_vehicle_subscription(NET, kind, "9"))
            assert _allowed(conf, me, "put", "egress", wire.slot_key(NET, kind, "plant", v))
            assert not _allowed(conf, me, "put", "egress", wire.slot_key(NET, kind, "plant", "9"))
        assert not _allowed(conf, me, "declare_subscriber", "ingress",
                            wire.slot_manager_subscription(NET, k.SLOT_REQUEST, "plant"))
    # the plant hears no requests (the wave-slot manager, rsu, answers them)
    sub = wire.slot_manager_subscription
    assert not _allowed(conf, "plant", "declare_subscriber", "ingress",
                        sub(NET, k.SLOT_REQUEST, "plant"))
    assert not _allowed(conf, "plant", "put", "egress",
                        wire.slot_key(NET, k.SLOT_REQUEST, "plant", "2"))
    assert _allowed(conf, "rsu", "put", "egress", wire.slot_key(NET, k.SLOT_REQUEST, "plant", "2"))
    # the plant's lockstep link: it asks as itself, hears the answers to it; rsu answers
    link = wire.wave_link_key
    for ident in fleet.identities:
        n, role = ident.name, ident.role
        for plant_id in ("plant", "plant-2"):
            for kind in (k.WAVE_TICK, k.WAVE_ADMIT):
                ok = _allowed(conf, n, "put", "ingress", link(NET, kind, "plant", plant_id))
                assert ok is (role is pki.Role.PLANT and plant_id == n), (n, kind, plant_id)
            ok = _allowed(conf, n, "put", "ingress", link(NET, k.WAVE_ACK, "plant", plant_id))
            assert ok is (role is pki.Role.RSU), (n, plant_id)
    assert _allowed(conf, "plant", "declare_subscriber", "ingress",
                    link(NET, k.WAVE_ACK, "plant", "plant"))
    assert not _allowed(conf, "plant", "declare_subscriber", "ingress",
                        link(NET, k.WAVE_ACK, "plant", "plant-2"))
    for kind in (k.WAVE_TICK, k.WAVE_ADMIT):
        assert _allowed(conf, "rsu", "declare_subscriber", "ingress", link(NET, kind, "m", "plant"))
        assert not _allowed(conf, "vehicle-1", "declare_subscriber", "ingress",
                            link(NET, kind, "m", "plant"))
        assert not _allowed(conf, "plant", "declare_subscriber", "ingress",
                            link(NET, kind, "m", "plant"))
    assert not _allowed(conf, "plant", "declare_subscriber", "ingress",
                        sub(NET, k.SLOT_CONFIRM, "plant"))
    for kind in wire.SLOT_TO_MANAGER:
        assert _allowed(conf, "rsu", "declare_subscriber", "ingress", sub(NET, kind, "slots-1"))
    assert _allowed(conf, "rsu", "liveliness_token", "ingress",
                    wire.alive_key(NET, ALIVE_ROLE, "slots-1"))
    assert not _allowed(conf, "plant", "liveliness_token", "ingress",
                        wire.alive_key(NET, ALIVE_ROLE, "slots-1"))


@pytest.mark.network
def test_acl_denies_a_vehicle_forging_a_slot_grant_or_anothers_request(
    pki_dir: Path, tls_router: RouterProc
) -> None:
    """Vehicle 1 (valid certificate) puts a grant to vehicle 0 under the manager id ``plant``
    and a re-grant request as vehicle 2: the router drops both; the roadside wave-slot
    manager's (``rsu``) own grant to vehicle 0 and vehicle 1's own request arrive (each sent
    after the denied put on the same link)."""
    fleet = pki.load_fleet(pki_dir)
    plant = _client(acl.client_config(fleet, "rsu", pki_dir, connect=[tls_router.endpoint]))
    victim = _vehicle(pki_dir, tls_router, "0")
    intruder = _vehicle(pki_dir, tls_router, "1")
    k = wire.KeyKind
    try:
        grants, requests = _Collector(), _Collector()
        s1 = victim.declare_subscriber(wire.slot_vehicle_subscription(NET, k.SLOT_GRANT, "0"),
                                       grants)
        s2 = plant.declare_subscriber(wire.slot_manager_subscription(NET, k.SLOT_REQUEST, "plant"),
                                      requests)
        grant_0 = wire.slot_key(NET, k.SLOT_GRANT, "plant", "0")
        req_2, req_1 = (wire.slot_key(NET, k.SLOT_REQUEST, "plant", v) for v in ("2", "1"))
        p_forged, p_req2, p_req1 = _matched_publishers(intruder, grant_0, req_2, req_1)
        (p_grant,) = _matched_publishers(plant, grant_0)
        p_forged.put(b"forged grant")
        p_req2.put(b"forged request")
        p_req1.put(b"own request")
        assert requests.wait_for(req_1, TIMEOUT_S)
        p_grant.put(b"genuine grant")
        assert grants.wait_for(grant_0, TIMEOUT_S)
        assert requests.keys == [req_1]
        assert grants.keys == [grant_0]  # the manager's only: the forged one (sent first) is gone
        s1.undeclare()
        s2.undeclare()
    finally:
        intruder.close()
        victim.close()
        plant.close()


def test_acl_spat_hears_the_plants_grants_and_revokes_and_puts_none() -> None:
    """``kv2x spat --controller kuramoto-slots`` subscribes to the plant's grants and revokes
    (``P/slot_grant/plant/*``, ``P/slot_revoke/plant/*``): allowed, and received; another
    manager's answers, the vehicles' asks and any put of the slot family are not."""
    from infrastructure.spat.grant_feed import grant_subscriptions

    conf = acl.access_control(pki.make_fleet(2, NET))
    k = wire.KeyKind
    for sub in grant_subscriptions(NET, "plant"):
        assert _allowed(conf, "spat", "declare_subscriber", "ingress", sub)
    for kind in (k.SLOT_GRANT, k.SLOT_REVOKE):
        assert _allowed(conf, "spat", "put", "egress", wire.slot_key(NET, kind, "plant", "1"))
        assert not _allowed(conf, "spat", "put", "egress",
                            wire.slot_key(NET, kind, "slots-1", "1"))
    for sub in grant_subscriptions(NET, "slots-1"):
        assert not _allowed(conf, "spat", "declare_subscriber", "ingress", sub)
    for kind in (k.SLOT_DENY, *wire.SLOT_TO_MANAGER):
        assert not _allowed(conf, "spat", "declare_subscriber", "ingress",
                            wire.slot_manager_subscription(NET, kind, "plant"))
    for kind in wire.SLOT_KINDS:
        assert not _allowed(conf, "spat", "put", "ingress", wire.slot_key(NET, kind, "plant", "1"))
