"""Deployment files against the CLI: compose services and commands, the Dockerfile, and drift
between ``deploy/compose.yaml`` and ``kv2x up`` (same roles, router port, network id, fleet).

No Docker engine is needed: ``compose.yaml`` is JSON-compatible YAML (parsed with ``json`` after
its ``#`` comment lines; also with PyYAML when installed). Every service's settings are resolved
as the process resolves them: its command parsed by the process's own argparse parser, its
``environment`` (``KV2X_*``, each a field of the role's config model) and the model's defaults
(``runtime.process_config.load_config``); the topology checks compare resolved configs.
"""

from __future__ import annotations

import argparse
import json
import re
import shlex
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path
from typing import Any

import pytest

from infrastructure.router import DEFAULT_LISTEN
from infrastructure.router import build_parser as router_parser
from kv2x.cli import build_parser
from runtime import process_config as pc
from tests.helpers import capture_up_children

ROOT = Path(__file__).resolve().parents[2]
DEPLOY = ROOT / "deploy"
COMPOSE = DEPLOY / "compose.yaml"
DOCKERFILE = DEPLOY / "Dockerfile"
ROUTER_PORT = int(DEFAULT_LISTEN.rsplit(":", 1)[1])
ROLE_MODELS: dict[str, type[pc.BaseModel]] = {
    "agent": pc.AgentConfig,
    "plant": pc.PlantConfig,
    "router": pc.RouterConfig,
    "spat": pc.SpatConfig,
}
_VAR = re.compile(r"\$\{([A-Z0-9_]+)(?::-([^}]*))?\}")


def _load_compose() -> dict[str, Any]:
    text = COMPOSE.read_text(encoding="utf-8")
    body = "".join(line for line in text.splitlines(True) if not line.lstrip().startswith("#"))
    doc: dict[str, Any] = json.loads(body)
    try:
        import yaml  # type: ignore[import-untyped]
    except ImportError:
        return doc
    assert yaml.safe_load(text) == doc
    return doc


def _interpolate(value: str, env: dict[str, str] | None = None) -> str:
    """Compose's ``${VAR:-default}`` with an empty environment (or ``env``)."""
    env = env or {}

    def sub(m: re.Match[str]) -> str:
        if m.group(1) in env:
            return env[m.group(1)]
        assert m.group(2) is not None, f"${{{m.group(1)}}} has no default"
        return m.group(2)

    return _VAR.sub(sub, value)


@pytest.fixture(scope="module")
def compose() -> dict[str, Any]:
    return _load_compose()


def _command(svc: dict[str, Any]) -> list[str]:
    cmd = svc["command"]
    assert isinstance(cmd, list), "commands are exec-form lists"
    return [_interpolate(c) for c in cmd]


def _parse(cmd: list[str]) -> argparse.Namespace:
    """Parse ``kv2x <cmd>`` as kv2x.cli.main would (router is dispatched before argparse)."""
    if cmd[0] == "router":
        return router_parser().parse_args(cmd[1:])
    return build_parser().parse_args(cmd)  # agent, plant, spat: subcommands of kv2x


def _role(cmd: list[str]) -> str:
    return cmd[0]


def _env(svc: dict[str, Any], host: dict[str, str] | None = None) -> dict[str, str]:
    """The service's environment as the container sees it (``host``: the shell's variables
    compose interpolates)."""
    return {k: _interpolate(v, host) for k, v in svc.get("environment", {}).items()}


def _resolve(cmd: list[str], env: dict[str, str]) -> Any:
    """The process's config: ``cmd`` parsed by its parser, then ``env``, then defaults."""
    return pc.load_config(ROLE_MODELS[cmd[0]], cli=_parse(cmd), env=env)


def _port(endpoint: str) -> int:
    return int(endpoint.rsplit(":", 1)[1])


def _flag(cmd: list[str], name: str) -> list[str]:
    return [cmd[i + 1] for i, c in enumerate(cmd[:-1]) if c == name]


# --------------------------------------------------------------------------------------------
# compose.yaml
# --------------------------------------------------------------------------------------------


def test_compose_services_images_networks(compose: dict[str, Any]) -> None:
    services: dict[str, Any] = compose["services"]
    roles = {_role(_command(s)) for s in services.values()}
    assert roles == {"router", "plant", "spat", "agent"}
    assert compose["networks"]["kv2x"]["name"] == "kv2x"
    images = {s["image"] for s in services.values()}
    assert images == {"kv2x:latest"}, "one image for every role"
    built = [n for n, s in services.items() if "build" in s]
    assert built == ["router"]
    build = services["router"]["build"]
    assert (DEPLOY / build["context"] / build["dockerfile"]).resolve() == DOCKERFILE
    for name, svc in services.items():
        assert svc["networks"] == ["kv2x"], name
        assert svc["restart"] in {"unless-stopped", "on-failure", "always"}, name
        hc = svc["healthcheck"]
        assert hc["test"][0] == "CMD" and hc["test"][1] == "python", name
        assert {"interval", "timeout", "retries"} <= set(hc), name
        if name != "router":
            assert svc["depends_on"]["router"]["condition"] == "service_healthy", name
            # one-shot processes must not be restarted after a clean end of the run
            if _role(_command(svc)) in ("agent", "plant"):
                assert svc["restart"] == "on-failure", name
        for vol in svc.get("volumes", []):
            src = vol.split(":", 1)[0]
            if src.startswith("."):
                assert (DEPLOY / src).exists(), f"{name}: {src}"
            else:
                assert src in compose["volumes"], f"{name}: {src}"


def test_compose_commands_parse_with_the_cli(compose: dict[str, Any]) -> None:
    for name, svc in compose["services"].items():
        cmd = _command(svc)
        args = _parse(cmd)
        assert args is not None, name
        if cmd[0] != "router":
            assert args.command == cmd[0], name


def test_compose_spat_command(compose: dict[str, Any]) -> None:
    svc = compose["services"]["spat"]
    cfg = _resolve(_command(svc), _env(svc))
    assert cfg.network == "kv2x" and cfg.clock == "sim"
    assert cfg.connect == (f"tcp/router:{ROUTER_PORT}",)


def test_compose_topology_endpoints_and_fleet(compose: dict[str, Any]) -> None:
    services = compose["services"]
    rsvc = services["router"]
    rcfg = _resolve(_command(rsvc), _env(rsvc))
    assert rcfg.listen == (f"tcp/0.0.0.0:{ROUTER_PORT}",)
    hc = " ".join(rsvc["healthcheck"]["test"])
    assert f"{ROUTER_PORT})" in hc
    assert rsvc["ports"] == [f"${{KV2X_ROUTER_PORT:-{ROUTER_PORT}}}:{ROUTER_PORT}"]
    # the mounted zenoh config the router is given exists and is a valid zenoh config
    import zenoh

    cfg = str(rcfg.zenoh_config)
    mount = next(v for v in rsvc["volumes"] if cfg.startswith(v.split(":")[1]))
    host_dir, container_dir = mount.split(":")[:2]
    zenoh.Config.from_file(str(DEPLOY / host_dir / Path(cfg).relative_to(container_dir)))
    # compose documents the development mode: plain TCP, so the router needs --insecure
    assert rcfg.insecure is True and "--insecure" in _command(rsvc)
    assert "DEVELOPMENT" in COMPOSE.read_text(encoding="utf-8")
    vehicles: list[int] = []
    n_plant = None
    for name, svc in services.items():
        cmd = _command(svc)
        if cmd[0] == "router":
            continue
        c = _resolve(cmd, _env(svc))
        assert c.connect == (f"tcp/router:{ROUTER_PORT}",), name
        assert c.network == "kv2x", name
        if cmd[0] == "agent":
            assert name == f"agent-{c.vehicle}"
            vehicles.append(int(c.vehicle))
            assert c.report == Path(f"/data/agents/{c.vehicle}.json"), name
        if cmd[0] == "plant":
            n_plant = c.vehicles
    assert sorted(vehicles) == list(range(len(vehicles)))
    assert n_plant == len(vehicles), "the plant waits for exactly the agents compose starts"
    # from the shell: KV2X_VEHICLES reaches the plant, KV2X_NETWORK / KV2X_CONNECT every client
    host = {"KV2X_VEHICLES": "4", "KV2X_NETWORK": "lab", "KV2X_CONNECT": "tcp/rsu:7447"}
    assert _resolve(_command(services["plant"]), _env(services["plant"], host)).vehicles == 4
    for name, svc in services.items():
        if _role(_command(svc)) != "router":
            c = _resolve(_command(svc), _env(svc, host))
            assert (c.network, c.connect) == ("lab", ("tcp/rsu:7447",)), name


def test_compose_environment_is_settings_of_the_role(compose: dict[str, Any]) -> None:
    """Every ``KV2X_*`` variable a service sets is a field of its role's config model (the
    router's ``KV2X_ROUTER_*``), and the service's settings resolve (command + environment)."""
    for name, svc in compose["services"].items():
        cmd = _command(svc)
        model = ROLE_MODELS[cmd[0]]
        known = {pc.env_var(model, f): f for f in model.model_fields}
        for var in svc.get("environment", {}):
            assert var.startswith(pc.ENV_PREFIX), f"{name}: {var}"
            assert var in known, f"{name}: {var} is not a setting of kv2x {cmd[0]}"
        cfg = _resolve(cmd, _env(svc))
        for var, value in _env(svc).items():
            got = getattr(cfg, known[var])
            got = ",".join(got) if isinstance(got, tuple) else got
            assert str(got) == value or got == type(got)(value), f"{name}: {var}"
    # a misspelt variable would be ignored by the process: the check above must catch it
    env0 = compose["services"]["agent-0"]["environment"]
    bad = {**compose["services"]["agent-0"],
           "environment": {**{k: v for k, v in env0.items() if k != "KV2X_VEHICLE"},
                           "KV2X_VEHICEL": "0"}}
    model = ROLE_MODELS["agent"]
    assert "KV2X_VEHICEL" not in {pc.env_var(model, f) for f in model.model_fields}
    with pytest.raises(pc.ConfigError, match="'vehicle'"):
        _resolve(_command(bad), _env(bad))


def test_zenoh_config_files_parse() -> None:
    import zenoh

    files = sorted((DEPLOY / "zenoh").glob("*.json5"))
    assert files
    for f in files:
        conf = zenoh.Config.from_file(str(f))
        assert json.loads(conf.get_json("scouting/multicast/enabled")) is False, f.name


# --------------------------------------------------------------------------------------------
# Dockerfile
# --------------------------------------------------------------------------------------------


def _dockerfile() -> list[tuple[str, str]]:
    """``(INSTRUCTION, arguments)`` with continuation lines joined and comments dropped."""
    out: list[tuple[str, str]] = []
    buf = ""
    for line in DOCKERFILE.read_text(encoding="utf-8").splitlines():
        if line.lstrip().startswith("#") and not buf:
            continue
        buf += line.rstrip("\\").strip() + " " if line.endswith("\\") else line.strip()
        if line.endswith("\\"):
            continue
        if buf:
            instr, _, rest = buf.partition(" ")
            out.append((instr.upper(), rest.strip()))
        buf = ""
    return out


def test_dockerfile_base_user_entrypoint_and_copies() -> None:
    import tomllib

    instrs = _dockerfile()
    froms = [a for i, a in instrs if i == "FROM"]
    assert len(froms) == 1 and re.fullmatch(r"python:3\.1[1-9]-slim", froms[0])
    users = [a for i, a in instrs if i == "USER"]
    assert users and users[-1] not in ("root", "0")
    # the last USER comes after every RUN (nothing runs as root at the end)
    last_user = max(k for k, (i, _) in enumerate(instrs) if i == "USER")
    assert all(k < last_user for k, (i, _) in enumerate(instrs) if i == "RUN")
    (entry,) = [json.loads(a) for i, a in instrs if i == "ENTRYPOINT"]
    pyproject = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))
    assert entry == ["kv2x"] and "kv2x" in pyproject["project"]["scripts"]
    (cmd,) = [json.loads(a) for i, a in instrs if i == "CMD"]
    assert cmd[0] == "router" and _flag(cmd, "--listen") == [f"tcp/0.0.0.0:{ROUTER_PORT}"]
    assert "--insecure" in cmd, "plain TCP: the default router must say it is insecure"
    router_parser().parse_args(cmd[1:])
    copied = []
    for i, a in instrs:
        if i == "COPY":
            *srcs, _dst = shlex.split(a)
            for s in srcs:
                assert (ROOT / s).exists(), s
                copied.append(s)
    for pattern in pyproject["tool"]["setuptools"]["packages"]["find"]["include"]:
        pkg = pattern.rstrip("*")
        assert pkg in copied, f"package {pkg} is not copied into the image"
    assert pyproject["project"]["readme"] in copied
    runs = [a for i, a in instrs if i == "RUN"]
    assert any(re.search(r"pip install \.(\s|$)", r) for r in runs)
    assert any("kv2x --help" in r for r in runs), "the image build smoke-tests the CLI"


@pytest.mark.slow
def test_dockerfile_install_builds_from_the_copied_files(tmp_path: Path) -> None:
    """What the image's ``pip install .`` sees (only the COPY'd files) yields the ``kv2x``
    script and every process module: setuptools' metadata of a copy of the build context (no
    dependency download), and a wheel when the ``wheel`` package is available."""
    ctx = tmp_path / "ctx"
    ctx.mkdir()
    for i, a in _dockerfile():
        if i == "COPY":
            *srcs, _dst = shlex.split(a)
            for s in srcs:
                src = ROOT / s
                if src.is_dir():
                    shutil.copytree(src, ctx / s, ignore=shutil.ignore_patterns("__pycache__"))
                else:
                    shutil.copy2(src, ctx / s)
    meta = tmp_path / "meta"
    meta.mkdir()
    res = subprocess.run(
        [sys.executable, "-c", "import setuptools; setuptools.setup()", "-q", "egg_info",
         "--egg-base", str(meta)],
        cwd=ctx, capture_output=True, text=True, timeout=120,
    )
    assert res.returncode == 0, res.stderr
    (info,) = meta.glob("*.egg-info")
    assert "kv2x = kv2x.cli:main" in (info / "entry_points.txt").read_text()
    sources = (info / "SOURCES.txt").read_text().split()
    for mod in ("agent/node.py", "simulator_bridge/plant_node.py", "infrastructure/router.py",
                "kv2x/cli.py", "infrastructure/pki.py", "infrastructure/acl.py"):
        assert mod in sources, mod
    try:
        import wheel  # noqa: F401
    except ImportError:
        return
    res = subprocess.run(
        [sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "-q",
         "-w", str(tmp_path / "dist"), str(ctx)],
        capture_output=True, text=True, timeout=120,
    )
    assert res.returncode == 0, res.stderr
    (whl,) = (tmp_path / "dist").glob("kuramoto_v2x-*.whl")
    with zipfile.ZipFile(whl) as z:
        assert "kv2x/cli.py" in z.namelist()


# --------------------------------------------------------------------------------------------
# drift between kv2x up and compose
# --------------------------------------------------------------------------------------------

_MODULE_ROLE = {
    "infrastructure.router": "router",
    "agent.node": "agent",
    "simulator_bridge.plant_node": "plant",
    "infrastructure.spat_node": "spat",
}


def _up_commands(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> list[list[str]]:
    """The argv ``kv2x up`` gives its children, captured without starting any process."""
    import kv2x.up as up

    defaults = up.up_config(up.build_parser().parse_args([]))
    _, _, spawned = capture_up_children(
        monkeypatch, defaults.vehicles, tmp_path / "up", network=defaults.network
    )
    cmds = []
    for argv in spawned:
        assert argv[1] == "-m"
        cmds.append([_MODULE_ROLE[argv[2]], *argv[3:]])
    return cmds


def _topology(cmds: list[tuple[list[str], dict[str, str]]]) -> dict[str, Any]:
    """What must agree between ``kv2x up`` and compose, from resolved configs."""
    resolved = [(c[0], _resolve(c, env)) for c, env in cmds]
    (router,) = [cfg for role, cfg in resolved if role == "router"]
    (port,) = {_port(e) for e in router.listen}
    clients = [(role, cfg) for role, cfg in resolved if role != "router"]
    (plant,) = [cfg for role, cfg in clients if role == "plant"]
    return {
        "roles": sorted({role for role, _ in resolved}),
        "router_port_matches_clients": {_port(e) for _, c in clients for e in c.connect}
        == {port},
        "connect_protocols": {e.split("/", 1)[0] for _, c in clients for e in c.connect},
        "router_insecure": router.insecure,
        "networks": {c.network for _, c in clients},
        "vehicles": plant.vehicles,
        "agent_ids": sorted(int(c.vehicle) for role, c in clients if role == "agent"),
        "spat_clock": {c.clock for role, c in clients if role == "spat"},
        "plant_waits_for_spat": plant.wait_spat,
    }


def test_up_and_compose_describe_the_same_topology(
    compose: dict[str, Any], tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    from kv2x.up import child_env

    up_cmds = [(c, child_env({})) for c in _up_commands(tmp_path, monkeypatch)]
    dc_cmds = [(_command(s), _env(s)) for s in compose["services"].values()]
    up_t, dc_t = _topology(up_cmds), _topology(dc_cmds)
    assert set(up_t["roles"]) == {"router", "agent", "plant", "spat"}
    assert set(dc_t["roles"]) == set(up_t["roles"])
    assert len(up_cmds) == len(up_t["roles"]) - 1 + up_t["vehicles"]  # one process per agent
    assert up_t == dc_t
    assert up_t["router_port_matches_clients"]
    assert up_t["networks"] == {"kv2x"}
    assert up_t["connect_protocols"] == {"tcp"} and up_t["router_insecure"] is True
    # compose pins the router's default port; kv2x up picks one unless --port is given
    (router_cmd, router_env) = next(c for c in dc_cmds if c[0][0] == "router")
    assert {_port(e) for e in _resolve(router_cmd, router_env).listen} == {ROUTER_PORT}


def test_topology_check_detects_drift(
    compose: dict[str, Any], tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The comparison above fails on a compose file that drifted (fleet, network, port)."""
    dc_cmds = [(_command(s), _env(s)) for s in compose["services"].values()]
    base = _topology(dc_cmds)
    drifted = [
        [(c, {**e, "KV2X_NETWORK": "other"} if c[0] == "plant" else e) for c, e in dc_cmds],
        [(c, {**e, "KV2X_VEHICLES": "11"} if c[0] == "plant" else e) for c, e in dc_cmds],
        [(c, {**e, "KV2X_ROUTER_LISTEN": "tcp/0.0.0.0:7448"} if c[0] == "router" else e)
         for c, e in dc_cmds],
    ]
    for cmds in drifted:
        assert _topology(cmds) != base
