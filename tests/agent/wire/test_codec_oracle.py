"""The msgspec codec refuses and accepts exactly what the pydantic codec did.

Every case starts from a valid message of one kind (``message_strategies``), takes its JSON and
applies one mutation (missing field, extra field, wrong type, out-of-range or non-finite
number, bad id, wrong version, truncation, oversize, or an arbitrary JSON value in a field),
then decodes the bytes with both codecs: the old one is the frozen pydantic copy in
``pydantic_oracle``. Both accept (with equal decoded values) or both refuse; when pydantic
found exactly one fault they give the same :class:`wire.DropReason`. (msgspec stops at the
first fault, so with several faults in one payload only the refusal is compared: see
:mod:`agent.wire.struct_errors`.)
"""

from __future__ import annotations

import json
import math
from typing import Any

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from agent import wire
from agent.wire.codec import decode_as
from tests.agent.wire import pydantic_oracle as oracle
from tests.agent.wire.message_strategies import KWARGS

LIMIT = 8192
"""Byte limit given to both codecs (above every valid message drawn, below some mutations)."""
BIG = "__1e400__"
"""Placeholder for a number literal that overflows a double (json.dumps cannot write one)."""

NASTY: list[Any] = [
    None, True, False, 0, -1, 1, 2, 3, 2**31, 2**63 - 1, 2**63, 2**64, -(2**63), 10**30, 1.5,
    -0.0, 1e-310, 100.0, 100.000001, 1e6, 1000000.0001, -1e6 - 1, 1e9 + 1, 1e308,
    -1e-300, 1.0000001, -1.0, 30.000001, -30.000001, 100000.001, -100000.001, 1000001,
    86400.001, 1000000000.001, 0.5, 7.0, -7.0, 2 * math.pi,
    math.nan, math.inf, -math.inf, BIG, "", "x", "1", "1.0", "a/b", "a b", "a\n", "a\u00a0",
    "x" * 64, "x" * 65, "qp", "hold", "bogus", "liveliness", "position", "rate", [], [0.0],
    [math.nan], ["a"], [1.0] * 201, ["v1", "v1"], ["x" * 65], {}, {"a": 1}, [[1]],
]  # fmt: skip
json_values = st.recursive(
    st.none() | st.booleans() | st.floats() | st.integers() | st.text(max_size=8),
    lambda kids: (
        st.lists(kids, max_size=4) | st.dictionaries(st.text(max_size=6), kids, max_size=3)
    ),
    max_leaves=8,
)


def dumps(doc: Any) -> bytes:
    return json.dumps(doc, separators=(",", ":")).encode().replace(f'"{BIG}"'.encode(), b"1e400")


@st.composite
def mutated(draw: st.DrawFn, doc: dict[str, Any]) -> tuple[str, bytes]:
    fields = sorted(doc)
    how = draw(st.sampled_from(
        ["keep", "drop", "extra", "nasty", "any", "version", "truncate", "pad", "nested"]
    ))  # fmt: skip
    doc = dict(doc)
    if how == "drop":
        del doc[draw(st.sampled_from(fields))]
    elif how == "extra":
        doc[draw(st.sampled_from(["junk", "colour", "Seq", "phase_rad", "spat_"]))] = draw(
            st.sampled_from(NASTY)
        )
    elif how == "nasty":
        doc[draw(st.sampled_from(fields))] = draw(st.sampled_from(NASTY))
    elif how == "any":
        doc[draw(st.sampled_from(fields))] = draw(json_values)
    elif how == "version":
        doc["schema_version"] = draw(st.sampled_from([1, 3, 9, -2, "2", True, 2.0, None]))
    elif how == "nested":
        lists = [f for f in fields if isinstance(doc[f], list | dict) and doc[f]]
        if lists:
            name = draw(st.sampled_from(lists))
            doc[name] = _mutate_inside(draw, doc[name])
    payload = dumps(doc)
    if how == "truncate":
        payload = payload[: draw(st.integers(0, len(payload) - 1))]
    elif how == "pad":  # whitespace is valid JSON: only the size limit speaks
        payload = payload + b" " * draw(st.integers(0, LIMIT))
    return how, payload


def _mutate_inside(draw: st.DrawFn, node: Any) -> Any:
    if isinstance(node, list):
        node = list(node)
        i = draw(st.integers(0, len(node) - 1))
        node[i] = (
            _mutate_inside(draw, node[i])
            if isinstance(node[i], list | dict) and node[i] and draw(st.booleans())
            else draw(st.sampled_from(NASTY))
        )
        return node
    node = dict(node)
    key = draw(st.sampled_from(sorted(node)))
    if isinstance(node[key], list | dict) and node[key] and draw(st.booleans()):
        node[key] = _mutate_inside(draw, node[key])
    elif draw(st.booleans()):
        node[key] = draw(st.sampled_from(NASTY))
    else:
        del node[key]
    return node


def outcome(decode: Any, *args: Any) -> tuple[Any, wire.WireError | None]:
    try:
        return decode(*args), None
    except wire.WireError as exc:
        return None, exc


def stricter_by_design(payload: bytes) -> str | None:
    """Why the msgspec codec may refuse this payload although pydantic accepted it (the known,
    intended differences), or None."""
    try:
        doc = json.loads(payload)
    except ValueError:
        return None
    version = doc.get("schema_version") if isinstance(doc, dict) else None
    if type(version) is float and version == wire.SCHEMA_VERSION:
        return "schema_version 2.0: pydantic's Literal[2] compared by equality"
    if any(type(v) is bool or (type(v) is float and v.is_integer())
           for v in _nested_versions(doc)):
        return "a nested schema_version true or 1.0: pydantic's lax int takes it as 1"
    return None


def _nested_versions(node: Any, top: bool = True) -> list[Any]:
    """Every ``schema_version`` value below the top level of ``node`` (e.g. ``spat``'s)."""
    if isinstance(node, list):
        return [v for item in node for v in _nested_versions(item, False)]
    if not isinstance(node, dict):
        return []
    own = [node["schema_version"]] if "schema_version" in node and not top else []
    return own + [v for item in node.values() for v in _nested_versions(item, False)]


def check_same(name: str, payload: bytes) -> None:
    new, new_err = outcome(decode_as, getattr(wire, name), payload)
    if len(payload) > LIMIT:
        assert new_err is not None and new_err.reason is wire.DropReason.OVERSIZED
    new, new_err = outcome(lambda: decode_as(getattr(wire, name), payload, max_bytes=LIMIT))
    old, old_err = outcome(lambda: oracle.decode(oracle.MODELS[name], payload, LIMIT))
    if old_err is None and new_err is not None and stricter_by_design(payload):
        assert new_err.reason is wire.DropReason.MALFORMED
        return
    if old_err is None:
        assert new_err is None, f"new refuses what pydantic accepted: {new_err}"
        assert json.loads(wire.encode(new)) == json.loads(oracle.encode(old))
        return
    assert new_err is not None, f"new accepts what pydantic refused: {old_err}"
    if old_err.errors <= 1:  # type: ignore[attr-defined]
        assert new_err.reason is old_err.reason, f"new: {new_err}\nold: {old_err}"
    assert new_err.detail.startswith(name) or new_err.reason is wire.DropReason.OVERSIZED


@pytest.mark.parametrize("name", sorted(KWARGS))
@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(data=st.data())
def test_old_and_new_codecs_agree_on_mutations(name: str, data: st.DataObject) -> None:
    msg = getattr(wire, name)(**data.draw(KWARGS[name]))
    doc = json.loads(wire.encode(msg))
    how, payload = data.draw(mutated(doc))
    check_same(name, payload)


@pytest.mark.parametrize("name", sorted(KWARGS))
@settings(max_examples=4, deadline=None)
@given(data=st.data())
def test_old_and_new_codecs_agree_on_every_field_and_value(name: str, data: st.DataObject) -> None:
    """Exhaustive: each field of a drawn message missing, and set to each value of NASTY."""
    msg = getattr(wire, name)(**data.draw(KWARGS[name]))
    doc = json.loads(wire.encode(msg))
    check_same(name, dumps(doc))
    for field in sorted(doc):
        check_same(name, dumps({k: v for k, v in doc.items() if k != field}))
        for value in NASTY:
            check_same(name, dumps({**doc, field: value}))
    check_same(name, dumps({**doc, "junk": 1}))
    payload = dumps(doc)
    for end in range(len(payload)):  # truncated anywhere
        check_same(name, payload[:end])


@pytest.mark.parametrize("name", sorted(KWARGS))
@settings(max_examples=50, deadline=None)
@given(data=st.data())
def test_old_encoding_decodes_to_the_same_message(name: str, data: st.DataObject) -> None:
    """Mixed fleets: what the pydantic codec wrote, the msgspec codec reads, and back."""
    kwargs = data.draw(KWARGS[name])
    new = getattr(wire, name)(**kwargs)
    old = oracle.MODELS[name](**oracle.old_kwargs(kwargs))
    assert decode_as(type(new), oracle.encode(old), max_bytes=LIMIT) == new
    assert wire.encode(new) == oracle.encode(old)  # byte for byte
    assert json.loads(oracle.encode(oracle.decode(type(old), wire.encode(new), LIMIT))) == (
        json.loads(wire.encode(new))
    )


@pytest.mark.parametrize(
    "payload",
    [b"", b"null", b"[]", b"{}", b"not json", b"\xff\xfe", b'{"seq":', b"{" * 5000, b"1e400",
     b'{"schema_version":2,"schema_version":3}', b'{"sender_id":"\\ud800"}'],
)  # fmt: skip
@pytest.mark.parametrize("name", sorted(KWARGS))
def test_garbage_refused_alike(name: str, payload: bytes) -> None:
    check_same(name, payload)
