"""Process configuration: one frozen model per process (``agent.runtime.process_config``), fed
by flags > ``KV2X_*`` variables > a TOML/JSON5 file > defaults, adopted by ``kv2x agent``,
``kv2x plant``, ``kv2x spat`` and ``kv2x router``; the router's insecure mode.

The per-process tests go through each process's own parser and ``main`` (bad settings exit 2
before any session opens, so no network is used here).
"""

from __future__ import annotations

import json
import logging
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest

from agent.onboard import node as agent_node
from agent.runtime import process_config as pc
from agent.runtime import session
from infrastructure.roadside import router
from infrastructure.spat import node as spat_node
from simulator_bridge.plant_process import node as plant_node

EP = "tcp/127.0.0.1:7447"


# --------------------------------------------------------------------------------------------
# the module
# --------------------------------------------------------------------------------------------


def test_precedence_shared_top_level_and_frozen(tmp_path: Path) -> None:
    toml = tmp_path / "kv2x.toml"
    toml.write_text('network = "filenet"\nloss = 0.1\nvehicles = 4\n[agent]\nvehicle = 7\n'
                    'seed = 3\n[plant]\ndeadline_ms = 250\n[router]\nlisten = ["tls/0.0.0.0:1"]\n')
    env = {"KV2X_SEED": "5", "KV2X_CONNECT": "tcp/a:1, tcp/b:2", "KV2X_UNRELATED": "x"}
    cfg = pc.load_config(pc.AgentConfig, cli={"seed": 9, "command": "agent"}, env=env, file=toml)
    assert (cfg.vehicle, cfg.network, cfg.loss) == ("7", "filenet", 0.1)  # file
    assert cfg.connect == ("tcp/a:1", "tcp/b:2")  # env over default
    assert cfg.seed == 9  # flag over env over file
    assert pc.load_config(pc.AgentConfig, env=env, file=toml).seed == 5
    with pytest.raises(Exception, match="frozen"):
        cfg.seed = 1  # type: ignore[misc]
    # top-level keys go to the client processes that have them; tables to their process
    plant = pc.load_config(pc.PlantConfig, env=env, file=toml)
    assert (plant.vehicles, plant.deadline_ms, plant.network) == (4, 250.0, "filenet")
    # the router reads only [router] and KV2X_ROUTER_*: the clients' connect is not its own
    r = pc.load_config(pc.RouterConfig, env={**env, "KV2X_ROUTER_MULTICAST_SCOUTING": "on"},
                       file=toml)
    assert r.listen == ("tls/0.0.0.0:1",) and r.connect == () and r.multicast_scouting is True
    # the file may come from KV2X_CONFIG_FILE; JSON5 comments and trailing commas are fine
    j5 = tmp_path / "plant.json5"
    j5.write_text('// dev\n{"connect": ["tcp/r:7447"], "plant": {"summary": "s.json",},}\n')
    plant = pc.load_config(pc.PlantConfig, env={"KV2X_CONFIG_FILE": str(j5)})
    assert plant.summary == Path("s.json") and plant.connect == ("tcp/r:7447",)


def test_defaults_match_the_previous_command_lines() -> None:
    # no --connect: none (the zenoh config's endpoints, or an error); router: loopback default
    assert pc.load_config(pc.AgentConfig, env={"KV2X_VEHICLE": "0", "KV2X_ZENOH_CONFIG": "c.json5"}
                          ).connect == ()
    assert pc.load_config(pc.RouterConfig).listen == (pc.DEFAULT_LISTEN,)
    assert pc.load_config(pc.RouterConfig, cli={"zenoh_config": "r.json5"}).listen == ()
    spat = pc.load_config(pc.SpatConfig, cli={"connect": [EP]})
    assert (spat.log_level, spat.rate_hz, spat.clock, spat.node_id) == (
        "INFO", 10.0, "wall", "spat")


@pytest.mark.parametrize(
    ("kwargs", "setting", "source"),
    [
        ({"env": {"KV2X_VEHICLE": "1", "KV2X_LOSS": "2", "KV2X_CONNECT": EP}}, "loss",
         "KV2X_LOSS"),
        ({"cli": {"vehicle": "1", "latency_ms": "-1", "connect": [EP]}}, "latency_ms",
         "--latency-ms"),
        ({"cli": {"vehicle": "1", "connect": ["tcp/nope"]}}, "connect", "--connect"),
        ({"env": {"KV2X_VEHICLE": "1"}}, "connect", "default"),
        ({"env": {"KV2X_CONNECT": EP}}, "vehicle", "missing"),
        ({"env": {"KV2X_VEHICLE": "1"}, "file": "bad.toml"}, "speeed", "bad.toml"),
        ({"env": {"KV2X_VEHICLE": "1"}, "file": "table.toml"}, "agnet", "table.toml"),
        ({"env": {"KV2X_VEHICLE": "1"}, "file": "router.toml"}, "listen", "router.toml"),
    ],
)
def test_errors_name_the_setting_and_the_source(
    tmp_path: Path, kwargs: dict[str, Any], setting: str, source: str
) -> None:
    (tmp_path / "bad.toml").write_text("speeed = 3\n")
    (tmp_path / "table.toml").write_text("[agnet]\nseed = 3\n")
    (tmp_path / "router.toml").write_text('listen = ["tcp/0.0.0.0:7447"]\n')  # router-only
    if "file" in kwargs:
        kwargs = {**kwargs, "file": tmp_path / kwargs["file"]}
    with pytest.raises(pc.ConfigError) as info:
        pc.load_config(pc.AgentConfig, **kwargs)
    assert info.value.setting == setting
    assert source in info.value.source
    assert repr(setting) in str(info.value)


def test_generated_flags_and_checks() -> None:
    import argparse

    p = argparse.ArgumentParser(prog="kv2x agent")
    pc.add_config_arguments(p, pc.AgentConfig)
    args = p.parse_args(["--vehicle", "3", "--connect", "tcp/r:7447", "--connect", "tcp/s:7447"])
    assert args.network is None, "unset flags are None so that variables and files count"
    cfg = pc.load_config(pc.AgentConfig, cli=args, env={"KV2X_NETWORK": "n1"})
    assert cfg.connect == ("tcp/r:7447", "tcp/s:7447") and cfg.network == "n1"

    def check(c: pc.AgentConfig) -> None:
        if c.seed == 13:
            raise pc.SettingError("seed", "unlucky")

    with pytest.raises(pc.ConfigError, match=r"'seed' \(env KV2X_SEED='13'\): unlucky"):
        pc.load_config(pc.AgentConfig, cli=args, env={"KV2X_SEED": "13"}, checks=[check])
    # the router's zenoh config keeps its --config flag; --zenoh-config is an alias
    rp = router.build_parser()
    assert rp.parse_args(["--zenoh-config", "a.json5"]).zenoh_config == "a.json5"
    assert pc.flag_of(pc.RouterConfig, "zenoh_config") == "--config"
    assert pc.env_var(pc.RouterConfig, "insecure") == "KV2X_ROUTER_INSECURE"


# --------------------------------------------------------------------------------------------
# every process: file < KV2X_* < flag, and a bad value in each source exits 2
# --------------------------------------------------------------------------------------------

_Main = Callable[[list[str]], int]
_Case = tuple[_Main, Any, type[pc.BaseModel], list[str], str, tuple[str, ...], str]
# process: its main, its parser, model, base argv, setting, file/env/flag values, bad value
PROCESSES: dict[str, _Case] = {
    "agent": (agent_node.main, agent_node.build_parser, pc.AgentConfig,
              ["--vehicle", "0", "--connect", EP], "seed", ("1", "2", "3"), "x"),
    "plant": (plant_node.main, plant_node.build_parser, pc.PlantConfig,
              ["--connect", EP], "deadline_ms", ("100", "200", "300"), "0"),
    "spat": (spat_node.main, spat_node.build_parser, pc.SpatConfig,
             ["--connect", EP], "rate_hz", ("5", "6", "7"), "1e6"),
    "router": (router.main, router.build_parser, pc.RouterConfig, ["--insecure"],
               "listen", ("tcp/127.0.0.1:1", "tcp/127.0.0.1:2", "tcp/127.0.0.1:3"),
               "tcp/127.0.0.1:99999"),
}


def _file_value(model: type[pc.BaseModel], name: str, raw: str) -> Any:
    if name == "listen":
        return [raw]
    ann = model.model_fields[name].annotation
    return int(raw) if ann is int else float(raw)


def _write(tmp_path: Path, section: str, values: dict[str, Any]) -> Path:
    path = tmp_path / "kv2x.json5"
    path.write_text("// test\n" + json.dumps({section: values}), encoding="utf-8")
    return path


@pytest.mark.parametrize("process", sorted(PROCESSES))
def test_file_then_env_then_flag(process: str, tmp_path: Path) -> None:
    _main, parser, model, base, name, (v_file, v_env, v_flag), _bad = PROCESSES[process]
    f = _write(tmp_path, process, {name: _file_value(model, name, v_file)})
    flag = pc.flag_of(model, name)
    var = pc.env_var(model, name)

    def resolve(argv: list[str], env: dict[str, str]) -> Any:
        args = parser().parse_args([*base, "--config-file", str(f), *argv])
        return getattr(pc.load_config(model, cli=args, env=env), name)

    want = {n: _file_value(model, name, v) for n, v in
            (("file", v_file), ("env", v_env), ("flag", v_flag))}
    norm = tuple if name == "listen" else (lambda x: x)
    assert resolve([], {}) == norm(want["file"])
    assert resolve([], {var: v_env}) == norm(want["env"])
    assert resolve([flag, v_flag], {var: v_env}) == norm(want["flag"])


@pytest.mark.parametrize("where", ["file", "env", "flag"])
@pytest.mark.parametrize("process", sorted(PROCESSES))
def test_bad_value_exits_2_naming_setting_and_source(
    process: str, where: str, tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
    capsys: pytest.CaptureFixture[str],
) -> None:
    main, _parser, model, base, name, _good, bad = PROCESSES[process]
    for var in [k for k in __import__("os").environ if k.startswith("KV2X_")]:
        monkeypatch.delenv(var)
    flag, var = pc.flag_of(model, name), pc.env_var(model, name)
    argv = list(base)
    if where == "file":
        raw: Any = [bad] if name == "listen" else bad
        argv += ["--config-file", str(_write(tmp_path, process, {name: raw}))]
        source = "file "
    elif where == "env":
        monkeypatch.setenv(var, bad)
        source = f"env {var}="
    else:
        argv += [flag, bad]
        source = f"flag {flag}="
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert f"setting {name!r} ({source}" in err, err
    assert bad in err


@pytest.mark.parametrize("process", sorted(PROCESSES))
def test_unknown_file_key_is_rejected(
    process: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    main, _parser, _model, base, *_ = PROCESSES[process]
    f = _write(tmp_path, process, {"speeed": 3})
    assert main([*base, "--config-file", str(f)]) == 2
    err = capsys.readouterr().err
    assert "setting 'speeed'" in err and str(f) in err and "unknown" in err


def test_processes_use_the_resolved_models(tmp_path: Path) -> None:
    args = agent_node.build_parser().parse_args(
        ["--connect", EP, "--barrier-ms", "0", "--report", "r.json"])
    cfg = agent_node.options(args, {"KV2X_VEHICLE": "4", "KV2X_TOPOLOGY": "knn:3"})
    assert isinstance(cfg, pc.AgentConfig)
    assert (cfg.vehicle, cfg.barrier_timeout_s, cfg.topology) == ("4", 0.0, "knn:3")
    assert cfg.report == Path("r.json") and cfg.connect == (EP,)
    with pytest.raises(pc.ConfigError, match=r"'topology' \(env KV2X_TOPOLOGY='ring'\)"):
        agent_node.options(args, {"KV2X_VEHICLE": "4", "KV2X_TOPOLOGY": "ring"})
    with pytest.raises(pc.ConfigError, match=r"'scenario' \(env KV2X_SCENARIO='nope.toml'\)"):
        agent_node.options(args, {"KV2X_VEHICLE": "4", "KV2X_SCENARIO": "nope.toml"})
    pcfg = plant_node.options(plant_node.build_parser().parse_args(
        ["--connect", EP, "--vehicles", "3", "--max-steps", "9", "--trajectories", "t.npz",
         "--drain-s", "50"]), {})
    assert (pcfg.vehicles, pcfg.max_steps, pcfg.trajectories, pcfg.drain_s) == (
        3, 9, Path("t.npz"), 50.0)
    assert pcfg.deadline_s == pcfg.deadline_ms / 1000.0
    sargs = spat_node.build_parser().parse_args(["--connect", EP, "--id", "rsu-1",
                                                 "--amber-s", "0.5", "--clock", "sim"])
    scfg = spat_node.options(sargs, {"KV2X_MIN_COHERENCE": "0.3"})
    timing = spat_node._node_config(scfg)
    assert (scfg.node_id, scfg.clock, timing.amber_s, timing.min_coherence) == (
        "rsu-1", "sim", 0.5, 0.3)
    with pytest.raises(pc.ConfigError, match=r"'min_coherence' \(env KV2X_MIN_COHERENCE='2'\)"):
        spat_node.options(sargs, {"KV2X_MIN_COHERENCE": "2"})


@pytest.mark.parametrize(
    ("model", "values", "setting"),
    [
        (pc.AgentConfig, {"vehicle": "0", "connect": [EP], "latency_ms": "5"}, "latency_ms"),
        (pc.AgentConfig, {"vehicle": "0", "connect": [EP], "seed": True}, "seed"),
        (pc.AgentConfig, {"vehicle": "0", "connect": [EP], "loss": False}, "loss"),
        (pc.PlantConfig, {"connect": [EP], "vehicles": "12"}, "vehicles"),
        (pc.PlantConfig, {"connect": [EP], "vehicles": 12.0}, "vehicles"),
        (pc.PlantConfig, {"connect": [EP], "wait_spat": 1}, "wait_spat"),
        (pc.SpatConfig, {"connect": [EP], "rate_hz": "10"}, "rate_hz"),
        (pc.RouterConfig, {"insecure": "yes"}, "insecure"),
    ],
)
def test_models_are_strict(
    tmp_path: Path, model: type[pc.BaseModel], values: dict[str, Any], setting: str
) -> None:
    """A string or a boolean where a number (or a boolean) is expected is refused, in code and
    in a typed file; the text of a flag or variable is parsed first."""
    with pytest.raises(pc.ValidationError):
        model.model_validate(values)
    section = {v: k for k, v in pc.MODELS.items()}[model]
    f = _write(tmp_path, section, {k: v for k, v in values.items() if k == setting})
    env = {"KV2X_VEHICLE": "0", "KV2X_CONNECT": EP}
    with pytest.raises(pc.ConfigError) as info:
        pc.load_config(model, env=env, file=f)
    assert info.value.setting == setting and "file " in info.value.source


def test_config_argv_and_env_round_trip() -> None:
    """The generated command line and variables resolve to the same model (what kv2x up and
    the compose file use for the children)."""
    import argparse

    cfg = pc.AgentConfig(vehicle="3", connect=(EP, "tcp/127.0.0.1:7448"), latency_ms=2.5,
                         seed=7, topology="knn:2", report=Path("r.json"), scenario="x.toml")
    argv = pc.config_argv(cfg)
    assert "--network" not in argv and "--loss" not in argv  # defaults are left out
    p = argparse.ArgumentParser()
    pc.add_config_arguments(p, pc.AgentConfig)
    assert pc.load_config(pc.AgentConfig, cli=p.parse_args(argv)) == cfg
    assert pc.load_config(pc.AgentConfig, env=pc.config_env(cfg)) == cfg
    plant = pc.PlantConfig(connect=(EP,), wait_spat=True, max_steps=5, deadline_ms=0.1 + 0.2)
    pp = argparse.ArgumentParser()
    pc.add_config_arguments(pp, pc.PlantConfig)
    assert pc.load_config(pc.PlantConfig, cli=pp.parse_args(pc.config_argv(plant))) == plant
    assert pc.load_config(pc.PlantConfig, env=pc.config_env(plant)) == plant
    router = pc.RouterConfig(listen=(EP,), insecure=True, multicast_scouting=False)
    assert pc.config_argv(router) == ["--listen", EP, "--insecure"]


# --------------------------------------------------------------------------------------------
# insecure mode
# --------------------------------------------------------------------------------------------


def test_router_refuses_plain_tcp_without_insecure(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    monkeypatch.delenv("KV2X_ROUTER_INSECURE", raising=False)
    assert router.main(["--listen", "tcp/127.0.0.1:7447"]) == 2
    err = capsys.readouterr().err
    assert "setting 'insecure'" in err and "plain (non-TLS) listen endpoint" in err
    assert "--insecure" in err and "no access control" in err


def test_router_security_of_configs(tmp_path: Path) -> None:
    import zenoh

    from agent.runtime.zenoh_io import make_config
    from infrastructure.security import acl, pki

    fleet = pki.init_pki(tmp_path / "p", 1, zenoh_configs=False)
    secure = acl.router_config(fleet, tmp_path / "p", listen=["tls/127.0.0.1:7447"])

    def conf(d: dict[str, Any]) -> zenoh.Config:
        return make_config("router", listen=[], base=zenoh.Config.from_json5(json.dumps(d)))

    assert router.security_of(conf(secure)) == []
    no_acl = acl.router_config(fleet, tmp_path / "p", listen=["tls/127.0.0.1:7447"], acl=False)
    assert router.security_of(conf(no_acl)) == ["no access control"]
    plain = make_config("router", listen=["tcp/127.0.0.1:7447"])
    assert len(router.security_of(plain)) == 3
    # a plain endpoint next to the TLS one is insecure too
    mixed = {**secure, "listen": {"endpoints": ["tls/127.0.0.1:7447", "tcp/127.0.0.1:7448"]}}
    assert router.security_of(conf(mixed)) == [
        "plain (non-TLS) listen endpoint tcp/127.0.0.1:7448"]


def test_clients_warn_on_plain_tcp(tmp_path: Path, caplog: pytest.LogCaptureFixture) -> None:
    caplog.set_level(logging.WARNING, logger="kv2x.agent")
    assert session.warn_if_plaintext("agent", [EP], None) is True
    assert any("INSECURE" in r.getMessage() and EP in r.getMessage() for r in caplog.records)
    caplog.clear()
    assert session.warn_if_plaintext("agent", ["tls/127.0.0.1:7447"], None) is False
    f = tmp_path / "c.json5"
    f.write_text('{"mode": "client", "connect": {"endpoints": ["tcp/r:7447"]}}')
    assert session.warn_if_plaintext("plant", [], str(f)) is True
    assert [r.getMessage().split(":")[0] for r in caplog.records] == ["plant"]


def test_up_children_get_no_kv2x_variables() -> None:
    from kv2x.up import child_env

    env = child_env({"PATH": "/bin", "KV2X_ZENOH_CONFIG": "x.json5", "KV2X_CONFIG_FILE": "f"})
    assert env == {"PATH": "/bin"}
