"""The agent's msgspec settings (``agent.runtime.agent_settings.AgentSettings``) are the twin
of its pydantic config (``AgentConfig``): the same fields in the same order, defaults, bounds
and choices, and the same documents accepted (with equal values) and refused. The pydantic
model is the oracle, as ``tests/agent/wire/test_codec_oracle.py`` does for the wire codec.

The one deliberate difference: AgentConfig's text fields (``strict=False``) also take a number
(``vehicle = 7`` in a file); the settings document is the JSON of a validated config, where
they are strings, so AgentSettings takes a string only (:func:`looser`).
"""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path
from typing import Any, get_args

import annotated_types as at
import msgspec
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from pydantic import ValidationError
from pydantic.types import Strict

from agent.onboard.control import AgentRun
from agent.runtime import process_config as pc
from agent.runtime.agent_settings import (
    AgentSettings,
    SettingsError,
    agent_settings,
    decode_agent_settings,
)
from agent.runtime.process_config import AgentConfig
from agent.scenario.model import PAPER

EP = "tcp/127.0.0.1:7447"
VALID = AgentConfig(vehicle="3", connect=(EP,)).model_dump(mode="json")
"""A valid settings document (the JSON form of a validated config)."""

NASTY: list[Any] = [
    None, True, False, 0, -1, 1, 7, 2**63 - 1, 2**63, 2**64, -(2**63), 1.5, -0.0, 0.0, 1e-310,
    0.3, 1.0, 1.0000001, -1e-9, 1e6, 1000000.0001, 1e308, math.nan, math.inf, -math.inf, "",
    "x", "7", "a b", "a/b", "x" * 64, "x" * 65, "INFO", "info", "kuramoto-slots", "frozen_phase",
    "tcp/127.0.0.1:7447", "tcp/x", "udp/[::1]:9", "/tmp/z.json5", [], [EP], ["tcp/x"], [7],
    ["3"], ["a b"], {}, {"a": 1},
]  # fmt: skip


def pydantic_verdict(doc: dict[str, Any]) -> AgentSettings | None:
    """The oracle: the settings of ``doc`` validated by AgentConfig, or None if refused."""
    try:
        cfg = AgentConfig.model_validate_json(json.dumps(doc))
    except ValidationError:
        return None
    return agent_settings(cfg)


def msgspec_verdict(doc: dict[str, Any]) -> AgentSettings | None:
    try:
        return decode_agent_settings(json.dumps(doc))
    except SettingsError:
        return None


def looser(field: str, value: Any) -> bool:
    """Where AgentConfig takes what AgentSettings refuses by design (module docstring): a
    number in a text field (pydantic's ``strict=False`` fields)."""
    text = any(isinstance(m, Strict) and m.strict is False
               for m in AgentConfig.model_fields[field].metadata)
    return text and isinstance(value, (int, float)) and not isinstance(value, bool)


def test_fields_order_and_defaults_match() -> None:
    fields = AgentConfig.model_fields
    assert AgentSettings.__struct_fields__ == tuple(fields)
    twin = msgspec.inspect.type_info(AgentSettings)
    assert isinstance(twin, msgspec.inspect.StructType)
    for f in twin.fields:
        pyd = fields[f.name]
        if pyd.is_required():
            assert f.required, f.name
        else:
            default = pyd.default if pyd.default is None else type(pyd.default)(pyd.default)
            got = f.default
            assert (str(got) if default is not None and f.name in ("zenoh_config", "report")
                    else got) == default, f.name


def _bounds(metadata: list[Any]) -> dict[str, float]:
    out: dict[str, float] = {}
    for m in metadata:
        for kind in ("ge", "gt", "le", "lt"):
            if isinstance(m, getattr(at, kind.capitalize())):
                out[kind] = getattr(m, kind)
    return out


def test_bounds_and_choices_match() -> None:
    info = msgspec.inspect.type_info(AgentSettings)
    assert isinstance(info, msgspec.inspect.StructType)
    twin = {f.name: f.type for f in info.fields}
    checked = 0
    for name, pyd in AgentConfig.model_fields.items():
        t = twin[name]
        if isinstance(t, msgspec.inspect.FloatType):
            got = {k: getattr(t, k) for k in ("ge", "gt", "le", "lt") if getattr(t, k) is not None}
            assert got == _bounds(pyd.metadata), name
            checked += 1
        elif isinstance(t, msgspec.inspect.LiteralType):
            assert set(t.values) == set(get_args(pyd.annotation)), name
            checked += 1
    floats = {n for n, f in AgentConfig.model_fields.items() if f.annotation is float}
    assert floats == {n for n, t in twin.items() if isinstance(t, msgspec.inspect.FloatType)}
    assert checked == len(floats) + 3 == 12  # 9 numbers, 3 choices
    ids = {n for n, t in twin.items() if getattr(t, "pattern", None) == pc.ID_PATTERN}
    assert ids == set(pc._ID_LABELS) & set(AgentConfig.model_fields)


def test_a_validated_config_converts_with_equal_values() -> None:
    cfg = AgentConfig(vehicle="5", connect=(EP, "tls/host:7448"), report=Path("r.json"),
                      zenoh_config=Path("v.json5"), fault="phase_plus_pi", fault_vehicles=("5",),
                      barrier_ms=120.0)
    s = agent_settings(cfg)
    assert json.loads(msgspec.json.encode(s)) == cfg.model_dump(mode="json")
    assert (s.lies, s.barrier_timeout_s) == (cfg.lies, cfg.barrier_timeout_s) == (True, 0.12)
    assert decode_agent_settings(cfg.model_dump_json()) == s
    assert agent_settings(s) is s


@pytest.mark.parametrize("field", [f for f in AgentConfig.model_fields])
@pytest.mark.parametrize("value", NASTY, ids=repr)
def test_one_field_mutated_both_accept_or_both_refuse(field: str, value: Any) -> None:
    doc = {**VALID, field: value}
    if isinstance(value, float) and not math.isfinite(value):
        return  # json.dumps writes NaN/Infinity, which is no JSON: both refuse it (below)
    want, got = pydantic_verdict(doc), msgspec_verdict(doc)
    if want is not None and got is None and looser(field, value):
        return
    assert got == want, (field, value)


def test_missing_unknown_and_non_json() -> None:
    docs: list[dict[str, Any]] = [{k: v for k, v in VALID.items() if k != "vehicle"},
                                  {**VALID, "bogus": 1}]
    for doc in (*docs,
                {**VALID, "connect": [], "zenoh_config": None}):
        assert pydantic_verdict(doc) is None and msgspec_verdict(doc) is None
    for text in ('{"vehicle": "1", "connect": ["tcp/a:1"], "latency_ms": NaN}',
                 '{"vehicle": "1", "connect": ["tcp/a:1"], "loss": Infinity}', "[]", "{", ""):
        with pytest.raises(SettingsError):
            decode_agent_settings(text)


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.dictionaries(st.sampled_from(sorted(AgentConfig.model_fields)),
                       st.sampled_from(NASTY[:-6]), max_size=3))
def test_several_fields_mutated(mutation: dict[str, Any]) -> None:
    if any(isinstance(v, float) and not math.isfinite(v) for v in mutation.values()):
        return
    doc = {**VALID, **mutation}
    want, got = pydantic_verdict(doc), msgspec_verdict(doc)
    if want is not None and got is None and any(looser(k, v) for k, v in mutation.items()):
        return
    assert got == want, mutation


@pytest.mark.parametrize(("mutation", "names"), [
    ({"latency_ms": -1.5}, ["'latency_ms'", "-1.5", ">= 0.0"]),
    ({"loss": 2}, ["'loss'", "2", "<= 1.0"]),
    ({"peer_timeout_s": 0}, ["'peer_timeout_s'", "0", "> 0.0"]),
    ({"vehicle": "a b"}, ["'vehicle'", "'a b'", "[A-Za-z0-9_.-]{1,64}"]),
    ({"fault": "lie"}, ["'fault'", "'lie'"]),
    ({"connect": ["tcp/x"]}, ["'connect'", "tcp/x", "<host>:<port>"]),
    ({"colour": "red"}, ["'colour'", "unknown setting"]),
])  # fmt: skip
def test_a_refusal_names_field_value_and_limit(mutation: dict[str, Any], names: list[str]) -> None:
    with pytest.raises(SettingsError) as err:
        decode_agent_settings(json.dumps({**VALID, **mutation}))
    for text in names:
        assert text in str(err.value)
    assert err.value.setting == next(iter(mutation))


def test_constructed_in_code_is_checked_and_frozen() -> None:
    with pytest.raises(SettingsError, match="latency_ms"):
        AgentSettings(vehicle="1", connect=(EP,), latency_ms=math.inf)
    with pytest.raises(SettingsError, match="vehicle"):
        AgentSettings(vehicle="a/b", connect=(EP,))
    s = AgentSettings(vehicle="1", connect=(EP,))
    with pytest.raises(AttributeError):
        s.seed = 2  # type: ignore[misc]
    with pytest.raises(SettingsError, match="loss"):
        msgspec.structs.replace(s, loss=1.5)


def test_the_agent_runs_on_the_settings_twin() -> None:
    cfg = AgentConfig(vehicle="0", connect=(EP,), topology="knn:3", seed=4)
    run = AgentRun(cfg, PAPER)
    assert isinstance(run.cfg, AgentSettings) and run.cfg == agent_settings(cfg)
    twin = AgentRun(agent_settings(cfg), PAPER)
    assert (twin.selection, twin.vid, twin.dt_ns) == (run.selection, run.vid, run.dt_ns)


def test_the_settings_module_imports_no_pydantic() -> None:
    code = ("import sys, agent.runtime.agent_settings as m; "
            "print(sorted(k for k in sys.modules if k.split('.')[0] == 'pydantic'))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True, timeout=60).stdout
    assert out.strip() == "[]"
