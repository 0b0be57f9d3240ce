"""The resolved payload ``kv2x up`` hands each agent (agent/onboard/resolved.py): what the
launcher validated with pydantic comes back equal, and a bad payload is refused with one line
naming the setting or scenario field, the value and the limit (exit 2, before any session)."""

from __future__ import annotations

import json
import subprocess
import sys
from typing import Any

import pytest

from agent.onboard.resolved import decode_payload, encode_payload, main
from agent.runtime.agent_settings import AgentSettings
from agent.runtime.process_config import AgentConfig
from agent.runtime.settings_errors import ConfigError
from agent.scenario import lean
from agent.scenario.model import PAPER_SAFE, scenario_json, scenario_sha256

CFG = AgentConfig.model_validate({"vehicle": "3", "connect": ("tcp/127.0.0.1:1",),
                                  "network": "n", "topology": "knn:2", "latency_ms": 1.5})


def _doc() -> dict[str, Any]:
    return json.loads(encode_payload(CFG.model_dump(mode="json"), scenario_json(PAPER_SAFE)))


def test_payload_round_trip() -> None:
    cfg, scenario = decode_payload(json.dumps(_doc()))
    assert isinstance(cfg, AgentSettings) and isinstance(scenario, lean.Scenario)
    assert (cfg.vehicle, cfg.topology, cfg.latency_ms, cfg.connect) == (
        "3", "knn:2", 1.5, ("tcp/127.0.0.1:1",))
    assert scenario_sha256(scenario) == scenario_sha256(PAPER_SAFE)


def _with(path: tuple[str, ...], value: Any) -> str:
    doc = _doc()
    node = doc
    for k in path[:-1]:
        node = node[k]
    if value is None and path[-1] == "-":
        del node[path[-2]]
    else:
        node[path[-1]] = value
    return json.dumps(doc)


@pytest.mark.parametrize(
    ("payload", "setting", "detail"),
    [
        ("not json", "payload", "not JSON"),
        ("[]", "payload", "expected a JSON object, got list"),
        (_with(("colour",), 1), "payload", r"unknown \['colour'\]"),
        (_with(("payload_version",), 2), "payload_version",
         "2 refused: this agent reads version 1"),
        (_with(("settings",), "x"), "settings", "expected an object"),
        (_with(("settings", "loss"), 1.5), "loss", r"1\.5 refused: Expected `float` <= 1\.0"),
        (_with(("settings", "vehicle"), "a/b"), "vehicle", "'a/b' refused"),
        (_with(("settings", "colour"), 1), "colour", "unknown setting"),
        (_with(("settings", "connect"), ["udp/x"]), "connect", "udp/x"),
        (_with(("scenario", "grid", "rows"), 99), "scenario.grid.rows",
         "99 refused: Expected `int` <= 20"),
        (_with(("scenario", "design", "speed_mps"), 20.0), "scenario",
         "design.speed_mps=20.0 must be <= speed_limit_mps=13.89"),
        (_with(("scenario", "sim", "dt_s"), "0.1"), "scenario.sim.dt_s",
         "'0.1' refused: Expected `float`, got `str`"),
    ],
)
def test_bad_payload_is_refused_naming_the_setting_value_and_limit(
    payload: str, setting: str, detail: str
) -> None:
    with pytest.raises(ConfigError, match=detail) as info:
        decode_payload(payload)
    assert info.value.setting.startswith(setting), info.value.setting
    assert "resolved payload" in str(info.value)


def test_process_exits_2_with_one_line_on_a_bad_payload(capsys: pytest.CaptureFixture[str]) -> None:
    assert main([_with(("scenario", "grid", "rows"), 99)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("kv2x agent: error: setting 'scenario.grid.rows'")
    assert main([]) == 2


def test_process_entry_runs_as_a_module() -> None:
    out = subprocess.run([sys.executable, "-m", "agent.onboard.resolved", "{}"],
                         capture_output=True, text=True, timeout=120)
    assert out.returncode == 2
    assert "setting 'payload' (resolved payload): keys must be" in out.stderr


def test_up_starts_each_agent_on_its_resolved_payload(
    tmp_path: Any, monkeypatch: pytest.MonkeyPatch
) -> None:
    """``kv2x up`` gives every agent ``-m agent.onboard.resolved PAYLOAD``: its own settings
    (vehicle id, seed, report) and the run's scenario."""
    from agent.scenario.model import PAPER
    from tests import helpers

    raw: list[list[str]] = []

    def keep(argv: list[str]) -> list[str]:
        raw.append(argv)
        return argv

    monkeypatch.setattr(helpers, "as_flag_argv", keep)
    helpers.capture_up_children(monkeypatch, 2, tmp_path / "up", network="n", latency_ms=1.5)
    agents = [a for a in raw if a[2] == "agent.onboard.resolved"]
    assert len(agents) == 2 and all(len(a) == 4 for a in agents)
    for i, argv in enumerate(agents):
        cfg, scenario = decode_payload(argv[3])
        assert (cfg.vehicle, cfg.seed, cfg.network, cfg.latency_ms) == (str(i), i, "n", 1.5)
        assert cfg.report is not None and cfg.report.endswith(f"agents/{i}.json")
        assert scenario_sha256(scenario) == scenario_sha256(PAPER)
